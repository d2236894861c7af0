"""Every metric against an obvious per-sample reference written here, plus analytic cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spvtp_bench.geometry import rot6d_from_matrix, rotation_about_axis
from spvtp_bench.metrics.core import METRIC_KEYS, VALUE_KEYS, per_sample_values, summarize


def ref_gram_schmidt(r: list[float]) -> np.ndarray:
    a, b = np.array(r[:3]), np.array(r[3:])
    u = a / math.sqrt(a @ a)
    bp = b - (u @ b) * u
    v = bp / math.sqrt(bp @ bp)
    return np.array([u, v, np.cross(u, v)])


def ref_metrics(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """The paper's formulas, one sample and one step at a time."""
    N, H, _ = pred.shape
    sums = dict.fromkeys(VALUE_KEYS, 0.0)
    for i in range(N):
        for h in range(H):
            p, g = pred[i, h], gt[i, h]
            ep = math.dist(p[:3], g[:3])
            Rp, Rg = ref_gram_schmidt(list(p[3:9])), ref_gram_schmidt(list(g[3:9]))
            c = (np.trace(Rp.T @ Rg) - 1) / 2
            er = math.degrees(math.acos(min(1.0, max(-1.0, c))))
            sums["pos_l2_cm"] += 100 * ep / (N * H)
            sums["rot_geo_deg"] += er / (N * H)
            sums["grip_l1_mm"] += 1000 * abs(p[9] - g[9]) / (N * H)
            sums["rot6d_l2"] += math.dist(p[3:9], g[3:9]) / (N * H)
            if h == H - 1:
                fde = 100 * ep
                grip_ok = (p[9] * 1000 > 30) == (g[9] * 1000 > 30)
                sums["fde_cm"] += fde / N
                sums["rot_geo_end_deg"] += er / N
                for x, k in ((2, "s2_pct"), (5, "s5_pct"), (10, "s10_pct")):
                    sums[k] += 100 * (fde <= x) / N
                for t, k in ((10, "r10_pct"), (20, "r20_pct")):
                    sums[k] += 100 * (er <= t) / N
                sums["g_end_pct"] += 100 * grip_ok / N
                for x, k in ((5, "combined5_pct"), (10, "combined10_pct")):
                    sums[k] += 100 * (fde <= x and er <= 20 and grip_ok) / N
    return sums


def random_chunks(rng: np.random.Generator, n: int, h: int = 16) -> np.ndarray:
    a = np.empty((n, h, 10))
    a[..., :3] = rng.normal(0, 0.1, (n, h, 3))
    axes = rng.normal(size=(n, h, 3))
    a[..., 3:9] = rot6d_from_matrix(rotation_about_axis(axes, rng.uniform(0, np.pi, (n, h))))
    a[..., 9] = rng.uniform(0, 0.08, (n, h))
    return a


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_against_reference_on_random_data(seed: int) -> None:
    rng = np.random.default_rng(seed)
    gt = random_chunks(rng, 40)
    pred = gt.copy()
    pred[..., :3] += rng.normal(0, 0.05, pred[..., :3].shape)
    pred[..., 3:9] += rng.normal(0, 0.2, pred[..., 3:9].shape)  # non-orthonormal 6D, as a network outputs
    pred[..., 9] = np.clip(pred[..., 9] + rng.normal(0, 0.01, pred[..., 9].shape), 0, None)
    got = summarize(per_sample_values(pred, gt))
    ref = ref_metrics(pred, gt)
    assert list(got) == list(METRIC_KEYS)
    for k in VALUE_KEYS:
        assert got[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-9), k
    assert got["n_samples"] == 40


def test_row_order_invariance() -> None:
    rng = np.random.default_rng(5)
    gt, pred = random_chunks(rng, 30), random_chunks(rng, 30)
    perm = rng.permutation(30)
    a = summarize(per_sample_values(pred, gt))
    b = summarize(per_sample_values(pred[perm], gt[perm]))
    for k in METRIC_KEYS:
        assert a[k] == pytest.approx(b[k], rel=1e-12)


def test_ground_truth_is_perfect() -> None:
    gt = random_chunks(np.random.default_rng(1), 20).astype(np.float32)
    m = summarize(per_sample_values(gt, gt))
    for k in ("pos_l2_cm", "fde_cm", "grip_l1_mm", "rot6d_l2"):
        assert m[k] == 0.0
    assert m["rot_geo_deg"] < 0.05 and m["rot_geo_end_deg"] < 0.05  # acos near 1 in float32 input
    for k in ("s2_pct", "s5_pct", "s10_pct", "r10_pct", "r20_pct", "g_end_pct", "combined5_pct", "combined10_pct"):
        assert m[k] == 100.0


def chunk(translation: float = 0.0, angle_deg: float = 0.0, grip: float = 0.05, h: int = 16) -> np.ndarray:
    a = np.zeros((1, h, 10))
    a[..., 0] = translation
    a[..., 3:9] = rot6d_from_matrix(rotation_about_axis(np.array([0.0, 0.0, 1.0]), np.radians(angle_deg)))
    a[..., 9] = grip
    return a


def test_pure_translation_offset() -> None:
    m = summarize(per_sample_values(chunk(0.07), chunk(0.0)))
    assert m["pos_l2_cm"] == pytest.approx(7.0) and m["fde_cm"] == pytest.approx(7.0)
    assert m["rot_geo_deg"] == 0.0 and m["grip_l1_mm"] == 0.0
    assert (m["s2_pct"], m["s5_pct"], m["s10_pct"]) == (0.0, 0.0, 100.0)
    assert (m["combined5_pct"], m["combined10_pct"]) == (0.0, 100.0)


@pytest.mark.parametrize("angle, r10, r20, c10", [(90.0, 0.0, 0.0, 0.0), (180.0, 0.0, 0.0, 0.0)], ids=["90deg", "180deg"])
def test_large_rotations(angle: float, r10: float, r20: float, c10: float) -> None:
    m = summarize(per_sample_values(chunk(angle_deg=angle), chunk()))
    assert m["rot_geo_deg"] == pytest.approx(angle, abs=1e-4)
    assert m["rot_geo_end_deg"] == pytest.approx(angle, abs=1e-4)
    assert (m["r10_pct"], m["r20_pct"], m["combined10_pct"]) == (r10, r20, c10)
    assert m["s2_pct"] == 100.0


@pytest.mark.parametrize("cm", [2.0, 5.0, 10.0])
def test_translation_exactly_at_threshold_counts(cm: float) -> None:
    pred = chunk(cm / 100).astype(np.float32)
    m = summarize(per_sample_values(pred, chunk(0.0)))
    key = {2.0: "s2_pct", 5.0: "s5_pct", 10.0: "s10_pct"}[cm]
    assert m[key] == 100.0
    just_over = summarize(per_sample_values(chunk(cm / 100 + 1e-6), chunk(0.0)))
    assert just_over[key] == 0.0


@pytest.mark.parametrize("deg", [10.0, 20.0])
def test_rotation_exactly_at_threshold_counts(deg: float) -> None:
    m = summarize(per_sample_values(chunk(angle_deg=deg).astype(np.float32), chunk()))
    key = {10.0: "r10_pct", 20.0: "r20_pct"}[deg]
    assert m[key] == 100.0
    assert summarize(per_sample_values(chunk(angle_deg=deg + 0.01), chunk()))[key] == 0.0


@pytest.mark.parametrize(
    "pred_mm, gt_mm, agree",
    [(30.0, 10.0, True), (30.001, 10.0, False), (31.0, 60.0, True), (29.0, 31.0, False)],
    ids=["at-30-is-closed", "just-open", "both-open", "closed-vs-open"],
)
def test_gripper_state_threshold(pred_mm: float, gt_mm: float, agree: bool) -> None:
    m = summarize(per_sample_values(chunk(grip=pred_mm / 1000), chunk(grip=gt_mm / 1000)))
    assert m["g_end_pct"] == (100.0 if agree else 0.0)
    assert m["grip_l1_mm"] == pytest.approx(abs(pred_mm - gt_mm))
    assert m["combined10_pct"] == (100.0 if agree else 0.0)


def test_weights_give_subset_means() -> None:
    rng = np.random.default_rng(9)
    gt, pred = random_chunks(rng, 20), random_chunks(rng, 20)
    v = per_sample_values(pred, gt)
    mask = np.zeros(20)
    mask[[1, 4, 7]] = 1
    sub = summarize(per_sample_values(pred[[1, 4, 7]], gt[[1, 4, 7]]))
    got = summarize(v, mask)
    for k in METRIC_KEYS:
        assert got[k] == pytest.approx(sub[k])
