"""Per-phase, pick/place and horizon scoring against obvious loop implementations on seeded random data, and
the sample labels of a real bundle against a loop over its samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.analysis.phase_scoring import (
    HORIZON_METRICS,
    STEP_METRICS,
    group_weights,
    horizon_curves,
    phase_metrics,
    stage_metrics,
)
from spvtp_bench.geometry import rot6d_from_matrix, rotation_about_axis
from spvtp_bench.metrics.core import VALUE_KEYS, episode_balanced_weights, per_sample_errors, values_from_errors

N, H, E, G = 240, 16, 17, 5


def random_scores(seed: int = 0) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    gt = np.empty((N, H, 10))
    gt[..., :3] = rng.normal(0, 0.15, (N, H, 3))
    gt[..., 3:9] = rot6d_from_matrix(rotation_about_axis(rng.normal(size=(N, H, 3)), rng.uniform(0, 0.6, (N, H))))
    gt[..., 9] = rng.uniform(0, 0.08, (N, H))
    pred = gt + rng.normal(0, 0.04, gt.shape)
    pred[..., 9] = np.clip(pred[..., 9], 0, 0.2)
    err = per_sample_errors(pred, gt)
    ep = np.sort(rng.integers(0, E, N))
    step_phase = np.sort(rng.integers(0, G - 1, (N, H)), axis=1)  # phase 4 left empty on purpose
    return values_from_errors(err), err, ep, step_phase[:, -1], step_phase


def loop_mean(pairs: list[tuple[int, float]], balanced: bool) -> float | None:
    """Mean of values, or the mean over episodes of per-episode means; pairs are (episode, value)."""
    if not pairs:
        return None
    if not balanced:
        return float(np.mean([v for _, v in pairs]))
    per: dict[int, list[float]] = {}
    for e, v in pairs:
        per.setdefault(e, []).append(v)
    return float(np.mean([np.mean(v) for v in per.values()]))


@pytest.mark.parametrize("balanced", [False, True], ids=["sample", "episode-balanced"])
def test_phase_metrics_match_loops(balanced: bool) -> None:
    values, err, ep, end_phase, step_phase = random_scores()
    got = phase_metrics(values, err, end_phase, step_phase, G, ep if balanced else None)
    for k in range(G):
        for j, key in enumerate(VALUE_KEYS):
            if key in STEP_METRICS:
                ekey, scale = STEP_METRICS[key]
                pairs = [(ep[i], err[ekey][i, h] * scale) for i in range(N) for h in range(H) if step_phase[i, h] == k]
            else:
                pairs = [(ep[i], values[i, j]) for i in range(N) if end_phase[i] == k]
            want = loop_mean(pairs, balanced)
            assert (got[k][key] is None) == (want is None) and (want is None or got[k][key] == pytest.approx(want)), (k, key)
        assert got[k]["n_samples"] == int(np.sum(end_phase == k))
        assert got[k]["n_steps"] == int(np.sum(step_phase == k))
    assert got[4]["fde_cm"] is None and got[4]["pos_l2_cm"] is None  # an empty phase has no metrics


def test_stage_metrics_are_episode_balanced() -> None:
    values, _, ep, _, _ = random_scores(1)
    stage = np.random.default_rng(1).integers(-1, 2, N)  # -1: outside both contact windows
    got = stage_metrics(values, stage, ep)
    for k in (0, 1):
        for j, key in enumerate(VALUE_KEYS):
            want = loop_mean([(ep[i], values[i, j]) for i in range(N) if stage[i] == k], balanced=True)
            assert got[k][key] == pytest.approx(want)
        assert got[k]["n_samples"] == int(np.sum(stage == k))
        assert got[k]["n_episodes"] == len({ep[i] for i in range(N) if stage[i] == k})


@pytest.mark.parametrize("balanced", [False, True], ids=["sample", "episode-balanced"])
def test_horizon_curves_match_loops(balanced: bool) -> None:
    _, err, ep, _, step_phase = random_scores(2)
    curves, counts = horizon_curves(err, step_phase, G, ep if balanced else None)
    for k in range(G):
        for h in range(H):
            assert counts[k, h] == int(np.sum(step_phase[:, h] == k))
            for j, key in enumerate(HORIZON_METRICS):
                ekey, scale = STEP_METRICS[key]
                want = loop_mean([(ep[i], err[ekey][i, h] * scale) for i in range(N) if step_phase[i, h] == k], balanced)
                got = curves[k, h, j]
                assert (want is None and np.isnan(got)) or got == pytest.approx(want)
    overall, _ = horizon_curves(err, np.zeros((N, H), int), 1)
    np.testing.assert_allclose(overall[0, :, 0], err["pos_err_m"].mean(axis=0) * 100)


def test_balanced_weights_give_each_episode_one_vote() -> None:
    _, _, ep, end_phase, _ = random_scores(3)
    W = group_weights(end_phase, G, ep)
    for k in range(G):
        for e in np.unique(ep[end_phase == k]):
            assert W[k, ep == e].sum() == pytest.approx(1.0)
    mask = end_phase == 1
    w = episode_balanced_weights(ep, mask)
    assert np.all(w[~mask] == 0) and w.sum() == pytest.approx(len(np.unique(ep[mask])))


def test_sample_labels_match_a_loop(tiny_gt: Path) -> None:
    from spvtp_bench.analysis.five_phase import PHASES
    from spvtp_bench.analysis.segmentation import CONTACT_WINDOW_FRAMES, segment_bundle
    from spvtp_bench.submission import load_gt

    gt = load_gt(tiny_gt)
    seg = segment_bundle(gt)
    assert segment_bundle(gt) is seg  # segmented once per bundle
    lab = seg.sample_labels(gt.episode_keys, gt.t, gt.horizon)
    for i in range(len(gt.sample_ids)):
        e = seg.episodes[str(gt.episode_keys[i])]
        b = e.five.boundaries
        for h in range(1, gt.horizon + 1):
            step = int(gt.t[i]) + h
            assert lab.step_phase[i, h - 1] == sum(step >= x for x in b) < len(PHASES)
        end = int(gt.endpoint_step[i])
        assert lab.endpoint_phase[i] == lab.step_phase[i, -1]
        assert lab.half[i] == (0 if end < e.contacts.apex_step else 1)
        ef = e.frame_index[end]
        d = [abs(ef - e.frame_index[e.contacts.pick_step]), abs(ef - e.frame_index[e.contacts.place_step])]
        want = -1 if min(d) > CONTACT_WINDOW_FRAMES else (0 if d[0] <= d[1] else 1)
        assert lab.window[i] == want
        assert lab.high_confidence[i] == e.contacts.high_confidence
    assert set(lab.window.tolist()) >= {-1, 0, 1} and set(lab.half.tolist()) == {0, 1}


def test_ground_truth_scores_perfectly_in_every_group(tiny_gt: Path) -> None:
    from spvtp_bench.analysis.report import phase_report
    from spvtp_bench.scoring import score_predictions
    from spvtp_bench.submission import Predictions, load_gt

    gt = load_gt(tiny_gt)
    rows = np.arange(len(gt.sample_ids))
    preds = Predictions("oracle", gt.protocol_id, {("correct", None): (rows, gt.actions.astype(np.float64))}, [])
    rep = phase_report(score_predictions(preds, gt))
    for block in rep["five_phase"]["scopes"]["all"]["correct"].values():
        m = block["metrics"]
        assert m["fde_cm"] in (None, 0.0) and m["s2_pct"] in (None, 100.0)
        assert m["pos_l2_cm"] in (None, 0.0)
    for split in ("task_half", "contact_window"):
        for block in rep["pick_place"]["subsets"]["all"][split]["correct"].values():
            assert block["metrics"]["fde_cm"] == 0.0 and block["metrics"]["s10_pct"] == pytest.approx(100.0)
    np.testing.assert_allclose(rep["horizon"]["all"]["correct"]["mean"][0], 0.0, atol=1e-5)


def _segmentation(frames: dict[str, np.ndarray], contacts: dict[str, tuple[int, int, int]]):  # type: ignore[no-untyped-def]
    """A hand-made ``BundleSegmentation``: per episode its raw frame index and (pick, apex, place) steps."""
    from spvtp_bench.analysis.five_phase import DEFAULT_FIVE_PHASE, FivePhaseResult
    from spvtp_bench.analysis.pick_place import DEFAULT_PICK_PLACE, PickPlaceResult
    from spvtp_bench.analysis.segmentation import BundleSegmentation, EpisodeSegmentation

    eps = {}
    for key, f in frames.items():
        M = len(f)
        pick, apex, place = contacts[key]
        five = FivePhaseResult(M, (M // 5, 2 * M // 5, 3 * M // 5, 4 * M // 5), "fallback", "too_short")
        cont = PickPlaceResult(M, pick, place, apex, "gripper", "", 0.9, True)
        eps[key] = EpisodeSegmentation(key, "scene1", np.asarray(f, np.int64), five, cont)
    return BundleSegmentation("0" * 64, eps, DEFAULT_FIVE_PHASE, DEFAULT_PICK_PLACE)


def test_contact_window_is_15_raw_frames_and_a_tie_goes_to_pick() -> None:
    """The appendix's +-15 raw frames, pinned as a literal (the constant would move with a bug). Stride-3 frames
    0, 3, 6, ...: pick at step 10 (frame 30), place at step 30 (frame 90) in "a"; in "b" step 15 is frame 46
    (16 frames from the pick); in "c" pick at step 10 (frame 30) and place at step 20 (frame 60), so the
    endpoint frame 45 is 15 frames from both."""
    from spvtp_bench.analysis.segmentation import CONTACT_WINDOW_FRAMES

    assert CONTACT_WINDOW_FRAMES == 15
    a = 3 * np.arange(40)
    b = a.copy()
    b[15] = 46
    seg = _segmentation({"a": a, "b": b, "c": a}, {"a": (10, 20, 30), "b": (10, 20, 30), "c": (10, 14, 20)})
    H = 4
    cases = [  # (episode, endpoint step, expected window stage)
        ("a", 15, 0),  # frame 45: exactly 15 frames after the pick
        ("a", 5, 0),  # frame 15: exactly 15 frames before the pick
        ("a", 16, -1),  # frame 48: 18 from the pick, 42 from the place
        ("a", 25, 1),  # frame 75: exactly 15 frames before the place
        ("b", 15, -1),  # frame 46: 16 frames from the pick
        ("c", 15, 0),  # frame 45: 15 frames from the pick and from the place: a tie goes to pick
        ("c", 16, 1),  # frame 48: 18 from the pick, 12 from the place
    ]
    keys = np.array([k for k, _, _ in cases], dtype=object)
    t = np.array([e - H for _, e, _ in cases])
    lab = seg.sample_labels(keys, t, H)
    assert lab.window.tolist() == [w for _, _, w in cases]
    assert lab.half.tolist() == [0, 0, 0, 1, 0, 1, 1]  # endpoint before the apex: pick


def test_horizon_std_over_seeds_is_the_sample_std(tiny_gt: Path) -> None:
    """Two seeds: the std of each horizon-curve point is |a - b| / sqrt(2) (ddof 1), not |a - b| / 2."""
    from spvtp_bench.analysis.five_phase import PHASES
    from spvtp_bench.analysis.report import phase_report
    from spvtp_bench.scoring import score_predictions
    from spvtp_bench.submission import Predictions, load_gt

    gt = load_gt(tiny_gt)
    rows = np.arange(len(gt.sample_ids))
    truth = gt.actions.astype(np.float64)
    preds = {}
    for seed in (0, 1):
        a = truth.copy()
        a[..., :3] += np.random.default_rng(seed).normal(0, 0.02 * (seed + 1), a[..., :3].shape)
        preds[("correct", seed)] = (rows, a)
    rep = phase_report(score_predictions(Predictions("noisy", gt.protocol_id, preds, []), gt))
    block = rep["horizon"]["all"]["correct"]
    assert block["groups"] == ["all", *PHASES]
    per_seed = [per_sample_errors(preds[("correct", s)][1], truth)["pos_err_m"].mean(axis=0) * 100 for s in (0, 1)]
    want = np.abs(per_seed[0] - per_seed[1]) / np.sqrt(2.0)
    assert np.all(want > 0.01)
    np.testing.assert_allclose(block["mean"][0, :, 0], (per_seed[0] + per_seed[1]) / 2, rtol=1e-5)
    np.testing.assert_allclose(block["std"][0, :, 0], want, rtol=1e-5)
