"""``spvtp-bench reference``: regenerate the committed reference results and the README blocks quoting them."""

from __future__ import annotations

import click


@click.command("reference")
@click.option("--scale", type=click.Choice(["tiny", "small", "full"]), required=True)
@click.option("--work", required=True, type=click.Path(file_okay=False),
              help="Scratch folder for the data, ground truth and predictions (reused when it already matches).")
@click.option("--width", type=int, default=None, help="Video width for the synthetic data (multiple of 128).")
@click.option("--height", type=int, default=None, help="Video height (even).")
@click.option("--frames", type=click.Choice(["rendered", "blank"]), default="rendered", show_default=True,
              help="blank: gray videos (synth --frames blank); the baselines read no frame, so the results are the "
                   "same, in a fraction of the time (the full scale's committed folder is made so).")
@click.option("--reference-root", type=click.Path(file_okay=False), default=None,
              help="Where synthetic-<scale>/ is written (default: the repository's reference_results/).")
@click.option("--readme", type=click.Path(dir_okay=False), default=None,
              help="Also rewrite this README's generated blocks from the reference JSON.")
@click.option("--readme-only", is_flag=True, help="Only rewrite the README blocks; run nothing.")
def command(scale: str, work: str, width: int | None, height: int | None, frames: str, reference_root: str | None,
            readme: str | None, readme_only: bool) -> None:
    """Regenerate reference_results/synthetic-SCALE/ (baselines, statistics, interventions) from the code."""
    from .. import reference

    root = reference_root or reference.REFERENCE_ROOT
    if not readme_only:
        reference.regenerate(scale, work, reference_root=root, width=width, height=height, echo=click.echo,
                             frames=frames)
    if readme or readme_only:
        names = reference.update_readme(readme or reference.README, reference_root=root)
        click.echo(f"rewrote README blocks: {', '.join(names) or 'none'}")
