"""Helpers shared by the baselines."""

from __future__ import annotations

from typing import Any

import numpy as np

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import PredictorContext

IDENTITY_ROT6D = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])


def hold_chunk(gripper_m: np.ndarray, horizon: int) -> np.ndarray:
    """(B, H, 10) chunks that stay at the current pose with the given gripper widths."""
    out = np.zeros((len(gripper_m), horizon, 10))
    out[..., 3:9] = IDENTITY_ROT6D
    out[..., 9] = np.asarray(gripper_m)[:, None]
    return out


def training_histories(context: PredictorContext) -> tuple[list[Any], np.ndarray, np.ndarray]:
    """The training split's episodes, flattened histories (N, K*10) and future chunks (N, H, 10), float64."""
    ds = context.train_dataset(frames=False)
    hist, fut, eps = [], [], []
    for i, ep in enumerate(ds.episodes):
        _, f, h = ds.actions(i)
        hist.append(h.reshape(len(h), -1).astype(np.float64))
        fut.append(f.astype(np.float64))
        eps += [ep] * len(h)
    if not hist:
        raise ConfigError("the training split has no usable episodes", fix="check the manifest and data root")
    return eps, np.concatenate(hist), np.concatenate(fut)


class Standardiser:
    """Per-feature standardisation fitted on training features (std clamped to 1e-6)."""

    def __init__(self, x: np.ndarray) -> None:
        self.mu = x.mean(axis=0)
        self.sd = np.maximum(x.std(axis=0), 1e-6)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.mu) / self.sd
