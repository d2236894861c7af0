"""The main job end to end, against the committed reference results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.metrics.core import METRIC_KEYS
from tests.helpers import float_paths_note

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
        assert got["protocol_id"] == ref["protocol_id"], float_paths_note()
        for k in METRIC_KEYS:
            assert got["metrics"][k] == pytest.approx(ref["metrics"][k], rel=1e-6, abs=1e-9), (ref_file.stem, k)
    for name in ("zero-motion", "constant-velocity", "mean-chunk", "nearest-neighbour", "prompt-retrieval"):
        assert name in r.output
