"""The shared visual backbone: a timm model, weights from a local file only, tokens in (B, N + 1, C).

Nothing here downloads: models are created with ``pretrained=False`` and filled from ``--backbone-weights PATH``
(Meta's DINOv2 checkpoint or timm's, ``.pth``/``.bin``/``.safetensors``); timm's own checkpoint filter of the
model family converts key names and resamples position embeddings to the model's image size. Without a
weights file the backbone is randomly initialised from a fixed seed (``SpotConfig.backbone_init_seed``).

Token 0 of the output is the image-summary token (the CLS token for ViTs; the mean of the tokens for models
without one), followed by the remaining prefix and patch tokens.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from spvtp_bench.errors import ConfigError

from .configuration import SpotConfig


def create_timm_model(cfg: SpotConfig) -> nn.Module:
    """The backbone without classifier, randomly initialised from ``cfg.backbone_init_seed`` (no download)."""
    import timm

    if not timm.is_model(cfg.backbone):
        import difflib

        close = difflib.get_close_matches(cfg.backbone, timm.list_models(), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"timm does not know the backbone {cfg.backbone!r}",
                          fix=f"{hint}use a timm model name such as vit_base_patch14_dinov2")
    kwargs: dict[str, Any] = {"pretrained": False, "num_classes": 0, **cfg.backbone_kwargs}
    kwargs.setdefault("img_size", cfg.backbone_image_size)
    state = torch.random.get_rng_state()
    torch.manual_seed(cfg.backbone_init_seed)
    try:
        try:
            model = timm.create_model(cfg.backbone, **kwargs)
        except TypeError:  # families without an img_size argument
            kwargs.pop("img_size")
            model = timm.create_model(cfg.backbone, **kwargs)
    finally:
        torch.random.set_rng_state(state)
    return model


def read_state_dict(path: str | Path, backbone_name: str = "the backbone") -> dict[str, torch.Tensor]:
    """Tensors of a local checkpoint file (safetensors or a torch pickle of tensors; nested ``model``/``state_dict``)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"weights file for timm model {backbone_name!r} not found", where=str(p),
                          fix="pass an existing local file to --backbone-weights (nothing is downloaded)")
    try:
        if p.suffix == ".safetensors":
            from safetensors.torch import load_file

            sd: Any = load_file(str(p))
        else:
            sd = torch.load(str(p), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ConfigError(f"cannot read the weights for timm model {backbone_name!r} ({type(exc).__name__})", where=str(p),
                          fix="the file is damaged or not a checkpoint; copy it again") from None
    for key in ("model", "state_dict", "teacher"):
        if isinstance(sd, dict) and key in sd and isinstance(sd[key], dict):
            sd = sd[key]
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise ConfigError(f"the weights file holds no state dict of tensors for timm model {backbone_name!r}",
                          where=str(p), fix="pass Meta's or timm's checkpoint file")
    return {k.removeprefix("backbone.").removeprefix("module."): v for k, v in sd.items()}


def load_backbone_weights(model: nn.Module, path: str | Path, backbone_name: str) -> None:
    """Fill ``model`` from a local file, through the timm family's checkpoint filter; one-line errors on mismatch."""
    import sys

    sd = read_state_dict(path, backbone_name)
    filter_fn = getattr(sys.modules.get(type(model).__module__), "checkpoint_filter_fn", None)
    if filter_fn is not None:
        try:
            sd = filter_fn(sd, model)
        except Exception as exc:
            raise ConfigError(f"the weights do not fit timm model {backbone_name!r} ({type(exc).__name__}: {exc})",
                              where=str(path), fix=f"pass a checkpoint of {backbone_name}") from None
    own = model.state_dict()
    sd = {k: v for k, v in sd.items() if k in own or not k.startswith("head")}
    missing = [k for k in own if k not in sd]
    unexpected = [k for k in sd if k not in own]
    wrong = [k for k in own if k in sd and tuple(sd[k].shape) != tuple(own[k].shape)]
    if missing or unexpected or wrong:
        first = (missing or unexpected or wrong)[0]
        kind = "missing" if missing else ("unexpected" if unexpected else "of another shape")
        raise ConfigError(f"the weights do not fit timm model {backbone_name!r}: {len(missing)} missing, "
                          f"{len(unexpected)} unexpected, {len(wrong)} mis-shaped tensors (first {kind}: {first})",
                          where=str(path), fix=f"pass a checkpoint of {backbone_name}")
    model.load_state_dict(sd, strict=True)


def state_sha256(module: nn.Module) -> str:
    """sha256 over the names, shapes and bytes of a module's state: the identity of its weights."""
    h = hashlib.sha256()
    for k, v in sorted(module.state_dict().items()):
        arr = v.detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str(tuple(arr.shape)).encode())
        h.update(arr.view(torch.uint8).numpy().tobytes() if arr.numel() else b"")
    return h.hexdigest()


class Backbone(nn.Module):
    """Frames (B, S, S, 3) uint8 -> tokens (B, N + 1, C) float32, token 0 the image summary.

    Frames are resized to ``backbone_image_size`` (bilinear, antialiased) and normalised with the model's
    pretraining mean and std. A frozen backbone rounds its tokens to ``feature_dtype``, so online tokens equal
    the feature cache's. ``frames_encoded`` counts frames passed through the network (for the benchmarks).
    """

    def __init__(self, cfg: SpotConfig, weights: str | Path | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.model = create_timm_model(cfg)
        if weights is not None:
            load_backbone_weights(self.model, weights, cfg.backbone)
        pcfg = getattr(self.model, "pretrained_cfg", None) or {}
        mean = pcfg.get("mean", (0.485, 0.456, 0.406))
        std = pcfg.get("std", (0.229, 0.224, 0.225))
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.frozen = cfg.freeze_backbone
        if self.frozen:
            self.model.requires_grad_(False)
            self.model.eval()
        self.frames_encoded = 0
        self._dims: tuple[int, int] | None = None

    def train(self, mode: bool = True) -> Backbone:
        super().train(mode)
        if self.frozen:
            self.model.eval()  # a frozen backbone stays in eval mode
        return self

    def preprocess(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, S, S, 3) uint8 -> (B, 3, s, s) float normalised, s = backbone_image_size."""
        x = frames.permute(0, 3, 1, 2).float().div_(255.0)
        s = self.cfg.backbone_image_size
        if x.shape[-1] != s or x.shape[-2] != s:
            x = F.interpolate(x, size=(s, s), mode="bilinear", align_corners=False, antialias=True)
        return (x - self.mean) / self.std

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        self.frames_encoded += int(frames.shape[0])
        x = self.preprocess(frames.to(self.mean.device))
        if self.frozen:
            with torch.no_grad():
                tokens = self._tokens(x)
            return self.round(tokens)
        return self._tokens(x)

    def _tokens(self, x: torch.Tensor) -> torch.Tensor:
        out = self.model.forward_features(x)
        if out.ndim == 4:  # (B, C, h, w) feature maps (SAM-style necks)
            out = out.flatten(2).transpose(1, 2)
        if int(getattr(self.model, "num_prefix_tokens", 0)) == 0:
            out = torch.cat([out.mean(dim=1, keepdim=True), out], dim=1)
        return out.float()

    def round(self, tokens: torch.Tensor) -> torch.Tensor:
        """Tokens as the feature cache stores them (``feature_dtype``), back in float32."""
        return tokens.to(getattr(torch, self.cfg.feature_dtype)).float()

    @property
    def token_shape(self) -> tuple[int, int]:
        """(N + 1, C) of one frame's tokens."""
        if self._dims is None:
            s = self.cfg.backbone_image_size
            with torch.no_grad():
                was = self.model.training
                self.model.eval()
                out = self._tokens(torch.zeros(1, 3, s, s, device=self.mean.device))
                self.model.train(was)
            self._dims = (int(out.shape[1]), int(out.shape[2]))
        return self._dims


def numpy_dtype(name: str) -> Any:
    return np.float16 if name == "float16" else np.float32
