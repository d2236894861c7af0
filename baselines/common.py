"""Helpers shared by the baselines."""

from __future__ import annotations

import numpy as np

IDENTITY_ROT6D = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])


def hold_chunk(gripper_m: np.ndarray, horizon: int) -> np.ndarray:
    """(B, H, 10) chunks that stay at the current pose with the given gripper widths."""
    out = np.zeros((len(gripper_m), horizon, 10))
    out[..., 3:9] = IDENTITY_ROT6D
    out[..., 9] = np.asarray(gripper_m)[:, None]
    return out
