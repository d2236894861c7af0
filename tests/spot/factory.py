"""Factories for the SPOT tests (LeRobot-style ``tests/fixtures``): tiny configs and a one-call tiny training run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from spvtp_baselines.spot.configuration import PRESETS, SpotConfig, TrainConfig

#: a 2-block, 48-wide DINOv2-style ViT: the real timm code path at test size (the ``tiny`` preset's backbone)
TINY_VIT: dict[str, Any] = {k: PRESETS["tiny"][0][k] for k in ("backbone", "backbone_kwargs")}
SPOT_MODULES = ("torch", "timm", "accelerate", "diffusers", "safetensors")


def tiny_config(**over: Any) -> SpotConfig:
    """The ``tiny`` preset's model config (28 px backbone input: 4 patches + CLS), with ``over`` applied."""
    return SpotConfig(**{**PRESETS["tiny"][0], **over})


def tiny_train(**over: Any) -> TrainConfig:
    """The ``tiny`` preset's training config, with ``over`` applied."""
    return TrainConfig(**{**PRESETS["tiny"][1], **over})


def train_run(root: Path, manifest: Path, out: Path, weights: Path, features: Path | None,
              cfg: SpotConfig | None = None, tc: TrainConfig | None = None, **job: Any) -> Any:
    """Train a tiny run on CPU without progress bars; returns the ``TrainResult``."""
    from spvtp_baselines.spot.training import TrainJob, train

    return train(TrainJob(str(root), str(manifest), str(out), cfg or tiny_config(), tc or tiny_train(),
                          backbone_weights=str(weights), feature_cache=str(features) if features else None,
                          device="cpu", progress=False, **{"seed": 0, **job}))
