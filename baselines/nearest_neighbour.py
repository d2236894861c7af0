"""Nearest-neighbour retrieval of a training chunk by action history."""

from __future__ import annotations

import numpy as np

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import PredictorContext, SampleBatch

from .common import Standardiser, training_histories


class NearestNeighbour:
    """Returns the future chunk of the training sample whose history is closest (Euclidean, after per-
    feature standardisation); ties go to the lower training index, so results are deterministic."""

    name = "nearest-neighbour"

    def __init__(self) -> None:
        self.keys: np.ndarray | None = None

    def setup(self, context: PredictorContext) -> None:
        _, hist, self.values = training_histories(context)
        self.standardise = Standardiser(hist)
        self.keys = self.standardise(hist)
        self.key_sq = (self.keys**2).sum(axis=1)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        if self.keys is None:
            raise ConfigError("NearestNeighbour.predict called before setup", fix="run it through spvtp-bench predict")
        q = self.standardise(batch.history.reshape(len(batch), -1))
        d = self.key_sq[None, :] - 2.0 * q @ self.keys.T  # |q|^2 is constant per row
        return self.values[np.argmin(d, axis=1)]
