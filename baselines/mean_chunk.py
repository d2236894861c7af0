"""The training-set mean chunk."""

from __future__ import annotations

import numpy as np

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import PredictorContext, SampleBatch


class MeanChunk:
    """Predicts the mean of every training target chunk (per step and dimension) for every sample."""

    name = "mean-chunk"

    def __init__(self) -> None:
        self.mean: np.ndarray | None = None

    def setup(self, context: PredictorContext) -> None:
        ds = context.train_dataset(frames=False)
        if not ds.episodes:
            raise ConfigError("the training split has no usable episodes", fix="check the manifest and data root")
        chunks = [ds.actions(i)[1].astype(np.float64) for i in range(len(ds.episodes))]
        self.mean = np.concatenate(chunks).mean(axis=0)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        if self.mean is None:
            raise ConfigError("MeanChunk.predict called before setup", fix="run it through spvtp-bench predict")
        return np.broadcast_to(self.mean, (len(batch),) + self.mean.shape).copy()
