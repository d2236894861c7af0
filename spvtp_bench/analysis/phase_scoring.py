"""Per-phase, pick/place and horizon-curve metrics: pure functions of the per-sample values and per-step errors
that scoring already computed (``metrics.core``), grouped by labels from the ground truth.

Assignment rules (paper, Appendix "Five-Stage Phase Segmentation" and "Pick/Place Boundary Analysis"):

- five phases: a chunk's endpoint metrics (FDE, endpoint Rot.geo, S@X, R@X, G-end, Combined@X) go to the phase
  of its endpoint t + H; the per-step metrics (Pos.L2, Rot.geo, Grip.L1, Rot6D L2) are means over the future
  steps that fall in the phase (each step t + h by its own phase);
- pick/place: a chunk goes to the stage of its endpoint (task half, or contact window), every metric of the chunk
  with it; averaged within episode, then across episodes (always episode-balanced, as the paper does);
- horizon curves: Pos.L2, Rot.geo and Grip.L1 at each future step h = 1..H, overall and by the phase of step t + h.

``episode_balanced`` weights every sample by 1 / (its episode's samples in the group), which makes any weighted
mean the mean over episodes of per-episode means (``metrics.core.episode_balanced_weights``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..metrics.core import VALUE_KEYS, aggregate
from ..types import BoolArray, FloatArray, IntArray

#: per-step metrics: summary key -> (per_sample_errors key, unit scale)
STEP_METRICS = {"pos_l2_cm": ("pos_err_m", 100.0), "rot_geo_deg": ("rot_err_deg", 1.0),
                "grip_l1_mm": ("grip_err_m", 1000.0), "rot6d_l2": ("rot6d_l2", 1.0)}
#: the curves over the horizon
HORIZON_METRICS = ("pos_l2_cm", "rot_geo_deg", "grip_l1_mm")


def group_weights(groups: IntArray, n_groups: int, episode_idx: IntArray | None = None) -> FloatArray:
    """(G, n) weights: row g selects the samples of group g (labels -1 belong to none).

    Args:
        groups: (n,) group label per sample in ``-1 .. n_groups - 1``.
        episode_idx: (n,) episode per sample; given, each sample weighs ``1 / (samples of its episode in g)``.
    """
    g = np.asarray(groups, dtype=np.int64)
    onehot = (g[None, :] == np.arange(n_groups)[:, None]).astype(np.float64)
    if episode_idx is None:
        return onehot
    e = np.asarray(episode_idx, dtype=np.int64)
    n_ep = int(e.max()) + 1 if len(e) else 0
    valid = g >= 0
    counts = np.bincount(g[valid] * n_ep + e[valid], minlength=n_groups * n_ep).astype(np.float64)
    denom = np.where(valid, counts[np.where(valid, g, 0) * n_ep + e], 1.0)
    return onehot / denom[None, :]


def grouped_values(values: FloatArray, groups: IntArray, n_groups: int,
                   episode_idx: IntArray | None = None) -> FloatArray:
    """(G, K) group means of (n, K) per-sample values (NaN for an empty group); see ``group_weights``."""
    if len(values) == 0:
        return np.full((n_groups, values.shape[1]), np.nan)
    return aggregate(values, group_weights(groups, n_groups, episode_idx))


@dataclass(frozen=True)
class StepBins:
    """The grouping of (n, H) future steps that ``step_means`` sums over, built once per labelling.

    Attributes:
        labels: (m,) group of every labelled step (label >= 0), in row-major order.
        labelled: (n * H,) which steps carry a label; None when all do.
        counts: (G,) steps per group.
        weights: (m,) weight of every labelled step; None when each weighs one.
        totals: (G,) sum of the weights per group.
    """

    labels: IntArray
    labelled: BoolArray | None
    counts: IntArray
    weights: FloatArray | None
    totals: FloatArray


def step_bins(step_groups: IntArray, n_groups: int, episode_idx: IntArray | None = None) -> StepBins:
    """``StepBins`` of (n, H) step labels (-1: none); with (n,) ``episode_idx`` each step weighs
    ``1 / (steps of its episode in its group)``."""
    g = np.asarray(step_groups, dtype=np.int64).ravel()
    valid = g >= 0
    labelled = None if valid.all() else valid
    if labelled is not None:
        g = g[labelled]
    counts = np.bincount(g, minlength=n_groups)
    if episode_idx is None:
        # weights of one: the weight sums are the counts, exactly
        return StepBins(g, labelled, counts, None, counts.astype(np.float64))
    e = np.broadcast_to(np.asarray(episode_idx, dtype=np.int64)[:, None], np.shape(step_groups)).ravel()
    if labelled is not None:
        e = e[labelled]
    n_ep = int(e.max()) + 1 if len(e) else 1
    per = np.bincount(g * n_ep + e, minlength=n_groups * n_ep).astype(np.float64)
    w = 1.0 / per[g * n_ep + e]
    return StepBins(g, labelled, counts, w, np.bincount(g, weights=w, minlength=n_groups).astype(np.float64, copy=False))


def step_means(bins: StepBins, err: FloatArray) -> FloatArray:
    """(G,) weighted means of (n, H) per-step errors over the steps of each group of ``bins`` (NaN if empty)."""
    x = np.asarray(err, dtype=np.float64).ravel()
    if bins.labelled is not None:
        x = x[bins.labelled]
    num = np.bincount(bins.labels, weights=x if bins.weights is None else bins.weights * x, minlength=len(bins.totals))
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / bins.totals


def grouped_step_means(err: FloatArray, step_groups: IntArray, n_groups: int,
                       episode_idx: IntArray | None = None) -> tuple[FloatArray, IntArray]:
    """Means of (n, H) per-step errors over the steps of each group, and the (G,) step counts.

    Args:
        err: (n, H) per-step errors.
        step_groups: (n, H) group label of every step (-1: none).
        episode_idx: (n,) episode per sample; given, each step weighs ``1 / (steps of its episode in g)``.

    Returns:
        (G,) means (NaN for an empty group) and (G,) step counts.
    """
    bins = step_bins(step_groups, n_groups, episode_idx)
    return step_means(bins, err), bins.counts


def _to_dict(row: FloatArray, n_samples: int) -> dict[str, float | None]:
    out: dict[str, float | None] = {k: (None if not np.isfinite(v) else float(v)) for k, v in zip(VALUE_KEYS, row)}
    out["n_samples"] = int(n_samples)
    return out


def phase_metrics(values: FloatArray, errors: dict[str, FloatArray], endpoint_phase: IntArray, step_phase: IntArray,
                  n_phases: int, episode_idx: IntArray | None = None) -> list[dict[str, Any]]:
    """Every metric per phase: endpoint metrics by endpoint phase, per-step metrics by each step's phase.

    Args:
        values: (n, 14) per-sample values (``metrics.core.values_from_errors``).
        errors: the matching ``metrics.core.per_sample_errors`` output ((n, H) arrays).
        endpoint_phase: (n,) phase of each sample's endpoint; step_phase: (n, H) phase of each future step.
        episode_idx: (n,) episodes, for episode-balanced means (None: every sample / step weighs one).

    Returns:
        Per phase a dict of every ``VALUE_KEYS`` metric (None when the phase is empty), ``n_samples`` (chunks
        whose endpoint lies in the phase) and ``n_steps`` (future steps in the phase).
    """
    agg = grouped_values(values, endpoint_phase, n_phases, episode_idx)
    n_end = np.bincount(np.asarray(endpoint_phase, dtype=np.int64), minlength=n_phases)
    bins = step_bins(step_phase, n_phases, episode_idx)
    n_steps = bins.counts
    for key, (ekey, scale) in STEP_METRICS.items():
        agg[:, VALUE_KEYS.index(key)] = step_means(bins, errors[ekey] * scale)
    out = []
    for k in range(n_phases):
        d: dict[str, Any] = _to_dict(agg[k], int(n_end[k]))
        d["n_steps"] = int(n_steps[k])
        out.append(d)
    return out


def stage_metrics(values: FloatArray, stage: IntArray, episode_idx: IntArray, n_stages: int = 2) -> list[dict[str, Any]]:
    """Every metric per stage (pick, place), averaged within episode and then across episodes.

    Args:
        values: (n, 14) per-sample values; stage: (n,) stage of each sample's endpoint (-1: none);
        episode_idx: (n,) episodes.

    Returns:
        Per stage a dict of every ``VALUE_KEYS`` metric, ``n_samples`` and ``n_episodes``.
    """
    agg = grouped_values(values, stage, n_stages, episode_idx)
    s = np.asarray(stage, dtype=np.int64)
    e = np.asarray(episode_idx, dtype=np.int64)
    out = []
    for k in range(n_stages):
        d: dict[str, Any] = _to_dict(agg[k], int(np.sum(s == k)))
        d["n_episodes"] = int(len(np.unique(e[s == k])))
        out.append(d)
    return out


def horizon_curves(errors: dict[str, FloatArray], step_groups: IntArray, n_groups: int,
                   episode_idx: IntArray | None = None) -> tuple[FloatArray, IntArray]:
    """Pos.L2 (cm), Rot.geo (deg) and Grip.L1 (mm) at each future step, per group.

    Args:
        errors: ``per_sample_errors`` output for n samples ((n, H) arrays).
        step_groups: (n, H) group of every future step (all zeros for one overall curve; -1: none).
        episode_idx: (n,) episodes, for episode-balanced means.

    Returns:
        (G, H, 3) curves in ``HORIZON_METRICS`` order (NaN where a group has no step h) and (G, H) counts.
    """
    g = np.asarray(step_groups, dtype=np.int64)
    n, H = g.shape
    hh = np.broadcast_to(np.arange(H)[None, :], (n, H))
    combined = np.where(g >= 0, g * H + hh, -1)  # group x step bins
    bins = step_bins(combined, n_groups * H, episode_idx)
    curves = np.empty((n_groups, H, len(HORIZON_METRICS)))
    for j, key in enumerate(HORIZON_METRICS):
        ekey, scale = STEP_METRICS[key]
        curves[:, :, j] = step_means(bins, errors[ekey] * scale).reshape(n_groups, H)
    return curves, bins.counts.reshape(n_groups, H)
