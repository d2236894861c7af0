"""Human-like pick-and-place trajectories for the synthetic EgoSPT episodes.

An episode is a chain of segments: hold, approach, pre-grasp (slow descent), close (grasp), lift,
transport, place (final approach), release, retreat. Positions follow minimum-jerk profiles between
waypoints with random lateral and vertical arcs, durations vary per episode, and a small smooth tremor is
added, so speed and path differ from one demonstration to the next. Orientation is yaw/pitch/roll of the
EE-mounted camera, interpolated with the same profile. Units: meters, seconds, world Y up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import Float64Array
from .render import matmul3, vecmat
from .scene import FORK_HEIGHT_M, RECEPTACLE_DIMS, Layout

#: Point between the finger tips, in the camera/EE frame (x right, y down, z forward), meters.
TIP_C = np.array([0.0, 0.05, 0.14])

#: Camera-to-world rotation at yaw = pitch = roll = 0: looking along world +Z, image y down (-Y world).
_R0 = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])

SEGMENTS = ("hold", "approach", "pregrasp", "close", "lift", "transport", "place", "release", "retreat")
#: mean and std of each segment's duration in seconds at time scale 1
DURATIONS_S = {
    "hold": (0.35, 0.1), "approach": (1.25, 0.25), "pregrasp": (0.75, 0.15), "close": (0.35, 0.07),
    "lift": (0.45, 0.08), "transport": (1.35, 0.3), "place": (0.65, 0.15), "release": (0.35, 0.07),
    "retreat": (0.4, 0.1),
}


def rotation_ypr(yaw: Float64Array, pitch: Float64Array, roll: Float64Array) -> Float64Array:
    """(..., 3, 3) camera-to-world rotations: yaw about world Y, pitch down about camera x, roll about z."""
    yaw, pitch, roll = (np.asarray(a, dtype=np.float64) for a in (yaw, pitch, roll))
    cy, sy = np.cos(yaw), np.sin(yaw)
    one, zero = np.ones_like(cy), np.zeros_like(cy)
    Ry = np.stack([np.stack([cy, zero, sy], -1), np.stack([zero, one, zero], -1), np.stack([-sy, zero, cy], -1)], -2)
    cp, sp = np.cos(-pitch), np.sin(-pitch)
    Rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cp, -sp], -1), np.stack([zero, sp, cp], -1)], -2)
    cr, sr = np.cos(roll), np.sin(roll)
    Rz = np.stack([np.stack([cr, -sr, zero], -1), np.stack([sr, cr, zero], -1), np.stack([zero, zero, one], -1)], -2)
    return matmul3(matmul3(matmul3(Ry, np.broadcast_to(_R0, Ry.shape)), Rx), Rz)


def _min_jerk(tau: Float64Array) -> Float64Array:
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def _heading(a: Float64Array, b: Float64Array) -> float:
    return float(np.arctan2(b[0] - a[0], b[2] - a[2]))


@dataclass
class TrajectoryPlan:
    """A sampled pick-and-place motion; evaluate it at any times with ``at``."""

    seg_names: list[str]
    seg_start_s: Float64Array  # (S,)
    seg_dur_s: Float64Array  # (S,)
    wp_pos: Float64Array  # (S+1, 3) waypoint positions
    wp_ypr: Float64Array  # (S+1, 3) waypoint yaw/pitch/roll
    arcs: Float64Array  # (S, 2) lateral and vertical arc amplitudes
    tremor: Float64Array  # (3, 3, 3): axis x component x (amp, freq, phase)
    widths: tuple[float, float, float]  # open, closed, reopened (m)
    object_start: tuple[float, float, float]  # fork x, z, yaw on the table
    target_xz: tuple[float, float]
    target_top_m: float

    @property
    def duration_s(self) -> float:
        return float(self.seg_start_s[-1] + self.seg_dur_s[-1])

    def boundary_s(self, name: str, end: bool = False) -> float:
        i = self.seg_names.index(name)
        return float(self.seg_start_s[i] + (self.seg_dur_s[i] if end else 0.0))

    def phase_times_s(self) -> dict[str, float]:
        """True phase boundaries (seconds) in the paper's five-phase vocabulary and contact events."""
        return {
            "approach_start": 0.0,
            "pregrasp_start": self.boundary_s("pregrasp"),
            "grasp_onset": self.boundary_s("close"),
            "closure_complete": self.boundary_s("close", end=True),
            "transport_start": self.boundary_s("lift", end=True),
            "placement_start": self.boundary_s("place"),
            "release_onset": self.boundary_s("release"),
            "release_complete": self.boundary_s("release", end=True),
            "pick_contact": self.boundary_s("close") + 0.5 * float(self.seg_dur_s[SEGMENTS.index("close")]),
            "place_contact": self.boundary_s("release") + 0.5 * float(self.seg_dur_s[SEGMENTS.index("release")]),
            "end": self.duration_s,
        }

    def at(self, times_s: Float64Array) -> tuple[Float64Array, Float64Array, Float64Array]:
        """Positions (T, 3), rotations (T, 3, 3) and gripper widths (T,) at ``times_s``."""
        t = np.asarray(times_s, dtype=np.float64)
        seg = np.clip(np.searchsorted(self.seg_start_s, t, side="right") - 1, 0, len(self.seg_names) - 1)
        tau = np.clip((t - self.seg_start_s[seg]) / self.seg_dur_s[seg], 0.0, 1.0)
        s = _min_jerk(tau)[:, None]
        a, b = self.wp_pos[seg], self.wp_pos[seg + 1]
        pos = a + s * (b - a)
        d = b - a
        lat = np.stack([d[:, 2], np.zeros(len(d)), -d[:, 0]], -1)
        lat /= np.maximum(np.linalg.norm(lat, axis=-1, keepdims=True), 1e-9)
        bump = np.sin(np.pi * s)
        pos = pos + bump * self.arcs[seg, 0:1] * lat + bump * self.arcs[seg, 1:2] * np.array([0.0, 1.0, 0.0])
        amp, freq, ph = self.tremor[..., 0], self.tremor[..., 1], self.tremor[..., 2]
        pos = pos + np.sum(amp[None] * np.sin(2 * np.pi * freq[None] * t[:, None, None] + ph[None]), axis=-1)
        ypr = self.wp_ypr[seg] + s * (self.wp_ypr[seg + 1] - self.wp_ypr[seg])
        R = rotation_ypr(ypr[:, 0], ypr[:, 1], ypr[:, 2])
        w_open, w_closed, w_re = self.widths
        close_s, close_e = self.boundary_s("close"), self.boundary_s("close", end=True)
        rel_s, rel_e = self.boundary_s("release"), self.boundary_s("release", end=True)
        c = _min_jerk((t - close_s) / (close_e - close_s))
        r = _min_jerk((t - rel_s) / (rel_e - rel_s))
        g = w_open + c * (w_closed - w_open) + r * (w_re - w_closed)
        return pos, R, g


def plan_trajectory(layout: Layout, obj: str, tgt: str, rng: np.random.Generator, time_scale: float) -> TrajectoryPlan:
    """Sample one demonstration of moving ``obj`` into ``tgt``."""
    fork = layout.objects[obj]
    rec = layout.objects[tgt]
    _, top = RECEPTACLE_DIMS[rec.kind]
    start = np.array([rng.normal(0.0, 0.04), rng.uniform(0.36, 0.42), rng.uniform(-0.42, -0.34)])
    fork_pt = np.array([fork.x, FORK_HEIGHT_M, fork.z])
    tgt_pt = np.array([rec.x, top + 0.035, rec.z])

    yaw_g = _heading(start, fork_pt)
    ypr_start = np.array([0.5 * yaw_g + rng.normal(0, 0.05), np.radians(rng.normal(38, 4)), rng.normal(0, 0.04)])
    ypr_g = np.array([yaw_g + rng.normal(0, 0.05), np.radians(rng.normal(58, 5)), rng.normal(0, 0.05)])
    R_g = rotation_ypr(ypr_g[0], ypr_g[1], ypr_g[2])
    grasp = fork_pt - vecmat(TIP_C, R_g.T)
    fwd_g = np.array([np.sin(yaw_g), 0.0, np.cos(yaw_g)])
    pregrasp = grasp + np.array([0.0, rng.normal(0.07, 0.015), 0.0]) - 0.05 * fwd_g
    lift = grasp + np.array([0.0, rng.normal(0.12, 0.02), 0.0])
    ypr_l = np.array([ypr_g[0], np.radians(rng.normal(48, 4)), rng.normal(0, 0.04)])
    yaw_p = _heading(lift, tgt_pt)
    ypr_p = np.array([yaw_p + rng.normal(0, 0.05), np.radians(rng.normal(58, 5)), rng.normal(0, 0.05)])
    R_p = rotation_ypr(ypr_p[0], ypr_p[1], ypr_p[2])
    place = tgt_pt - vecmat(TIP_C, R_p.T)
    fwd_p = np.array([np.sin(yaw_p), 0.0, np.cos(yaw_p)])
    above = place + np.array([0.0, rng.normal(0.09, 0.02), 0.0]) - 0.04 * fwd_p
    retreat = place + np.array([0.0, 0.06, 0.0]) - 0.06 * fwd_p
    ypr_a = np.array([ypr_p[0], np.radians(rng.normal(50, 4)), rng.normal(0, 0.04)])
    ypr_r = np.array([ypr_p[0], np.radians(rng.normal(45, 4)), rng.normal(0, 0.04)])

    wp_pos = np.stack([start, start, pregrasp, grasp, grasp, lift, above, place, place, retreat])
    wp_ypr = np.stack([ypr_start, ypr_start, ypr_g, ypr_g, ypr_g, ypr_l, ypr_a, ypr_p, ypr_p, ypr_r])
    wp_ypr[:, 0] = np.unwrap(wp_ypr[:, 0])
    durs = np.array([max(rng.normal(*DURATIONS_S[n]), 0.4 * DURATIONS_S[n][0]) for n in SEGMENTS]) * time_scale
    starts = np.concatenate([[0.0], np.cumsum(durs)[:-1]])
    arcs = np.zeros((len(SEGMENTS), 2))
    arcs[SEGMENTS.index("approach")] = [rng.normal(0, 0.04), rng.uniform(0.0, 0.04)]
    arcs[SEGMENTS.index("transport")] = [rng.normal(0, 0.05), rng.uniform(0.02, 0.07)]
    tremor = np.stack(
        [rng.uniform(0.0005, 0.0018, (3, 3)), rng.uniform(0.8, 3.5, (3, 3)), rng.uniform(0, 2 * np.pi, (3, 3))], -1
    )
    widths = (rng.uniform(0.075, 0.085), rng.uniform(0.009, 0.015), rng.uniform(0.06, 0.08))
    return TrajectoryPlan(
        seg_names=list(SEGMENTS), seg_start_s=starts, seg_dur_s=durs, wp_pos=wp_pos, wp_ypr=wp_ypr, arcs=arcs,
        tremor=tremor, widths=widths, object_start=(fork.x, fork.z, fork.yaw), target_xz=(rec.x, rec.z),
        target_top_m=top,
    )
