"""Sample-construction parameters (the paper's defaults: H=16, K=4, stride 3, 224x224)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from ..errors import ConfigError

RESIZE_MODES = ("squash", "center_crop")


@dataclass(frozen=True)
class SampleConfig:
    """How samples are cut from an episode.

    Attributes:
        horizon: H, future steps per chunk.
        history: K, past steps in the history window.
        stride: keep every `stride`-th valid frame.
        image_size: S, frames are resized to S x S.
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
        if self.horizon < 1:
            raise ConfigError(f"horizon must be >= 1, got {self.horizon}", fix="pass --horizon 16")
        if self.history < 0:
            raise ConfigError(f"history must be >= 0, got {self.history}", fix="pass --history 4")
        if self.stride < 1:
            raise ConfigError(f"stride must be >= 1, got {self.stride}", fix="pass --stride 3")
        if self.image_size < 8:
            raise ConfigError(f"image size must be >= 8, got {self.image_size}", fix="pass --image-size 224")
        if self.resize not in RESIZE_MODES:
            raise ConfigError(
                f"unknown resize mode {self.resize!r}", fix=f"use one of {', '.join(RESIZE_MODES)}"
            )

    @property
    def min_strided_steps(self) -> int:
        """K + H + 1: the fewest strided steps that give one sample."""
        return self.history + self.horizon + 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
