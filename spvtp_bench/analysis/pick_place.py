"""The paper's pick/place contact detector (Appendix "Pick/Place Boundary Analysis"), independent of the
five-phase segmenter.

One episode's strided ground-truth gripper widths and EE positions (world Y up) in; the pick contact, the place
contact, the transport apex and a confidence out. Rules (every constant is in ``PickPlaceParams``):

1. smoothing: EE positions by a running mean over 3 steps; gripper widths by a running median over 5 steps;
2. calibration: open level = 90th percentile, closed level = 5th percentile of the smoothed width; the gripper is
   calibrated when they differ by at least 15 mm; openness ``q = (w - closed) / (open - closed)``;
3. sustained closing: the first run of at least 3 steps with ``q <= 0.5``; its first step is the closing
   transition; holding level = median ``q`` over that run;
4. sustained reopening: the first run of at least 2 steps (or one reaching the episode's end) with
   ``q >= holding + 0.15`` after the gripper has reached its holding level (``q <= holding + 0.05``) following
   the closing; its first step is the reopening transition (a partial release still counts);
5. contacts: within +-``max(4, 0.1 M rounded half up)`` steps of each transition, the lowest smoothed EE height; its basin
   is the contiguous run around it within 1 cm of that height; the contact is the centre (rounded mean step) of
   the basin's low-speed steps, those within 4 mm per step of the basin's slowest step (speed as in the
   five-phase segmenter);
6. apex: the highest smoothed EE position strictly between the contacts;
7. position-only fallback, when the gripper is not calibrated (``gripper_flat``), has no sustained closing
   (``no_closing``) or reopening (``no_reopening``), or the contacts are out of order (``order``: pick, apex,
   place not strictly increasing): the apex is the step whose height above the lowest point before it and the
   lowest point after it is largest (the most prominent transport peak), the pick and place basins are those
   lowest points, and each contact is refined as in rule 5 around them;
8. confidence = mean of five scores in [0, 1]: basin prominence ``min(y_apex - y_pick, y_apex - y_place) / 5 cm``;
   low EE speed ``1 - max(v_pick, v_place) / median speed``; gripper/position agreement ``1 - (largest
   distance between the gripper-path and the position-only contacts) / 5 steps`` (0 on the fallback path);
   gripper amplitude ``(open - closed) / 40 mm``; plausible order (1 when pick < apex < place, the contacts are
   at least 20% of the episode apart and the pick lies after 5% and the place before 98% of it, else 0);
   each clipped to [0, 1]. High confidence: confidence >= 0.8.

Changing any rule or constant changes ``PICK_PLACE_VERSION``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..types import FloatArray, IntArray
from .signals import (
    batch_episodes,
    first_run_start_rows,
    first_true_rows,
    last_true_rows,
    median_filter_rows,
    median_sorted,
    moving_average_rows,
    pad_rows,
    percentile_sorted,
    sorted_rows,
    speed_per_step_rows,
)

PICK_PLACE_VERSION = 1
CONFIDENCE_PARTS = ("prominence", "low_speed", "agreement", "amplitude", "order")
FALLBACK_REASONS = ("gripper_flat", "no_closing", "no_reopening", "order", "too_short")


@dataclass(frozen=True)
class PickPlaceParams:
    """Every constant of the contact detector (part of the protocol: changing one changes the version)."""

    position_smooth: int = 3
    gripper_median: int = 5
    open_percentile: float = 90.0
    closed_percentile: float = 5.0
    min_amplitude_m: float = 0.015
    closed_q: float = 0.5
    closed_steps: int = 3
    reopen_rise: float = 0.15
    reopen_steps: int = 2
    radius_share: float = 0.10
    radius_min_steps: int = 4
    basin_tol_m: float = 0.01
    speed_tol_m: float = 0.004
    speed_smooth: int = 3
    prominence_ref_m: float = 0.05
    agreement_steps: float = 5.0
    amplitude_ref_m: float = 0.04
    min_separation_share: float = 0.20
    pick_after_share: float = 0.05
    place_before_share: float = 0.98
    high_confidence: float = 0.8

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


DEFAULT_PICK_PLACE = PickPlaceParams()


@dataclass(frozen=True)
class PickPlaceResult:
    """One episode's contacts, in strided steps.

    Attributes:
        n_steps: M.
        pick_step, place_step, apex_step: the pick contact, the place contact and the transport apex.
        path: ``"gripper"`` (rules 3-5) or ``"position"`` (the position-only fallback).
        reason: why the fallback was used (one of ``FALLBACK_REASONS``), ``""`` on the gripper path.
        confidence: in [0, 1]; ``parts`` holds its five scores.
        high_confidence: ``confidence >= params.high_confidence``.
        frames: the raw video frames of ``pick``, ``apex`` and ``place``; ``None`` from ``detect_pick_place``
            alone, set by ``segmentation.segment_bundle`` (which knows the frame index) through ``with_frames``.
    """

    n_steps: int
    pick_step: int
    place_step: int
    apex_step: int
    path: str
    reason: str
    confidence: float
    high_confidence: bool
    parts: dict[str, float] = field(default_factory=dict)
    frames: dict[str, int] | None = None

    def with_frames(self, frame_index: IntArray) -> PickPlaceResult:
        """This result with ``frames`` from the episode's (M,) raw frame index of every strided step."""
        f = np.asarray(frame_index, dtype=np.int64)
        if len(f) != self.n_steps:
            raise ValueError(f"frame index has {len(f)} steps, the detection {self.n_steps}")
        return replace(self, frames={"pick": int(f[self.pick_step]), "apex": int(f[self.apex_step]),
                                     "place": int(f[self.place_step])})

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``*_step`` in strided steps, ``*_frame`` in raw frames (null when unknown)."""
        fr = self.frames or {}
        return {"n_steps": self.n_steps, "pick_step": self.pick_step, "place_step": self.place_step,
                "apex_step": self.apex_step, "pick_frame": fr.get("pick"), "place_frame": fr.get("place"),
                "apex_frame": fr.get("apex"), "path": self.path, "reason": self.reason,
                "confidence": round(self.confidence, 6), "high_confidence": self.high_confidence,
                "parts": {k: round(v, 6) for k, v in self.parts.items()}}


def refine_contact_rows(y: FloatArray, v: FloatArray, lengths: IntArray, centre: IntArray, radius: IntArray,
                        params: PickPlaceParams) -> IntArray:
    """Rule 5 on (E, L) rows of heights ``y`` and speeds ``v``: each row's contact within its ``centre +- radius``.

    The lowest height in the window; its basin, the contiguous steps of the window within ``basin_tol_m`` of it;
    the rounded mean (half up) of the basin's steps within ``speed_tol_m`` of its slowest one.
    """
    E, L = y.shape
    t = np.arange(L)[None, :]
    lo = np.maximum(0, centre - radius)
    hi = np.minimum(np.asarray(lengths) - 1, centre + radius)
    window = (t >= lo[:, None]) & (t <= hi[:, None])
    k = np.argmin(np.where(window, y, np.inf), axis=1)
    near = window & (y <= (y[np.arange(E), k] + params.basin_tol_m)[:, None])
    b0 = last_true_rows(~near & (t <= k[:, None])) + 1
    b1 = first_true_rows(~near & (t > k[:, None]), L)
    basin = (t >= b0[:, None]) & (t < b1[:, None])
    v_min = np.where(basin, v, np.inf).min(axis=1)
    slow = basin & (v <= (v_min + params.speed_tol_m)[:, None])
    mean = np.where(slow, t - b0[:, None], 0).sum(axis=1) / slow.sum(axis=1)  # over steps from b0: exact sums
    return b0 + np.floor(mean + 0.5).astype(np.int64)


def refine_contact(y: FloatArray, v: FloatArray, centre: int, radius: int, params: PickPlaceParams) -> int:
    """Rule 5: the low-speed centre of the lowest-height basin of (M,) heights ``y`` within ``centre +- radius``."""
    y, v = np.asarray(y, dtype=np.float64), np.asarray(v, dtype=np.float64)
    return int(refine_contact_rows(y[None], v[None], np.array([len(y)]), np.array([centre]), np.array([radius]),
                                   params)[0])


def position_contacts_rows(y: FloatArray, v: FloatArray, lengths: IntArray, radius: IntArray,
                           params: PickPlaceParams) -> tuple[IntArray, IntArray, IntArray]:
    """Rule 7 on (E, L) rows: (E,) pick, apex and place steps from EE heights alone (the most prominent peak
    between two basins)."""
    L = y.shape[1]
    t = np.arange(L)[None, :]
    last = (np.asarray(lengths) - 1)[:, None]
    y_in = np.where(t <= last, y, np.inf)
    before = np.minimum.accumulate(y_in, axis=1)
    after = np.minimum.accumulate(y_in[:, ::-1], axis=1)[:, ::-1]
    prom = np.where((t > 0) & (t < last), np.minimum(y - before, y - after), -np.inf)
    apex = np.argmax(prom, axis=1)
    pick0 = np.argmin(np.where(t < apex[:, None], y, np.inf), axis=1)
    place0 = np.argmin(np.where((t > apex[:, None]) & (t <= last), y, np.inf), axis=1)
    pick = refine_contact_rows(y, v, lengths, pick0, np.minimum(radius, np.maximum(apex - pick0 - 1, 0)), params)
    place = refine_contact_rows(y, v, lengths, place0, np.minimum(radius, np.maximum(place0 - apex - 1, 0)), params)
    return pick, apex, place


def position_contacts(y: FloatArray, v: FloatArray, radius: int, params: PickPlaceParams) -> tuple[int, int, int]:
    """Rule 7: (pick, apex, place) steps from EE heights alone (the most prominent peak between two basins)."""
    y, v = np.asarray(y, dtype=np.float64), np.asarray(v, dtype=np.float64)
    pick, apex, place = position_contacts_rows(y[None], v[None], np.array([len(y)]), np.array([radius]), params)
    return int(pick[0]), int(apex[0]), int(place[0])


def _apex_between_rows(y: FloatArray, pick: IntArray, place: IntArray) -> IntArray:
    """(E,) the highest step strictly between each row's pick and place (the pick when none lies between)."""
    t = np.arange(y.shape[1])[None, :]
    between = (t > pick[:, None]) & (t < place[:, None])
    return np.where(place - pick < 2, pick, np.argmax(np.where(between, y, -np.inf), axis=1))


def detect_pick_place(gripper_m: FloatArray, positions_m: FloatArray,
                      params: PickPlaceParams = DEFAULT_PICK_PLACE) -> PickPlaceResult:
    """Detect the pick and place contacts and the transport apex of one episode.

    Args:
        gripper_m: (M,) ground-truth gripper widths (m) at the strided steps.
        positions_m: (M, 3) ground-truth EE positions (m, world frame, Y up) at the strided steps.
    """
    return detect_pick_place_batch([(gripper_m, positions_m)], params)[0]


def detect_pick_place_batch(episodes: Sequence[tuple[FloatArray, FloatArray]],
                            params: PickPlaceParams = DEFAULT_PICK_PLACE) -> list[PickPlaceResult]:
    """``detect_pick_place`` of every (gripper_m (M,), positions_m (M, 3)) episode, vectorised over episodes.

    One pass over padded rows (``signals.*_rows``) instead of one per episode; each result is exactly the one
    the episode gets alone.
    """
    def short(g: FloatArray, _p: FloatArray) -> PickPlaceResult | None:
        M = len(g)
        if M < 5:  # too short for basins (only with unusual --stride/--horizon): fixed progress points, zero confidence
            pick, apex, place = (int(math.floor(f * (M - 1) + 0.5)) for f in (0.3, 0.5, 0.8))
            return PickPlaceResult(M, pick, place, apex, "position", "too_short", 0.0, False,
                                   dict.fromkeys(CONFIDENCE_PARTS, 0.0))
        return None

    return batch_episodes(episodes, short, lambda rows: _detect_rows(rows, params))


def _gripper_transitions(w: FloatArray, lengths: IntArray, w_closed: FloatArray, amplitude: FloatArray,
                         params: PickPlaceParams) -> tuple[IntArray, IntArray]:
    """Rules 3-4 on (E, L) rows of smoothed widths: (E,) closing and reopening transitions (-1: none)."""
    E, L = w.shape
    t = np.arange(L)[None, :]
    inside = t < np.asarray(lengths)[:, None]
    q = (w - w_closed[:, None]) / amplitude[:, None]
    closing = inside & (q <= params.closed_q)
    c = first_run_start_rows(closing, params.closed_steps)
    c0 = np.maximum(c, 0)
    run_end = first_true_rows(~closing & (t >= c0[:, None]), L)  # the sustained run starts a maximal run at c
    hold = median_sorted(sorted_rows(q, (t >= c0[:, None]) & (t < run_end[:, None])), np.maximum(run_end - c0, 1))
    closed = first_true_rows(inside & (t >= c0[:, None]) & (q <= (hold + params.reopen_rise / 3)[:, None]), c0)
    later = inside & (q >= (hold + params.reopen_rise)[:, None]) & (t > closed[:, None])
    # a run cut short by the end of the episode counts as sustained
    n_tail = params.reopen_steps - 1
    te = np.arange(L + n_tail)[None, :]
    ext = np.concatenate([later, np.zeros((E, n_tail), bool)], axis=1)
    ext |= (te >= np.asarray(lengths)[:, None]) & (te < (np.asarray(lengths) + n_tail)[:, None])
    r = first_run_start_rows(ext, params.reopen_steps)
    return c, np.where((c >= 0) & (r < lengths), r, -1)


def _detect_rows(rows: list[tuple[FloatArray, FloatArray]], params: PickPlaceParams) -> list[PickPlaceResult]:
    """Rules 1-8 on episodes of at least 5 steps, as (E, L) rows."""
    g, M = pad_rows([r[0] for r in rows])
    p, _ = pad_rows([r[1] for r in rows])
    inside = np.arange(g.shape[1])[None, :] < M[:, None]
    y = moving_average_rows(p[..., 1], M, params.position_smooth)
    v = speed_per_step_rows(p, M, params.speed_smooth)
    w = median_filter_rows(g, M, params.gripper_median)
    w_sorted = sorted_rows(w, inside)
    w_open = percentile_sorted(w_sorted, M, params.open_percentile)
    w_closed = percentile_sorted(w_sorted, M, params.closed_percentile)
    amplitude = w_open - w_closed
    radius = np.maximum(params.radius_min_steps, np.floor(params.radius_share * M + 0.5).astype(np.int64))
    pos = np.stack(position_contacts_rows(y, v, M, radius, params), axis=1)  # (E, 3): pick, apex, place

    calibrated = ~(amplitude < params.min_amplitude_m)
    with np.errstate(divide="ignore", invalid="ignore"):  # flat grippers divide by ~0; their rows are discarded
        c, r = _gripper_transitions(w, M, w_closed, amplitude, params)
    pick = refine_contact_rows(y, v, M, np.maximum(c, 0), radius, params)
    place = refine_contact_rows(y, v, M, np.maximum(r, 0), radius, params)
    grip = np.stack([pick, _apex_between_rows(y, pick, place), place], axis=1)
    v_median = median_sorted(sorted_rows(v, inside), M)

    picks, raw = [], []
    for i, (m, cal, ci, ri, amp, vm) in enumerate(zip(M.tolist(), calibrated.tolist(), c.tolist(), r.tolist(),
                                                     amplitude.tolist(), v_median.tolist())):
        pos_pick, pos_apex, pos_place = pos[i].tolist()
        pick, apex, place = grip[i].tolist()
        reason = ("gripper_flat" if not cal else "no_closing" if ci < 0 else "no_reopening" if ri < 0
                  else "" if pick < apex < place else "order")
        if reason:
            pick, apex, place, path = pos_pick, pos_apex, pos_place, "position"
        else:
            path = "gripper"
        picks.append((m, pick, apex, place, path, reason))
        raw.append(_confidence_parts(m, pick, apex, place, reason, (pos_pick, pos_place), y[i], v[i], amp, vm, params))
    parts = np.clip(np.array(raw, dtype=np.float64).reshape(-1, len(CONFIDENCE_PARTS)), 0.0, 1.0)
    out = []
    for (m, pick, apex, place, path, reason), row in zip(picks, parts):
        conf = float(np.mean(row))
        out.append(PickPlaceResult(m, int(pick), int(place), int(apex), path, reason, conf,
                                   conf >= params.high_confidence, dict(zip(CONFIDENCE_PARTS, row.tolist()))))
    return out


def _confidence_parts(M: int, pick: int, apex: int, place: int, reason: str, pos: tuple[int, int], y: FloatArray,
                      v: FloatArray, amplitude: float, v_median: float,
                      params: PickPlaceParams) -> tuple[float, float, float, float, float]:
    """Rule 8 before clipping: the five scores (``CONFIDENCE_PARTS``) of one episode's contacts, from its (M,)
    heights and speeds (``pos``: the position-only pick and place)."""
    v_ref = max(v_median, 1e-9)
    ordered = (pick < apex < place and place - pick >= params.min_separation_share * M
               and pick >= params.pick_after_share * (M - 1) and place <= params.place_before_share * (M - 1))
    agree = 0.0 if reason else 1.0 - max(abs(pick - pos[0]), abs(place - pos[1])) / params.agreement_steps
    return (min(y[apex] - y[pick], y[apex] - y[place]) / params.prominence_ref_m,  # prominence
            1.0 - max(v[pick], v[place]) / v_ref,  # low speed
            agree,
            amplitude / params.amplitude_ref_m,
            1.0 if ordered else 0.0)
