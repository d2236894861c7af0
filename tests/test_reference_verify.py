"""``reference.verify``: a retrained run against the committed one, judged by the committed seeds' spread.
Prediction files are the tiny ground truth plus seeded noise; no training here (the end-to-end ``--verify`` of a
SPOT run is in tests/spot/test_spot_reference_run.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.reference import verify as vf
from spvtp_bench.submission import load_gt, write_predictions


def _file(gt_dir: Path, path: Path, noise_seed: int, scale: float, seed: int = 42, base: np.ndarray | None = None
          ) -> Path:
    gt = load_gt(gt_dir)
    rng = np.random.default_rng(noise_seed)
    a = (gt.actions.astype(np.float64) if base is None else base).copy()
    a[..., :3] += rng.normal(0, scale, a[..., :3].shape)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_predictions(path, gt.sample_ids, a, gt.protocol_id, "m", seed=seed)


def _record(losses: dict[int, float], fde: list[float]) -> dict:
    return {"losses": [{"step": s, "loss": v} for s, v in losses.items()],
            "validation": [{"epoch": i + 1, "fde_cm": f} for i, f in enumerate(fde)]}


@pytest.fixture()
def committed(tiny_gt: Path, tmp_path: Path) -> dict[int, Path]:
    """Three committed seeds, each the truth plus 3 cm of its own noise."""
    return {s: _file(tiny_gt, tmp_path / "ref" / f"seed{s}.parquet", s, 0.03, seed=s) for s in (42, 0, 1)}


def test_the_same_actions_are_bit_identical_whatever_the_metadata(tiny_gt: Path, tmp_path: Path,
                                                                  committed: dict[int, Path]) -> None:
    gt = load_gt(tiny_gt)
    import pyarrow.parquet as pq

    acts = np.asarray(pq.read_table(committed[42]).column("actions").to_pylist(), np.float32).reshape(-1, 16, 10)
    again = write_predictions(tmp_path / "new.parquet", gt.sample_ids, acts, gt.protocol_id, "another name", seed=42,
                              predictor_options={"checkpoint": "/elsewhere"})
    r = vf.verify(again, committed[42], _record({10: 1.0}, [5.0]), _record({10: 1.0}, [5.0]), committed, tiny_gt,
                  tmp_path / "s", resamples=1000, allow_few_episodes=True, what="x")
    assert r["verdict"] == "bit-identical" and vf.passed(r)
    assert all(m["difference"] == 0.0 for m in r["metrics"].values())
    assert r["paired_bootstrap_new_minus_committed"] is None


def test_a_retrain_within_the_seed_spread_passes_and_one_outside_does_not(tiny_gt: Path, tmp_path: Path,
                                                                          committed: dict[int, Path]) -> None:
    import pyarrow.parquet as pq

    base = np.asarray(pq.read_table(committed[42]).column("actions").to_pylist(), np.float64).reshape(-1, 16, 10)
    near = _file(tiny_gt, tmp_path / "near.parquet", 7, 0.0005, base=base)  # 0.5 mm off the committed file
    far = _file(tiny_gt, tmp_path / "far.parquet", 7, 0.3, base=base)  # 30 cm
    r = vf.verify(near, committed[42], _record({10: 1.0, 20: 0.5}, [5.0]), _record({10: 1.0, 20: 0.75}, [5.5]),
                  committed, tiny_gt, tmp_path / "s", resamples=1000, allow_few_episodes=True, what="x")
    assert r["verdict"] == "within the seed spread" and vf.passed(r) and not r["outside"]
    assert r["training"]["loss"] == {"steps_compared": 2, "max_abs_difference": 0.25, "at_step": 20,
                                     "committed": 0.75, "new": 0.5}
    assert r["training"]["validation_fde_cm"] == [{"epoch": 1, "committed": 5.5, "new": 5.0, "difference": -0.5}]
    assert sorted(tuple(p["seeds"]) for p in r["seed_spread"]["pairs"]) == [(0, 1), (0, 42), (1, 42)]
    # the bound is the largest |interval end| over the three pairs, per metric
    for k in vf.HEADLINE:
        ends = [abs(p["metrics"][k][e]) for p in r["seed_spread"]["pairs"] for e in ("ci_low", "ci_high")]
        assert r["seed_spread"]["bound"][k] == max(ends)
        assert abs(r["metrics"][k]["difference"]) <= r["seed_spread"]["bound"][k]
    # the metrics are the files' own scores, independently: FDE of the near file from the actions
    gt = load_gt(tiny_gt)
    near_a = np.asarray(pq.read_table(near).column("actions").to_pylist(), np.float64).reshape(-1, 16, 10)
    fde = np.linalg.norm(near_a[:, -1, :3] - gt.actions[:, -1, :3].astype(np.float64), axis=1).mean() * 100
    assert r["metrics"]["fde_cm"]["new"] == pytest.approx(fde, rel=1e-5)
    text = vf.verify_text(r)
    assert text.startswith("verify x: within the seed spread") and "largest difference 0.25 at step 20" in text

    r = vf.verify(far, committed[42], {}, {}, committed, tiny_gt, tmp_path / "s2", resamples=1000,
                  allow_few_episodes=True, what="x")
    assert r["verdict"] == "outside the seed spread" and not vf.passed(r)
    assert "fde_cm" in r["outside"] and "<- outside" in vf.verify_text(r)
    p = r["paired_bootstrap_new_minus_committed"]["fde_cm"]
    assert p["ci_low"] <= p["delta"] <= p["ci_high"] and p["ci_low"] > 0  # far is worse, clearly


def test_one_committed_seed_gives_no_spread(tiny_gt: Path, tmp_path: Path, committed: dict[int, Path]) -> None:
    new = _file(tiny_gt, tmp_path / "new.parquet", 9, 0.03)
    r = vf.verify(new, committed[42], {}, {}, {42: committed[42]}, tiny_gt, tmp_path / "s", resamples=1000,
                  allow_few_episodes=True, what="x")
    assert r["verdict"] == "no seed spread" and not vf.passed(r) and r["seed_spread"] is None
    assert "no seed spread" in vf.verify_text(r)


def test_the_spread_comes_from_the_variant_else_from_the_one_with_most_seeds(tmp_path: Path) -> None:
    for v, seeds in (("a", (42,)), ("b", (42, 0, 1)), ("c", (42, 0))):
        for s in seeds:
            (tmp_path / "predictions" / v).mkdir(parents=True, exist_ok=True)
            (tmp_path / "predictions" / v / f"seed{s}.parquet").write_bytes(b"x")
    assert vf.spread_files(tmp_path, "c")[0] == "c" and sorted(vf.spread_files(tmp_path, "c")[1]) == [0, 42]
    name, files = vf.spread_files(tmp_path, "a")
    assert name == "b" and sorted(files) == [0, 1, 42]
