"""The ``spvtp-bench`` command line: one thin module per command, each calling one library function."""

from __future__ import annotations

import logging
import sys
from typing import Any

import click

from .. import __version__
from ..errors import SpvtpError


class _Group(click.Group):
    """Print user errors as one line and exit non-zero, without a traceback."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except SpvtpError as exc:
            click.echo(f"error: {exc.one_line()}", err=True)
            ctx.exit(exc.exit_code)


@click.group(cls=_Group)
@click.version_option(__version__, prog_name="spvtp-bench")
@click.option("-v", "--verbose", is_flag=True, help="Log skipped episodes and other details.")
def main(verbose: bool) -> None:
    """Benchmark toolkit for Spatially Prompted Visual Trajectory Prediction (SP-VTP) on EgoSPT."""
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(message)s",
                        stream=sys.stderr)


def _register() -> None:
    from . import check, compare, conformance, demo, gt, predict, score, split, stats, synth, validate

    for mod in (synth, check, split, stats, gt, validate, score, compare, conformance, demo):
        main.add_command(mod.command)
    for cmd in (predict.predict_command, predict.interventions_command, predict.merge_command):
        main.add_command(cmd)


_register()
