"""Options shared by several commands, and ``~`` expansion for every path option."""

from __future__ import annotations

import os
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


class ExpandedPath(click.Path):
    """``click.Path`` that expands a leading ``~`` (as a shell would), also when the value has no shell."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, str):
            value = os.path.expanduser(value)
        elif isinstance(value, os.PathLike):
            value = os.path.expanduser(os.fspath(value))
        return super().convert(value, param, ctx)


def expand_user_paths(command: click.Command) -> None:
    """Make every ``click.Path`` option and argument of ``command`` (and its subcommands) expand ``~``.

    Called once on the root group, so a command added later gets it without doing anything: a quoted
    ``--out "~/runs"``, a default, or an environment value never creates a literal ``~`` folder.
    """
    for p in command.params:
        if isinstance(p.type, click.Path) and not isinstance(p.type, ExpandedPath):
            p.type.__class__ = ExpandedPath  # same fields, one more step in convert
    if isinstance(command, click.Group):
        for sub in command.commands.values():
            expand_user_paths(sub)
