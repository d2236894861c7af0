"""Nearest-neighbour retrieval by action history *and* prompt positions: the simplest prompt-aware baseline."""

from __future__ import annotations

import numpy as np

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import PredictorContext, SampleBatch

from .common import Standardiser, training_histories


def _centres(prompt: np.ndarray) -> np.ndarray:
    """(B, 2) centres of (B, 4) boxes or (B, 2) points."""
    return (prompt[:, :2] + prompt[:, 2:]) / 2 if prompt.shape[1] == 4 else prompt[:, :2]


class PromptRetrieval:
    """Returns the future chunk of the training sample closest in standardised history plus prompt centres.

    Distance: ``|h - h'|^2 + (w / 0.1)^2 * sum over present roles |c - c'|^2``, with ``h`` the standardised
    flattened history and ``c`` the normalised object/target box centres, so a prompt offset of 0.1 of the image
    counts like ``w`` standard deviations of history. Roles absent from the batch (variant or intervention)
    are left out of the distance; with no coordinate prompt it is history retrieval. Ties go to the lower
    training index.
    """

    name = "prompt-retrieval"

    def __init__(self, weight: float = 3.0) -> None:
        self.weight = float(weight)
        self.keys: np.ndarray | None = None

    def setup(self, context: PredictorContext) -> None:
        eps, hist, self.values = training_histories(context)
        self.standardise = Standardiser(hist)
        self.keys = self.standardise(hist)
        centres = {}
        for ep in eps:
            if ep.key not in centres:
                o, t = ep.annotation.normalised()
                centres[ep.key] = [(o[0] + o[2]) / 2, (o[1] + o[3]) / 2, (t[0] + t[2]) / 2, (t[1] + t[3]) / 2]
        self.centres = np.array([centres[ep.key] for ep in eps]) * (self.weight / 0.1)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        if self.keys is None:
            raise ConfigError("PromptRetrieval.predict called before setup", fix="run it through spvtp-bench predict")
        q = self.standardise(batch.history.reshape(len(batch), -1))
        d = (self.keys**2).sum(1)[None, :] - 2.0 * q @ self.keys.T
        if batch.prompt_object.shape[1]:
            for j, prompt in enumerate((batch.prompt_object, batch.prompt_target)):
                m = batch.prompt_mask[:, j].astype(np.float64)[:, None]
                c = _centres(prompt.astype(np.float64)) * (self.weight / 0.1)
                k = self.centres[:, 2 * j : 2 * j + 2]
                d = d + m * ((k**2).sum(1)[None, :] - 2.0 * c @ k.T)
        return self.values[np.argmin(d, axis=1)]
