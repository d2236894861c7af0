"""Hand-built episode signals with known phase boundaries and contacts, and synthetic episodes without video."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np


def gripper_profile(M: int = 50, close: tuple[int, int] = (20, 23), release: tuple[int, int] | None = (38, 41),
                    w_open: float = 0.08, w_closed: float = 0.012, w_reopen: float = 0.07) -> np.ndarray:
    """(M,) widths: open, linear closing over ``close`` steps, held, linear reopening over ``release``."""
    t = np.arange(M, dtype=np.float64)
    c0, c1 = close
    g = w_open + (w_closed - w_open) * np.clip((t - c0) / (c1 - c0), 0, 1)
    if release is not None:
        r0, r1 = release
        g = g + (w_reopen - w_closed) * np.clip((t - r0) / (r1 - r0), 0, 1)
    return g


def path_from_increments(inc: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
    """(M, 3) positions moving ``inc[t]`` meters along x from step t to t + 1; heights ``y`` (default 0.3 m)."""
    M = len(inc) + 1
    p = np.zeros((M, 3))
    p[1:, 0] = np.cumsum(inc)
    p[:, 1] = 0.3 if y is None else y
    return p


def five_phase_episode() -> tuple[np.ndarray, np.ndarray]:
    """M = 50: closure 20..23, reopening 38..41; a slow step at 14 and a sharp slow-down at step 31.

    Worked by hand from the rules (see ``test_five_phase.test_worked_example``): b1 = 14, b2 = 21, b3 = 26,
    b4 = 31; closure completion 23, release completion 40, release onset 39.
    """
    inc = np.full(49, 0.02)
    inc[13:15] = 0.002  # slow at step 14
    inc[24:31] = 0.05
    inc[31:] = 0.01  # decelerate at 31
    return gripper_profile(), path_from_increments(inc)


@lru_cache(maxsize=4)
def simulated(scale: str = "small", seed: int = 0) -> list[dict[str, Any]]:
    """Every episode of a synthetic scale as the bundle would hold it (strided, no video), with its truth."""
    from spvtp_bench.synth.generator import SCALES, plan_episodes, simulate_episode

    out = []
    for plan in plan_episodes(scale, seed):
        sim = simulate_episode(plan, seed, SCALES[scale])
        out.append({"key": plan.key, "gripper_m": sim["gripper_widths"][::3],
                    "positions": sim["pose_interp"][::3, :3, 3], "frame_index": sim["valid_indices"][::3],
                    "truth": sim["truth"]})
    return out
