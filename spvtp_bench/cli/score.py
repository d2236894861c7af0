"""``spvtp-bench score PRED... [--gt GT_DIR] [--out OUT_DIR]``."""

from __future__ import annotations

import click

from ..analysis.report import score_with_phases
from ..analysis.tables import phase_table, pick_place_table
from ..reporting.text import intervention_table, score_head, score_table


@click.command("score")
@click.argument("predictions", nargs=-1, required=True, type=click.Path())
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground-truth bundle (default: registered one).")
@click.option("--out", type=click.Path(file_okay=False), default="eval_metrics", show_default=True,
              help="Output folder (never read back as predictions, also when it is the predictions folder).")
@click.option("--allow-partial", is_flag=True, help="Score the covered subset; coverage is stated in every output.")
@click.option("--episode-balanced", is_flag=True,
              help="Every metric as the mean over episodes of per-episode means (default: every sample weighs one).")
@click.option("--phases/--no-phases", default=True, show_default=True,
              help="Also the five-phase, pick/place and horizon-curve groups (OUT/phases, OUT/pick_place, "
                   "OUT/<scope>/horizon.csv), labelled from the ground truth.")
def command(predictions: tuple[str, ...], gt_dir: str | None, out: str, allow_partial: bool, episode_balanced: bool,
            phases: bool) -> None:
    """Score predictions: every metric of the paper, overall, per scene and per condition.

    Values shown as a±b are the mean and the sample standard deviation (ddof 1) over seeds.
    """
    result, report = score_with_phases(list(predictions), gt_dir=gt_dir, out=out, allow_partial=allow_partial,
                                       episode_balanced=episode_balanced, phases=phases)
    summaries = result.summaries
    for note in result.predictions.notes:  # e.g. identical rows in two files, counted once
        click.echo(f"note: {note}")
    if len(summaries["all"]["conditions"]) > 1:  # interventions: the short table first, the long one below
        click.echo(score_head(summaries))
        click.echo("\nprompt conditions (all samples):")
        click.echo(intervention_table(summaries["all"]))
        click.echo("\nevery condition and scope:")
        click.echo(score_table(summaries, head=False))
    else:
        click.echo(score_table(summaries))
    if report is not None:
        click.echo("\n" + phase_table(report["five_phase"]))
        click.echo("\n" + pick_place_table(report["pick_place"]))
        click.echo("\n" + pick_place_table(report["pick_place"], "high_confidence"))
    click.echo(f"wrote {out}/all/summary.json, per-scene summaries and {out}/per_sample.parquet"
               + (f"; {out}/phases/, {out}/pick_place/ and {out}/<scope>/horizon.csv" if report is not None else ""))
