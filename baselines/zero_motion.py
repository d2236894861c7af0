"""Zero motion: hold the current pose and the latest gripper width."""

from __future__ import annotations

from typing import Any

import numpy as np

from spvtp_bench.harness.api import SampleBatch

from .common import hold_chunk


class ZeroMotion:
    """Predicts no motion; the gripper keeps its most recent width (history step t-1)."""

    name = "zero-motion"

    def __init__(self, horizon: int = 16) -> None:
        self.horizon = horizon

    def setup(self, context: Any) -> None:
        """Predict the protocol's horizon (``--horizon`` of the run), not the constructor's default."""
        self.horizon = int(context.config.horizon)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        return hold_chunk(batch.current_gripper_hint_m, self.horizon)
