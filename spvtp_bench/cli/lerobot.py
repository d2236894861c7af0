"""``spvtp-bench lerobot reference``: LeRobot's round trip on synthetic data, regenerated from the code.

Thin: the command parses its options into ``reference.request.LeRobotRequest``, which checks them and runs the
round trip's plan.
"""

from __future__ import annotations

from typing import Any

import click


@click.group("lerobot")
def command() -> None:
    """LeRobot: the measured round trip (export, lerobot-train, predict, score) on synthetic data."""


@command.command("reference")
@click.option("--scale", type=click.Choice(["tiny", "small", "full"]), default="small", show_default=True)
@click.option("--work", type=click.Path(file_okay=False), default=None,
              help="Scratch folder for data, the export, runs and predictions (finished stages are reused; it may "
                   "be SPOT's `spot reference --work`).")
@click.option("--seeds", default="42,0,1", show_default=True, help="One lerobot-train run per seed.")
@click.option("--steps", default=300, show_default=True, help="lerobot-train steps per run.")
@click.option("--batch-size", default=16, show_default=True)
@click.option("--threads", default=1, show_default=True, help="Torch threads of each lerobot-train (OMP_NUM_THREADS).")
@click.option("--num-workers", default=1, show_default=True, help="lerobot-train's data-loader workers.")
@click.option("--image-size", default=64, show_default=True, help="The export's and the policy's image side.")
@click.option("--resamples", default=10_000, show_default=True, help="Bootstrap resamples of the compares.")
@click.option("--allow-few-episodes", is_flag=True, help="Pass --allow-few-episodes to the compares (tiny scale).")
@click.option("--set", "settings", multiple=True,
              help="A lerobot-train option key=value for every run, replacing the default's (repeatable), e.g. "
                   "--set policy.dim_model=128.")
@click.option("--width", type=int, default=None, help="Video width of the synthetic data (as `synth --width`).")
@click.option("--height", type=int, default=None, help="Video height of the synthetic data (as `synth --height`).")
@click.option("--reference-root", type=click.Path(file_okay=False), default=None,
              help="Where synthetic-<scale>/lerobot/ is written (default: the repository's reference_results/).")
@click.option("--readme", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Also rewrite this README's generated blocks.")
@click.option("--collect-only", is_flag=True, help="Write the reference folder from --work's outputs; run nothing.")
@click.option("--dry-run", is_flag=True, help="Print the commands and exit.")
@click.option("--verify", type=int, default=None, metavar="SEED",
              help="Retrain the committed ACT run of SEED from its commands in --work (an empty folder) and report "
                   "how far it lands from the committed record: bit-identical, within the committed seeds' spread "
                   "(exit 0), or outside it (exit 1).")
def reference_command(**kw: Any) -> None:
    """Export synthetic-SCALE for LeRobot, train ACT with lerobot-train per seed, predict through the harness,
    score and bootstrap against the best simple baseline and SPOT, and write
    reference_results/synthetic-SCALE/lerobot/ with the exact commands (needs the [lerobot] extra)."""
    from ..reference.request import LeRobotRequest

    if not LeRobotRequest(**kw).run(click.echo):
        raise SystemExit(1)
