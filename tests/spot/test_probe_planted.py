"""The prompt-readability probe: R^2 per output column against the textbook formula, and each R^2 of a probe row
under the role it measures (an encoder whose tokens carry the object's centre and not the target's)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

for _m in ("torch", "timm", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from spvtp_baselines.spot import probe  # noqa: E402

from spvtp_bench.protocol import load_manifest  # noqa: E402
from tests.spot.factory import tiny_config  # noqa: E402


def _reference_r2(y: np.ndarray, pred: np.ndarray) -> list[float]:
    """One column at a time: 1 - sum (y - pred)^2 / sum (y - mean of that column)^2."""
    out = []
    for j in range(y.shape[1]):
        col, p = y[:, j], pred[:, j]
        out.append(1.0 - float(np.sum((col - p) ** 2)) / float(np.sum((col - col.mean()) ** 2)))
    return out


def test_r2_centres_each_column_on_its_own_mean() -> None:
    rng = np.random.default_rng(4)
    y = rng.normal(size=(60, 4)) * [1.0, 0.5, 2.0, 1.0] + [0.0, 10.0, -100.0, 0.3]
    pred = y + rng.normal(0, 0.4, y.shape)
    np.testing.assert_allclose(probe.r2(y, pred), _reference_r2(y, pred), rtol=1e-12)
    shifted = y.mean(0) + 0 * y  # predicting each column's mean scores 0 in every column, whatever the means
    np.testing.assert_allclose(probe.r2(y, shifted), np.zeros(4), atol=1e-12)


# ---- the roles of a probe row -----------------------------------------------------------------------------


def _fake_first_frames(data_root: str, manifest: Any, split: str, variant: str, sc: Any,
                       frame_cache_dir: str | None) -> tuple[np.ndarray, np.ndarray]:
    """(E, 4, 4, 3) frames whose pixel (0, 0) holds the object centre (x, y) in its first two channels and whose
    other pixels are noise; (E, 4) centres, the target's drawn independently of the frame."""
    rng = np.random.default_rng({"train": 1, "val": 2}[split])
    n = {"train": 60, "val": 30}[split]
    frames = rng.integers(0, 256, (n, 4, 4, 3), dtype=np.uint8)
    obj = rng.integers(20, 236, (n, 2))
    frames[:, 0, 0, :2] = obj
    centres = np.concatenate([obj / 255.0, rng.uniform(0.1, 0.9, (n, 2))], axis=1)
    return frames, centres


class _PixelEncoder(torch.nn.Module):
    """Tokens (B, 3, 4) read off the frame: every token holds the object centre of pixel (0, 0) and two noise
    pixels, so a linear probe finds the object (R^2 near 1) and cannot find the target (R^2 near 0 or below)."""

    token_shape = (3, 4)

    def __init__(self, cfg: Any, weights: Any = None) -> None:
        super().__init__()
        self.model = torch.nn.Linear(1, 1)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        x = frames.double() / 255.0
        toks = [torch.stack([x[:, 0, 0, 0], x[:, 0, 0, 1], x[:, 1 + t, 2, 0], x[:, 2, 1 + t, 1]], dim=-1)
                for t in range(3)]
        return torch.stack(toks, dim=1).float()


def test_each_r2_of_a_row_is_its_roles(monkeypatch: pytest.MonkeyPatch, tiny_root: Path,
                                       tiny_manifest_path: Path) -> None:
    from spvtp_baselines.spot import backbone

    monkeypatch.setattr(probe, "_first_frames", _fake_first_frames)
    monkeypatch.setattr(backbone, "Backbone", _PixelEncoder)
    res = probe.run_probe(str(tiny_root), load_manifest(tiny_manifest_path), tiny_config(), None,
                          variants=("vision_bbox",))
    (row,) = res["rows"]
    assert (row["n_train"], row["n_val"]) == (60, 30) and row["boxes_drawn"]
    assert row["pooled_r2_object"] > 0.95 and row["tokens_r2_object"] > 0.95
    assert row["pooled_r2_target"] < 0.3 and row["tokens_r2_target"] < 0.3
