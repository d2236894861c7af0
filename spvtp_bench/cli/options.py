"""Options shared by several commands."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from ..data.config import RESIZE_MODES, SampleConfig


def sample_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--horizon/--history/--stride/--image-size/--resize."""
    for opt in reversed([
        click.option("--horizon", default=16, show_default=True, help="H, future steps per chunk."),
        click.option("--history", default=4, show_default=True, help="K, history steps."),
        click.option("--stride", default=3, show_default=True, help="Stride over valid frames."),
        click.option("--image-size", default=224, show_default=True, help="Model frame side S."),
        click.option("--resize", type=click.Choice(RESIZE_MODES), default="squash", show_default=True,
                     help="How frames become S x S."),
    ]):
        f = opt(f)
    return f


def config_from(kw: dict[str, Any]) -> SampleConfig:
    """The sample options of a command's keyword arguments."""
    return SampleConfig(horizon=kw["horizon"], history=kw["history"], stride=kw["stride"],
                        image_size=kw["image_size"], resize=kw["resize"])
