"""The pick/place detector's ``low_speed`` confidence score: the faster of the two contacts decides it (rule 8:
``1 - max(v_pick, v_place) / median speed``), on an episode whose pick is still and whose place slides."""

from __future__ import annotations

import numpy as np
import pytest

from spvtp_bench.analysis.pick_place import detect_pick_place
from spvtp_bench.analysis.signals import speed_per_step
from tests.analysis.handmade import gripper_profile

M = 50


def sliding_place_path(drift_m: float) -> np.ndarray:
    """(50, 3): a still pick basin at steps 15..20 (y 0.10), an apex at 30, then a place basin at 40..44 (y 0.20)
    that slides ``drift_m`` along x while the gripper opens."""
    t = np.arange(M)
    knots_t = [0, 15, 20, 30, 40, 44, 49]
    y = np.interp(t, knots_t, [0.40, 0.10, 0.10, 0.35, 0.20, 0.20, 0.26])
    x = np.interp(t, knots_t, [0.00, 0.20, 0.20, 0.40, 0.60, 0.60 + drift_m, 0.62 + drift_m])
    return np.stack([x, y, np.zeros(M)], axis=1)


@pytest.mark.parametrize("drift_m", [0.02, 0.04, 0.06])
def test_low_speed_is_set_by_the_faster_contact(drift_m: float) -> None:
    pos = sliding_place_path(drift_m)
    r = detect_pick_place(gripper_profile(M=M, close=(16, 18), release=(41, 43)), pos)
    assert (r.path, r.reason) == ("gripper", "")
    v = speed_per_step(pos, 3)
    v_pick, v_place = v[r.pick_step], v[r.place_step]
    assert v_pick < 1e-12 < v_place  # the premise: a still pick, a moving place
    want = float(np.clip(1.0 - max(v_pick, v_place) / np.median(v), 0.0, 1.0))
    assert 0.0 < want < 1.0
    assert r.parts["low_speed"] == pytest.approx(want, abs=1e-12)
    assert r.confidence == pytest.approx(np.mean(list(r.parts.values())), abs=1e-12)


def test_a_faster_sliding_place_lowers_the_score() -> None:
    scores = [detect_pick_place(gripper_profile(M=M, close=(16, 18), release=(41, 43)),
                                sliding_place_path(d)).parts["low_speed"] for d in (0.0, 0.02, 0.04, 0.06)]
    assert all(b < a for a, b in zip(scores, scores[1:])), scores
