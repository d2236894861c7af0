"""Factories for the SPOT tests (LeRobot-style ``tests/fixtures``): tiny configs and a one-call tiny training run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from spvtp_baselines.spot.configuration import SpotConfig, TrainConfig

#: a 2-block, 48-wide DINOv2-style ViT: the real timm code path at test size
TINY_VIT: dict[str, Any] = {"backbone": "vit_small_patch14_dinov2",
                            "backbone_kwargs": {"depth": 2, "embed_dim": 48, "num_heads": 2}}
SPOT_MODULES = ("torch", "timm", "accelerate", "diffusers", "safetensors")


def tiny_config(**over: Any) -> SpotConfig:
    """A SPOT config with every dimension tiny (28 px backbone input: 4 patches + CLS)."""
    d: dict[str, Any] = {**TINY_VIT, "backbone_image_size": 28, "dim": 32, "fusion_layers": 1, "fusion_heads": 2,
                         "decoder_layers": 2, "decoder_heads": 2, "diffusion_train_steps": 20,
                         "diffusion_inference_steps": 5}
    d.update(over)
    return SpotConfig(**d)


def tiny_train(**over: Any) -> TrainConfig:
    d: dict[str, Any] = {"lr": 1e-3, "global_batch": 8, "epochs": 1, "warmup_steps": 0, "val_every": 1,
                         "val_batches": 1, "num_workers": 0, "mixed_precision": "no", "checkpoint_every": 1}
    d.update(over)
    return TrainConfig(**d)


def train_run(root: Path, manifest: Path, out: Path, weights: Path, features: Path | None,
              cfg: SpotConfig | None = None, tc: TrainConfig | None = None, **job: Any) -> Any:
    """Train a tiny run on CPU without progress bars; returns the ``TrainResult``."""
    from spvtp_baselines.spot.training import TrainJob, train

    return train(TrainJob(str(root), str(manifest), str(out), cfg or tiny_config(), tc or tiny_train(),
                          backbone_weights=str(weights), feature_cache=str(features) if features else None,
                          device="cpu", progress=False, **{"seed": 0, **job}))
