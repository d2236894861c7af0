"""Human-like pick-and-place trajectories for the synthetic EgoSPT episodes.

An episode is a chain of segments: hold, approach, pre-grasp (slow descent), close (grasp), lift,
transport, place (final approach), release, retreat. Positions follow minimum-jerk profiles between
waypoints with random lateral and vertical arcs (the pre-grasp descent and the final target approach glide at a
steady slow pace instead), durations vary per episode, and a small smooth tremor is added, so speed and path
differ from one demonstration to the next. Orientation is yaw/pitch/roll of the EE-mounted camera,
interpolated with the same profile. Units: meters, seconds, world Y up.

Demonstrations hesitate as people do (``HESITATION_P``: a long still start, pauses, a partial closure, a regrasp,
a paused or partial release), the recorded gripper width has noise and single-frame glitches
(``GripperSensor``), and 16% of the episodes carry a recording defect that defeats the signal-based phase rules
(``DEFECT_P``), so the phase detectors' fallbacks are exercised at about the paper's rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import Float64Array
from . import fmath as fm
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

#: Recording defects and their probabilities. Each one breaks a signal the phase detectors rely on (the paper's
#: fallback conditions): ``short`` a quick demonstration of few strided steps; ``gripper_flat`` a width estimate
#: compressed to a few millimetres of travel (marker calibration failed); ``end_squeeze`` the operator squeezes
#: the gripper shut after the release, so the fork-holding width is no longer near the episode's closed level;
#: ``release_lost`` the width reading freezes at the closed value when the release starts (markers occluded).
#: Together 16%, the paper's fallback share (40 of 257 validation episodes).
DEFECT_P = {"short": 0.04, "gripper_flat": 0.04, "end_squeeze": 0.04, "release_lost": 0.04}
#: Human hesitations (independent of the defects): a long still start before the approach, pauses within the approach and the transport, a partial
#: closure before the grasp, a regrasp, a paused release, and a partial release (the gripper opens just enough
#: to let the fork go).
HESITATION_P = {"slow_start": 0.2, "approach_pause": 0.15, "transport_pause": 0.3, "preclose": 0.25, "regrasp": 0.12,
                "release_pause": 0.2, "partial_release": 0.06}
#: segments that move at a steady, slow pace (pre-grasp descent, final target approach) instead of min-jerk
_GLIDING = np.array([SEGMENTS.index("pregrasp"), SEGMENTS.index("place")])
#: a ``short`` episode has this many strided steps (stride 3), uniformly
SHORT_STEPS = (22.0, 25.5)
#: other demonstrations last at least this share of the mean duration (so only ``short`` ones are short)
MIN_DURATION_SHARE = 0.9


def rotation_ypr(yaw: Float64Array, pitch: Float64Array, roll: Float64Array) -> Float64Array:
    """(..., 3, 3) camera-to-world rotations: yaw about world Y, pitch down about camera x, roll about z."""
    yaw, pitch, roll = (np.asarray(a, dtype=np.float64) for a in (yaw, pitch, roll))
    cy, sy = fm.cos(yaw), fm.sin(yaw)
    one, zero = np.ones_like(cy), np.zeros_like(cy)
    Ry = np.stack([np.stack([cy, zero, sy], -1), np.stack([zero, one, zero], -1), np.stack([-sy, zero, cy], -1)], -2)
    cp, sp = fm.cos(-pitch), fm.sin(-pitch)
    Rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cp, -sp], -1), np.stack([zero, sp, cp], -1)], -2)
    cr, sr = fm.cos(roll), fm.sin(roll)
    Rz = np.stack([np.stack([cr, -sr, zero], -1), np.stack([sr, cr, zero], -1), np.stack([zero, zero, one], -1)], -2)
    return matmul3(matmul3(matmul3(Ry, np.broadcast_to(_R0, Ry.shape)), Rx), Rz)


def _min_jerk(tau: Float64Array) -> Float64Array:
    tau = np.clip(tau, 0.0, 1.0)
    return tau * tau * tau * (10 - 15 * tau + 6 * (tau * tau))


def _progress(tau: Float64Array, a: Float64Array, p: Float64Array) -> Float64Array:
    """Minimum-jerk progress through a segment with an optional pause.

    With ``p > 0`` the motion stops at segment fraction ``a`` for a fraction ``p`` of the segment, at the progress
    ``a / (1 - p)`` it would have reached moving at the mean pace; ``a + p = 1`` means moving early, then holding.
    """
    tau = np.clip(tau, 0.0, 1.0)
    no = p <= 0
    a_ = np.where(no, 1.0, a)
    p_ = np.where(no, 0.0, p)
    sp = np.where(no, 1.0, np.minimum(a_ / np.maximum(1.0 - p_, 1e-9), 1.0))
    first = sp * _min_jerk(tau / np.maximum(a_, 1e-9))
    last = sp + (1.0 - sp) * _min_jerk((tau - a_ - p_) / np.maximum(1.0 - a_ - p_, 1e-9))
    return np.where(tau < a_, first, np.where(tau < a_ + p_, sp, last))


def _glide(tau: Float64Array, ramp: float = 0.2) -> Float64Array:
    """Progress of a slow, steady final approach: speed eases in and out over ``ramp`` of the segment (cosine
    ramps) and is constant in between, so the only stops are at the ends."""
    tau = np.clip(tau, 0.0, 1.0)
    V = 1.0 / (1.0 - ramp)

    def ease(x: Float64Array) -> Float64Array:
        return V * (x / 2.0 - ramp / (2.0 * np.pi) * fm.sin(np.pi * x / ramp))

    mid = V * (ramp / 2.0 + (tau - ramp))
    return np.where(tau < ramp, ease(tau), np.where(tau > 1.0 - ramp, 1.0 - ease(1.0 - tau), mid))


def _piecewise_min_jerk(t: Float64Array, knots_s: Float64Array, values: Float64Array) -> Float64Array:
    """Minimum-jerk blends between successive (time, value) knots; constant before the first and after the last."""
    i = np.clip(np.searchsorted(knots_s, t, side="right") - 1, 0, len(knots_s) - 2)
    tau = (t - knots_s[i]) / (knots_s[i + 1] - knots_s[i])
    return values[i] + _min_jerk(tau) * (values[i + 1] - values[i])


@dataclass(frozen=True)
class GripperSensor:
    """How the recorded gripper width departs from the physical one.

    Attributes:
        noise_m: std of white measurement noise (m).
        spike_rate: probability that a frame's reading is a glitch.
        spike_m: (low, high) magnitude of a glitch (m), sign random.
        gain: recorded travel / physical travel about ``center_m`` (1 = faithful).
        center_m: width about which ``gain`` compresses (m).
        stuck_from_s: from this time on the reading holds the value it had then (None: never).
    """

    noise_m: float
    spike_rate: float = 0.01
    spike_m: tuple[float, float] = (0.004, 0.02)
    gain: float = 1.0
    center_m: float = 0.0
    stuck_from_s: float | None = None

    def record(self, times_s: Float64Array, widths_m: Float64Array, rng: np.random.Generator) -> Float64Array:
        """(T,) recorded widths (m, >= 0) of the physical widths (T,) at ``times_s``; draws noise from ``rng``."""
        w = self.center_m + self.gain * (np.asarray(widths_m, dtype=np.float64) - self.center_m)
        if self.stuck_from_s is not None:
            i = int(np.searchsorted(times_s, self.stuck_from_s))
            if i < len(w):
                w[i:] = w[max(i - 1, 0)]
        noise = rng.normal(0.0, self.noise_m, size=w.shape)
        spikes = rng.random(w.shape) < self.spike_rate
        mag = rng.uniform(self.spike_m[0], self.spike_m[1], size=w.shape) * rng.choice([-1.0, 1.0], size=w.shape)
        return np.clip(w + noise + np.where(spikes, mag, 0.0), 0.0, None)


def _heading(a: Float64Array, b: Float64Array) -> float:
    return float(fm.arctan2(b[0] - a[0], b[2] - a[2]))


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
    widths: tuple[float, float, float]  # open, closed (holding), reopened (m)
    object_start: tuple[float, float, float]  # fork x, z, yaw on the table
    target_xz: tuple[float, float]
    target_top_m: float
    pauses: Float64Array  # (S, 2) pause start and length as fractions of each segment (0, 0: no pause)
    grip_knots_s: Float64Array  # (G,) physical gripper width knots: times (s)
    grip_knots_m: Float64Array  # (G,) and widths (m)
    sensor: GripperSensor
    defect: str | None = None
    hesitations: tuple[str, ...] = ()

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
        """Positions (T, 3), rotations (T, 3, 3) and physical gripper widths (T,) at ``times_s``."""
        t = np.asarray(times_s, dtype=np.float64)
        seg = np.clip(np.searchsorted(self.seg_start_s, t, side="right") - 1, 0, len(self.seg_names) - 1)
        tau = np.clip((t - self.seg_start_s[seg]) / self.seg_dur_s[seg], 0.0, 1.0)
        s = _progress(tau, self.pauses[seg, 0], self.pauses[seg, 1])
        s = np.where(np.isin(seg, _GLIDING), _glide(tau), s)[:, None]
        a, b = self.wp_pos[seg], self.wp_pos[seg + 1]
        pos = a + s * (b - a)
        d = b - a
        lat = np.stack([d[:, 2], np.zeros(len(d)), -d[:, 0]], -1)
        lat /= np.maximum(fm.norm3(lat), 1e-9)
        bump = fm.sin(np.pi * s)
        pos = pos + bump * self.arcs[seg, 0:1] * lat + bump * self.arcs[seg, 1:2] * np.array([0.0, 1.0, 0.0])
        amp, freq, ph = self.tremor[..., 0], self.tremor[..., 1], self.tremor[..., 2]
        pos = pos + np.sum(amp[None] * fm.sin(2 * np.pi * freq[None] * t[:, None, None] + ph[None]), axis=-1)
        ypr = self.wp_ypr[seg] + s * (self.wp_ypr[seg + 1] - self.wp_ypr[seg])
        R = rotation_ypr(ypr[:, 0], ypr[:, 1], ypr[:, 2])
        g = _piecewise_min_jerk(t, self.grip_knots_s, self.grip_knots_m)
        return pos, R, g


def _sample_defect(rng: np.random.Generator) -> str | None:
    u = float(rng.random())
    for name, p in DEFECT_P.items():
        if u < p:
            return name
        u -= p
    return None


def _gripper_knots(starts: Float64Array, durs: Float64Array, widths: tuple[float, float, float], hes: set[str],
                   squeeze: tuple[float, float, float] | None, end_s: float, rng: np.random.Generator
                   ) -> tuple[Float64Array, Float64Array]:
    """Physical gripper width knots: open, close (with a partial pre-closure or a regrasp), hold, release
    (possibly paused), and for ``end_squeeze`` a closure to ``squeeze = (start_s, ramp_s, width_m)`` at the end."""
    w_o, w_c, w_re = widths
    ci, ri = SEGMENTS.index("close"), SEGMENTS.index("release")
    cs, dc, rs, dr = starts[ci], durs[ci], starts[ri], durs[ri]
    knots: list[tuple[float, float]] = [(0.0, w_o), (cs, w_o)]
    if "preclose" in hes:
        w = w_o - rng.uniform(0.25, 0.45) * (w_o - w_c)
        knots += [(cs + 0.3 * dc, w), (cs + 0.55 * dc, w)]
    elif "regrasp" in hes:
        knots += [(cs + 0.3 * dc, w_c), (cs + 0.42 * dc, w_c), (cs + 0.62 * dc, w_c + rng.uniform(0.35, 0.6) * (w_o - w_c))]
    knots += [(cs + dc, w_c), (rs, w_c)]
    if "release_pause" in hes:
        w = w_c + rng.uniform(0.2, 0.35) * (w_re - w_c)
        knots += [(rs + 0.3 * dr, w), (rs + 0.6 * dr, w)]
    knots += [(rs + dr, w_re)]
    if squeeze is not None:
        s0, ramp, w_sq = squeeze
        knots += [(s0, w_re), (s0 + ramp, w_sq)]
        w_re = w_sq
    knots += [(max(end_s, knots[-1][0]) + 1.0, w_re)]
    arr = np.array(knots)
    return arr[:, 0], arr[:, 1]


def plan_trajectory(layout: Layout, obj: str, tgt: str, rng: np.random.Generator, time_scale: float,
                    defect: str | None | bool = True) -> TrajectoryPlan:
    """Sample one demonstration of moving ``obj`` into ``tgt``.

    The draws from ``rng`` come in stages, always in this order: the waypoints, the motion (durations, arcs,
    tremor, gripper widths), the behaviour (defect, hesitations and their sizes), the gripper's knots.

    Args:
        defect: True to draw a recording defect with ``DEFECT_P``; a name from ``DEFECT_P`` or None to force one
            (or none). The draws from ``rng`` are the same either way, so forcing changes only that choice.
    """
    fork = layout.objects[obj]
    rec = layout.objects[tgt]
    _, top = RECEPTACLE_DIMS[rec.kind]
    wp_pos, wp_ypr = _waypoints(np.array([fork.x, FORK_HEIGHT_M, fork.z]), np.array([rec.x, top + 0.035, rec.z]), rng)
    durs, arcs, tremor, widths = _motion(rng, time_scale)
    b = _Behaviour.draw(rng, time_scale, defect)
    pauses, widths, squeeze = _behave(b, durs, widths, time_scale)
    starts = np.concatenate([[0.0], np.cumsum(durs)[:-1]])
    end_s = float(starts[-1] + durs[-1])
    knots_s, knots_m = _gripper_knots(starts, durs, widths, b.hesitations, squeeze, end_s, rng)
    sensor = GripperSensor(noise_m=b.sensor_noise)
    if b.defect == "gripper_flat":
        sensor = GripperSensor(noise_m=b.sensor_noise, gain=b.flat_gain, center_m=0.5 * (widths[0] + widths[1]))
    elif b.defect == "release_lost":
        sensor = GripperSensor(noise_m=b.sensor_noise, stuck_from_s=float(starts[SEGMENTS.index("release")]))
    return TrajectoryPlan(
        seg_names=list(SEGMENTS), seg_start_s=starts, seg_dur_s=durs, wp_pos=wp_pos, wp_ypr=wp_ypr, arcs=arcs,
        tremor=tremor, widths=widths, object_start=(fork.x, fork.z, fork.yaw), target_xz=(rec.x, rec.z),
        target_top_m=top, pauses=pauses, grip_knots_s=knots_s, grip_knots_m=knots_m, sensor=sensor,
        defect=b.defect, hesitations=tuple(n for n in HESITATION_P if n in b.hesitations),
    )


def _waypoints(fork_pt: Float64Array, tgt_pt: Float64Array, rng: np.random.Generator
               ) -> tuple[Float64Array, Float64Array]:
    """(S+1, 3) waypoint positions and (S+1, 3) yaw/pitch/roll of a demonstration that grasps at ``fork_pt`` and
    places at ``tgt_pt`` (world, m): start, pre-grasp, grasp, lift, above the target, place, retreat."""
    start = np.array([rng.normal(0.0, 0.04), rng.uniform(0.36, 0.42), rng.uniform(-0.42, -0.34)])
    yaw_g = _heading(start, fork_pt)
    ypr_start = np.array([0.5 * yaw_g + rng.normal(0, 0.05), np.radians(rng.normal(38, 4)), rng.normal(0, 0.04)])
    ypr_g = np.array([yaw_g + rng.normal(0, 0.05), np.radians(rng.normal(58, 5)), rng.normal(0, 0.05)])
    R_g = rotation_ypr(ypr_g[0], ypr_g[1], ypr_g[2])
    grasp = fork_pt - vecmat(TIP_C, R_g.T)
    fwd_g = np.array([fm.sin(yaw_g), 0.0, fm.cos(yaw_g)])
    pregrasp = grasp + np.array([0.0, rng.normal(0.07, 0.015), 0.0]) - 0.05 * fwd_g
    lift = grasp + np.array([0.0, rng.normal(0.12, 0.02), 0.0])
    ypr_l = np.array([ypr_g[0], np.radians(rng.normal(48, 4)), rng.normal(0, 0.04)])
    yaw_p = _heading(lift, tgt_pt)
    ypr_p = np.array([yaw_p + rng.normal(0, 0.05), np.radians(rng.normal(58, 5)), rng.normal(0, 0.05)])
    R_p = rotation_ypr(ypr_p[0], ypr_p[1], ypr_p[2])
    place = tgt_pt - vecmat(TIP_C, R_p.T)
    fwd_p = np.array([fm.sin(yaw_p), 0.0, fm.cos(yaw_p)])
    above = place + np.array([0.0, rng.normal(0.09, 0.02), 0.0]) - 0.04 * fwd_p
    retreat = place + np.array([0.0, 0.06, 0.0]) - 0.06 * fwd_p
    ypr_a = np.array([ypr_p[0], np.radians(rng.normal(50, 4)), rng.normal(0, 0.04)])
    ypr_r = np.array([ypr_p[0], np.radians(rng.normal(45, 4)), rng.normal(0, 0.04)])

    wp_pos = np.stack([start, start, pregrasp, grasp, grasp, lift, above, place, place, retreat])
    wp_ypr = np.stack([ypr_start, ypr_start, ypr_g, ypr_g, ypr_g, ypr_l, ypr_a, ypr_p, ypr_p, ypr_r])
    wp_ypr[:, 0] = np.unwrap(wp_ypr[:, 0])
    return wp_pos, wp_ypr


def _motion(rng: np.random.Generator, time_scale: float
            ) -> tuple[Float64Array, Float64Array, Float64Array, tuple[float, float, float]]:
    """(S,) segment durations (s), (S, 2) arc amplitudes, (3, 3, 3) tremor and the open, closed and reopened
    gripper widths (m) of a demonstration before its behaviour."""
    durs = np.array([max(rng.normal(*DURATIONS_S[n]), 0.4 * DURATIONS_S[n][0]) for n in SEGMENTS]) * time_scale
    mean_total_s = time_scale * sum(m for m, _ in DURATIONS_S.values())
    durs *= max(1.0, MIN_DURATION_SHARE * mean_total_s / float(durs.sum()))
    arcs = np.zeros((len(SEGMENTS), 2))
    arcs[SEGMENTS.index("approach")] = [rng.normal(0, 0.04), rng.uniform(0.0, 0.04)]
    arcs[SEGMENTS.index("transport")] = [rng.normal(0, 0.05), rng.uniform(0.02, 0.07)]
    tremor = np.stack(
        [rng.uniform(0.0005, 0.0018, (3, 3)), rng.uniform(0.8, 3.5, (3, 3)), rng.uniform(0, 2 * np.pi, (3, 3))], -1
    )
    widths = (rng.uniform(0.065, 0.075), rng.uniform(0.009, 0.014), rng.uniform(0.048, 0.066))
    return durs, arcs, tremor, widths


@dataclass(frozen=True)
class _Behaviour:
    """A demonstration's behaviour: its defect (drawn or forced), its hesitations and the sizes of each, every one
    drawn whatever is chosen, so a forced defect changes nothing else."""

    defect: str | None
    hesitations: set[str]
    pause_draw: Float64Array  # (2, 2): the approach's and the transport's pause (length, position)
    short_steps: float
    flat_gain: float
    squeeze_w: tuple[float, float, float]  # open and closed widths of an end_squeeze episode, its squeezed width
    sensor_noise: float
    partial_w: float
    slow_start_s: float

    @classmethod
    def draw(cls, rng: np.random.Generator, time_scale: float, defect: str | None | bool) -> _Behaviour:
        drawn = _sample_defect(rng)
        chosen = drawn if defect is True else (defect or None)
        if chosen is not None and chosen not in DEFECT_P:
            raise ValueError(f"unknown defect {chosen!r}; use one of {sorted(DEFECT_P)}")
        u = rng.random(len(HESITATION_P))
        hes = {name for name, ui in zip(HESITATION_P, u) if ui < HESITATION_P[name]}
        if "regrasp" in hes:
            hes.discard("preclose")
        if "partial_release" in hes:
            hes.discard("release_pause")
        pause_draw = rng.uniform(0.0, 1.0, (2, 2))
        short_steps = rng.uniform(*SHORT_STEPS)
        flat_gain = rng.uniform(0.06, 0.16)
        squeeze_w = (rng.uniform(0.07, 0.078), rng.uniform(0.027, 0.0295), rng.uniform(0.001, 0.003))
        sensor_noise = rng.uniform(0.0002, 0.0009)
        partial_w = rng.uniform(0.22, 0.33)
        slow_start_s = rng.uniform(0.8, 2.0) * time_scale
        return cls(chosen, hes, pause_draw, short_steps, flat_gain, squeeze_w, sensor_noise, partial_w, slow_start_s)


def _behave(b: _Behaviour, durs: Float64Array, widths: tuple[float, float, float], time_scale: float
            ) -> tuple[Float64Array, tuple[float, float, float], tuple[float, float, float] | None]:
    """Apply behaviour ``b`` to the motion: ``durs`` (S,) is changed in place (pauses, slower segments, a slow
    start, an end squeeze, a short demonstration); returns the (S, 2) pauses, the gripper widths and the end
    squeeze (start s, ramp s, width m; None without one)."""
    hes, chosen = b.hesitations, b.defect
    pauses = np.zeros((len(SEGMENTS), 2))
    for k, (name, seg) in enumerate((("approach_pause", "approach"), ("transport_pause", "transport"))):
        if name in hes:
            i = SEGMENTS.index(seg)
            p = 0.12 + 0.13 * b.pause_draw[k, 0]
            pauses[i] = [(0.3 + 0.3 * b.pause_draw[k, 1]) * (1.0 - p), p]
            durs[i] /= 1.0 - p  # the moving part keeps its pace
    for name, seg, factor in (("preclose", "close", 1.6), ("regrasp", "close", 2.0), ("release_pause", "release", 1.6)):
        if name in hes:
            durs[SEGMENTS.index(seg)] *= factor
    if "slow_start" in hes:
        durs[SEGMENTS.index("hold")] += b.slow_start_s
    if chosen == "end_squeeze":
        widths = (b.squeeze_w[0], b.squeeze_w[1], widths[2])
    if "partial_release" in hes:
        widths = (widths[0], widths[1], widths[1] + b.partial_w * (widths[0] - widths[1]))
    squeeze = None
    if chosen == "end_squeeze":
        # move away, then squeeze shut: closed for the last 15% of the episode, from about 82% on
        ri = SEGMENTS.index("retreat")
        base = float(durs.sum())
        ramp = 0.2 * time_scale
        total = (base + 0.1 * time_scale + ramp) / 0.85
        moving = durs[ri]
        durs[ri] = total - (base - moving)
        pauses[ri] = [moving / durs[ri], 1.0 - moving / durs[ri]]
        squeeze = (base + 0.1 * time_scale, ramp, b.squeeze_w[2])
    if chosen == "short":
        # a quick demonstration: (30 fps * T - ~2.5 first frames) * 0.98 kept / stride 3 = target steps
        durs *= ((b.short_steps * 3.0 / 0.98 + 2.5) / 30.0) / float(durs.sum())
    return pauses, widths, squeeze
