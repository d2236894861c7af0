"""The pick/place contact detector: hand-built basins, the position-only fallback, the confidence score, and
contacts against the synthetic truth (+-15 raw frames)."""

from __future__ import annotations

import numpy as np
import pytest

from spvtp_bench.analysis.pick_place import (
    CONFIDENCE_PARTS,
    DEFAULT_PICK_PLACE,
    detect_pick_place,
    refine_contact,
)
from spvtp_bench.analysis.signals import moving_average, speed_per_step
from tests.analysis.handmade import gripper_profile, simulated

M = 50


def pick_place_path() -> np.ndarray:
    """(50, 3): down to a pick basin held still at steps 15..20 (y 0.10), up to an apex at 30 (y 0.35), down to a
    place basin held at 40..44 (y 0.20), a small retreat."""
    knots_t = [0, 15, 20, 30, 40, 44, 49]
    knots_y = [0.40, 0.10, 0.10, 0.35, 0.20, 0.20, 0.26]
    knots_x = [0.00, 0.20, 0.20, 0.40, 0.60, 0.60, 0.62]
    t = np.arange(M)
    return np.stack([np.interp(t, knots_t, knots_x), np.interp(t, knots_t, knots_y), np.zeros(M)], axis=1)


def reference_refine(y: np.ndarray, v: np.ndarray, centre: int, radius: int, basin_tol: float, speed_tol: float) -> int:
    """Rule 5 with loops: lowest point in the window, grow its basin, average the slow steps."""
    lo, hi = max(0, centre - radius), min(len(y) - 1, centre + radius)
    k = min(range(lo, hi + 1), key=lambda t: (y[t], t))
    a = k
    while a - 1 >= lo and y[a - 1] <= y[k] + basin_tol:
        a -= 1
    b = k
    while b + 1 <= hi and y[b + 1] <= y[k] + basin_tol:
        b += 1
    vmin = min(v[a : b + 1])
    slow = [t for t in range(a, b + 1) if v[t] <= vmin + speed_tol]
    return int(np.floor(np.mean(slow) + 0.5))


def test_contacts_at_the_centre_of_the_still_basins() -> None:
    pos = pick_place_path()
    g = gripper_profile(M=M, close=(16, 18), release=(41, 43))
    r = detect_pick_place(g, pos)
    assert (r.path, r.reason) == ("gripper", "")
    assert 17 <= r.pick_step <= 18 and 41 <= r.place_step <= 43  # centres of 15..20 and 40..44
    y = moving_average(pos, 3)[:, 1]
    assert r.apex_step == 30 == r.pick_step + 1 + int(np.argmax(y[r.pick_step + 1 : r.place_step]))
    assert r.high_confidence and r.confidence >= DEFAULT_PICK_PLACE.high_confidence
    assert set(r.parts) == set(CONFIDENCE_PARTS) and all(0.0 <= x <= 1.0 for x in r.parts.values())


@pytest.mark.parametrize(("gripper", "reason"), [
    (dict(w_open=0.02, w_closed=0.012, w_reopen=0.02), "gripper_flat"),
    (dict(close=(16, 18), release=None), "no_reopening"),
], ids=["flat gripper", "never reopens"])
def test_position_only_fallback(gripper: dict, reason: str) -> None:
    """Without a usable gripper signal the low-height basins alone give the contacts."""
    pos = pick_place_path()
    r = detect_pick_place(gripper_profile(M=M, **gripper), pos)
    assert (r.path, r.reason) == ("position", reason)
    assert 15 <= r.pick_step <= 20 and 40 <= r.place_step <= 44 and r.apex_step == 30
    assert r.parts["agreement"] == 0.0  # nothing to agree with on the fallback path


def test_a_chattering_gripper_has_no_sustained_closing() -> None:
    """Two steps closed, two open, over and over: amplitude enough, but never closed for closed_steps in a row."""
    g = np.where((np.arange(M) // 2) % 2 == 0, 0.08, 0.012)
    r = detect_pick_place(g, pick_place_path())
    assert (r.path, r.reason) == ("position", "no_closing")
    assert 15 <= r.pick_step <= 20 and 40 <= r.place_step <= 44 and r.apex_step == 30


def test_gripper_contacts_out_of_order_fall_back_to_position() -> None:
    """Closing at 16..18 and reopening right after (19..21): both gripper contacts refine into the pick basin,
    so pick < apex < place fails and the position-only contacts are used."""
    r = detect_pick_place(gripper_profile(M=M, close=(16, 18), release=(19, 21)), pick_place_path())
    assert (r.path, r.reason) == ("position", "order")
    assert r.pick_step < r.apex_step == 30 < r.place_step


def test_confidence_drops_with_a_weak_gripper_and_a_shallow_transport() -> None:
    pos = pick_place_path()
    strong = detect_pick_place(gripper_profile(M=M, close=(16, 18), release=(41, 43)), pos)
    flat_pos = pos.copy()
    flat_pos[:, 1] = np.minimum(flat_pos[:, 1], 0.215)  # the apex barely above the place basin
    weak = detect_pick_place(gripper_profile(M=M, close=(16, 18), release=(41, 43), w_open=0.03, w_reopen=0.03),
                             flat_pos)
    assert weak.parts["amplitude"] < strong.parts["amplitude"] and weak.parts["prominence"] < 0.5
    assert weak.confidence < strong.confidence and not weak.high_confidence
    assert weak.confidence == pytest.approx(np.mean([weak.parts[k] for k in CONFIDENCE_PARTS]))


def test_refinement_matches_the_reference() -> None:
    rng = np.random.default_rng(0)
    P = DEFAULT_PICK_PLACE
    for _ in range(200):
        pos = rng.normal(0, 0.01, (40, 3)).cumsum(axis=0)
        y, v = moving_average(pos, 3)[:, 1], speed_per_step(pos, 3)
        c, r = int(rng.integers(0, 40)), int(rng.integers(1, 8))
        assert refine_contact(y, v, c, r, P) == reference_refine(y, v, c, r, P.basin_tol_m, P.speed_tol_m)


def test_contacts_near_the_synthetic_truth() -> None:
    """Synthetic-small: every contact within +-15 raw frames of the true one (the contact-window width)."""
    errs, apex, high = [], [], {True: [], False: []}
    for e in simulated("small"):
        r = detect_pick_place(e["gripper_m"], e["positions"])
        f, tf = e["frame_index"], e["truth"]["phase_frames"]
        errs += [f[r.pick_step] - tf["pick_contact"], f[r.place_step] - tf["place_contact"]]
        apex.append(f[r.apex_step] - tf["transport_apex"])
        high[e["truth"]["defect"] is None].append(r.high_confidence)
        if e["truth"]["defect"] in ("gripper_flat", "release_lost"):
            assert r.path == "position", e["key"]
        if r.path == "position":
            assert r.reason and r.parts["agreement"] == 0.0
    assert np.abs(errs).max() <= 15 and np.median(np.abs(errs)) <= 3
    assert np.mean(np.abs(apex) <= 15) >= 0.97
    assert np.mean(high[True]) >= 0.9 and np.mean(high[False]) <= 0.5  # defects are mostly low-confidence


@pytest.mark.parametrize("M", range(1, 5))
def test_episodes_under_five_steps_get_fixed_points_and_zero_confidence(M: int) -> None:
    g = gripper_profile(M=27, close=(9, 11), release=(20, 22))[:M]
    pos = np.cumsum(np.full((M, 3), 0.01), axis=0)
    r = detect_pick_place(g, pos)
    assert (r.path, r.reason, r.confidence, r.high_confidence) == ("position", "too_short", 0.0, False)
    assert 0 <= r.pick_step <= r.apex_step <= r.place_step <= M - 1


def test_confidence_equal_to_the_threshold_is_high() -> None:
    """The high-confidence subset is confidence >= 0.8 (the paper's 183 of 257): an episode whose confidence equals
    the threshold is in it, one just above the threshold's reach is not."""
    from dataclasses import replace

    assert DEFAULT_PICK_PLACE.high_confidence == 0.8
    pos = pick_place_path()
    g = gripper_profile(M=M, close=(16, 18), release=(41, 43))
    conf = detect_pick_place(g, pos).confidence
    at = detect_pick_place(g, pos, replace(DEFAULT_PICK_PLACE, high_confidence=conf))
    assert at.confidence == conf and at.high_confidence
    above = detect_pick_place(g, pos, replace(DEFAULT_PICK_PLACE, high_confidence=float(np.nextafter(conf, 2.0))))
    assert not above.high_confidence


def test_contact_frames_follow_the_frame_index() -> None:
    r = detect_pick_place(gripper_profile(M=M, close=(16, 18), release=(41, 43)), pick_place_path())
    assert r.frames is None and r.to_dict()["pick_frame"] is None
    d = r.with_frames(3 * np.arange(M) + 1).to_dict()
    assert (d["pick_frame"], d["apex_frame"], d["place_frame"]) == tuple(
        3 * s + 1 for s in (r.pick_step, r.apex_step, r.place_step))
