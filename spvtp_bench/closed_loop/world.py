"""A kinematic twin of one synthetic episode: the gripper moves where it is told, forks are grasped and dropped.

The world is built from the generator's own layout of the episode (``synth.generator.simulate_episode``: forks,
receptacles, clutter), never from its video. Its state is the end effector's world pose, the commanded gripper
width, each fork's pose on the table (or in a receptacle), and which fork is held with which offset. One
:meth:`World.step` per strided step (10 Hz at stride 3) applies the two rules below; :meth:`World.render` draws
the scene from the current pose with the generator's renderer, so a frame shows what the recorded video would
show at that pose (up to the video's compression).

Grasp. The gripper *closes* when its width falls :data:`CLOSE_TRAVEL_M` below the median of the previous
:data:`WIDTH_WINDOW` widths and stays so for :data:`CONFIRM_STEPS` steps; a fork is grasped when, at the first of
those steps, its handle axis passes within :data:`GRASP_RADIUS_M` of the point between the finger tips
(``trajectory.TIP_C`` in the gripper frame). The nearest such fork is taken, the task's or a distractor. From then
on it keeps its pose in the gripper frame (as ``render_episode`` moves the fork of a demonstration).

Release. The gripper *opens* when its width rises :data:`OPEN_TRAVEL_M` above that median for
:data:`CONFIRM_STEPS` steps; a held fork then drops, from where it was at the first of those steps, onto what is
under its centre: inside a receptacle's rim it rests in that receptacle (the task's target: a success; another
receptacle: a wrong target), elsewhere on the table (a drop; it can be grasped again).

Why relative widths and a confirmation: the recorded widths are a sensor's (``trajectory.GripperSensor``): white
noise up to 0.9 mm, single-frame glitches of 4-20 mm, an episode's holding width anywhere between 9 and 30 mm,
partial releases that open only 9-22 mm, and travel compressed to a few millimetres where the marker calibration
failed. No absolute width separates holding from releasing across them; a change against the recent median,
held for two steps, does, and a one-step glitch never counts. The calibration (``closed_loop.calibration``)
measures the rules on the demonstrations themselves.

The limits of the twin: no physics beyond these rules. No collisions (the gripper and a held fork pass through
the table, receptacles and clutter), no slipping, no pushing (an open gripper moves nothing), a dropped fork
lands flat at once (clutter counts as table), and a fork in a receptacle stays there.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..synth import fmath as fm
from ..synth.render import Primitive, Renderer, vecmat
from ..synth.scene import (
    FORK_HALF_LEN_M,
    FORK_HEIGHT_M,
    FORKS,
    RECEPTACLE_DIMS,
    Layout,
    Placed,
    clutter_primitives,
    fork_primitives,
    receptacle_primitives,
)
from ..synth.trajectory import TIP_C
from ..types import Float64Array

#: a fork's handle axis within this distance (m) of the point between the finger tips is between the fingers:
#: the fingers open to 65-78 mm, so a handle up to about 30 mm off the centre line still lies between them
GRASP_RADIUS_M = 0.03
#: a closure: the width this far (m) below the recent median; a demonstration closes by 35-65 mm, one whose
#: sensor travel is compressed by 3.5-9 mm, while the sensor's noise is at most 0.9 mm (std)
CLOSE_TRAVEL_M = 0.002
#: an opening: the width this far (m) above the recent median; a partial release opens by 9-22 mm, a compressed
#: sensor's release by 2.2-8.6 mm
OPEN_TRAVEL_M = 0.002
#: the median is over this many previous widths (steps), so one glitch never moves it
WIDTH_WINDOW = 5
#: a closure or an opening counts once it lasts this many steps (a glitch lasts one frame)
CONFIRM_STEPS = 2
#: a fork resting in a receptacle lies this far (m) above the receptacle's top, as ``render_episode`` draws it
PLACED_CLEARANCE_M = 0.003

#: where a fork can be: on the table, held, or in the named receptacle
TABLE, HELD = "table", "held"


@dataclass(frozen=True)
class ForkState:
    """One fork: centre (x, z) in meters on the table plane, yaw (rad), height of its top (m), where it rests."""

    x: float
    z: float
    yaw: float
    height_m: float = FORK_HEIGHT_M
    resting_on: str = TABLE

    def axis_points(self) -> tuple[Float64Array, Float64Array]:
        """The two ends (3,) of the handle axis in the world frame (meters)."""
        c = np.array([self.x, self.height_m, self.z])
        d = np.array([float(fm.cos(self.yaw)), 0.0, float(fm.sin(self.yaw))]) * FORK_HALF_LEN_M
        return c - d, c + d


@dataclass(frozen=True)
class Event:
    """Something that happened at a step: ``grasp``, ``release`` (of ``fork``, ``onto`` a receptacle or the table)."""

    step: int
    kind: str
    fork: str
    onto: str = ""


def point_segment_distance(p: Float64Array, a: Float64Array, b: Float64Array) -> float:
    """Distance (m) from point ``p`` (3,) to the segment ``a``-``b`` (3,) each."""
    ab = b - a
    u = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + u * ab)))


@dataclass
class _Gripper:
    """The closing/opening detector over the commanded widths (see the module docstring)."""

    widths: list[float] = field(default_factory=list)
    closed: bool = False
    pending: int = 0  # consecutive steps of a change not yet confirmed
    pending_from: int = -1  # the step that change began

    def update(self, width_m: float, step: int) -> tuple[str, int] | None:
        """Feed one width; ``("close" | "open", first step)`` when a change is confirmed at this step."""
        before = self.widths[-WIDTH_WINDOW:]
        self.widths.append(width_m)
        if not before:
            return None
        ref = float(np.median(before))
        changing = width_m >= ref + OPEN_TRAVEL_M if self.closed else width_m <= ref - CLOSE_TRAVEL_M
        if not changing:
            self.pending, self.pending_from = 0, -1
            return None
        if self.pending == 0:
            self.pending_from = step
        self.pending += 1
        if self.pending < CONFIRM_STEPS:
            return None
        self.closed = not self.closed
        first, self.pending, self.pending_from = self.pending_from, 0, -1
        return ("close" if self.closed else "open", first)


class World:
    """The twin of one episode. ``step(pose, width)`` once per strided step, ``render()`` for the frame there.

    Args:
        layout: the episode's layout (``simulate_episode(...)["layout"]``).
        object_id: the task's fork; ``target_id``: the task's receptacle.
    """

    def __init__(self, layout: Layout, object_id: str, target_id: str) -> None:
        self.layout = layout
        self.object_id, self.target_id = object_id, target_id
        self.forks = {n: ForkState(p.x, p.z, p.yaw) for n, p in layout.objects.items() if n.startswith("fork")}
        self.receptacles = {n: p for n, p in layout.objects.items() if not n.startswith("fork")}
        self.pose_w = np.eye(4)
        self.width_m = 0.0
        self.step_index = -1
        self.held: str | None = None
        self._grip_offset_c = np.zeros(3)  # held fork's centre in the gripper frame
        self._grip_dir_c = np.zeros(3)  # held fork's axis direction in the gripper frame
        self._gripper = _Gripper()
        self._poses: list[Float64Array] = []  # every step's pose, for the fork position at a change's first step
        self.events: list[Event] = []
        self._static: dict[str, list[Primitive]] | None = None  # clutter (""), each receptacle
        self._fork_cache: dict[tuple[str, float, float, float, float], list[Primitive]] = {}

    # ---- the rules ------------------------------------------------------------------------------------------

    def tip_w(self, pose_w: Float64Array | None = None) -> Float64Array:
        """(3,) the point between the finger tips in the world frame (meters)."""
        T = self.pose_w if pose_w is None else pose_w
        return T[:3, 3] + vecmat(TIP_C, T[:3, :3].T)

    def fork_between_fingers(self, pose_w: Float64Array) -> str | None:
        """The nearest fork on the table whose handle axis lies within ``GRASP_RADIUS_M`` of the finger tips."""
        tip = self.tip_w(pose_w)
        best, best_d = None, GRASP_RADIUS_M
        for name, f in self.forks.items():
            if f.resting_on != TABLE:
                continue
            d = point_segment_distance(tip, *f.axis_points())
            if d <= best_d:
                best, best_d = name, d
        return best

    def step(self, pose_w: Float64Array, width_m: float) -> list[Event]:
        """Move the gripper to ``pose_w`` (4, 4) world pose with commanded width ``width_m`` (m); the events it
        causes (a grasp, a release), dated at the step their change began."""
        self.step_index += 1
        self.pose_w = np.asarray(pose_w, dtype=np.float64)
        self.width_m = float(width_m)
        self._poses.append(self.pose_w)
        if self.held is not None:
            self.forks[self.held] = self._held_pose(self.held, self.pose_w)
        change = self._gripper.update(self.width_m, self.step_index)
        out: list[Event] = []
        if change is not None:
            kind, first = change
            then = self._poses[first]
            if kind == "close" and self.held is None:
                name = self.fork_between_fingers(then)
                if name is not None:
                    self._attach(name, then)
                    self.forks[name] = self._held_pose(name, self.pose_w)
                    out.append(Event(first, "grasp", name))
            elif kind == "open" and self.held is not None:
                name = self.held
                onto = self._drop(name, self._held_pose(name, then))
                out.append(Event(first, "release", name, onto))
        self.events += out
        return out

    def _attach(self, name: str, pose_w: Float64Array) -> None:
        f = self.forks[name]
        R, c = pose_w[:3, :3], pose_w[:3, 3]
        self._grip_offset_c = vecmat(np.array([f.x, f.height_m, f.z]) - c, R)
        self._grip_dir_c = vecmat(np.array([float(fm.cos(f.yaw)), 0.0, float(fm.sin(f.yaw))]), R)
        self.held = name

    def _held_pose(self, name: str, pose_w: Float64Array) -> ForkState:
        R, c = pose_w[:3, :3], pose_w[:3, 3]
        ctr = c + vecmat(self._grip_offset_c, R.T)
        d = vecmat(self._grip_dir_c, R.T)
        return ForkState(float(ctr[0]), float(ctr[2]), float(fm.arctan2(d[2], d[0])), float(ctr[1]), HELD)

    def receptacle_under(self, x: float, z: float) -> str | None:
        """The receptacle whose rim contains the point (x, z) on the table plane, or None."""
        for name, p in self.receptacles.items():
            r, _ = RECEPTACLE_DIMS[p.kind]
            if (x - p.x) ** 2 + (z - p.z) ** 2 < r * r:
                return name
        return None

    def _drop(self, name: str, at: ForkState) -> str:
        onto = self.receptacle_under(at.x, at.z)
        if onto is None:
            self.forks[name] = replace(at, height_m=FORK_HEIGHT_M, resting_on=TABLE)
        else:
            top = RECEPTACLE_DIMS[self.receptacles[onto].kind][1]
            self.forks[name] = replace(at, height_m=top + PLACED_CLEARANCE_M, resting_on=onto)
        self.held = None
        return onto or TABLE

    # ---- what it looks like ---------------------------------------------------------------------------------

    def primitives(self) -> list[Primitive]:
        """The scene's primitives in ``render_episode``'s order: clutter, every object but the task's fork, then
        that fork, each fork where it is now. A fork's primitives are built once per place it takes (the renderer
        caches each primitive's outline and colour on the object)."""
        if self._static is None:
            self._static = {}
            clutter: list[Primitive] = []
            for pl, hl, hw, h, color in self.layout.clutter:
                clutter += clutter_primitives(pl, hl, hw, h, color)
            self._static[""] = clutter
            for name, pl in self.layout.objects.items():
                if name not in self.forks:
                    self._static[name] = receptacle_primitives(pl)
        prims = list(self._static[""])
        for name in self.layout.objects:
            if name != self.object_id:
                prims += self._fork_prims(name) if name in self.forks else self._static[name]
        return prims + self._fork_prims(self.object_id)

    def _fork_prims(self, name: str) -> list[Primitive]:
        f = self.forks[name]
        key = (name, f.x, f.z, f.yaw, f.height_m)
        hit = self._fork_cache.get(key)
        if hit is None:
            if len(self._fork_cache) > 64:
                self._fork_cache.clear()
            hit = fork_primitives(Placed(name, f.x, f.z, f.yaw), height_m=f.height_m, index=FORKS.index(name))
            self._fork_cache[key] = hit
        return hit

    def render(self, renderer: Renderer) -> np.ndarray:
        """(H, W, 3) uint8 frame from the current pose, with the gripper at the commanded width."""
        T = self.pose_w
        return renderer.render(T[:3, :3], T[:3, 3], self.primitives(), self.width_m)

    # ---- the outcome ----------------------------------------------------------------------------------------

    @property
    def placed(self) -> Event | None:
        """The first release into a receptacle (which ends an episode), or None."""
        return next((e for e in self.events if e.kind == "release" and e.onto != TABLE), None)

    def snapshot(self) -> dict[str, Any]:
        """The state as plain values (pose, width, forks, held), for tests and the rollout's record."""
        return {"step": self.step_index, "pose_w": self.pose_w.tolist(), "width_m": self.width_m, "held": self.held,
                "forks": {n: vars(f).copy() for n, f in self.forks.items()}}
