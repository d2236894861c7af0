"""The paper's metrics (Appendix C, "Metrics and outputs"), vectorized.

For sample i and future step h, with prediction/target translation p, 6D rotation r and gripper g:

- ``e^p_{i,h} = |p^_{i,h} - p_{i,h}|_2`` and ``e^g_{i,h} = |g^_{i,h} - g_{i,h}|``;
- Pos.L2 = mean over all N*H waypoints of e^p (cm); FDE = mean over samples of e^p_{i,H} (cm);
  Grip.L1 = mean of e^g (mm);
- rotations are decoded by Gram-Schmidt and ``e^R = acos(clip((tr(R^^T R) - 1)/2, -1, 1))`` in degrees;
  Rot.geo = mean of e^R over all waypoints, endpoint Rot.geo = mean of e^R_{i,H};
  R@tau = % of samples with e^R_{i,H} <= tau (tau in 10, 20 degrees);
- Rot6D L2 = mean of |r^ - r|_2 (dimensionless, diagnostic only);
- S@X = % of samples with e^p_{i,H} <= X cm (X in 2, 5, 10);
- gripper state: open when g > 30 mm, closed otherwise; G-end = % of samples whose predicted and target
  endpoint states agree;
- Combined@X = % of samples with e^p_{i,H} <= X cm, e^R_{i,H} <= 20 degrees and the right endpoint
  gripper state (X in 5, 10).

Every metric is a mean over samples of a per-sample value (every sample has the same H), so
``per_sample_values`` returns one row per sample and any aggregate (overall, per scene, per phase, a
bootstrap resample) is a weighted mean of those rows (``aggregate``). The ``<=`` comparisons allow
``Thresholds.atol_*`` so that an error stored in float32 that is meant to be exactly on a threshold counts as
on it (float32 rounding moves 10 cm by about 1e-7 cm).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..geometry import geodesic_angle_deg, matrix_from_rot6d
from ..types import BoolArray, FloatArray, IntArray

METRIC_KEYS = (
    "pos_l2_cm", "fde_cm", "rot_geo_deg", "rot_geo_end_deg", "grip_l1_mm", "rot6d_l2",
    "s2_pct", "s5_pct", "s10_pct", "r10_pct", "r20_pct", "g_end_pct", "combined5_pct", "combined10_pct",
    "n_samples",
)
#: the metrics that are means of per-sample values (all but n_samples)
VALUE_KEYS = METRIC_KEYS[:-1]


@dataclass(frozen=True)
class Thresholds:
    """Success thresholds of the protocol."""

    success_cm: tuple[float, ...] = (2.0, 5.0, 10.0)
    rotation_deg: tuple[float, ...] = (10.0, 20.0)
    gripper_open_mm: float = 30.0
    combined_cm: tuple[float, ...] = (5.0, 10.0)
    combined_rotation_deg: float = 20.0
    atol_cm: float = 1e-5
    atol_deg: float = 1e-4

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


DEFAULT_THRESHOLDS = Thresholds()


def per_sample_errors(pred: FloatArray, gt: FloatArray) -> dict[str, FloatArray]:
    """Per-waypoint errors.

    Args:
        pred: (N, H, 10) predicted actions ``[dp (m), rot6d, g (m)]``.
        gt: (N, H, 10) target actions.

    Returns:
        ``pos_err_m`` (N, H), ``rot_err_deg`` (N, H), ``grip_err_m`` (N, H), ``rot6d_l2`` (N, H),
        ``pred_end_grip_m`` (N,) and ``gt_end_grip_m`` (N,) endpoint gripper widths.
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    return {
        "pos_err_m": np.linalg.norm(pred[..., :3] - gt[..., :3], axis=-1),
        "rot_err_deg": geodesic_angle_deg(matrix_from_rot6d(pred[..., 3:9]), matrix_from_rot6d(gt[..., 3:9])),
        "grip_err_m": np.abs(pred[..., 9] - gt[..., 9]),
        "rot6d_l2": np.linalg.norm(pred[..., 3:9] - gt[..., 3:9], axis=-1),
        "pred_end_grip_m": pred[:, -1, 9],
        "gt_end_grip_m": gt[:, -1, 9],
    }


def values_from_errors(err: dict[str, FloatArray], th: Thresholds = DEFAULT_THRESHOLDS) -> FloatArray:
    """(N, len(VALUE_KEYS)) per-sample metric values from ``per_sample_errors`` output."""
    fde_cm = err["pos_err_m"][:, -1] * 100.0
    rot_end = err["rot_err_deg"][:, -1]
    pred_open = err["pred_end_grip_m"] * 1000.0 > th.gripper_open_mm
    gt_open = err["gt_end_grip_m"] * 1000.0 > th.gripper_open_mm
    grip_ok: BoolArray = pred_open == gt_open
    rot_ok = rot_end <= th.combined_rotation_deg + th.atol_deg
    cols = {
        "pos_l2_cm": err["pos_err_m"].mean(axis=1) * 100.0,
        "fde_cm": fde_cm,
        "rot_geo_deg": err["rot_err_deg"].mean(axis=1),
        "rot_geo_end_deg": rot_end,
        "grip_l1_mm": err["grip_err_m"].mean(axis=1) * 1000.0,
        "rot6d_l2": err["rot6d_l2"].mean(axis=1),
    }
    for x, key in zip(th.success_cm, ("s2_pct", "s5_pct", "s10_pct")):
        cols[key] = 100.0 * (fde_cm <= x + th.atol_cm)
    for tau, key in zip(th.rotation_deg, ("r10_pct", "r20_pct")):
        cols[key] = 100.0 * (rot_end <= tau + th.atol_deg)
    cols["g_end_pct"] = 100.0 * grip_ok
    for x, key in zip(th.combined_cm, ("combined5_pct", "combined10_pct")):
        cols[key] = 100.0 * ((fde_cm <= x + th.atol_cm) & rot_ok & grip_ok)
    return np.stack([np.asarray(cols[k], dtype=np.float64) for k in VALUE_KEYS], axis=-1)


def per_sample_values(pred: FloatArray, gt: FloatArray, th: Thresholds = DEFAULT_THRESHOLDS) -> FloatArray:
    """(N, 14) per-sample metric values, columns in ``VALUE_KEYS`` order."""
    return values_from_errors(per_sample_errors(pred, gt), th)


def aggregate(values: FloatArray, weights: FloatArray | None = None) -> FloatArray:
    """Weighted mean of per-sample values.

    Args:
        values: (N, K) per-sample values.
        weights: (N,) or (B, N) non-negative weights (a mask, or bootstrap counts); None for all ones.

    Returns:
        (K,) or (B, K) metric values (NaN where the weights sum to zero).
    """
    if weights is None:
        return values.mean(axis=0) if len(values) else np.full(values.shape[1], np.nan)
    w = np.asarray(weights, dtype=np.float64)
    total = w.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (w @ values) / total


def summarize(values: FloatArray, weights: FloatArray | None = None) -> dict[str, float | None]:
    """Metric dict with exactly ``METRIC_KEYS`` (``n_samples`` counts samples with non-zero weight).

    With no samples (all weights zero) every metric but ``n_samples`` is None.
    """
    agg = aggregate(values, weights)
    out: dict[str, float | None] = {k: (None if np.isnan(v) else float(v)) for k, v in zip(VALUE_KEYS, agg)}
    out["n_samples"] = int(len(values) if weights is None else np.count_nonzero(weights))
    return out


def episode_balanced_weights(episode_idx: IntArray, mask: BoolArray | None = None) -> FloatArray:
    """(n,) weights that make ``aggregate`` the mean over episodes of per-episode means.

    Args:
        episode_idx: (n,) episode index (>= 0) of each sample.
        mask: (n,) samples in scope (None: all); samples outside weigh 0.

    Each sample in scope weighs ``1 / n_e``, n_e its episode's samples in scope, so
    ``sum_i w_i v_i / sum_i w_i = mean_e (mean_{i in e} v_i)`` over the episodes with samples in scope.
    """
    e = np.asarray(episode_idx, dtype=np.int64)
    m = np.ones(len(e), bool) if mask is None else np.asarray(mask, dtype=bool)
    counts = np.bincount(e[m], minlength=int(e.max()) + 1 if len(e) else 0)
    return np.where(m, 1.0 / np.maximum(counts[e], 1), 0.0) if len(e) else np.zeros(0)
