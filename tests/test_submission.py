"""Ground-truth bundle and the predictions contract: every validate error code from a crafted bad file."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.errors import SubmissionError
from spvtp_bench.protocol import load_manifest
from spvtp_bench.submission import load_gt, lookup_gt, validate_predictions, write_predictions


def test_bundle_content_matches_the_dataset(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    ds = EgoSPTDataset(tiny_root, manifest=load_manifest(tiny_manifest_path), split="val", frames=False)
    assert gt.sample_ids.tolist() == [s.sample_id for s in ds.samples]
    np.testing.assert_array_equal(gt.actions, np.stack([s.future for s in ds]))
    np.testing.assert_array_equal(gt.endpoint_step, gt.t + 16)
    protocol = json.loads((tiny_gt / "protocol.json").read_text())
    assert protocol["manifest_sha256"] == load_manifest(tiny_manifest_path).sha256
    assert protocol["horizon"] == 16 and protocol["thresholds"]["gripper_open_mm"] == 30.0
    ep = gt.episodes[gt.episode_keys[0]]
    assert ep["positions"].shape == (len(ep["frame_index"]), 3) and ep["rotations"].shape[1:] == (3, 3)
    assert load_gt(lookup_gt(gt.protocol_id)).protocol_id == gt.protocol_id  # the latest bundle of this protocol


def test_bundle_is_reproducible_and_tamper_evident(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    from spvtp_bench.submission import build_gt

    build_gt(tiny_root, load_manifest(tiny_manifest_path), tmp_path / "gt2", register=False)
    for name in ("protocol.json", "samples.parquet", "episodes.parquet"):
        assert (tmp_path / "gt2" / name).read_bytes() == (tiny_gt / name).read_bytes()
    p = json.loads((tmp_path / "gt2" / "protocol.json").read_text())
    p["horizon"] = 15
    (tmp_path / "gt2" / "protocol.json").write_text(json.dumps(p))
    with pytest.raises(SubmissionError, match="does not match"):
        load_gt(tmp_path / "gt2")


def good_file(gt_dir: Path, path: Path, **kw: object) -> Path:
    gt = load_gt(gt_dir)
    return write_predictions(path, gt.sample_ids, gt.actions, gt.protocol_id, "oracle", **kw)  # type: ignore[arg-type]


def rewrite(path: Path, fn: Callable[[pa.Table], pa.Table]) -> None:
    pq.write_table(fn(pq.read_table(path)), path)


def set_actions(table: pa.Table, acts: np.ndarray) -> pa.Table:
    col = pa.FixedSizeListArray.from_arrays(pa.array(acts.astype(np.float32).reshape(-1)), 160)
    return table.set_column(table.column_names.index("actions"), "actions", col)


def acts_of(table: pa.Table) -> np.ndarray:
    return table.column("actions").combine_chunks().flatten().to_numpy().reshape(-1, 16, 10).copy()


def bad_not_parquet(p: Path) -> None:
    p.write_bytes(b"definitely not parquet")


def bad_missing_column(p: Path) -> None:
    rewrite(p, lambda t: t.drop_columns(["actions"]))


def bad_wrong_type(p: Path) -> None:
    rewrite(p, lambda t: t.set_column(0, "sample_id", pa.array(range(t.num_rows), pa.int64())))


def bad_wrong_length(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        rows = [v[:150] if i == 3 else v for i, v in enumerate(t.column("actions").to_pylist())]
        return t.set_column(t.column_names.index("actions"), "actions", pa.array(rows, pa.list_(pa.float32())))

    rewrite(p, f)


def bad_missing_ids(p: Path) -> None:
    rewrite(p, lambda t: t.slice(0, t.num_rows - 2))


def bad_extra_ids(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        ids = t.column("sample_id").to_pylist()
        ids[0] = "scene9/put_fork1_to_plate1/episode_000@4"
        return t.set_column(0, "sample_id", pa.array(ids, pa.string()))

    rewrite(p, f)


def bad_duplicate_ids(p: Path) -> None:
    rewrite(p, lambda t: pa.concat_tables([t, t.slice(0, 1)]))


def bad_nan(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[2, 5, 0] = np.nan
        a[3, 0, 9] = np.inf
        return set_actions(t, a)

    rewrite(p, f)


def bad_degenerate(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[1, 0, 3:9] = [1, 0, 0, 2, 0, 0]
        a[4, 7, 3:9] = 0
        return set_actions(t, a)

    rewrite(p, f)


def bad_gripper(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[0, 0, 9] = -0.01
        a[5, 0, 9] = 0.5
        return set_actions(t, a)

    rewrite(p, f)


def bad_protocol(p: Path) -> None:
    rewrite(p, lambda t: t.replace_schema_metadata({b"spvtp.protocol_id": b"0" * 64, b"spvtp.model": b"m"}))


def bad_no_model(p: Path) -> None:
    rewrite(p, lambda t: t.replace_schema_metadata({k: v for k, v in t.schema.metadata.items() if k != b"spvtp.model"}))


BAD = [
    (bad_not_parquet, "not_parquet", 0),
    (bad_missing_column, "missing_column", 0),
    (bad_wrong_type, "wrong_type", 0),
    (bad_wrong_length, "wrong_length", 1),
    (bad_missing_ids, "missing_ids", 2),
    (bad_extra_ids, "extra_ids", 1),
    (bad_duplicate_ids, "duplicate_ids", 1),
    (bad_nan, "non_finite", 2),
    (bad_degenerate, "degenerate_rotation", 2),
    (bad_gripper, "gripper_out_of_range", 2),
    (bad_protocol, "protocol_mismatch", 0),
    (bad_no_model, "missing_metadata", 0),
]


@pytest.mark.parametrize("make_bad, code, count", BAD, ids=[c for _, c, _ in BAD])
def test_each_error_code(tiny_gt: Path, tmp_path: Path, make_bad: Callable[[Path], None], code: str, count: int) -> None:
    p = good_file(tiny_gt, tmp_path / "pred.parquet")
    make_bad(p)
    report = validate_predictions([p], load_gt(tiny_gt))
    codes = [i.code for i in report.issues]
    assert code in codes, codes
    issue = report.issues[codes.index(code)]
    assert issue.fix and issue.file == str(p)
    if count:
        assert issue.count == count and len(issue.examples) == min(count, 5)
    runner = CliRunner()
    r = runner.invoke(main, ["validate", str(p), "--gt", str(tiny_gt), "--json"])
    assert r.exit_code == 1 and code in {i["code"] for i in json.loads(r.output)["issues"]}
    r = runner.invoke(main, ["score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and code in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "out" / "all" / "summary.json").exists()


def test_clean_file_validates_and_partial_is_allowed(tiny_gt: Path, tmp_path: Path) -> None:
    p = good_file(tiny_gt, tmp_path / "p.parquet", seed=3)
    assert validate_predictions([p], load_gt(tiny_gt)).ok
    bad_missing_ids(p)
    rep = validate_predictions([p], load_gt(tiny_gt), allow_partial=True)
    assert rep.ok
    (label, cov), = rep.coverage.items()
    assert cov["n_scored"] == cov["n_total"] - 2


def test_write_predictions_rejects_bad_shapes(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    with pytest.raises(SubmissionError, match=r"\(N, H, 10\)"):
        write_predictions(tmp_path / "x.parquet", gt.sample_ids, gt.actions[:, :, :9], gt.protocol_id, "m")
    assert not (tmp_path / "x.parquet").exists()
