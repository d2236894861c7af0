"""Nearest-neighbour retrieval of a training chunk by action history."""

from __future__ import annotations

import numpy as np

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import PredictorContext, SampleBatch


class NearestNeighbour:
    """Returns the future chunk of the training sample whose history is closest (Euclidean, after per-
    feature standardisation); ties go to the lower training index, so results are deterministic."""

    name = "nearest-neighbour"

    def __init__(self) -> None:
        self.keys: np.ndarray | None = None
        self.values: np.ndarray | None = None

    def setup(self, context: PredictorContext) -> None:
        ds = context.train_dataset()
        hist, fut = [], []
        for i in range(len(ds.episodes)):
            _, f, h = ds.actions(i)
            hist.append(h.reshape(len(h), -1).astype(np.float64))
            fut.append(f.astype(np.float64))
        if not hist:
            raise ConfigError("the training split has no usable episodes", fix="check the manifest and data root")
        keys = np.concatenate(hist)
        self.mu = keys.mean(axis=0)
        self.sd = np.maximum(keys.std(axis=0), 1e-6)
        self.keys = (keys - self.mu) / self.sd
        self.key_sq = (self.keys**2).sum(axis=1)
        self.values = np.concatenate(fut)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        if self.keys is None or self.values is None:
            raise ConfigError("NearestNeighbour.predict called before setup", fix="run it through spvtp-bench predict")
        q = (batch.history.reshape(len(batch), -1).astype(np.float64) - self.mu) / self.sd
        d = self.key_sq[None, :] - 2.0 * q @ self.keys.T  # |q|^2 is constant per row
        return self.values[np.argmin(d, axis=1)]
