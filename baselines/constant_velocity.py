"""Constant velocity: repeat the last observed step's rigid motion for H steps."""

from __future__ import annotations

from typing import Any

import numpy as np

from spvtp_bench.geometry import pose_from_action, rot6d_from_matrix, se3_inverse
from spvtp_bench.harness.api import SampleBatch

from .common import hold_chunk


class ConstantVelocity:
    """From ``A = T_t^{-1} T_{t-1}`` (the last history entry), one step is ``D = A^{-1}``; the chunk is
    ``D, D^2, ..., D^H`` (a constant body-frame twist). The gripper keeps its latest width."""

    name = "constant-velocity"

    def __init__(self, horizon: int = 16) -> None:
        self.horizon = horizon

    def setup(self, context: Any) -> None:
        """Predict the protocol's horizon (``--horizon`` of the run), not the constructor's default."""
        self.horizon = int(context.config.horizon)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        g = batch.current_gripper_hint_m
        if batch.history.shape[1] == 0:
            return hold_chunk(g, self.horizon)
        last = batch.history[:, -1].astype(np.float64)
        D = se3_inverse(pose_from_action(last))
        out = np.empty((len(batch), self.horizon, 10))
        P = np.tile(np.eye(4), (len(batch), 1, 1))
        for h in range(self.horizon):
            P = P @ D
            out[:, h, :3] = P[:, :3, 3]
            out[:, h, 3:9] = rot6d_from_matrix(P[:, :3, :3])
        out[..., 9] = g[:, None]
        return out
