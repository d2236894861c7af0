"""Predictors that calibrate the closed loop: the demonstration replayed, and a scripted expert (an oracle).

- :class:`DemonstrationFuture` returns, at step t, the demonstration's own future chunk (its recorded actions
  relative to the recorded pose at t, the last pose held past the end): open loop it is the ground truth; in the
  loop it reproduces the demonstration while the executed poses follow the recorded ones.
- :class:`ScriptedExpert` is an **oracle that reads the synthetic truth**: before every prediction the rollout
  hands it the world's state (where each fork is, which one is held, the pose), and it re-plans from there with
  the generator's own geometry (the grasp pose puts ``trajectory.TIP_C`` on the fork at the demonstrations'
  pitch, the place pose puts the fork above the receptacle's centre, waypoints joined by minimum-jerk moves). It
  is the ceiling of the twin, not a model: its rows are labelled "oracle" everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data.samples import parse_sample_id
from ..geometry import actions_from_relative, relative_pose
from ..harness.api import PredictorContext, SampleBatch
from ..synth import fmath as fm
from ..synth.render import vecmat
from ..synth.scene import FORK_HEIGHT_M, RECEPTACLE_DIMS
from ..synth.trajectory import TIP_C, rotation_ypr
from .world import TABLE

#: the expert's widths (m): open, and closed on a fork (the demonstrations' 65-75 and 9-14 mm)
EXPERT_OPEN_M, EXPERT_CLOSED_M = 0.07, 0.012
#: its pitch (rad) at the grasp and the place, the demonstrations' mean (58 degrees)
EXPERT_PITCH_RAD = float(np.radians(58.0))
#: its top speed (m per strided step: 0.3 m/s at 10 Hz) and the tolerance (m) at which a waypoint counts as reached
EXPERT_STEP_M, EXPERT_REACHED_M = 0.03, 0.004
#: steps it holds still while the gripper closes or opens (the world confirms a change after two)
EXPERT_GRIP_STEPS = 3
#: heights (m) above the grasp and the place poses it comes from and leaves to
EXPERT_ABOVE_M = 0.08


class DemonstrationFuture:
    """The demonstration's recorded future at every step (the closed loop's replay through a predictor)."""

    name = "demonstration-future"

    def __init__(self) -> None:
        self.demos: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.horizon = 16

    def setup(self, context: PredictorContext) -> None:
        from ..data.dataset import EgoSPTDataset

        ds = EgoSPTDataset(context.data_root, manifest=context.manifest, split="val", config=context.config,
                           frames=False)
        self.horizon = int(context.config.horizon)
        self.demos = {str(e.key): (e.strided_poses, e.strided_gripper_m) for e in ds.episodes}

    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = np.zeros((len(batch), self.horizon, 10))
        for i, sid in enumerate(batch.sample_ids):
            key, t = parse_sample_id(sid)
            T, g = self.demos[key]
            now = min(t, len(T) - 1)  # past the demonstration's end: its last pose, held
            idx = np.minimum(np.arange(now + 1, now + 1 + self.horizon), len(T) - 1)
            out[i] = actions_from_relative(relative_pose(T[now][None], T[idx]), g[idx])
        return out


@dataclass(frozen=True)
class _Waypoint:
    position_w: np.ndarray  # (3,) world position of the camera (m)
    rotation_w: np.ndarray  # (3, 3) camera-to-world rotation
    width_m: float
    hold_steps: int = 0  # steps to stay once there (a closure or an opening)


def _heading(a: np.ndarray, b: np.ndarray) -> float:
    return float(fm.arctan2(b[0] - a[0], b[2] - a[2]))


def _rotation(yaw: float, pitch: float) -> np.ndarray:
    return np.asarray(rotation_ypr(np.array([yaw]), np.array([pitch]), np.array([0.0]))[0])


class ScriptedExpert:
    """The oracle: grasp the task's fork, place it in the task's receptacle, re-planned from the world's state."""

    name = "scripted-expert (oracle)"
    wants_world = True  # the rollout calls observe_world(snapshot) before each predict

    def __init__(self) -> None:
        self.horizon = 16
        self.snapshot: dict[str, Any] | None = None
        self.scene: dict[str, dict[str, Any]] = {}

    def setup(self, context: PredictorContext) -> None:
        from ..data.dataset import EgoSPTDataset
        from .twin import SyntheticTwin

        self.horizon = int(context.config.horizon)
        twin = SyntheticTwin(context.data_root)
        ds = EgoSPTDataset(context.data_root, manifest=context.manifest, split="val", config=context.config,
                           frames=False)
        self.scene = {}
        for ep in ds.episodes:
            world, _ = twin.world(ep)
            self.scene[str(ep.key)] = {"object": world.object_id, "target": world.target_id,
                                       "receptacles": {n: (p.x, p.z, p.kind) for n, p in world.receptacles.items()}}

    def observe_world(self, snapshot: dict[str, Any]) -> None:
        self.snapshot = snapshot

    def predict(self, batch: SampleBatch) -> np.ndarray:
        if self.snapshot is None or len(batch) != 1:
            raise ValueError("the scripted expert runs only in the closed loop, one episode at a time")
        key, _ = parse_sample_id(batch.sample_ids[0])
        pose = np.asarray(self.snapshot["pose_w"], dtype=np.float64)
        plan = self._waypoints(self.scene[key], self.snapshot, pose)
        poses, widths = _follow(pose, float(self.snapshot["width_m"]), plan, self.horizon)
        return actions_from_relative(relative_pose(pose[None], poses), widths)[None]

    def _waypoints(self, scene: dict[str, Any], snap: dict[str, Any], pose: np.ndarray) -> list[_Waypoint]:
        """What to do from here: release a wrong fork; reach, close on and lift the task's fork; carry it above
        the receptacle, lower it and open."""
        c = pose[:3, 3]
        held, forks = snap["held"], snap["forks"]
        if held is not None and held != scene["object"]:
            return [_Waypoint(c, pose[:3, :3], EXPERT_OPEN_M, EXPERT_GRIP_STEPS)]
        if held is None:
            f = forks[scene["object"]]
            if f["resting_on"] not in (TABLE,):
                return [_Waypoint(c, pose[:3, :3], EXPERT_OPEN_M, 1)]  # placed already: nothing left to do
            fork_pt = np.array([f["x"], FORK_HEIGHT_M, f["z"]])
            R = _rotation(_heading(c, fork_pt), EXPERT_PITCH_RAD)
            grasp = fork_pt - vecmat(TIP_C, R.T)
            above = grasp + np.array([0.0, EXPERT_ABOVE_M, 0.0])
            w = float(snap["width_m"])
            plan = []
            if np.linalg.norm(c - grasp) > EXPERT_REACHED_M:
                if w < EXPERT_OPEN_M - 0.01:
                    plan.append(_Waypoint(c, pose[:3, :3], EXPERT_OPEN_M, EXPERT_GRIP_STEPS))
                if not _over(c, grasp):  # from anywhere but straight above: come down from above
                    plan.append(_Waypoint(above, R, EXPERT_OPEN_M))
                plan.append(_Waypoint(grasp, R, EXPERT_OPEN_M))
            plan += [_Waypoint(grasp, R, EXPERT_CLOSED_M, EXPERT_GRIP_STEPS),
                     _Waypoint(above, R, EXPERT_CLOSED_M)]
            return plan
        # holding the task's fork: its centre in the gripper frame decides where the gripper must be
        f = forks[held]
        offset_c = vecmat(np.array([f["x"], f["height_m"], f["z"]]) - c, pose[:3, :3])
        rx, rz, kind = scene["receptacles"][scene["target"]]
        top = RECEPTACLE_DIMS[kind][1]
        drop_pt = np.array([rx, top + 0.035, rz])
        R = _rotation(_heading(c, drop_pt), EXPERT_PITCH_RAD)
        place = drop_pt - vecmat(offset_c, R.T)
        above = place + np.array([0.0, EXPERT_ABOVE_M, 0.0])
        opening = _Waypoint(place, R, EXPERT_OPEN_M, EXPERT_GRIP_STEPS)
        if np.linalg.norm(c - place) <= EXPERT_REACHED_M:
            return [opening]
        if _over(c, place):
            return [_Waypoint(place, R, EXPERT_CLOSED_M), opening]
        lift = c + np.array([0.0, max(0.0, above[1] - c[1]), 0.0])
        return [_Waypoint(lift, pose[:3, :3], EXPERT_CLOSED_M), _Waypoint(above, R, EXPERT_CLOSED_M),
                _Waypoint(place, R, EXPERT_CLOSED_M), opening]


def _over(c: np.ndarray, goal: np.ndarray) -> bool:
    """The camera at ``c`` (3,) is straight above ``goal`` (3,): within ``EXPERT_REACHED_M`` across, higher up."""
    return bool(np.hypot(c[0] - goal[0], c[2] - goal[2]) <= EXPERT_REACHED_M and c[1] >= goal[1])


def _follow(pose: np.ndarray, width_m: float, plan: list[_Waypoint], horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, 4, 4) poses and (H,) widths that go through ``plan`` at the expert's speed: each move split into equal
    steps of at most ``EXPERT_STEP_M`` on a minimum-jerk profile, rotations blended alongside; then held."""
    poses, widths = [], []
    c, R, w = pose[:3, 3].copy(), pose[:3, :3].copy(), width_m
    for wp in plan:
        dist = float(np.linalg.norm(wp.position_w - c))
        n = max(1, int(np.ceil(dist / EXPERT_STEP_M))) if dist > EXPERT_REACHED_M or wp.width_m == w else 0
        for i in range(1, n + 1):
            s = i / n
            s = s * s * s * (10 - 15 * s + 6 * s * s)
            poses.append(_pose(c + s * (wp.position_w - c), _blend(R, wp.rotation_w, s)))
            widths.append(w if wp.hold_steps else wp.width_m)
        c, R = wp.position_w.copy(), wp.rotation_w.copy()
        for _ in range(wp.hold_steps):
            poses.append(_pose(c, R))
            widths.append(wp.width_m)
        w = wp.width_m
        if len(poses) >= horizon:
            break
    while len(poses) < horizon:
        poses.append(_pose(c, R))
        widths.append(w)
    return np.stack(poses[:horizon]), np.asarray(widths[:horizon], dtype=np.float64)


def _pose(c: np.ndarray, R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, c
    return T


def _blend(A: np.ndarray, B: np.ndarray, s: float) -> np.ndarray:
    """The rotation a fraction ``s`` of the way from ``A`` to ``B`` (about the axis of ``A^T B``)."""
    from ..geometry import rotation_about_axis

    D = A.T @ B
    angle = float(np.arccos(np.clip((np.trace(D) - 1.0) / 2.0, -1.0, 1.0)))
    if angle < 1e-9:
        return B.copy() if s >= 1.0 else A.copy()
    axis = np.array([D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1]])
    if np.linalg.norm(axis) < 1e-9:  # a half turn: any perpendicular axis
        axis = np.linalg.svd(D - np.eye(3))[2][-1]
    return A @ rotation_about_axis(axis, np.asarray(s * angle))

