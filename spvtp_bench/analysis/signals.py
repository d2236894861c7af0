"""Signal helpers shared by the phase segmenters: edge-padded filters, speeds, runs and order statistics,
vectorised over steps and over episodes.

The ``*_rows`` functions take E episodes at once as padded rows: ``x`` (E, L) or (E, L, 3) with L the longest
episode, and ``lengths`` (E,) the steps M_e of each row; what lies past a row's length is never read into a
result (each row is edge-padded with its own end values, masked, or cut). Every row gives exactly the values the
one-episode helper gives on that episode alone (the same operations in the same order), which is what lets
``segmentation.segment_bundle`` run both detectors on a whole bundle in one pass. Nothing here loops over steps
in Python, nor over episodes beyond gathering them into rows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np

from ..types import BoolArray, FloatArray, IntArray

#: a detector's result per episode (``batch_episodes``)
R = TypeVar("R")


def pad_rows(arrays: Sequence[FloatArray]) -> tuple[FloatArray, IntArray]:
    """E arrays of shape (M_e, ...) as (E, L, ...) float64 rows (zeros past each end) and their (E,) lengths."""
    parts = [np.asarray(a, dtype=np.float64) for a in arrays]
    lengths = np.array([len(a) for a in parts], dtype=np.int64)
    tail = parts[0].shape[1:] if parts else ()
    out = np.zeros((len(parts), int(lengths.max(initial=0)), *tail))
    if parts and lengths.sum():
        offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        rows = np.repeat(np.arange(len(parts)), lengths)
        out[rows, np.arange(int(lengths.sum())) - np.repeat(offsets, lengths)] = np.concatenate(parts)
    return out, lengths


def episode_signals(gripper_m: FloatArray, positions_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """One episode's (M,) gripper widths and (M, 3) positions as float64, checked: M >= 1, shapes agree."""
    g = np.asarray(gripper_m, dtype=np.float64)
    p = np.asarray(positions_m, dtype=np.float64)
    M = len(g)
    if p.shape != (M, 3):
        raise ValueError(f"positions must be ({M}, 3) like the gripper widths, got {p.shape}")
    if M < 1:
        raise ValueError("an episode needs at least one step")
    return g, p


#: the most (episode x step) cells one padded block of rows holds (a few MB per signal)
MAX_ROW_CELLS = 1 << 18


def row_chunks(lengths: Sequence[int], max_cells: int | None = None) -> list[list[int]]:
    """Indices of E rows grouped by length, shortest first, so that no group's padded (E_g, L_g) block exceeds
    ``max_cells`` (default ``MAX_ROW_CELLS``; bounded memory, little padding; a longer row forms a group alone)."""
    max_cells = MAX_ROW_CELLS if max_cells is None else max_cells
    chunks: list[list[int]] = []
    current: list[int] = []
    for i in sorted(range(len(lengths)), key=lambda k: lengths[k]):
        if current and (len(current) + 1) * lengths[i] > max_cells:
            chunks.append(current)
            current = []
        current.append(i)
    if current:
        chunks.append(current)
    return chunks


def batch_episodes(episodes: Sequence[tuple[FloatArray, FloatArray]],
                   short: Callable[[FloatArray, FloatArray], R | None],
                   detect: Callable[[list[tuple[FloatArray, FloatArray]]], list[R]]) -> list[R]:
    """A detector over many (gripper_m (M,), positions_m (M, 3)) episodes: each episode's checked signals
    (``episode_signals``) go to ``short``, which gives the result of an episode too short for the rows' rules
    (else None); the others go to ``detect`` as padded rows, in groups of similar length (``row_chunks``).
    Results come back in the episodes' order."""
    out: list[R | None] = []
    rows: list[tuple[FloatArray, FloatArray]] = []
    for gripper_m, positions_m in episodes:
        g, p = episode_signals(gripper_m, positions_m)
        r = short(g, p)
        out.append(r)
        if r is None:
            rows.append((g, p))
    found: dict[int, R] = {}
    for idx in row_chunks([len(g) for g, _ in rows]):  # episodes of similar length together, memory bounded
        found.update(zip(idx, detect([rows[i] for i in idx])))
    detected = (found[i] for i in range(len(rows)))
    return [r if r is not None else next(detected) for r in out]


def _odd_width(width: int) -> None:
    if width < 1 or width % 2 == 0:
        raise ValueError(f"filter width must be odd and >= 1, got {width}")


def _edge_padded(x: FloatArray, lengths: IntArray, half: int) -> FloatArray:
    """(E, L + 2 half, ...) rows padded with ``half`` copies of their own first and last value."""
    E, L = x.shape[:2]
    idx = np.clip(np.arange(L + 2 * half)[None, :] - half, 0, (np.asarray(lengths) - 1)[:, None])
    return x[np.arange(E)[:, None], idx]


def median_filter_rows(x: FloatArray, lengths: IntArray, width: int) -> FloatArray:
    """(E, L) running median of (E, L) rows over ``width`` (odd) steps, each row padded with its end values."""
    _odd_width(width)
    x = np.asarray(x, dtype=np.float64)
    if x.shape[1] == 0 or width == 1:
        return x.copy()
    half = width // 2
    E, L = x.shape
    idx = np.clip(np.arange(L)[:, None] + np.arange(-half, half + 1)[None, :], 0, None)[None]  # (1, L, width)
    idx = np.minimum(idx, (np.asarray(lengths) - 1)[:, None, None])
    return np.partition(x[np.arange(E)[:, None, None], idx], half, axis=2)[..., half]


def median_filter(x: FloatArray, width: int) -> FloatArray:
    """(M,) running median of (M,) ``x`` over ``width`` (odd) steps, edges padded with the end values."""
    x = np.asarray(x, dtype=np.float64)
    return median_filter_rows(x[None], np.array([len(x)]), width)[0]


def moving_average_rows(x: FloatArray, lengths: IntArray, width: int) -> FloatArray:
    """(E, L, ...) running mean of (E, L, ...) rows over ``width`` (odd) steps along axis 1, edge-padded.

    A cumulative sum per row (the same sums in the same order as one episode alone).
    """
    _odd_width(width)
    x = np.asarray(x, dtype=np.float64)
    if x.shape[1] == 0 or width == 1:
        return x.copy()
    c = np.cumsum(_edge_padded(x, lengths, width // 2), axis=1)
    c = np.concatenate([np.zeros_like(c[:, :1]), c], axis=1)
    return (c[:, width:] - c[:, :-width]) / width


def moving_average(x: FloatArray, width: int) -> FloatArray:
    """(M, ...) running mean over ``width`` (odd) steps along axis 0, edges padded with the end values."""
    x = np.asarray(x, dtype=np.float64)
    return moving_average_rows(x[None], np.array([len(x)]), width)[0]


def gradient_rows(x: FloatArray, lengths: IntArray) -> FloatArray:
    """(E, L, ...) ``numpy.gradient`` of each row along its steps (central differences, one-sided at both of its
    ends); rows need at least 2 steps."""
    x = np.asarray(x, dtype=np.float64)
    e, last = np.arange(len(x)), np.asarray(lengths) - 1
    out = np.zeros_like(x)  # past a row's end: 0 (never read)
    out[:, 1:-1] = (x[:, 2:] - x[:, :-2]) / 2.0
    out[:, 0] = (x[:, 1] - x[:, 0]) / 1.0
    out[e, last] = (x[e, last] - x[e, last - 1]) / 1.0
    return out


def speed_per_step_rows(positions_m: FloatArray, lengths: IntArray, smooth: int = 3) -> FloatArray:
    """(E, L) EE translation speed in meters per strided step from (E, L, 3) rows of positions.

    Central differences (one-sided at the ends, ``numpy.gradient``) of the positions, then a running mean over
    ``smooth`` steps; a row of fewer than 2 steps has speed 0.
    """
    p = np.asarray(positions_m, dtype=np.float64)
    lengths = np.asarray(lengths)
    if p.shape[1] < 2:
        return np.zeros(p.shape[:2])
    v = moving_average_rows(np.linalg.norm(gradient_rows(p, np.maximum(lengths, 2)), axis=-1), lengths, smooth)
    return np.where(lengths[:, None] < 2, 0.0, v)


def speed_per_step(positions_m: FloatArray, smooth: int = 3) -> FloatArray:
    """(M,) EE translation speed in meters per strided step from (M, 3) positions (see ``speed_per_step_rows``)."""
    p = np.asarray(positions_m, dtype=np.float64)
    return speed_per_step_rows(p[None], np.array([len(p)]), smooth)[0]


def sorted_rows(x: FloatArray, keep: BoolArray) -> FloatArray:
    """(E, L) each row's kept values sorted ascending, NaN after them (the input to ``*_sorted``)."""
    return np.sort(np.where(keep, x, np.nan), axis=1)


def percentile_sorted(a: FloatArray, n: IntArray, q: float) -> FloatArray:
    """(E,) ``numpy.percentile(x, q)`` (its default linear rule) of each row's n values, from ``sorted_rows``."""
    n = np.asarray(n, dtype=np.int64)
    e = np.arange(len(a))
    idx = q / 100.0 * (n - 1)
    lo = np.floor(idx).astype(np.int64)
    hi = np.minimum(lo + 1, n - 1)
    t = idx - lo
    lo_v, hi_v = a[e, lo], a[e, hi]
    return np.where(t >= 0.5, hi_v - (hi_v - lo_v) * (1.0 - t), lo_v + (hi_v - lo_v) * t)


def median_sorted(a: FloatArray, n: IntArray) -> FloatArray:
    """(E,) ``numpy.median`` of each row's n values, from ``sorted_rows``."""
    n = np.asarray(n, dtype=np.int64)
    e = np.arange(len(a))
    upper = a[e, n // 2]
    return np.where(n % 2 == 1, upper, (a[e, np.maximum(n // 2 - 1, 0)] + upper) / 2.0)


def percentile(x: FloatArray, q: float) -> float:
    """``numpy.percentile(x, q)`` (its default linear rule) for a short 1-D array."""
    x = np.asarray(x, dtype=np.float64)
    return float(percentile_sorted(np.sort(x)[None], np.array([len(x)]), q)[0])


def median(x: FloatArray) -> float:
    """``numpy.median`` of a short 1-D array."""
    x = np.asarray(x, dtype=np.float64)
    return float(median_sorted(np.sort(x)[None], np.array([len(x)]))[0])


def first_true_rows(cond: BoolArray, default: IntArray | int = -1) -> IntArray:
    """(E,) index of the first True value of each (E, n) row; ``default`` where there is none."""
    cond = np.asarray(cond, dtype=bool)
    if cond.shape[1] == 0:
        return np.broadcast_to(np.asarray(default, dtype=np.int64), cond.shape[:1]).copy()
    return np.where(cond.any(axis=1), np.argmax(cond, axis=1), default)


def last_true_rows(cond: BoolArray) -> IntArray:
    """(E,) index of the last True value of each (E, n) row; -1 where there is none."""
    return np.where(cond, np.arange(np.shape(cond)[1])[None, :], -1).max(axis=1, initial=-1)


def first_run_start_rows(cond: BoolArray, length: IntArray | int) -> IntArray:
    """(E,) first step of each (E, n) row that starts ``length`` (per row, or one for all) consecutive True
    values; -1 if none."""
    cond = np.asarray(cond, dtype=bool)
    E, n = cond.shape
    length = np.broadcast_to(np.asarray(length, dtype=np.int64), (E,))
    c = np.concatenate([np.zeros((E, 1), np.int64), np.cumsum(cond, axis=1)], axis=1)
    t = np.arange(n)[None, :]
    end = t + length[:, None]
    fits = (end <= n) & (length[:, None] >= 1)
    total = np.take_along_axis(c, np.minimum(end, n), axis=1) - c[:, :n]
    return first_true_rows(fits & (total == length[:, None]))


def first_run_start(cond: BoolArray, length: int) -> int:
    """Index of the first step that starts ``length`` consecutive True values of (M,) ``cond``; -1 if none."""
    return int(first_run_start_rows(np.asarray(cond, dtype=bool)[None], length)[0])


def last_true(cond: BoolArray) -> int:
    """Index of the last True value of (M,) ``cond``; -1 if none."""
    return int(last_true_rows(np.asarray(cond, dtype=bool)[None])[0])


def runs(cond: BoolArray) -> tuple[IntArray, IntArray]:
    """Maximal runs of True in (M,) ``cond``: (R,) start indices and (R,) exclusive end indices."""
    c = np.concatenate([[False], np.asarray(cond, dtype=bool), [False]])
    d = np.diff(c.astype(np.int8))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def extremum_in_window_rows(x: FloatArray, lengths: IntArray, lo: IntArray, hi: IntArray,
                            largest: bool = False) -> IntArray:
    """(E,) ``extremum_in_window`` of each (E, L) row in its own steps ``lo..hi`` (inclusive, (E,) each)."""
    x = np.asarray(x, dtype=np.float64)
    E, L = x.shape
    lengths = np.asarray(lengths)
    lo, hi = np.maximum(lo, 0), np.minimum(hi, lengths - 1)
    y = -x if largest else x
    t = np.arange(L)[None, :]
    inf = np.full((E, 1), np.inf)
    left = np.concatenate([inf, y[:, :-1]], axis=1)
    right = np.where(t == (lengths - 1)[:, None], np.inf, np.concatenate([y[:, 1:], inf], axis=1))
    window = (t >= lo[:, None]) & (t <= hi[:, None])
    local = window & (y <= left) & (y <= right)
    pick = np.where(local.any(axis=1), np.argmin(np.where(local, y, np.inf), axis=1),
                    np.argmin(np.where(window, y, np.inf), axis=1))
    return np.where(hi < lo, -1, pick)


def extremum_in_window(x: FloatArray, lo: int, hi: int, largest: bool = False) -> int:
    """The step of the smallest (or largest) local extremum of (M,) ``x`` in steps ``lo..hi`` (inclusive).

    A local minimum is a step no higher than both neighbours in the whole signal (the ends count with their one
    neighbour), so a window edge on a slope is not taken for an extremum; with none in the window, the window's
    smallest (largest) value. Returns -1 for an empty window.
    """
    x = np.asarray(x, dtype=np.float64)
    return int(extremum_in_window_rows(x[None], np.array([len(x)]), np.array([lo]), np.array([hi]), largest)[0])
