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
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..types import FloatArray, IntArray
from .signals import first_run_start, median, median_filter, moving_average, percentile, runs, speed_per_step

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


def refine_contact(y: FloatArray, v: FloatArray, centre: int, radius: int, params: PickPlaceParams) -> int:
    """Rule 5: the low-speed centre of the lowest-height basin of (M,) heights ``y`` within ``centre +- radius``."""
    M = len(y)
    lo, hi = max(0, centre - radius), min(M - 1, centre + radius)
    k = lo + int(np.argmin(y[lo : hi + 1]))
    near = y[lo : hi + 1] <= y[k] + params.basin_tol_m
    starts, ends = runs(near)
    i = int(np.searchsorted(ends, k - lo, side="right"))
    b0, b1 = lo + int(starts[i]), lo + int(ends[i])
    vb = v[b0:b1]
    slow = np.flatnonzero(vb <= vb.min() + params.speed_tol_m)
    return b0 + int(np.floor(float(slow.mean()) + 0.5))


def position_contacts(y: FloatArray, v: FloatArray, radius: int, params: PickPlaceParams) -> tuple[int, int, int]:
    """Rule 7: (pick, apex, place) steps from EE heights alone (the most prominent peak between two basins)."""
    M = len(y)
    before = np.minimum.accumulate(y)
    after = np.minimum.accumulate(y[::-1])[::-1]
    prom = np.minimum(y - before, y - after)
    prom[[0, M - 1]] = -np.inf
    apex = int(np.argmax(prom))
    pick0 = int(np.argmin(y[:apex]))
    place0 = apex + 1 + int(np.argmin(y[apex + 1 :]))
    pick = refine_contact(y, v, pick0, min(radius, max(apex - pick0 - 1, 0)), params)
    place = refine_contact(y, v, place0, min(radius, max(place0 - apex - 1, 0)), params)
    return pick, apex, place


def _apex_between(y: FloatArray, pick: int, place: int) -> int:
    if place - pick < 2:
        return pick
    return pick + 1 + int(np.argmax(y[pick + 1 : place]))


def detect_pick_place(gripper_m: FloatArray, positions_m: FloatArray,
                      params: PickPlaceParams = DEFAULT_PICK_PLACE) -> PickPlaceResult:
    """Detect the pick and place contacts and the transport apex of one episode.

    Args:
        gripper_m: (M,) ground-truth gripper widths (m) at the strided steps.
        positions_m: (M, 3) ground-truth EE positions (m, world frame, Y up) at the strided steps.
    """
    g = np.asarray(gripper_m, dtype=np.float64)
    p = np.asarray(positions_m, dtype=np.float64)
    M = len(g)
    if p.shape != (M, 3):
        raise ValueError(f"positions must be ({M}, 3) like the gripper widths, got {p.shape}")
    if M < 1:
        raise ValueError("an episode needs at least one step")
    if M < 5:  # too short for basins (only with unusual --stride/--horizon): fixed progress points, zero confidence
        pick, apex, place = (int(math.floor(f * (M - 1) + 0.5)) for f in (0.3, 0.5, 0.8))
        return PickPlaceResult(M, pick, place, apex, "position", "too_short", 0.0, False,
                               dict.fromkeys(CONFIDENCE_PARTS, 0.0))
    y = moving_average(p, params.position_smooth)[:, 1]
    v = speed_per_step(p, params.speed_smooth)
    w = median_filter(g, params.gripper_median)
    w_open = percentile(w, params.open_percentile)
    w_closed = percentile(w, params.closed_percentile)
    amplitude = w_open - w_closed
    radius = max(params.radius_min_steps, int(np.floor(params.radius_share * M + 0.5)))
    pos_pick, pos_apex, pos_place = position_contacts(y, v, radius, params)

    reason = ""
    if amplitude < params.min_amplitude_m:
        reason = "gripper_flat"
    else:
        q = (w - w_closed) / amplitude
        c = first_run_start(q <= params.closed_q, params.closed_steps)
        if c < 0:
            reason = "no_closing"
        else:
            s, e = runs(q <= params.closed_q)
            hold = median(q[c : int(e[np.searchsorted(s, c)])])
            closed = c + int(np.argmax(q[c:] <= hold + params.reopen_rise / 3))
            later = (q >= hold + params.reopen_rise) & (np.arange(M) > closed)
            # a run cut short by the end of the episode counts as sustained
            r = first_run_start(np.concatenate([later, np.ones(params.reopen_steps - 1, bool)]), params.reopen_steps)
            r = r if r < M else -1
            if r < 0:
                reason = "no_reopening"
            else:
                pick = refine_contact(y, v, c, radius, params)
                place = refine_contact(y, v, r, radius, params)
                apex = _apex_between(y, pick, place)
                if not pick < apex < place:
                    reason = "order"
    if reason:
        pick, apex, place, path = pos_pick, pos_apex, pos_place, "position"
    else:
        path = "gripper"

    v_ref = max(median(v), 1e-9)
    ordered = (pick < apex < place and place - pick >= params.min_separation_share * M
               and pick >= params.pick_after_share * (M - 1) and place <= params.place_before_share * (M - 1))
    agree = 0.0 if reason else 1.0 - max(abs(pick - pos_pick), abs(place - pos_place)) / params.agreement_steps
    parts = {
        "prominence": min(y[apex] - y[pick], y[apex] - y[place]) / params.prominence_ref_m,
        "low_speed": 1.0 - max(v[pick], v[place]) / v_ref,
        "agreement": agree,
        "amplitude": amplitude / params.amplitude_ref_m,
        "order": 1.0 if ordered else 0.0,
    }
    parts = {k: float(np.clip(x, 0.0, 1.0)) for k, x in parts.items()}
    conf = float(np.mean(list(parts.values())))
    return PickPlaceResult(M, int(pick), int(place), int(apex), path, reason, conf,
                           conf >= params.high_confidence, parts)
