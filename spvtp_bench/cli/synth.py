"""``spvtp-bench synth OUT``: write a synthetic EgoSPT root."""

from __future__ import annotations

import os

import click

from ..io import check_output_path
from ..synth import SCALES, generate, plan_episodes
from ..synth.generator import FRAMES


@click.command("synth")
@click.argument("out", type=click.Path(file_okay=False))
@click.option("--scale", type=click.Choice(list(SCALES)), default="tiny", show_default=True)
@click.option("--seed", default=0, show_default=True, help="Dataset seed; same seed, same bytes.")
@click.option("--width", type=int, default=None, help="Override the scale's video width: a multiple of 128 (other widths make x264's bytes "
              "irreproducible), e.g. 128, 256, 1024.")
@click.option("--height", type=int, default=None, help="Override the scale's video height (even).")
@click.option("--force", is_flag=True, help="Replace OUT if it exists.")
@click.option("--workers", type=int, default=None, help="Render processes (default: the CPU count); same bytes.")
@click.option("--frames", type=click.Choice(FRAMES), default="rendered", show_default=True,
              help="blank: uniform gray videos, every other file the same (the same ground truth and protocol id), "
                   "for pose-only work; many times faster.")
def command(out: str, scale: str, seed: int, width: int | None, height: int | None, force: bool,
            workers: int | None, frames: str) -> None:
    """Generate a synthetic EgoSPT dataset in the real processed layout."""
    from tqdm import tqdm

    check_output_path(out, folder=True)  # an unwritable OUT fails before rendering
    n = len(plan_episodes(scale, seed))
    with tqdm(total=n, desc=f"synth {scale}", unit="ep") as bar:
        generate(out, scale=scale, seed=seed, force=force, width=width, height=height,
                 progress=lambda i, _n: bar.update(1), workers=workers or os.cpu_count() or 1, frames=frames)
    click.echo(f"wrote {n} episodes to {out}")
