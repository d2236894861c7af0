"""The main job end to end, against the committed reference results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.metrics.core import METRIC_KEYS
from tests.helpers import protocol_change_note

REFERENCE = Path(__file__).resolve().parents[1] / "reference_results"


def test_demo_reproduces_reference_results(tiny_root: Path, tmp_path: Path) -> None:
    """Regenerate with: spvtp-bench reference --scale tiny --work /tmp/ref-tiny (see tests/test_reference.py)"""
    out = tmp_path / "demo"
    out.mkdir()
    (out / "egospt-tiny").symlink_to(tiny_root)  # reuse the session's synthetic data
    r = CliRunner().invoke(main, ["demo", "--scale", "tiny", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "reusing synthetic EgoSPT" in r.output and "leaderboard" in r.output
    for ref_file in sorted((REFERENCE / "synthetic-tiny").glob("*.json")):
        if ref_file.stem in ("stats", "timing"):
            continue
        ref = json.loads(ref_file.read_text())
        got = json.loads((out / "eval" / ref_file.stem / "all" / "summary.json").read_text())
        assert got["protocol_id"] == ref["protocol_id"], protocol_change_note()
        for k in METRIC_KEYS:
            assert got["metrics"][k] == pytest.approx(ref["metrics"][k], rel=1e-6, abs=1e-9), (ref_file.stem, k)
    for name in ("zero-motion", "constant-velocity", "mean-chunk", "nearest-neighbour", "prompt-retrieval"):
        assert name in r.output


def test_demo_scores_spots_reference_predictions_when_their_protocol_is_this_runs(
        tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    """SPOT's rows in the demo come from committed prediction files: one row per variant over its seeds, scored
    as `score` scores them; files made for another protocol are left out with a note, not an error."""
    import pyarrow.parquet as pq

    from spvtp_bench.demo import spot_reference_rows
    from spvtp_bench.scoring import score

    folder = tmp_path / "predictions"
    for variant, seeds in (("vision_bbox_and_bbox", (0, 1)), ("none", (0,))):
        for seed in seeds:
            r = CliRunner().invoke(main, ["predict", "--predictor", "mean-chunk", "--data-root", str(tiny_root),
                                          "--manifest", str(tiny_manifest_path), "--variant", variant, "--seed",
                                          str(seed), "--quiet", "--out", str(folder / variant / f"seed{seed}.parquet")])
            assert r.exit_code == 0, r.output
    pid = json.loads((tiny_gt / "protocol.json").read_text())["protocol_id"]
    lines: list[str] = []
    rows = spot_reference_rows(tiny_gt, tmp_path / "eval", pid, echo=lines.append, folder=folder)
    assert sorted(rows) == ["SPOT none", "SPOT vision_bbox_and_bbox"]
    assert rows["SPOT vision_bbox_and_bbox"]["seeds"] == [0, 1] and rows["SPOT none"]["seeds"] == [0]
    want = score(sorted((folder / "vision_bbox_and_bbox").glob("*.parquet")), gt_dir=tiny_gt)["all"]
    assert rows["SPOT vision_bbox_and_bbox"]["metrics"] == want["metrics"]
    assert (tmp_path / "eval" / "spot-none" / "all" / "summary.json").is_file()

    f = folder / "none" / "seed0.parquet"
    table = pq.read_table(f)
    meta = dict(table.schema.metadata)
    meta[b"spvtp.protocol_id"] = b"0" * 64
    pq.write_table(table.replace_schema_metadata(meta), f)
    lines.clear()
    assert spot_reference_rows(tiny_gt, tmp_path / "eval2", pid, echo=lines.append, folder=folder) == {}
    assert any("not shown" in line and "000000" in line for line in lines)
    assert spot_reference_rows(tiny_gt, tmp_path / "eval3", pid, echo=lines.append, folder=tmp_path / "none") == {}
