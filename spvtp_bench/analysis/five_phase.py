"""The paper's five-phase segmenter (Appendix "Five-Stage Phase Segmentation"), rule by rule.

One episode's strided ground-truth gripper widths and EE positions in, four boundaries out:

    Approach [0, b1)  Pre-grasp [b1, b2)  Grasp/occlusion [b2, b3)  Transport [b3, b4)  Placement [b4, M)

Rules (t is a strided step, M the episode's steps, progress t / (M - 1), shares of M rounded half up except the
open-level window of rule 1; every constant is in ``FivePhaseParams``):

1. gripper ``w``: running median over 5 steps (edges padded); open level = median of the first 12% of the
   episode, that is of the steps ``t < 0.12 M`` (``ceil(0.12 M)`` steps, rounded up so that the window covers
   the whole first 12%; at least 5); closed level = 10th percentile of the episode; openness
   ``q = (w - closed) / (open - closed)``;
2. closure completion ``c``: the first step that starts a sustained run of ``q <= 0.25`` inside 8%..78% progress;
   sustained = ``clip(round(0.05 M), 2, 5)`` consecutive steps (the paper's "two to five steps");
3. grasp onset ``b2``: one step after the last ``q >= 0.75`` in the 20% of the episode before ``c`` (the window
   start when there is none);
4. pre-grasp ``b1``: ``b2 - round(0.10 M)``, moved to the minimum EE speed within +-5 steps (never later than
   ``b2 - 2``); speed = central-difference translation per step, running mean over 3 steps; "minimum" = the
   slowest local minimum of the speed in the window (a window edge on a slope is no minimum), else the
   window's slowest step;
5. transport ``b3``: ``c + max(2, round(0.05 M))`` (the initial lift);
6. release completion ``r``: the first two-step run of ``q >= 0.40`` at or after 55% progress and after ``c``
   (a release follows its grasp, also when a long still start pushes the grasp past 55%); release onset
   ``o``: one step after the last ``q <= 0.20`` in the 20% before ``r`` (the window start when there is none);
   with no such run, ``o`` is the step of the strongest positive ``dq/dt`` (``numpy.gradient``) in the same
   range, if that is at least 0.05
   per step (a weak but real reopening), else there is no reliable release;
7. placement ``b4``: ``o - round(0.18 M)``, moved to the strongest EE deceleration (largest local maximum of
   ``-dv/dt``, as in rule 4) within +-7 steps (never earlier than ``b3 + 2``, never later than ``o``);
8. fallback to fixed progress boundaries 28/38/52/78% (``p (M - 1)`` rounded half up) when the episode has fewer than 28
   steps (``too_short``), less than 15 mm between the open and closed levels (``gripper_flat``), no closure
   (``no_closure``) or no reliable release (``no_release``), checked in that order;
9. order: every phase keeps at least 2 steps (``b1 >= 2``, ``b_{k+1} >= b_k + 2``, ``b4 <= M - 2``), enforced
   left to right and then right to left; ``adjusted`` says whether this moved a boundary.

The output records which path decided the boundaries and why, so "detector 217 of 257, fallback 40" is one line
of ``spvtp-bench phases``. Changing any rule or constant changes ``FIVE_PHASE_VERSION``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..types import BoolArray, FloatArray, IntArray
from .signals import (
    batch_episodes,
    extremum_in_window_rows,
    first_run_start_rows,
    gradient_rows,
    last_true_rows,
    median_filter_rows,
    median_sorted,
    pad_rows,
    percentile_sorted,
    sorted_rows,
    speed_per_step_rows,
)

FIVE_PHASE_VERSION = 1
PHASES = ("approach", "pre_grasp", "grasp", "transport", "placement")
PHASE_LABELS = ("Approach", "Pre-grasp", "Grasp/occl.", "Transport", "Placement")
FALLBACK_REASONS = ("too_short", "gripper_flat", "no_closure", "no_release")


@dataclass(frozen=True)
class FivePhaseParams:
    """Every constant of the five-phase rules (part of the protocol: changing one changes the version)."""

    median_width: int = 5
    open_share: float = 0.12
    open_min_steps: int = 5
    closed_percentile: float = 10.0
    closure_q: float = 0.25
    closure_window: tuple[float, float] = (0.08, 0.78)
    sustain_share: float = 0.05
    sustain_steps: tuple[int, int] = (2, 5)
    onset_q: float = 0.75
    onset_lookback: float = 0.20
    pregrasp_lead: float = 0.10
    pregrasp_radius: int = 5
    speed_smooth: int = 3
    lift_share: float = 0.05
    lift_min_steps: int = 2
    release_q: float = 0.40
    release_after: float = 0.55
    release_run: int = 2
    release_onset_q: float = 0.20
    release_lookback: float = 0.20
    derivative_min: float = 0.05
    placement_lead: float = 0.18
    placement_radius: int = 7
    min_steps: int = 28
    min_motion_m: float = 0.015
    fallback: tuple[float, float, float, float] = (0.28, 0.38, 0.52, 0.78)
    min_phase_steps: int = 2

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


DEFAULT_FIVE_PHASE = FivePhaseParams()


@dataclass(frozen=True)
class FivePhaseResult:
    """One episode's segmentation.

    Attributes:
        n_steps: M, strided steps.
        boundaries: (b1, b2, b3, b4) strided steps where Pre-grasp, Grasp, Transport and Placement begin.
        path: ``"detector"`` or ``"fallback"``.
        reason: why the fallback was used (one of ``FALLBACK_REASONS``), ``""`` for the detector.
        release_rule: ``"reopening"``, ``"derivative"`` or ``""`` (none found).
        events: detector events in strided steps (-1 where not found): ``closure_complete``, ``release_onset``,
            ``release_complete``.
        open_m, closed_m: calibrated gripper levels (m).
        adjusted: the order rule moved a boundary.
        boundary_frames: the four boundaries as raw video frames (the episode's frame index at each boundary
            step); ``None`` from ``segment_five_phase`` alone, set by ``segmentation.segment_bundle`` (which knows
            the frame index) through ``with_frames``.
    """

    n_steps: int
    boundaries: tuple[int, int, int, int]
    path: str
    reason: str = ""
    release_rule: str = ""
    events: dict[str, int] = field(default_factory=dict)
    open_m: float = float("nan")
    closed_m: float = float("nan")
    adjusted: bool = False
    boundary_frames: tuple[int, int, int, int] | None = None

    @property
    def motion_m(self) -> float:
        return self.open_m - self.closed_m

    def phases(self) -> IntArray:
        """(M,) phase index (0..4, see ``PHASES``) of every step."""
        return np.searchsorted(np.asarray(self.boundaries), np.arange(self.n_steps), side="right").astype(np.int8)

    def with_frames(self, frame_index: IntArray) -> FivePhaseResult:
        """This result with ``boundary_frames`` from the episode's (M,) raw frame index of every strided step."""
        f = np.asarray(frame_index, dtype=np.int64)
        if len(f) != self.n_steps:
            raise ValueError(f"frame index has {len(f)} steps, the segmentation {self.n_steps}")
        b = [int(f[min(x, self.n_steps - 1)]) for x in self.boundaries]
        return replace(self, boundary_frames=(b[0], b[1], b[2], b[3]))

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``boundaries`` in strided steps, ``boundary_frames`` in raw frames (null when unknown)."""
        return {"n_steps": self.n_steps, "boundaries": list(self.boundaries),
                "boundary_frames": None if self.boundary_frames is None else list(self.boundary_frames),
                "path": self.path, "reason": self.reason, "release_rule": self.release_rule,
                "events": dict(self.events), "open_m": _finite(self.open_m), "closed_m": _finite(self.closed_m),
                "adjusted": self.adjusted}


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else round(float(x), 6)


def fallback_boundaries(n_steps: int, params: FivePhaseParams = DEFAULT_FIVE_PHASE) -> tuple[int, int, int, int]:
    """The fixed progress boundaries (28/38/52/78% by default) of an episode of ``n_steps`` steps."""
    b = [int(math.floor(p * (n_steps - 1) + 0.5)) for p in params.fallback]
    return (b[0], b[1], b[2], b[3])


def enforce_order(b: list[int], n_steps: int, min_steps: int = 2) -> tuple[tuple[int, int, int, int], bool]:
    """Boundaries with at least ``min_steps`` steps in every phase (left to right, then right to left)."""
    out = list(b)
    out[0] = max(out[0], min_steps)
    for k in range(1, 4):
        out[k] = max(out[k], out[k - 1] + min_steps)
    out[3] = min(out[3], n_steps - min_steps)
    for k in range(2, -1, -1):
        out[k] = min(out[k], out[k + 1] - min_steps)
    return (out[0], out[1], out[2], out[3]), out != list(b)


def _steps(share: float, n: IntArray) -> IntArray:
    """``share`` of ``n`` steps (per row), rounded half up."""
    return np.floor(share * np.asarray(n) + 0.5).astype(np.int64)


def segment_five_phase(gripper_m: FloatArray, positions_m: FloatArray,
                       params: FivePhaseParams = DEFAULT_FIVE_PHASE) -> FivePhaseResult:
    """Segment one episode into the paper's five phases.

    Args:
        gripper_m: (M,) ground-truth gripper widths (m) at the strided steps.
        positions_m: (M, 3) ground-truth EE positions (m, world frame) at the strided steps.

    Returns:
        The boundaries, the path that decided them and the detector's intermediate events.
    """
    return segment_five_phase_batch([(gripper_m, positions_m)], params)[0]


def segment_five_phase_batch(episodes: Sequence[tuple[FloatArray, FloatArray]],
                             params: FivePhaseParams = DEFAULT_FIVE_PHASE) -> list[FivePhaseResult]:
    """``segment_five_phase`` of every (gripper_m (M,), positions_m (M, 3)) episode, vectorised over episodes.

    One pass over padded rows (``signals.*_rows``) instead of one per episode; each result is exactly the one
    the episode gets alone.
    """
    def short(g: FloatArray, _p: FloatArray) -> FivePhaseResult | None:
        M = len(g)
        if M < 5 * params.min_phase_steps:
            # too short for min_phase_steps per phase (only with unusual --stride/--horizon): the fixed fallback with
            # as many steps per phase as fit (M // 5, possibly 0: a phase may then be empty)
            b, adj = enforce_order(list(fallback_boundaries(M, params)), M, M // 5)
            return FivePhaseResult(M, b, "fallback", "too_short", adjusted=adj)
        if M < params.min_steps:
            b, adj = enforce_order(list(fallback_boundaries(M, params)), M, params.min_phase_steps)
            return FivePhaseResult(M, b, "fallback", "too_short", adjusted=adj)
        return None

    return batch_episodes(episodes, short, lambda rows: _segment_rows(rows, params))


@dataclass(frozen=True)
class _Grid:
    """The steps of E padded rows: ``lengths`` (E,) M per row, ``t`` (1, L) step index, ``inside`` (E, L)
    t < M, ``progress`` (E, L) t / (M - 1)."""

    lengths: IntArray
    t: IntArray
    inside: BoolArray
    progress: FloatArray


def _segment_rows(rows: list[tuple[FloatArray, FloatArray]], params: FivePhaseParams) -> list[FivePhaseResult]:
    """Rules 1-9 on episodes of at least ``min_steps`` steps, as (E, L) rows."""
    g, M = pad_rows([r[0] for r in rows])
    p, _ = pad_rows([r[1] for r in rows])
    t = np.arange(g.shape[1])[None, :]
    grid = _Grid(M, t, t < M[:, None], t / (M - 1)[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):  # flat grippers divide by ~0; their rows are discarded
        w_open, w_closed, q = _openness(g, grid, params)
        v = speed_per_step_rows(p, M, params.speed_smooth)
        c, b1, b2, b3 = _grasp(q, v, grid, params)
        r, o, strong, b4 = _release(q, v, c, b3, grid, params)
    flat = w_open - w_closed < params.min_motion_m
    return [_result(m, wo, wc, fl, ci, ri, st, oi, b, params)
            for m, wo, wc, fl, ci, ri, st, oi, b in zip(M.tolist(), w_open.tolist(), w_closed.tolist(), flat.tolist(),
                                                         c.tolist(), r.tolist(), strong.tolist(), o.tolist(),
                                                         np.stack([b1, b2, b3, b4], axis=1).tolist())]


def _openness(g: FloatArray, grid: _Grid, params: FivePhaseParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rule 1: (E,) open and closed levels and (E, L) openness q of (E, L) rows of gripper widths."""
    M = grid.lengths
    w = median_filter_rows(g, M, params.median_width)
    # steps t < 0.12 M: rounded up (math.ceil per episode, as the appendix reads)
    n_open = np.minimum([max(params.open_min_steps, int(math.ceil(params.open_share * m))) for m in M.tolist()], M)
    w_open = median_sorted(sorted_rows(w, grid.t < n_open[:, None]), n_open)
    w_closed = percentile_sorted(sorted_rows(w, grid.inside), M, params.closed_percentile)
    return w_open, w_closed, (w - w_closed[:, None]) / (w_open - w_closed)[:, None]


def _grasp(q: FloatArray, v: FloatArray, grid: _Grid,
           params: FivePhaseParams) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    """Rules 2-5: (E,) closure completion c (-1: none), pre-grasp b1, grasp onset b2 and transport b3."""
    M, t = grid.lengths, grid.t
    lo, hi = params.closure_window
    in_window = grid.inside & (grid.progress >= lo) & (grid.progress <= hi)
    sustain = np.clip(_steps(params.sustain_share, M), *params.sustain_steps)
    c = first_run_start_rows((q <= params.closure_q) & in_window, sustain)
    w0 = np.maximum(0, c - _steps(params.onset_lookback, M))
    j = last_true_rows((t >= w0[:, None]) & (t < c[:, None]) & (q >= params.onset_q))
    b2 = np.where(j >= 0, j + 1, w0)
    # pre-grasp: minimum speed near b2 - 10%
    centre = b2 - _steps(params.pregrasp_lead, M)
    s0 = np.maximum(1, centre - params.pregrasp_radius)
    s1 = np.minimum(centre + params.pregrasp_radius, b2 - params.min_phase_steps)
    b1 = np.where(s1 >= s0, extremum_in_window_rows(v, M, s0, s1), np.maximum(centre, 0))
    b3 = c + np.maximum(params.lift_min_steps, _steps(params.lift_share, M))
    return c, b1, b2, b3


def _release(q: FloatArray, v: FloatArray, c: IntArray, b3: IntArray, grid: _Grid,
             params: FivePhaseParams) -> tuple[IntArray, IntArray, BoolArray, IntArray]:
    """Rules 6-7: (E,) release completion r (-1: none), release onset o, whether the derivative rule found a
    strong enough opening, and placement b4."""
    M, t = grid.lengths, grid.t
    after = grid.inside & (grid.progress >= params.release_after) & (t > c[:, None])
    r = first_run_start_rows((q >= params.release_q) & after, params.release_run)
    r0 = np.maximum(0, r - _steps(params.release_lookback, M))
    j = last_true_rows((t >= r0[:, None]) & (t < r[:, None]) & (q <= params.release_onset_q))
    # with no reopening run: the strongest late opening
    dq = np.where(after, gradient_rows(q, M), -np.inf)
    o_grad = np.argmax(dq, axis=1)
    strong = dq[np.arange(len(dq)), o_grad] >= params.derivative_min
    o = np.where(r >= 0, np.where(j >= 0, j + 1, r0), o_grad)
    # placement: strongest deceleration near o - 18%
    decel = -gradient_rows(v, M)
    centre = o - _steps(params.placement_lead, M)
    s0 = np.maximum(b3 + params.min_phase_steps, centre - params.placement_radius)
    s1 = np.minimum(np.minimum(centre + params.placement_radius, o), M - 2)
    b4 = np.where(s1 >= s0, extremum_in_window_rows(decel, M, s0, s1, largest=True), centre)
    return r, o, strong, b4


def _result(M: int, w_open: float, w_closed: float, flat: bool, c: int, r: int, strong: bool, o: int,
            b: list[int], params: FivePhaseParams) -> FivePhaseResult:
    """Rules 8-9 for one episode: the fallback in its order of reasons, else the ordered detector boundaries."""
    events = {"closure_complete": -1, "release_onset": -1, "release_complete": -1}
    reason = rule = ""
    if flat:
        reason = "gripper_flat"
    elif c < 0:
        reason = "no_closure"
    else:
        events["closure_complete"] = c
        if r >= 0:
            rule = "reopening"
            events["release_complete"] = r
        elif not strong:
            reason = "no_release"
        else:
            rule = "derivative"
    if reason:
        fb, adj = enforce_order(list(fallback_boundaries(M, params)), M, params.min_phase_steps)
        return FivePhaseResult(M, fb, "fallback", reason, "", events, w_open, w_closed, adj)
    events["release_onset"] = o
    ordered, adj = enforce_order(b, M, params.min_phase_steps)
    return FivePhaseResult(M, ordered, "detector", "", rule, events, w_open, w_closed, adj)
