"""The twin's rules on hand-built states: each threshold at its edge, glitches, carrying, dropping, rendering."""

from __future__ import annotations

import numpy as np
import pytest

from spvtp_bench.closed_loop import world as W
from spvtp_bench.closed_loop.world import World, point_segment_distance
from spvtp_bench.synth.scene import FORK_HEIGHT_M, RECEPTACLE_DIMS, Layout, Placed
from spvtp_bench.synth.trajectory import TIP_C, rotation_ypr

R_DOWN = np.asarray(rotation_ypr(np.array([0.0]), np.array([np.radians(58.0)]), np.array([0.0]))[0])
OPEN, CLOSED = 0.07, 0.012


def layout() -> Layout:
    """fork1 along x at the origin, fork2 0.1 m further in x; plate1 and cup1 apart."""
    return Layout({"fork1": Placed("fork1", 0.0, 0.0, 0.0), "fork2": Placed("fork2", 0.0, 0.12, 0.0),
                   "plate1": Placed("plate1", 0.3, 0.3), "cup1": Placed("cup1", -0.3, 0.3)})


def pose_with_tip_at(p: np.ndarray, R: np.ndarray = R_DOWN) -> np.ndarray:
    """The camera pose whose finger-tip point lies at world point ``p``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(p, dtype=np.float64) - R @ TIP_C
    return T


def fork_point(world: World, name: str) -> np.ndarray:
    f = world.forks[name]
    return np.array([f.x, f.height_m, f.z])


def run(world: World, poses: list[np.ndarray] | np.ndarray, widths: list[float]) -> list[W.Event]:
    events = []
    if isinstance(poses, np.ndarray) and poses.ndim == 2:
        poses = [poses] * len(widths)
    for T, w in zip(poses, widths):
        events += world.step(T, w)
    return events


def grasped_world(at: np.ndarray | None = None) -> World:
    """A world holding fork1 (closed on it at the origin)."""
    w = World(layout(), "fork1", "plate1")
    T = pose_with_tip_at(np.array([0.0, FORK_HEIGHT_M, 0.0]) if at is None else at)
    run(w, T, [OPEN] * 5 + [CLOSED] * 4)
    assert w.held == "fork1"
    return w


# ---- geometry --------------------------------------------------------------------------------------------------


def test_point_segment_distance_by_hand() -> None:
    a, b = np.zeros(3), np.array([1.0, 0.0, 0.0])
    assert point_segment_distance(np.array([0.5, 0.3, 0.4]), a, b) == pytest.approx(0.5)
    assert point_segment_distance(np.array([2.0, 0.0, 0.0]), a, b) == pytest.approx(1.0)  # past the end
    assert point_segment_distance(np.array([-3.0, 4.0, 0.0]), a, b) == pytest.approx(5.0)


# ---- grasp -----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("off, grasped", [(W.GRASP_RADIUS_M - 1e-4, True), (W.GRASP_RADIUS_M + 1e-4, False)],
                         ids=["inside-radius", "outside-radius"])
def test_a_fork_is_grasped_only_within_the_radius(off: float, grasped: bool) -> None:
    w = World(layout(), "fork1", "plate1")
    T = pose_with_tip_at(np.array([0.02, FORK_HEIGHT_M, -off]))  # across the handle (it lies along x)
    events = run(w, T, [OPEN] * 5 + [CLOSED] * 2)
    assert (w.held == "fork1") is grasped
    assert [e.kind for e in events] == (["grasp"] if grasped else [])


@pytest.mark.parametrize("drop, grasped", [(W.CLOSE_TRAVEL_M, True), (W.CLOSE_TRAVEL_M - 1e-5, False)],
                         ids=["travel-at-edge", "travel-below-edge"])
def test_a_closure_needs_the_travel(drop: float, grasped: bool) -> None:
    w = World(layout(), "fork1", "plate1")
    T = pose_with_tip_at(np.array([0.0, FORK_HEIGHT_M, 0.0]))
    run(w, T, [OPEN] * 5 + [OPEN - drop] * 3)
    assert (w.held == "fork1") is grasped


def test_a_closure_counts_after_the_confirmation_steps_dated_at_its_first() -> None:
    w = World(layout(), "fork1", "plate1")
    T = pose_with_tip_at(np.array([0.0, FORK_HEIGHT_M, 0.0]))
    assert run(w, T, [OPEN] * 5 + [CLOSED] * (W.CONFIRM_STEPS - 1)) == []
    (e,) = w.step(T, CLOSED)
    assert (e.kind, e.fork, e.step) == ("grasp", "fork1", 5)


def test_a_one_step_glitch_neither_grasps_nor_releases() -> None:
    w = World(layout(), "fork1", "plate1")
    T = pose_with_tip_at(np.array([0.0, FORK_HEIGHT_M, 0.0]))
    assert run(w, T, [OPEN] * 5 + [CLOSED] + [OPEN] * 5) == []
    w = grasped_world()
    assert run(w, w.pose_w, [CLOSED] * 5 + [OPEN] + [CLOSED] * 5) == [] and w.held == "fork1"


def test_the_grasp_is_judged_where_the_closure_began() -> None:
    """The gripper lifts 5 cm during the confirmation step: the fork was between the fingers when they closed."""
    w = World(layout(), "fork1", "plate1")
    at = np.array([0.0, FORK_HEIGHT_M, 0.0])
    run(w, pose_with_tip_at(at), [OPEN] * 5 + [CLOSED])
    (e,) = w.step(pose_with_tip_at(at + [0.0, 0.05, 0.0]), CLOSED)
    assert e.kind == "grasp" and w.forks["fork1"].height_m == pytest.approx(FORK_HEIGHT_M + 0.05)


def test_the_nearest_fork_is_taken_and_a_distractor_can_be() -> None:
    w = World(layout(), "fork1", "plate1")
    T = pose_with_tip_at(np.array([0.0, FORK_HEIGHT_M, 0.11]))  # 1 cm from fork2, 11 cm from fork1
    run(w, T, [OPEN] * 5 + [CLOSED] * 2)
    assert w.held == "fork2" and w.events[0].fork == "fork2"


def test_a_closed_gripper_arriving_at_a_fork_grasps_nothing() -> None:
    w = World(layout(), "fork1", "plate1")
    far = pose_with_tip_at(np.array([0.0, 0.3, -0.3]))
    run(w, far, [OPEN] * 5 + [CLOSED] * 3)
    run(w, pose_with_tip_at(np.array([0.0, FORK_HEIGHT_M, 0.0])), [CLOSED] * 5)
    assert w.held is None and w.events == []


# ---- carrying and release --------------------------------------------------------------------------------------


def test_a_held_fork_keeps_its_pose_in_the_gripper_frame() -> None:
    w = grasped_world()
    before = np.linalg.inv(w.pose_w) @ np.append(fork_point(w, "fork1"), 1.0)
    R = np.asarray(rotation_ypr(np.array([0.7]), np.array([0.9]), np.array([0.1]))[0])
    T = pose_with_tip_at(np.array([0.2, 0.2, 0.1]), R)
    w.step(T, CLOSED)
    after = np.linalg.inv(T) @ np.append(fork_point(w, "fork1"), 1.0)
    np.testing.assert_allclose(after, before, atol=1e-12)
    assert w.forks["fork1"].resting_on == W.HELD


@pytest.mark.parametrize("rise, released", [(W.OPEN_TRAVEL_M, True), (W.OPEN_TRAVEL_M - 1e-5, False)],
                         ids=["travel-at-edge", "travel-below-edge"])
def test_a_release_needs_the_travel(rise: float, released: bool) -> None:
    w = grasped_world()
    run(w, w.pose_w, [CLOSED] * 5 + [CLOSED + rise] * 3)
    assert (w.held is None) is released


@pytest.mark.parametrize("inside, onto", [(True, "plate1"), (False, W.TABLE)], ids=["inside-rim", "outside-rim"])
def test_a_released_fork_lands_in_the_receptacle_whose_rim_holds_its_centre(inside: bool, onto: str) -> None:
    r = RECEPTACLE_DIMS["plate"][0]
    w = grasped_world()
    d = r - 1e-4 if inside else r + 1e-4
    shift = np.array([0.3 + d, 0.05, 0.3]) - fork_point(w, "fork1")  # the fork's centre d from the plate's
    T = w.pose_w.copy()
    T[:3, 3] += shift
    events = run(w, T, [CLOSED] * 5 + [OPEN] * 2)
    assert [(e.kind, e.onto) for e in events] == [("release", onto)]
    f = w.forks["fork1"]
    assert f.resting_on == onto
    assert f.height_m == pytest.approx(RECEPTACLE_DIMS["plate"][1] + W.PLACED_CLEARANCE_M if inside else FORK_HEIGHT_M)
    assert (w.placed is not None) is inside


def test_a_dropped_fork_can_be_grasped_again() -> None:
    w = grasped_world()
    run(w, w.pose_w, [CLOSED] * 5 + [OPEN] * 6)
    assert w.held is None and w.forks["fork1"].resting_on == W.TABLE
    run(w, w.pose_w, [CLOSED] * 3)
    assert w.held == "fork1" and [e.kind for e in w.events] == ["grasp", "release", "grasp"]


def test_a_fork_in_a_receptacle_is_never_grasped() -> None:
    w = World(layout(), "fork1", "plate1")
    w.forks["fork1"] = W.ForkState(0.3, 0.3, 0.0, 0.02, "plate1")
    run(w, pose_with_tip_at(np.array([0.3, 0.02, 0.3])), [OPEN] * 5 + [CLOSED] * 3)
    assert w.held is None


# ---- what it looks like ----------------------------------------------------------------------------------------


def test_before_the_grasp_the_world_renders_the_generators_frames(tiny_root) -> None:  # type: ignore[no-untyped-def]
    """At the recorded poses, with the physical widths, the twin draws exactly what ``render_episode`` drew."""
    from spvtp_bench.synth.generator import SCALES, plan_episodes, render_episode, simulate_episode
    from spvtp_bench.synth.render import Renderer

    plan = plan_episodes("tiny", 0)[0]
    sc = SCALES["tiny"]
    renderer = Renderer(sc.width, sc.height)
    sim = simulate_episode(plan, 0, sc)
    frames = render_episode(plan, 0, sc, renderer)["frames"]
    w = World(sim["layout"], sim["truth"]["object_id"], sim["truth"]["target_id"])
    pick = int(round(sim["phase_times_s"]["pick_contact"] * 30))
    checked = 0
    for i in sim["valid_indices"][::3]:
        if i >= pick - 6:
            break
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = sim["R"][i], sim["pos"][i]
        w.step(T, float(sim["g"][i]))
        np.testing.assert_array_equal(w.render(renderer), frames[i])
        checked += 1
    assert checked >= 5 and w.held is None
