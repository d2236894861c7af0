"""``submission.validate``: a predictions file of float64 actions is scored as its float32 values (the
contract's type), bit for bit the same as the float32 file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from spvtp_bench.scoring import score
from spvtp_bench.submission import load_gt, validate_predictions


def _write(path: Path, gt_dir: Path, ids: list[str], actions: np.ndarray, value_type: pa.DataType) -> Path:
    protocol = json.loads((gt_dir / "protocol.json").read_text())
    rows = [list(map(float, row)) for row in actions.reshape(len(ids), -1)]
    table = pa.table({"sample_id": pa.array(ids), "actions": pa.array(rows, pa.list_(value_type))},
                     metadata={"spvtp.protocol_id": protocol["protocol_id"], "spvtp.model": "f64"})
    pq.write_table(table, path)
    return path


def test_float64_actions_are_read_as_their_float32_values(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    rng = np.random.default_rng(3)
    pred = gt.actions.astype(np.float64).copy()
    pred[..., :9] += rng.normal(0, 0.02, pred[..., :9].shape)
    rounded = pred.astype(np.float32).astype(np.float64)
    assert not np.array_equal(pred, rounded)  # the premise: float32 changes these values
    ids = [str(s) for s in gt.sample_ids]
    f64 = _write(tmp_path / "f64.parquet", tiny_gt, ids, pred, pa.float64())
    f32 = _write(tmp_path / "f32.parquet", tiny_gt, ids, pred.astype(np.float32), pa.float32())
    report = validate_predictions([f64], gt)
    assert report.ok and report.predictions is not None
    ((rows, acts),) = report.predictions.groups.values()
    np.testing.assert_array_equal(acts, rounded[rows])
    s64, s32 = score([f64], gt_dir=tiny_gt), score([f32], gt_dir=tiny_gt)
    for scope in s32:
        assert s64[scope]["metrics"] == s32[scope]["metrics"], scope
