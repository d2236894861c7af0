"""``spvtp-bench score PRED... [--gt GT_DIR] [--out OUT_DIR]``."""

from __future__ import annotations

import click

from ..reporting.tables import intervention_table, score_table
from ..scoring import score


@click.command("score")
@click.argument("predictions", nargs=-1, required=True, type=click.Path())
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground-truth bundle (default: registered one).")
@click.option("--out", type=click.Path(file_okay=False), default="eval_metrics", show_default=True)
@click.option("--allow-partial", is_flag=True, help="Score the covered subset; coverage is stated in every output.")
def command(predictions: tuple[str, ...], gt_dir: str | None, out: str, allow_partial: bool) -> None:
    """Score predictions: every metric of the paper, overall, per scene and per condition."""
    summaries = score(list(predictions), gt_dir=gt_dir, out=out, allow_partial=allow_partial)
    click.echo(score_table(summaries))
    if len(summaries["all"]["conditions"]) > 1:
        click.echo("\nprompt conditions (all samples):")
        click.echo(intervention_table(summaries["all"]))
    click.echo(f"wrote {out}/all/summary.json, per-scene summaries and {out}/per_sample.parquet")
