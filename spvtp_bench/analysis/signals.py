"""Signal helpers shared by the phase segmenters: edge-padded filters, speeds and runs, vectorised over steps.

All inputs are per strided step of one episode; nothing here loops over steps in Python.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ..types import BoolArray, FloatArray, IntArray


def median_filter(x: FloatArray, width: int) -> FloatArray:
    """(M,) running median of (M,) ``x`` over ``width`` (odd) steps, edges padded with the end values."""
    if width < 1 or width % 2 == 0:
        raise ValueError(f"filter width must be odd and >= 1, got {width}")
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0 or width == 1:
        return x.copy()
    half = width // 2
    xp = np.concatenate([np.repeat(x[:1], half), x, np.repeat(x[-1:], half)])
    windows = sliding_window_view(xp, width)
    return np.partition(windows, half, axis=1)[:, half]


def percentile(x: FloatArray, q: float) -> float:
    """``numpy.percentile(x, q)`` (its default linear rule) for a short 1-D array, without numpy's general
    machinery (the detectors call it a few times per episode)."""
    a = np.sort(np.asarray(x, dtype=np.float64))
    idx = q / 100.0 * (len(a) - 1)
    lo = int(np.floor(idx))
    hi = min(lo + 1, len(a) - 1)
    t = idx - lo
    lo_v, hi_v = float(a[lo]), float(a[hi])
    return hi_v - (hi_v - lo_v) * (1.0 - t) if t >= 0.5 else lo_v + (hi_v - lo_v) * t


def median(x: FloatArray) -> float:
    """``numpy.median`` of a short 1-D array."""
    a = np.sort(np.asarray(x, dtype=np.float64))
    n = len(a)
    return float(a[n // 2]) if n % 2 else float((a[n // 2 - 1] + a[n // 2]) / 2.0)


def moving_average(x: FloatArray, width: int) -> FloatArray:
    """(M, ...) running mean over ``width`` (odd) steps along axis 0, edges padded with the end values."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0 or width == 1:
        return x.copy()
    half = width // 2
    xp = np.concatenate([np.repeat(x[:1], half, axis=0), x, np.repeat(x[-1:], half, axis=0)], axis=0)
    c = np.cumsum(xp, axis=0)
    c = np.concatenate([np.zeros_like(c[:1]), c], axis=0)
    return (c[width:] - c[:-width]) / width


def speed_per_step(positions_m: FloatArray, smooth: int = 3) -> FloatArray:
    """(M,) EE translation speed in meters per strided step from (M, 3) positions.

    Central differences (one-sided at the ends, ``numpy.gradient``) of the positions, then a running mean over
    ``smooth`` steps.
    """
    p = np.asarray(positions_m, dtype=np.float64)
    if len(p) < 2:
        return np.zeros(len(p))
    v = np.linalg.norm(np.gradient(p, axis=0), axis=1)
    return moving_average(v, smooth)


def first_run_start(cond: BoolArray, length: int) -> int:
    """Index of the first step that starts ``length`` consecutive True values of (M,) ``cond``; -1 if none."""
    cond = np.asarray(cond, dtype=bool)
    if length < 1 or len(cond) < length:
        return -1
    c = np.concatenate([[0], np.cumsum(cond)])
    hits = np.flatnonzero(c[length:] - c[:-length] == length)  # window sums: all True
    return int(hits[0]) if len(hits) else -1


def last_true(cond: BoolArray) -> int:
    """Index of the last True value of (M,) ``cond``; -1 if none."""
    hits = np.flatnonzero(np.asarray(cond, dtype=bool))
    return int(hits[-1]) if len(hits) else -1


def runs(cond: BoolArray) -> tuple[IntArray, IntArray]:
    """Maximal runs of True in (M,) ``cond``: (R,) start indices and (R,) exclusive end indices."""
    c = np.concatenate([[False], np.asarray(cond, dtype=bool), [False]])
    d = np.diff(c.astype(np.int8))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def extremum_in_window(x: FloatArray, lo: int, hi: int, largest: bool = False) -> int:
    """The step of the smallest (or largest) local extremum of (M,) ``x`` in steps ``lo..hi`` (inclusive).

    A local minimum is a step no higher than both neighbours in the whole signal (the ends count with their one
    neighbour), so a window edge on a slope is not taken for an extremum; with none in the window, the window's
    smallest (largest) value. Returns -1 for an empty window.
    """
    x = np.asarray(x, dtype=np.float64)
    lo, hi = max(lo, 0), min(hi, len(x) - 1)
    if hi < lo:
        return -1
    y = -x if largest else x
    left = np.concatenate([[np.inf], y[:-1]])
    right = np.concatenate([y[1:], [np.inf]])
    seg = y[lo : hi + 1]
    local = (seg <= left[lo : hi + 1]) & (seg <= right[lo : hi + 1])
    if local.any():
        return lo + int(np.argmin(np.where(local, seg, np.inf)))
    return lo + int(np.argmin(seg))
