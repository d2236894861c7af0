"""Sample-construction parameters (the paper's defaults: H=16, K=4, stride 3, 224x224)."""

from __future__ import annotations

import numbers
from dataclasses import asdict, dataclass
from typing import Any

from ..errors import ConfigError
from ..values import quote

RESIZE_MODES = ("squash", "center_crop")

#: field -> (smallest, largest, CLI option, default): the ranges a ``SampleConfig`` accepts. The image side
#: stops at 2048 (a 2048 x 2048 RGB frame is 12 MiB; an episode's cache entry at that size is gigabytes).
LIMITS: dict[str, tuple[int, int, str, int]] = {
    "horizon": (1, 1000, "--horizon", 16),
    "history": (0, 1000, "--history", 4),
    "stride": (1, 1000, "--stride", 3),
    "image_size": (8, 2048, "--image-size", 224),
}


@dataclass(frozen=True)
class SampleConfig:
    """How samples are cut from an episode; every field is range-checked on construction (``LIMITS``).

    Attributes:
        horizon: H, future steps per chunk.
        history: K, past steps in the history window.
        stride: keep every `stride`-th valid frame.
        image_size: S, frames are resized to S x S (8 to 2048).
        resize: ``"squash"`` (whole frame to S x S; normalised prompt coordinates stay valid, the default)
            or ``"center_crop"`` (largest centred square, then resize; prompts stay normalised by the
            source frame and no longer line up with the cropped image).
    """

    horizon: int = 16
    history: int = 4
    stride: int = 3
    image_size: int = 224
    resize: str = "squash"

    def __post_init__(self) -> None:
        # Every range is checked here, before anything is decoded: an image size of 100000 would otherwise
        # surface as a decoder failure that blames the video.
        for name, (lo, hi, option, default) in LIMITS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise ConfigError(f"{name} must be an integer, got {quote(value, 60)}",
                                  fix=f"pass {option} {default}")
            if not lo <= int(value) <= hi:
                raise ConfigError(f"{name} {quote(value, 40)} is out of range [{lo}, {hi}]",
                                  fix=f"pass {option} between {lo} and {hi} (default {default})")
            object.__setattr__(self, name, int(value))  # a numpy integer becomes a plain int (JSON, hashing)
        if self.resize not in RESIZE_MODES:
            raise ConfigError(
                f"unknown resize mode {quote(self.resize, 60)}", fix=f"use one of {', '.join(RESIZE_MODES)}"
            )

    @property
    def min_strided_steps(self) -> int:
        """K + H + 1: the fewest strided steps that give one sample."""
        return self.history + self.horizon + 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
