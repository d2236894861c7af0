"""``spvtp-bench demo``: the main job on the embedded synthetic default."""

from __future__ import annotations

import click

from ..demo import run_demo


@click.command("demo")
@click.option("--out", type=click.Path(file_okay=False), default="spvtp_demo", show_default=True)
@click.option("--scale", type=click.Choice(["tiny", "small", "full"]), default="small", show_default=True)
@click.option("--seed", default=0, show_default=True, help="Synthetic dataset seed.")
@click.option("--write-reference", type=click.Path(file_okay=False), default=None,
              help="Also copy each baseline's summary here (reference_results/synthetic-<scale>).")
def command(out: str, scale: str, seed: int, write_reference: str | None) -> None:
    """Synthesise EgoSPT, freeze its split, build the ground truth, run and score the simple baselines."""
    run_demo(out, scale=scale, seed=seed, reference_dir=write_reference)
