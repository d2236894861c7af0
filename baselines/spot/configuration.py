"""SPOT's configuration: the model (``SpotConfig``), the optimisation (``TrainConfig``) and the presets.

No torch here, so the CLI can validate options and print presets without the ``[spot]`` extra.

Every ablation of the paper is one value: ``head`` (``flow``, ``diffusion``), ``history`` (K in 0, 4, 8, 12),
``backbone`` (a timm name: ``vit_small|base|large_patch14_dinov2``, ``vit_base_patch16_siglip_224``, ...),
``freeze_backbone``, and the prompt ``variant``. Presets:

- ``paper``: the appendix's numbers (DINOv2 ViT-B/14 at 224 px, D = 768, 4-layer 12-head fusion, 6-layer 12-head
  decoder, K = 4, flow head with 10 Euler steps, lr 2e-4, global batch 128, 30 epochs, validation every 2,
  4 loader workers, bf16 where the hardware has it).
- ``cpu``: the same architecture shrunk to train on synthetic-small on a 2-core CPU in about a quarter of an hour
  per seed: DINOv2 ViT-S/14 at 98 px (50 backbone tokens instead of 257: the backbone and every cross-attention
  get ~5x cheaper, and the synthetic video is only 256x144 anyway), D = 192 with 4 heads, 2 fusion layers and
  4 decoder layers (~25x fewer FLOPs per sample than D = 768), history normalised like the actions (a small
  model learns faster from unit-scale inputs), global batch 64 with lr 3e-4 and a 100-step warmup
  (more steps from a small data set), 20 epochs (~1,600 steps on synthetic-small), validation every 5 epochs on
  4 batches, no loader workers (the feature cache makes loading trivial), fp32 (2-core CPUs have no fast bf16).
  Measured on the 2-core machine (1 thread): the one-off cache build ~2 min quiet, ~3.5 min under load
  (5,392 frames, shared by every seed and variant), then ~140 training samples/s, 11-13 min per seed with two
  seeds training side by side.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.prompts import VARIANTS
from spvtp_bench.values import quote

HEADS = ("flow", "diffusion")
DIFFUSION_PREDICTIONS = ("epsilon", "sample")
SCHEDULERS = ("constant", "constant_with_warmup", "linear", "cosine", "cosine_with_restarts", "polynomial")
MIXED_PRECISION = ("auto", "no", "bf16", "fp16")
#: flow-matching constants of the appendix: t ~ Beta(1.5, 1), then t = 0.999 t + 0.001
FLOW_BETA = (1.5, 1.0)
FLOW_T_SCALE, FLOW_T_SHIFT = 0.999, 0.001
#: periods of the sinusoidal time embedding
TIME_MIN_PERIOD, TIME_MAX_PERIOD = 4e-3, 4.0
ACTION_DIM = 10


def _check(cond: bool, what: str, fix: str) -> None:
    if not cond:
        raise ConfigError(what, where="SPOT config", fix=fix)


#: upper bounds that keep a typo (or an edited run.json) from building a model that cannot fit in memory
LIMITS = {"dim": 8192, "fusion_layers": 64, "fusion_heads": 128, "decoder_layers": 64, "decoder_heads": 128,
          "ffn_mult": 16, "horizon": 256, "history": 64, "flow_steps": 10_000, "diffusion_train_steps": 100_000,
          "diffusion_inference_steps": 100_000, "fourier_bands": 32, "backbone_image_size": 2048,
          "global_batch": 1 << 20, "epochs": 1_000_000, "warmup_steps": 1 << 30, "val_every": 1_000_000,
          "val_batches": 1 << 30, "num_workers": 256, "checkpoint_every": 1_000_000,
          "checkpoint_every_steps": 1 << 30, "keep_checkpoints": 1000, "backbone_init_seed": (1 << 63) - 1,
          "backbone_stage": 64, "backbone_frozen_blocks": 1024}


#: the ``timm.create_model`` arguments ``backbone_kwargs`` may set (architecture sizes of a test-sized or smaller
#: backbone), each with its type and bound; anything else (``pretrained``, ``checkpoint_path``,
#: ``pretrained_cfg_overlay``, ``features_only`` ...) is refused: weights come from ``--backbone-weights`` only, and
#: nothing is downloaded
BACKBONE_KWARGS: dict[str, tuple[type, float]] = {"depth": (int, 64), "embed_dim": (int, 4096), "num_heads": (int, 64),
                                                  "mlp_ratio": (float, 16.0), "drop_path_rate": (float, 0.99),
                                                  "drop_rate": (float, 0.99)}


def _check_backbone_kwargs(kwargs: dict[str, Any]) -> None:
    from spvtp_bench.values import quote

    for key, value in kwargs.items():
        _check(isinstance(key, str) and key in BACKBONE_KWARGS,
               f"backbone_kwargs may not set {quote(key, 60)}",
               f"use only {', '.join(BACKBONE_KWARGS)} (weights come from --backbone-weights)")
        kind, top = BACKBONE_KWARGS[key]
        ok = (isinstance(value, int) and not isinstance(value, bool)) if kind is int else (
            isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value))
        _check(ok and 0 <= value <= top, f"backbone_kwargs.{key} must be {'an integer' if kind is int else 'a number'} "
               f"in [0, {top}], got {quote(value, 60)}", f"set backbone_kwargs.{key} within [0, {top}]")


_NOUNS = {bool: "true or false", int: "an integer", float: "a finite number", str: "a string", dict: "a JSON object",
          tuple: "a list of numbers"}


def _check_types(obj: Any) -> None:
    """Every field has its default's type (an int where an int is due, never a bool or a string) and its limit."""
    from spvtp_bench.values import quote

    for f in dataclasses.fields(obj):
        value, default = getattr(obj, f.name), (f.default if f.default is not dataclasses.MISSING else f.default_factory())  # type: ignore[misc]
        kind = type(default)
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        elif kind is tuple:
            ok = isinstance(value, tuple) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        else:
            ok = isinstance(value, kind)
        noun = _NOUNS.get(kind, kind.__name__)
        _check(ok, f"{f.name} must be {noun}, got {quote(value, 60)}",
               f"set {f.name} to {noun} (e.g. {f.name}={json.dumps(default if kind is not tuple else list(default))})")
        if f.name in LIMITS and isinstance(value, int):
            _check(value <= LIMITS[f.name], f"{f.name} = {value} exceeds its limit {LIMITS[f.name]}",
                   f"choose {f.name} <= {LIMITS[f.name]}")


@dataclass(frozen=True)
class SpotConfig:
    """The SPOT architecture (Section 4, Appendix "Model Architecture Details").

    Attributes:
        variant: prompt variant the model is built for; it decides which prompt modules exist.
        backbone: timm model name of the shared visual backbone.
        backbone_kwargs: extra ``timm.create_model`` arguments (e.g. ``{"depth": 2}`` for a test-sized ViT).
        backbone_image_size: side in pixels the backbone sees; frames (harness size S) are resized to it.
        backbone_stage: where a CNN's image tokens come from: -1 the model's final features, k >= 0 the output
            of timm feature stage k (earlier: finer and narrower); ViTs take -1.
        freeze_backbone: frozen (excluded from the optimiser, kept in eval mode, tokens cacheable) or trained.
        backbone_frozen_blocks: with a trained backbone, how many of its first blocks (and the stem) stay frozen:
            0 fine-tunes all of it; batch-norm statistics are never updated.
        dim: policy width D.
        fusion_layers, fusion_heads: the prompt-to-image cross-attention decoder.
        decoder_layers, decoder_heads: the trajectory transformer decoder.
        ffn_mult: feed-forward width as a multiple of D.
        dropout: dropout in both transformer decoders.
        history: K, history actions used (the last K of the harness's history).
        horizon: H, waypoints per chunk.
        head: ``flow`` (flow matching, Euler integration) or ``diffusion`` (DDPM training, DDIM inference).
        flow_steps: Euler steps from t = 1 to t = 0.
        diffusion_prediction: ``epsilon`` or ``sample``.
        diffusion_train_steps, diffusion_inference_steps: DDPM steps and DDIM steps.
        fourier_bands: frequency bands of the coordinate-prompt Fourier features.
        normalize_history: standardise history actions with the action statistics before the history MLP.
        feature_dtype: storage dtype of frozen backbone tokens (the cache's; online tokens are rounded the same).
        backbone_init_seed: seed of a randomly initialised backbone (no weights file): fixed apart from the
            training seed, so every seed shares one backbone and one feature cache.
    """

    variant: str = "vision_bbox_and_bbox"
    backbone: str = "vit_base_patch14_dinov2"
    backbone_kwargs: dict[str, Any] = field(default_factory=dict)
    backbone_image_size: int = 224
    backbone_stage: int = -1
    freeze_backbone: bool = True
    backbone_frozen_blocks: int = 0
    dim: int = 768
    fusion_layers: int = 4
    fusion_heads: int = 12
    decoder_layers: int = 6
    decoder_heads: int = 12
    ffn_mult: int = 4
    dropout: float = 0.0
    history: int = 4
    horizon: int = 16
    head: str = "flow"
    flow_steps: int = 10
    diffusion_prediction: str = "epsilon"
    diffusion_train_steps: int = 100
    diffusion_inference_steps: int = 10
    fourier_bands: int = 10
    normalize_history: bool = False
    feature_dtype: str = "float16"
    backbone_init_seed: int = 0

    def __post_init__(self) -> None:
        _check_types(self)
        _check(self.variant in VARIANTS, f"unknown prompt variant {quote(self.variant, 80)}", f"use one of {', '.join(VARIANTS)}")
        _check(self.head in HEADS, f"unknown head {quote(self.head, 80)}", f"use one of {', '.join(HEADS)}")
        _check(self.diffusion_prediction in DIFFUSION_PREDICTIONS,
               f"unknown diffusion prediction {quote(self.diffusion_prediction, 80)}", "use epsilon or sample")
        for name in ("dim", "fusion_layers", "fusion_heads", "decoder_layers", "decoder_heads", "ffn_mult", "horizon",
                     "flow_steps", "diffusion_train_steps", "diffusion_inference_steps", "fourier_bands",
                     "backbone_image_size"):
            _check(int(getattr(self, name)) >= 1, f"{name} must be >= 1, got {getattr(self, name)}", f"set {name} to a positive value")
        _check(self.history >= 0, f"history must be >= 0, got {self.history}", "use K in 0, 4, 8, 12")
        _check(self.backbone_frozen_blocks >= 0, "backbone_frozen_blocks must be >= 0", "use 0 to train every block")
        _check(self.backbone_stage >= -1, f"backbone_stage must be -1 (final features) or a stage index >= 0, got "
               f"{self.backbone_stage}", "use -1, or e.g. 3 for a CNN's stride-16 stage")
        _check(self.dim % self.fusion_heads == 0 and self.dim % self.decoder_heads == 0,
               f"dim {self.dim} is not divisible by the head counts ({self.fusion_heads}, {self.decoder_heads})",
               "pick heads that divide dim")
        _check(0.0 <= self.dropout < 1.0, f"dropout must be in [0, 1), got {self.dropout}", "use 0.0")
        _check(self.diffusion_inference_steps <= self.diffusion_train_steps,
               "diffusion_inference_steps exceeds diffusion_train_steps", "use fewer DDIM steps")
        _check(self.feature_dtype in ("float16", "float32"), f"unknown feature dtype {quote(self.feature_dtype, 80)}",
               "use float16 or float32")
        _check_backbone_kwargs(self.backbone_kwargs)

    # Which prompt inputs the variant uses (the modules built follow from these).
    @property
    def coordinate_kind(self) -> str:
        """``box``, ``point`` or ``none``: the coordinate prompts of the variant."""
        return VARIANTS[self.variant].coordinate_kind

    @property
    def coordinate_roles(self) -> tuple[bool, bool]:
        """(object, target): which roles carry coordinate tokens."""
        v = VARIANTS[self.variant]
        return (v.object_coordinates, v.target_coordinates) if v.coordinate_kind != "none" else (False, False)

    @property
    def tokens_per_role(self) -> int:
        return {"box": 2, "point": 1, "none": 0}[self.coordinate_kind]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SpotConfig:
        return cls(**_known(cls, d))


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation and bookkeeping (Appendix "Training Details").

    Attributes:
        lr: AdamW learning rate; weight_decay, betas: AdamW's.
        global_batch: samples per optimiser step over all processes (each takes global_batch / processes).
        epochs: passes over the training samples (incomplete last batches are dropped).
        scheduler, warmup_steps: ``diffusers.optimization.get_scheduler`` name and warmup.
        grad_clip: gradient-norm clip.
        val_every: validate every N epochs (and after the last); val_batches: batches per validation (cap).
        num_workers: DataLoader worker processes.
        mixed_precision: ``auto`` (bf16 on a GPU that has it, else fp32), ``no``, ``bf16`` or ``fp16``.
        checkpoint_every: keep a resumable checkpoint every N epochs (and after the last).
        checkpoint_every_steps: also every N optimiser steps (0: off).
        keep_checkpoints: how many of the newest checkpoints to keep.
    """

    lr: float = 2e-4
    weight_decay: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    global_batch: int = 128
    epochs: int = 30
    scheduler: str = "cosine"
    warmup_steps: int = 500
    grad_clip: float = 1.0
    val_every: int = 2
    val_batches: int = 20
    num_workers: int = 4
    mixed_precision: str = "auto"
    checkpoint_every: int = 2
    checkpoint_every_steps: int = 0
    keep_checkpoints: int = 2

    def __post_init__(self) -> None:
        _check_types(self)
        _check(self.lr > 0, f"lr must be > 0, got {self.lr}", "use e.g. 2e-4")
        _check(self.global_batch >= 1 and self.epochs >= 1, "global_batch and epochs must be >= 1", "use positive values")
        _check(self.scheduler in SCHEDULERS, f"unknown scheduler {quote(self.scheduler, 80)}", f"use one of {', '.join(SCHEDULERS)}")
        _check(self.mixed_precision in MIXED_PRECISION, f"unknown mixed precision {quote(self.mixed_precision, 80)}",
               f"use one of {', '.join(MIXED_PRECISION)}")
        _check(self.val_every >= 1 and self.checkpoint_every >= 1 and self.keep_checkpoints >= 1,
               "val_every, checkpoint_every and keep_checkpoints must be >= 1", "use positive values")
        _check(self.num_workers >= 0 and self.warmup_steps >= 0 and self.val_batches >= 1,
               "num_workers and warmup_steps must be >= 0, val_batches >= 1", "fix the value")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["betas"] = list(self.betas)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        d = _known(cls, d)
        if "betas" in d:
            d["betas"] = tuple(d["betas"])
        return cls(**d)


def _known(cls: type, d: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ConfigError(f"unknown {cls.__name__} field(s) {', '.join(unknown)}",
                          fix=f"use one of {', '.join(sorted(names))}")
    return dict(d)


PRESETS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "paper": ({}, {}),
    "cpu": (
        {"backbone": "vit_small_patch14_dinov2", "backbone_image_size": 98, "dim": 192, "fusion_layers": 2,
         "fusion_heads": 4, "decoder_layers": 4, "decoder_heads": 4, "normalize_history": True},
        {"lr": 3e-4, "global_batch": 64, "epochs": 20, "warmup_steps": 100, "val_every": 5, "val_batches": 4,
         "num_workers": 0, "mixed_precision": "no", "checkpoint_every": 2},
    ),
    # ``cpu`` with the pretrained ImageNet EfficientNet-Lite0 (``--backbone-weights efficientnet-lite0``, the
    # default of this preset; extra ``[spot-pretrained]``), frozen, at 160 px with tokens from its stride-16
    # stage (10 x 10 + 1 tokens of 112 channels): fine enough for the outlines drawn on the first frame to
    # survive the resize (see ``spvtp-bench spot probe``); the feature cache makes it as cheap to train as ``cpu``
    "cpu-pretrained": (
        {"backbone": "tf_efficientnet_lite0", "backbone_image_size": 160, "backbone_stage": 3, "dim": 192,
         "fusion_layers": 2, "fusion_heads": 4, "decoder_layers": 4, "decoder_heads": 4, "normalize_history": True},
        {"lr": 3e-4, "global_batch": 64, "epochs": 20, "warmup_steps": 100, "val_every": 5, "val_batches": 4,
         "num_workers": 0, "mixed_precision": "no", "checkpoint_every": 2},
    ),
    # the same encoder fine-tuned on 2 CPU cores (no feature cache: every step runs the backbone forward and
    # backward on 2 x 64 frames): 96 px, the stem and the first 8 of the 11 blocks up to the stride-16 stage
    # frozen, so that stage's 3 blocks (112 channels) train; fewer epochs than ``cpu``
    "cpu-finetune": (
        {"backbone": "tf_efficientnet_lite0", "backbone_image_size": 96, "backbone_stage": 3,
         "freeze_backbone": False, "backbone_frozen_blocks": 8, "dim": 192, "fusion_layers": 2, "fusion_heads": 4,
         "decoder_layers": 4, "decoder_heads": 4, "normalize_history": True},
        {"lr": 3e-4, "global_batch": 64, "epochs": 6, "warmup_steps": 50, "val_every": 2, "val_batches": 4,
         "num_workers": 0, "mixed_precision": "no", "checkpoint_every": 1},
    ),
    # test-sized: a 2-block, 48-wide DINOv2-style ViT at 28 px (4 patches + CLS), D = 32; the real code path in
    # seconds, for the test suite and for trying a pipeline end to end (its numbers mean nothing)
    "tiny": (
        {"backbone": "vit_small_patch14_dinov2", "backbone_kwargs": {"depth": 2, "embed_dim": 48, "num_heads": 2},
         "backbone_image_size": 28, "dim": 32, "fusion_layers": 1, "fusion_heads": 2, "decoder_layers": 2,
         "decoder_heads": 2, "diffusion_train_steps": 20, "diffusion_inference_steps": 5},
        {"lr": 1e-3, "global_batch": 8, "epochs": 1, "warmup_steps": 0, "val_every": 1, "val_batches": 1,
         "num_workers": 0, "mixed_precision": "no", "checkpoint_every": 1},
    ),
}


#: the weights a preset trains with when ``--backbone-weights`` is not given (a packaged name, see backbone.py)
PRESET_WEIGHTS = {"cpu-pretrained": "efficientnet-lite0", "cpu-finetune": "efficientnet-lite0"}


def parse_overrides(pairs: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``key=value`` pairs (values parsed as JSON when they parse, else strings)."""
    out: dict[str, Any] = {}
    for p in pairs:
        key, sep, value = p.partition("=")
        if not sep or not key:
            raise ConfigError(f"setting {quote(p, 80)} is not key=value", fix="write --set head=diffusion")
        try:
            out[key.replace("-", "_")] = json.loads(value)
        except ValueError:
            out[key.replace("-", "_")] = value
    return out


def preset(name: str, variant: str | None = None, overrides: dict[str, Any] | None = None) -> tuple[SpotConfig, TrainConfig]:
    """The model and training configs of a preset, with ``overrides`` (any field of either) applied."""
    if name not in PRESETS:
        import difflib

        close = difflib.get_close_matches(name, list(PRESETS), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"unknown preset {quote(name, 80)}", fix=f"{hint}use one of {', '.join(PRESETS)}")
    model_d, train_d = (dict(x) for x in PRESETS[name])
    if variant is not None:
        model_d["variant"] = variant
    model_names = {f.name for f in dataclasses.fields(SpotConfig)}
    train_names = {f.name for f in dataclasses.fields(TrainConfig)}
    for key, value in (overrides or {}).items():
        if key in model_names:
            model_d[key] = value
        elif key in train_names:
            train_d[key] = value
        else:
            import difflib

            close = difflib.get_close_matches(key, sorted(model_names | train_names), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigError(f"unknown setting {quote(key, 80)}", fix=f"{hint}see `spvtp-bench spot presets`")
    return SpotConfig.from_dict(model_d), TrainConfig.from_dict(train_d)
