"""The five-phase segmenter: every rule and fallback on hand-built signals, a loop-based reference
implementation of the appendix rules, order always holding, and accuracy against the synthetic truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import median_filter as scipy_median

from spvtp_bench.analysis.five_phase import (
    DEFAULT_FIVE_PHASE,
    FivePhaseParams,
    enforce_order,
    fallback_boundaries,
    segment_five_phase,
)
from tests.analysis.handmade import five_phase_episode, gripper_profile, path_from_increments, simulated

P = DEFAULT_FIVE_PHASE


def half_up(x: float) -> int:
    return int(math.floor(x + 0.5))


def reference_segment(g: np.ndarray, pos: np.ndarray, p: FivePhaseParams = P) -> tuple[str, str, tuple[int, ...]]:
    """The appendix rules written out step by step with plain loops (slow, obvious)."""
    M = len(g)
    fb = tuple(half_up(x * (M - 1)) for x in p.fallback)
    if M < p.min_steps:
        return "fallback", "too_short", fb
    w = scipy_median(g, size=p.median_width, mode="nearest")
    n_open = max(p.open_min_steps, math.ceil(p.open_share * M))
    w_open, w_closed = float(np.median(w[:n_open])), float(np.percentile(w, p.closed_percentile))
    if w_open - w_closed < p.min_motion_m:
        return "fallback", "gripper_flat", fb
    q = [(x - w_closed) / (w_open - w_closed) for x in w]
    prog = [t / (M - 1) for t in range(M)]
    need = min(max(half_up(p.sustain_share * M), p.sustain_steps[0]), p.sustain_steps[1])
    c = next((t for t in range(M - need + 1)
              if all(q[u] <= p.closure_q and p.closure_window[0] <= prog[u] <= p.closure_window[1]
                     for u in range(t, t + need))), None)
    if c is None:
        return "fallback", "no_closure", fb
    w0 = max(0, c - half_up(p.onset_lookback * M))
    opens = [t for t in range(w0, c) if q[t] >= p.onset_q]
    b2 = opens[-1] + 1 if opens else w0
    raw = [float(np.linalg.norm(x)) for x in np.gradient(pos, axis=0)]
    v = [float(np.mean([raw[min(max(u, 0), M - 1)] for u in (t - 1, t, t + 1)])) for t in range(M)]

    def local_pick(x: list[float], lo: int, hi: int) -> int:
        cand = [t for t in range(lo, hi + 1)
                if (t == 0 or x[t] <= x[t - 1]) and (t == M - 1 or x[t] <= x[t + 1])]
        pool = cand or list(range(lo, hi + 1))
        return min(pool, key=lambda t: (x[t], t))

    centre = b2 - half_up(p.pregrasp_lead * M)
    b1 = local_pick(v, max(1, centre - p.pregrasp_radius), min(centre + p.pregrasp_radius, b2 - p.min_phase_steps))
    b3 = c + max(p.lift_min_steps, half_up(p.lift_share * M))
    late = [t for t in range(M) if prog[t] >= p.release_after and t > c]
    r = next((t for t in late[:-1] if t + 1 in late and q[t] >= p.release_q and q[t + 1] >= p.release_q), None)
    if r is not None:
        r0 = max(0, r - half_up(p.release_lookback * M))
        shut = [t for t in range(r0, r) if q[t] <= p.release_onset_q]
        o = shut[-1] + 1 if shut else r0
    else:
        dq = np.gradient(np.asarray(q))
        o = max(late, key=lambda t: (dq[t], -t))
        if dq[o] < p.derivative_min:
            return "fallback", "no_release", fb
    decel = list(-np.gradient(np.asarray(v)))
    centre = o - half_up(p.placement_lead * M)
    b4 = local_pick([-x for x in decel], max(b3 + p.min_phase_steps, centre - p.placement_radius),
                    min(centre + p.placement_radius, o, M - 2))
    return "detector", "", (b1, b2, b3, b4)


def _ordered(b: tuple[int, ...], M: int, gap: int = 2) -> bool:
    full = (0, *b, M)
    return all(full[i + 1] - full[i] >= gap for i in range(5))


def test_worked_example() -> None:
    """The rules by hand on a clean episode (M = 50): see ``handmade.five_phase_episode``."""
    g, pos = five_phase_episode()
    r = segment_five_phase(g, pos)
    assert r.path == "detector" and r.reason == "" and r.release_rule == "reopening"
    assert r.open_m == pytest.approx(0.08) and r.closed_m == pytest.approx(0.012)
    assert r.events == {"closure_complete": 23, "release_onset": 39, "release_complete": 40}
    assert r.boundaries == (14, 21, 26, 31)
    assert r.phases().tolist() == [0] * 14 + [1] * 7 + [2] * 5 + [3] * 5 + [4] * 19


def test_median_filter_ignores_glitches() -> None:
    """Single-step sensor glitches (and pairs) vanish in the 5-step median filter."""
    g, pos = five_phase_episode()
    g = g.copy()
    g[[8, 30, 31, 45]] = [0.0, 0.09, 0.09, 0.0]
    assert segment_five_phase(g, pos).boundaries == (14, 21, 26, 31)


def test_closure_must_be_sustained() -> None:
    """M = 100 needs 5 closed steps: a 4-step early pinch (it survives the filter) is not the closure."""
    pos = path_from_increments(np.full(99, 0.01))
    clean = gripper_profile(M=100, close=(40, 45), release=(80, 83))
    pinched = clean.copy()
    pinched[20:24] = 0.012
    a, b = segment_five_phase(clean, pos), segment_five_phase(pinched, pos)
    assert a.events["closure_complete"] == b.events["closure_complete"] == 44
    longer = clean.copy()
    longer[20:25] = 0.012  # five steps: sustained, so this is the closure
    assert segment_five_phase(longer, pos).events["closure_complete"] == 20


@pytest.mark.parametrize(("case", "gripper", "path", "reason", "rule"), [
    ("derivative release", dict(release=(38, 40), w_reopen=0.012 + 0.3 * 0.068), "detector", "", "derivative"),
    ("weak reopening", dict(w_reopen=0.012 + 0.08 * 0.068), "fallback", "no_release", ""),
    ("never reopens", dict(release=None), "fallback", "no_release", ""),
    ("closure after 78%", dict(close=(40, 43), release=None), "fallback", "no_closure", ""),
    ("flat gripper", dict(w_open=0.022, w_reopen=0.02), "fallback", "gripper_flat", ""),
], ids=lambda x: x if isinstance(x, str) else "")
def test_release_rules_and_fallbacks(case: str, gripper: dict, path: str, reason: str, rule: str) -> None:
    _, pos = five_phase_episode()
    g = gripper_profile(**gripper)
    r = segment_five_phase(g, pos)
    assert (r.path, r.reason, r.release_rule) == (path, reason, rule)
    assert reference_segment(g, pos)[:2] == (path, reason)
    if path == "fallback":
        assert r.boundaries == fallback_boundaries(50) == (14, 19, 25, 38)
    if case == "derivative release":  # q: 0, 0.15, 0.3 at steps 38..40: the largest gradient is at 39
        assert r.events["release_onset"] == 39 and r.boundaries == (14, 21, 26, 31)


def test_too_short_uses_the_fixed_boundaries() -> None:
    g = gripper_profile(M=27, close=(9, 11), release=(20, 22))
    pos = path_from_increments(np.full(26, 0.01))
    r = segment_five_phase(g, pos)
    assert (r.path, r.reason) == ("fallback", "too_short")
    assert r.boundaries == tuple(half_up(x * 26) for x in (0.28, 0.38, 0.52, 0.78)) == (7, 10, 14, 20)
    with pytest.raises(ValueError, match="at least one step"):
        segment_five_phase(g[:0], pos[:0])


@pytest.mark.parametrize("M", range(1, 10))
def test_episodes_too_short_for_two_steps_per_phase_still_segment(M: int) -> None:
    """Unusual --stride/--horizon give episodes of under 10 steps: the fallback, never an exception."""
    g = gripper_profile(M=27, close=(9, 11), release=(20, 22))[:M]
    pos = path_from_increments(np.full(26, 0.01))[:M]
    r = segment_five_phase(g, pos)
    assert (r.path, r.reason) == ("fallback", "too_short")
    b = r.boundaries
    assert 0 <= b[0] <= b[1] <= b[2] <= b[3] <= M
    assert min(np.diff([0, *b, M])) >= M // 5


def test_transport_lift_is_five_percent_with_a_two_step_minimum() -> None:
    for M, lift in ((50, 3), (30, 2), (100, 5)):
        c0 = int(0.4 * M)
        g = gripper_profile(M=M, close=(c0, c0 + 2), release=(int(0.8 * M), int(0.8 * M) + 2))
        r = segment_five_phase(g, path_from_increments(np.full(M - 1, 0.01)))
        assert r.path == "detector" and r.boundaries[2] == r.events["closure_complete"] + lift


def test_order_enforcement() -> None:
    assert enforce_order([5, 5, 5, 5], 20) == ((5, 7, 9, 11), True)
    assert enforce_order([0, 1, 30, 31], 32) == ((2, 4, 28, 30), True)
    assert enforce_order([3, 6, 9, 12], 20) == ((3, 6, 9, 12), False)


@settings(max_examples=60, deadline=None)
@given(M=st.integers(10, 90), seed=st.integers(0, 2**31 - 1), flat=st.booleans())
def test_boundaries_always_ordered(M: int, seed: int, flat: bool) -> None:
    rng = np.random.default_rng(seed)
    g = rng.uniform(0.0, 0.002 if flat else 0.09, M).cumsum() % 0.09 if not flat else rng.uniform(0.01, 0.012, M)
    pos = rng.normal(0, 0.02, (M, 3)).cumsum(axis=0)
    r = segment_five_phase(g, pos)
    assert _ordered(r.boundaries, M)
    ph = r.phases()
    assert np.all(np.diff(ph) >= 0) and set(ph.tolist()) == {0, 1, 2, 3, 4}


def test_matches_the_reference_on_synthetic_episodes() -> None:
    eps = simulated("small")
    for e in eps:
        got = segment_five_phase(e["gripper_m"], e["positions"])
        path, reason, b = reference_segment(e["gripper_m"], e["positions"])
        assert (got.path, got.reason) == (path, reason), e["key"]
        if path == "detector":
            assert got.boundaries == enforce_order(list(b), got.n_steps)[0], e["key"]


def test_fallback_exactly_on_the_defective_recordings() -> None:
    """Synthetic-small (286 episodes): the fallback takes exactly the episodes whose recording defeats a rule."""
    expected = {"short": "too_short", "gripper_flat": "gripper_flat", "end_squeeze": "no_closure",
                "release_lost": "no_release", None: ""}
    eps = simulated("small")
    got = [(segment_five_phase(e["gripper_m"], e["positions"]).reason, expected[e["truth"]["defect"]]) for e in eps]
    assert all(a == b for a, b in got), [x for x in got if x[0] != x[1]]
    n_fallback = sum(1 for a, _ in got if a)
    assert 0.10 <= n_fallback / len(eps) <= 0.20  # the paper: 40 of 257 (15.6%)


# tolerances in strided steps: (within this many steps, for at least this share; never more than this)
TOLERANCE = {"pregrasp_start": (2, 0.95, 6), "grasp_onset": (2, 0.98, 3), "transport_start": (2, 0.85, 4),
             "placement_start": (3, 0.75, 10)}


def test_boundaries_near_the_synthetic_truth() -> None:
    """Detector episodes of synthetic-small: each boundary within the stated tolerance of the true one."""
    names = list(TOLERANCE)
    errs = {n: [] for n in names}
    for e in simulated("small"):
        r = segment_five_phase(e["gripper_m"], e["positions"])
        if r.path == "detector":
            for n, b in zip(names, r.boundaries):
                errs[n].append(b - e["truth"]["phase_steps"][n])
    for n, (k, share, worst) in TOLERANCE.items():
        a = np.abs(np.array(errs[n]))
        assert np.mean(a <= k) >= share and a.max() <= worst, (n, np.mean(a <= k), a.max())


def test_tiny_data_on_disk_matches_the_simulation(tiny_root) -> None:  # type: ignore[no-untyped-def]
    """What the segmenter reads from a written root is what the no-video simulation gives."""
    from spvtp_bench.data.episodes import scan_data_root

    sim = {e["key"]: e for e in simulated("tiny")}
    for ep in scan_data_root(tiny_root).episodes:
        s = sim[str(ep.key)]
        np.testing.assert_array_equal(ep.strided_gripper_m, s["gripper_m"])
        np.testing.assert_array_equal(ep.strided_poses[:, :3, 3], s["positions"])
        np.testing.assert_array_equal(ep.strided_frames, s["frame_index"])


# --- the appendix's values, pinned as literals (a test reading the constant would move with a bug) ---------------

def test_parameters_are_the_appendix_values() -> None:
    """Appendix "Five-Stage Phase Segmentation", with the project's own fixes (28 steps, 0.05 per step)."""
    assert P.open_share == 0.12 and P.open_min_steps == 5 and P.closed_percentile == 10.0
    assert P.closure_q == 0.25 and P.closure_window == (0.08, 0.78) and P.sustain_steps == (2, 5)
    assert P.onset_q == 0.75 and P.onset_lookback == 0.20
    assert P.pregrasp_lead == 0.10 and P.pregrasp_radius == 5
    assert P.lift_share == 0.05 and P.lift_min_steps == 2
    assert P.release_q == 0.40 and P.release_after == 0.55 and P.release_run == 2
    assert P.release_onset_q == 0.20 and P.release_lookback == 0.20 and P.derivative_min == 0.05
    assert P.placement_lead == 0.18 and P.placement_radius == 7
    assert P.min_steps == 28 and P.min_motion_m == 0.015 and P.min_phase_steps == 2
    assert P.fallback == (0.28, 0.38, 0.52, 0.78)


def test_release_completion_only_after_55_percent() -> None:
    """M = 50 (progress t / 49): a reopening already open at steps 24.. completes at step 27, the first step at or
    after 55% progress (27 / 49 = 0.551); from 50% on it would be step 25 (25 / 49 = 0.510)."""
    g = gripper_profile(M=50, close=(10, 13), release=(23, 25))
    pos = path_from_increments(np.full(49, 0.01))
    r = segment_five_phase(g, pos)
    assert (r.path, r.release_rule) == ("detector", "reopening")
    assert r.events["release_complete"] == 27
    assert reference_segment(g, pos)[0] == "detector"


def test_an_episode_of_exactly_28_steps_is_segmented() -> None:
    """"Too short" is fewer than 28 steps: 27 steps take the fallback, 28 the detector."""
    for M, path, reason in ((27, "fallback", "too_short"), (28, "detector", "")):
        g = gripper_profile(M=M, close=(10, 12), release=(20, 22))
        r = segment_five_phase(g, path_from_increments(np.full(M - 1, 0.01)))
        assert (r.path, r.reason) == (path, reason), M


def test_open_level_window_is_every_step_of_the_first_12_percent() -> None:
    """M = 54: 0.12 M = 6.48, so the open level is the median of the 7 steps t < 6.48 (rounded up), not of 6
    (half up). A slow opening ramp 0.080, 0.079, ... makes the two differ: 0.077 against 0.0775."""
    M = 54
    g = gripper_profile(M=M, close=(20, 23), release=(40, 43))
    g[:11] = 0.080 - 0.001 * np.arange(11)
    r = segment_five_phase(g, path_from_increments(np.full(M - 1, 0.01)))
    assert r.open_m == pytest.approx(0.077, abs=1e-12)


def test_boundary_frames_follow_the_frame_index() -> None:
    g, pos = five_phase_episode()
    r = segment_five_phase(g, pos)
    assert r.boundary_frames is None and r.to_dict()["boundary_frames"] is None
    frames = 3 * np.arange(50) + 7
    d = r.with_frames(frames).to_dict()
    assert d["boundaries"] == [14, 21, 26, 31] and d["boundary_frames"] == [49, 70, 85, 100]
    with pytest.raises(ValueError, match="frame index"):
        r.with_frames(frames[:-1])
