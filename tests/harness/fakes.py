"""Predictors for the harness tests: they record what they see and count their lifecycle calls."""

from __future__ import annotations

import numpy as np

from spvtp_bench.harness.api import SampleBatch


def still(n: int, horizon: int = 16) -> np.ndarray:
    """(n, H, 10) zero-motion chunks with identity rotations and a 4 cm gripper."""
    out = np.zeros((n, horizon, 10), np.float32)
    out[..., 3] = out[..., 7] = 1
    out[..., 9] = 0.04
    return out


class Recorder:
    """Remembers every batch it sees, counts setup/reset, and predicts zero motion."""

    name = "recorder"

    def __init__(self) -> None:
        self.batches: list[SampleBatch] = []
        self.seeds: list[int] = []
        self.contexts: list[object] = []

    def setup(self, context: object) -> None:
        self.contexts.append(context)

    def reset(self, seed: int) -> None:
        self.seeds.append(seed)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        self.batches.append(batch)
        return still(len(batch))


class Exploding(Recorder):
    """Interrupted (KeyboardInterrupt) at its ``after``-th batch."""

    def __init__(self, after: int) -> None:
        super().__init__()
        self.after = after

    def predict(self, batch: SampleBatch) -> np.ndarray:
        if len(self.batches) >= self.after:
            raise KeyboardInterrupt
        return super().predict(batch)


class WantsSource(Recorder):
    wants_source_first_frame = True


class Spoiler(Recorder):
    """Writes ``value`` into channel ``column`` of one sample's chunk: an output ``validate`` refuses."""

    def __init__(self, bad_id: str, column: slice | int, value: float) -> None:
        super().__init__()
        self.bad_id, self.column, self.value = bad_id, column, value

    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = super().predict(batch).astype(np.float64)
        if self.bad_id in batch.sample_ids:
            out[batch.sample_ids.index(self.bad_id), 3, self.column] = self.value
        return out
