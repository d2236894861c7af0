"""The committed calibration of the twin on synthetic-small holds what the protocol promises.

Regenerate: ``spvtp-bench closed-loop calibrate --data-root <synth --scale small --seed 0> --manifest
protocols/synthetic-small/split_manifest.json --out reference_results/synthetic-small/closed-loop/calibration``.
"""

from __future__ import annotations

import json
from pathlib import Path

from spvtp_bench.closed_loop.run import RULES, read_rollouts

FOLDER = Path(__file__).resolve().parents[2] / "reference_results" / "synthetic-small" / "closed-loop" / "calibration"


def test_the_committed_calibration_passes_under_todays_rules() -> None:
    doc = json.loads((FOLDER / "calibration.json").read_text())
    assert doc["rules"] == RULES and doc["passes"] is True
    open_loop = json.loads((FOLDER.parents[1] / "zero-motion.json").read_text())  # the same protocol
    assert doc["protocol_id"] == open_loop["protocol_id"]
    checks = {c["check"]: c for c in doc["checks"]}
    assert checks["replay"]["success"] >= 0.95 and checks["replay"]["n"] == 24
    assert [f["defect"] for f in checks["replay"]["failures"]] == ["release_lost"]
    assert checks["replay-physical"]["success"] == 1.0 and checks["zero-motion"]["success"] == 0.0
    assert checks["expert"]["success"] == 1.0 and checks["expert-perturbed"]["success"] == 1.0
    assert checks["expert-perturbed"]["start_offset_m"] == 0.05
    for name in ("demonstration-future", "zero-motion", "expert", "expert-perturbed"):
        rows = read_rollouts(FOLDER / name)
        assert len(rows) == 24
        assert sum(r["success"] for r in rows) / 24 == checks[name]["success"]


def test_the_readme_tables_show_the_closed_loop_success_of_the_same_models(tmp_path: Path) -> None:
    from spvtp_bench.reference.baselines import closed_loop_cell, closed_loop_success, reference_table
    from spvtp_bench.reference.spot import spot_table

    small = FOLDER.parents[1]
    assert closed_loop_cell(small, "prompt-retrieval") == "0.0 (s0)"
    assert closed_loop_cell(small, "spot-cpu-bbox") == "not rolled out yet"
    assert closed_loop_cell(tmp_path, "prompt-retrieval") is None
    assert set(closed_loop_success(small)) == {"zero-motion", "constant-velocity", "mean-chunk",
                                               "nearest-neighbour", "prompt-retrieval"}
    assert reference_table(small).splitlines()[2].endswith("| closed-loop success % |")
    cpu = spot_table(small, "cpu")
    assert "| closed-loop success % (seeds) |" in cpu and "| 0.0 (s42) |" in cpu
    assert "closed-loop" not in spot_table(small, "cpu-pretrained")  # its folder predates the retrained checkpoints
