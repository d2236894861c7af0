"""The fast phase path gives exactly what the per-episode path gave: the vectorised detectors (``*_batch``,
``signals.*_rows``) and grouped step means against the per-episode implementation they replaced, written out below
as the slow reference; and every phase output file of ``score`` byte for byte against the same report built with
the reference (issue 24 section 4 made the phase groups fast; no output byte may move).

Exact equality throughout (``repr`` of every result, ``==`` of every array, bytes of every file): the fast path
does the same floating-point operations in the same order, so nothing here needs a tolerance.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.ndimage import median_filter as scipy_median

from spvtp_bench.analysis import five_phase, phase_scoring, pick_place, report, signals
from spvtp_bench.analysis.five_phase import DEFAULT_FIVE_PHASE, FivePhaseParams, FivePhaseResult
from spvtp_bench.analysis.pick_place import CONFIDENCE_PARTS, DEFAULT_PICK_PLACE, PickPlaceParams, PickPlaceResult
from tests.analysis.handmade import simulated

# --- the reference: the per-episode rules, one episode at a time (slow, obvious) -----------------------------------


def ref_moving_average(x: np.ndarray, width: int) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0 or width == 1:
        return x.copy()
    half = width // 2
    xp = np.concatenate([np.repeat(x[:1], half, axis=0), x, np.repeat(x[-1:], half, axis=0)], axis=0)
    c = np.cumsum(xp, axis=0)
    c = np.concatenate([np.zeros_like(c[:1]), c], axis=0)
    return (c[width:] - c[:-width]) / width


def ref_speed(p: np.ndarray, smooth: int) -> np.ndarray:
    if len(p) < 2:
        return np.zeros(len(p))
    return ref_moving_average(np.linalg.norm(np.gradient(p, axis=0), axis=1), smooth)


def ref_first_run(cond: np.ndarray, length: int) -> int:
    cond = np.asarray(cond, dtype=bool)
    return next((t for t in range(len(cond) - length + 1) if length >= 1 and cond[t : t + length].all()), -1)


def ref_last_true(cond: np.ndarray) -> int:
    hits = [t for t, c in enumerate(cond) if c]
    return hits[-1] if hits else -1


def ref_extremum(x: np.ndarray, lo: int, hi: int, largest: bool = False) -> int:
    y = -np.asarray(x, dtype=np.float64) if largest else np.asarray(x, dtype=np.float64)
    lo, hi = max(lo, 0), min(hi, len(y) - 1)
    if hi < lo:
        return -1
    local = [t for t in range(lo, hi + 1) if (t == 0 or y[t] <= y[t - 1]) and (t == len(y) - 1 or y[t] <= y[t + 1])]
    return min(local or range(lo, hi + 1), key=lambda t: (y[t], t))


def ref_segment_five_phase(g: np.ndarray, pos: np.ndarray, params: FivePhaseParams) -> FivePhaseResult:
    """The five-phase rules as ``segment_five_phase`` ran them before the batch path (one episode)."""
    enforce, fallback_b = five_phase.enforce_order, five_phase.fallback_boundaries
    M = len(g)
    if M < 5 * params.min_phase_steps:
        b, adj = enforce(list(fallback_b(M, params)), M, M // 5)
        return FivePhaseResult(M, b, "fallback", "too_short", adjusted=adj)
    if M < params.min_steps:
        b, adj = enforce(list(fallback_b(M, params)), M, params.min_phase_steps)
        return FivePhaseResult(M, b, "fallback", "too_short", adjusted=adj)

    def step(share: float) -> int:
        return int(math.floor(share * M + 0.5))

    prog = np.arange(M) / (M - 1)
    w = scipy_median(g, size=params.median_width, mode="nearest")
    n_open = max(params.open_min_steps, int(math.ceil(params.open_share * M)))
    w_open, w_closed = float(np.median(w[:n_open])), float(np.percentile(w, params.closed_percentile))
    events = {"closure_complete": -1, "release_onset": -1, "release_complete": -1}

    def fallback(reason: str) -> FivePhaseResult:
        b, adj = enforce(list(fallback_b(M, params)), M, params.min_phase_steps)
        return FivePhaseResult(M, b, "fallback", reason, "", events, w_open, w_closed, adj)

    if w_open - w_closed < params.min_motion_m:
        return fallback("gripper_flat")
    q = (w - w_closed) / (w_open - w_closed)
    lo, hi = params.closure_window
    c = ref_first_run((q <= params.closure_q) & (prog >= lo) & (prog <= hi),
                      int(np.clip(step(params.sustain_share), *params.sustain_steps)))
    if c < 0:
        return fallback("no_closure")
    events["closure_complete"] = c
    w0 = max(0, c - step(params.onset_lookback))
    j = ref_last_true(q[w0:c] >= params.onset_q)
    b2 = w0 + j + 1 if j >= 0 else w0
    v = ref_speed(pos, params.speed_smooth)
    centre = b2 - step(params.pregrasp_lead)
    s0, s1 = max(1, centre - params.pregrasp_radius), min(centre + params.pregrasp_radius, b2 - params.min_phase_steps)
    b1 = ref_extremum(v, s0, s1) if s1 >= s0 else max(centre, 0)
    b3 = c + max(params.lift_min_steps, step(params.lift_share))
    after = (prog >= params.release_after) & (np.arange(M) > c)
    r = ref_first_run((q >= params.release_q) & after, params.release_run)
    if r >= 0:
        rule = "reopening"
        events["release_complete"] = r
        r0 = max(0, r - step(params.release_lookback))
        j = ref_last_true(q[r0:r] <= params.release_onset_q)
        o = r0 + j + 1 if j >= 0 else r0
    else:
        dq = np.where(after, np.gradient(q), -np.inf)
        o = int(np.argmax(dq))
        if not dq[o] >= params.derivative_min:
            return fallback("no_release")
        rule = "derivative"
    events["release_onset"] = o
    centre = o - step(params.placement_lead)
    s0 = max(b3 + params.min_phase_steps, centre - params.placement_radius)
    s1 = min(centre + params.placement_radius, o, M - 2)
    b4 = ref_extremum(-np.gradient(v), s0, s1, largest=True) if s1 >= s0 else centre
    b, adj = enforce([b1, b2, b3, b4], M, params.min_phase_steps)
    return FivePhaseResult(M, b, "detector", "", rule, events, w_open, w_closed, adj)


def ref_refine(y: np.ndarray, v: np.ndarray, centre: int, radius: int, params: PickPlaceParams) -> int:
    lo, hi = max(0, centre - radius), min(len(y) - 1, centre + radius)
    k = lo + int(np.argmin(y[lo : hi + 1]))
    a = b = k
    while a - 1 >= lo and y[a - 1] <= y[k] + params.basin_tol_m:
        a -= 1
    while b + 1 <= hi and y[b + 1] <= y[k] + params.basin_tol_m:
        b += 1
    vb = v[a : b + 1]
    slow = np.flatnonzero(vb <= vb.min() + params.speed_tol_m)
    return a + int(np.floor(float(slow.mean()) + 0.5))


def ref_detect_pick_place(g: np.ndarray, p: np.ndarray, params: PickPlaceParams) -> PickPlaceResult:
    """The contact rules as ``detect_pick_place`` ran them before the batch path (one episode)."""
    M = len(g)
    if M < 5:
        pick, apex, place = (int(math.floor(f * (M - 1) + 0.5)) for f in (0.3, 0.5, 0.8))
        return PickPlaceResult(M, pick, place, apex, "position", "too_short", 0.0, False,
                               dict.fromkeys(CONFIDENCE_PARTS, 0.0))
    y = ref_moving_average(p, params.position_smooth)[:, 1]
    v = ref_speed(p, params.speed_smooth)
    w = scipy_median(g, size=params.gripper_median, mode="nearest")
    w_open, w_closed = float(np.percentile(w, params.open_percentile)), float(np.percentile(w, params.closed_percentile))
    amplitude = w_open - w_closed
    radius = max(params.radius_min_steps, int(np.floor(params.radius_share * M + 0.5)))
    # rule 7: the most prominent peak between two basins
    prom = np.minimum(y - np.minimum.accumulate(y), y - np.minimum.accumulate(y[::-1])[::-1])
    prom[[0, M - 1]] = -np.inf
    pos_apex = int(np.argmax(prom))
    pick0, place0 = int(np.argmin(y[:pos_apex])), pos_apex + 1 + int(np.argmin(y[pos_apex + 1 :]))
    pos_pick = ref_refine(y, v, pick0, min(radius, max(pos_apex - pick0 - 1, 0)), params)
    pos_place = ref_refine(y, v, place0, min(radius, max(place0 - pos_apex - 1, 0)), params)
    reason = ""
    if amplitude < params.min_amplitude_m:
        reason = "gripper_flat"
    else:
        q = (w - w_closed) / amplitude
        c = ref_first_run(q <= params.closed_q, params.closed_steps)
        if c < 0:
            reason = "no_closing"
        else:
            end = next((t for t in range(c, M) if not q[t] <= params.closed_q), M)
            hold = float(np.median(q[c:end]))
            closed = c + int(np.argmax(q[c:] <= hold + params.reopen_rise / 3))
            later = (q >= hold + params.reopen_rise) & (np.arange(M) > closed)
            r = ref_first_run(np.concatenate([later, np.ones(params.reopen_steps - 1, bool)]), params.reopen_steps)
            r = r if r < M else -1
            if r < 0:
                reason = "no_reopening"
            else:
                pick = ref_refine(y, v, c, radius, params)
                place = ref_refine(y, v, r, radius, params)
                apex = pick if place - pick < 2 else pick + 1 + int(np.argmax(y[pick + 1 : place]))
                if not pick < apex < place:
                    reason = "order"
    if reason:
        pick, apex, place, path = pos_pick, pos_apex, pos_place, "position"
    else:
        path = "gripper"
    v_ref = max(float(np.median(v)), 1e-9)
    ordered = (pick < apex < place and place - pick >= params.min_separation_share * M
               and pick >= params.pick_after_share * (M - 1) and place <= params.place_before_share * (M - 1))
    agree = 0.0 if reason else 1.0 - max(abs(pick - pos_pick), abs(place - pos_place)) / params.agreement_steps
    parts = {"prominence": min(y[apex] - y[pick], y[apex] - y[place]) / params.prominence_ref_m,
             "low_speed": 1.0 - max(v[pick], v[place]) / v_ref, "agreement": agree,
             "amplitude": amplitude / params.amplitude_ref_m, "order": 1.0 if ordered else 0.0}
    parts = {k: float(np.clip(x, 0.0, 1.0)) for k, x in parts.items()}
    conf = float(np.mean(list(parts.values())))
    return PickPlaceResult(M, int(pick), int(place), int(apex), path, reason, conf, conf >= params.high_confidence,
                           parts)


def ref_step_means(err: np.ndarray, groups: np.ndarray, n_groups: int,
                   episode_idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Grouped step means as ``phase_scoring.grouped_step_means`` computed them before ``StepBins``."""
    g = np.asarray(groups, dtype=np.int64).ravel()
    x = np.asarray(err, dtype=np.float64).ravel()
    valid = g >= 0
    g, x = g[valid], x[valid]
    counts = np.bincount(g, minlength=n_groups)
    if episode_idx is None:
        w = np.ones(len(g))
    else:
        e = np.broadcast_to(np.asarray(episode_idx, dtype=np.int64)[:, None], np.shape(groups)).ravel()[valid]
        n_ep = int(e.max()) + 1 if len(e) else 1
        per = np.bincount(g * n_ep + e, minlength=n_groups * n_ep).astype(np.float64)
        w = 1.0 / per[g * n_ep + e]
    num = np.bincount(g, weights=w * x, minlength=n_groups)
    den = np.bincount(g, weights=w, minlength=n_groups)
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den, counts


def ref_phase_metrics(values: np.ndarray, errors: dict[str, np.ndarray], endpoint_phase: np.ndarray,
                      step_phase: np.ndarray, n_phases: int, episode_idx: np.ndarray | None = None) -> list[dict[str, Any]]:
    from spvtp_bench.metrics.core import VALUE_KEYS

    agg = phase_scoring.grouped_values(values, endpoint_phase, n_phases, episode_idx)
    n_end = np.bincount(np.asarray(endpoint_phase, dtype=np.int64), minlength=n_phases)
    n_steps = np.zeros(n_phases, dtype=np.int64)
    for key, (ekey, scale) in phase_scoring.STEP_METRICS.items():
        agg[:, VALUE_KEYS.index(key)], n_steps = ref_step_means(errors[ekey] * scale, step_phase, n_phases, episode_idx)
    out = []
    for k in range(n_phases):
        d: dict[str, Any] = phase_scoring._to_dict(agg[k], int(n_end[k]))
        d["n_steps"] = int(n_steps[k])
        out.append(d)
    return out


def ref_horizon_curves(errors: dict[str, np.ndarray], step_groups: np.ndarray, n_groups: int,
                       episode_idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    g = np.asarray(step_groups, dtype=np.int64)
    n, H = g.shape
    combined = np.where(g >= 0, g * H + np.arange(H)[None, :], -1)
    curves = np.empty((n_groups, H, len(phase_scoring.HORIZON_METRICS)))
    counts = np.zeros((n_groups, H), dtype=np.int64)
    for j, key in enumerate(phase_scoring.HORIZON_METRICS):
        ekey, scale = phase_scoring.STEP_METRICS[key]
        means, cnt = ref_step_means(errors[ekey] * scale, combined, n_groups * H, episode_idx)
        curves[:, :, j], counts = means.reshape(n_groups, H), cnt.reshape(n_groups, H)
    return curves, counts


# --- inputs -----------------------------------------------------------------------------------------------------------

PARAMS = {
    "protocol": (DEFAULT_FIVE_PHASE, DEFAULT_PICK_PLACE),
    "other-constants": (dataclasses.replace(DEFAULT_FIVE_PHASE, median_width=3, pregrasp_radius=2, placement_radius=3,
                                            min_steps=12, sustain_steps=(1, 3), release_run=3),
                        dataclasses.replace(DEFAULT_PICK_PLACE, gripper_median=3, position_smooth=5, speed_smooth=5,
                                            radius_min_steps=2, closed_steps=2, reopen_steps=3)),
}


def _episodes() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Every synthetic-small episode, noisy copies, cut copies (1 .. M steps) and flat / still edge cases."""
    rng = np.random.default_rng(24)
    base = [(e["key"], e["gripper_m"], e["positions"]) for e in simulated("small")]
    out = list(base)
    for key, g, p in base[::2]:
        out.append((key + "+noise", g + rng.normal(0, 0.004, g.shape), p + rng.normal(0, 0.003, p.shape)))
        k = int(rng.integers(1, len(g) + 1))
        out.append((f"{key}+cut{k}", g[:k], p[:k]))
    g, p = base[0][1], base[0][2]
    out += [("flat", np.full(len(g), 0.05), p), ("still", g, np.zeros_like(p)),
            ("steps", np.round(g, 2), np.round(p, 2))]
    # one narrow basin that both gripper transitions refine to (contacts out of "order"); short isolated closings
    # that the median never sustains ("no_closing")
    t = np.arange(60)
    valley = np.stack([0.01 * t, 0.3 + 0.1 * np.abs(t - 30) / 30, np.zeros(60)], axis=1)
    out.append(("order", np.where((t >= 28) & (t < 33), 0.01, 0.08), valley))
    blips = np.full(60, 0.08)
    for d in (10, 22, 34, 46):
        blips[d : d + 5] = [0.01, 0.08, 0.01, 0.08, 0.01]
    out.append(("no_closing", blips, valley))
    return out


@pytest.fixture(scope="module")
def episodes() -> list[tuple[str, np.ndarray, np.ndarray]]:
    return _episodes()


# --- the detectors ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(PARAMS), ids=list(PARAMS))
def test_batched_detectors_equal_the_per_episode_reference(episodes, name: str) -> None:  # type: ignore[no-untyped-def]
    """Every episode, every field, every float bit (``repr``), batched over all episodes at once."""
    fp, pp = PARAMS[name]
    inputs = [(g, p) for _, g, p in episodes]
    fives = five_phase.segment_five_phase_batch(inputs, fp)
    contacts = pick_place.detect_pick_place_batch(inputs, pp)
    bad = [key for (key, g, p), f, c in zip(episodes, fives, contacts)
           if repr(f) != repr(ref_segment_five_phase(g, p, fp)) or repr(c) != repr(ref_detect_pick_place(g, p, pp))]
    assert not bad, bad[:10]
    # the inputs reach every path of both detectors
    assert {f.reason for f in fives} >= {"", "too_short", "gripper_flat", "no_closure", "no_release"}
    assert {c.reason for c in contacts} >= {"", "too_short", "gripper_flat", "no_closing", "no_reopening", "order"}


def test_one_episode_equals_the_batch(episodes) -> None:  # type: ignore[no-untyped-def]
    some = episodes[::37]
    batch_f = five_phase.segment_five_phase_batch([(g, p) for _, g, p in some])
    batch_c = pick_place.detect_pick_place_batch([(g, p) for _, g, p in some])
    for (_, g, p), f, c in zip(some, batch_f, batch_c):
        assert repr(five_phase.segment_five_phase(g, p)) == repr(f)
        assert repr(pick_place.detect_pick_place(g, p)) == repr(c)


def test_length_chunks_do_not_change_results(episodes, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Tiny blocks (every episode nearly alone) give the results of one block."""
    inputs = [(g, p) for _, g, p in episodes[:120]]
    whole = [repr(x) for x in five_phase.segment_five_phase_batch(inputs) + pick_place.detect_pick_place_batch(inputs)]
    monkeypatch.setattr(signals, "MAX_ROW_CELLS", 150)
    assert len(signals.row_chunks([len(g) for g, _ in inputs])) > 20
    parts = [repr(x) for x in five_phase.segment_five_phase_batch(inputs) + pick_place.detect_pick_place_batch(inputs)]
    assert parts == whole


def test_row_helpers_equal_one_row_at_a_time() -> None:
    """Ragged rows (1 .. 60 steps) against the one-episode operations on each row alone, exactly."""
    rng = np.random.default_rng(7)
    rows = [rng.normal(size=(int(m), 3)).cumsum(axis=0) for m in rng.integers(1, 61, 40)]
    x, M = signals.pad_rows(rows)
    for width in (1, 3, 5):
        med = signals.median_filter_rows(x[..., 0], M, width)
        avg = signals.moving_average_rows(x, M, width)
        spd = signals.speed_per_step_rows(x, M, width)
        for i, r in enumerate(rows):
            m = len(r)
            np.testing.assert_array_equal(med[i, :m], scipy_median(r[:, 0], size=width, mode="nearest"))
            np.testing.assert_array_equal(avg[i, :m], ref_moving_average(r, width))
            np.testing.assert_array_equal(spd[i, :m], ref_speed(r, width))
    keep = np.arange(x.shape[1])[None, :] < M[:, None]
    srt = signals.sorted_rows(x[..., 1], keep)
    for q in (5.0, 10.0, 90.0):
        np.testing.assert_array_equal(signals.percentile_sorted(srt, M, q), [np.percentile(r[:, 1], q) for r in rows])
    np.testing.assert_array_equal(signals.median_sorted(srt, M), [np.median(r[:, 1]) for r in rows])
    long = M >= 2
    grad = signals.gradient_rows(x[long], M[long])
    for i, r in enumerate(r for r in rows if len(r) >= 2):
        np.testing.assert_array_equal(grad[i, : len(r)], np.gradient(r, axis=0))
    cond = (x[..., 2] > 0) & keep
    for length in (0, 1, 2, 4):
        got = signals.first_run_start_rows(cond, length)
        assert got.tolist() == [ref_first_run(cond[i, : len(r)], length) for i, r in enumerate(rows)]
    assert signals.last_true_rows(cond).tolist() == [ref_last_true(cond[i, : len(r)]) for i, r in enumerate(rows)]
    lo, hi = rng.integers(-3, 40, len(rows)), rng.integers(-3, 60, len(rows))
    for largest in (False, True):
        got = signals.extremum_in_window_rows(x[..., 0], M, lo, hi, largest)
        assert got.tolist() == [ref_extremum(r[:, 0], int(a), int(b), largest) for r, a, b in zip(rows, lo, hi)]


def test_grouped_step_means_equal_the_reference() -> None:
    rng = np.random.default_rng(3)
    err = rng.gamma(2.0, 0.01, (300, 16)).astype(np.float32)  # per_sample_errors are float32 for float32 actions
    groups = rng.integers(-1, 5, (300, 16))
    ep = rng.integers(0, 9, 300)
    for bal in (None, ep):
        got, n = phase_scoring.grouped_step_means(err * 100.0, groups, 5, bal)
        want, n_ref = ref_step_means(err * 100.0, groups, 5, bal)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(n, n_ref)


# --- the files --------------------------------------------------------------------------------------------------------


def _predictions(gt: Any) -> Any:
    """Two seeds of two conditions (the second on part of the rows), noisy positions and widths."""
    from spvtp_bench.submission import Predictions

    rng = np.random.default_rng(11)
    n = len(gt.sample_ids)
    groups = {}
    for cond, rows in (("correct", np.arange(n)), ("swap", np.arange(n)[rng.random(n) < 0.7])):
        for seed in (0, 1):
            a = gt.actions[rows].astype(np.float64)
            a[..., :3] += rng.normal(0, 0.02 * (1 + seed), a[..., :3].shape)
            a[..., 9] = np.clip(a[..., 9] + rng.normal(0, 0.01, a[..., 9].shape), 0.0, 0.2)
            groups[(cond, seed)] = (rows, a)
    return Predictions("speed-identity", gt.protocol_id, groups, [])


def _reference_segmentation(gt: Any) -> Any:
    from spvtp_bench.analysis.segmentation import BundleSegmentation, EpisodeSegmentation

    eps = {}
    for key in sorted(gt.episodes):
        e = gt.episodes[key]
        g, p = np.asarray(e["gripper_m"], np.float64), np.asarray(e["positions"], np.float64)
        f = np.asarray(e["frame_index"], np.int64)
        eps[key] = EpisodeSegmentation(key, str(e.get("scene", key.split("/")[0])), f,
                                       ref_segment_five_phase(g, p, DEFAULT_FIVE_PHASE).with_frames(f),
                                       ref_detect_pick_place(g, p, DEFAULT_PICK_PLACE).with_frames(f))
    return BundleSegmentation(gt.protocol_id, eps, DEFAULT_FIVE_PHASE, DEFAULT_PICK_PLACE)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("balanced", [False, True], ids=["sample", "episode-balanced"])
def test_phase_output_files_are_byte_identical_to_the_reference(tiny_gt: Path, tmp_path: Path, monkeypatch,  # type: ignore[no-untyped-def]
                                                                balanced: bool) -> None:
    """phases/, pick_place/ and every scope's horizon.csv: the fast path against the reference, byte for byte."""
    from spvtp_bench.analysis import segmentation
    from spvtp_bench.scoring import score_predictions
    from spvtp_bench.submission import load_gt

    gt = load_gt(tiny_gt)
    result = score_predictions(_predictions(gt), gt, True, episode_balanced=balanced)
    segmentation._CACHE.clear()
    report.write_phase_outputs(tmp_path / "fast", report.phase_report(result, episode_balanced=balanced))

    monkeypatch.setattr(report, "phase_metrics", ref_phase_metrics)
    monkeypatch.setattr(report, "horizon_curves", ref_horizon_curves)
    ref = report.phase_report(result, _reference_segmentation(gt), episode_balanced=balanced)
    report.write_phase_outputs(tmp_path / "ref", ref)

    fast, slow = _files(tmp_path / "fast"), _files(tmp_path / "ref")
    assert sorted(fast) == sorted(slow) and {"phases/summary.json", "pick_place/summary.json", "all/horizon.csv"} <= set(fast)
    assert [k for k in fast if fast[k] != slow[k]] == []
