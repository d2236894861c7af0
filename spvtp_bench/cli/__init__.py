"""The ``spvtp-bench`` command line: one thin module per command, each calling one library function."""

from __future__ import annotations

import logging
import sys
from typing import Any

import click

from .. import __version__
from ..errors import SpvtpError


class _Group(click.Group):
    """Print user errors as one line and exit non-zero, without a traceback (with it under ``--debug``)."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except SpvtpError as exc:
            if ctx.params.get("debug"):
                import traceback

                click.echo("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)), err=True, nl=False)
            click.echo(f"error: {exc.one_line()}", err=True)
            ctx.exit(exc.exit_code)
        except BrokenPipeError:  # `spvtp-bench score ... | head`: end quietly with the shell's SIGPIPE status
            _silence_stdout()
            ctx.exit(141)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush does not hit the closed pipe again."""
    import os

    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # no real file descriptor (e.g. a test runner's buffer)
        pass


@click.group(cls=_Group)
@click.version_option(__version__, prog_name="spvtp-bench")
@click.option("-v", "--verbose", is_flag=True, help="Log skipped episodes and other details.")
@click.option("--debug", is_flag=True, help="On an error, also print the full traceback (e.g. of a predictor that raised).")
def main(verbose: bool, debug: bool) -> None:
    """Benchmark toolkit for Spatially Prompted Visual Trajectory Prediction (SP-VTP) on EgoSPT."""
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(message)s",
                        stream=sys.stderr)


def _register() -> None:
    from . import cache, check, compare, conformance, demo, gt, predict, score, split, stats, synth, validate

    for mod in (synth, check, split, stats, gt, validate, score, compare, conformance, demo, cache):
        main.add_command(mod.command)
    for cmd in (predict.predict_command, predict.interventions_command, predict.merge_command):
        main.add_command(cmd)
    from . import reference, spot

    main.add_command(reference.command)
    main.add_command(spot.command)
    from . import phases

    main.add_command(phases.command)
    from . import leaderboard, plot, submit_check

    for mod in (submit_check, leaderboard, plot):
        main.add_command(mod.command)
    from . import claims, report, tables

    for mod in (tables, claims, report):
        main.add_command(mod.command)
    from . import export, lerobot

    main.add_command(export.command)
    main.add_command(lerobot.command)
    from . import closed_loop

    main.add_command(closed_loop.command)
    from .options import expand_user_paths

    expand_user_paths(main)  # every path option of every command expands ~


_register()
