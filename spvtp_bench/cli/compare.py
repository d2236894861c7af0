"""``spvtp-bench compare A B [--gt GT_DIR]``."""

from __future__ import annotations

import json

import click

from ..analysis.report import compare_with_phases
from ..analysis.tables import compare_groups_table
from ..reporting.text import compare_table
from ..scoring import MIN_EPISODES, MIN_RESAMPLES, check_compare_output, compare


@click.command("compare")
@click.argument("a", type=click.Path())
@click.argument("b", type=click.Path())
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground-truth bundle (default: registered one).")
@click.option("--resamples", default=10_000, show_default=True, help=f"Bootstrap resamples (at least {MIN_RESAMPLES}).")
@click.option("--seed", default=0, show_default=True, help="Bootstrap seed (an integer >= 0).")
@click.option("--condition", default=None, help="A's condition, and B's unless --condition-b (default: correct).")
@click.option("--condition-b", default=None,
              help="B's condition: e.g. `compare P P --condition swap --condition-b correct` for what swap costs.")
@click.option("--allow-partial", is_flag=True, help="Compare on the samples both cover; the coverage is stated.")
@click.option("--allow-few-episodes", is_flag=True,
              help=f"Give a flagged interval over fewer than {MIN_EPISODES} validation episodes instead of refusing.")
@click.option("--common-seeds", is_flag=True,
              help="Where A and B were run at different seeds, compare at the seeds both have (named in a warning) "
                   "instead of refusing them as unpaired.")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="Also save the report as JSON here.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--phases/--no-phases", default=True, show_default=True,
              help="Also bootstrap each five-phase and pick/place group (chunks by endpoint, labels from the ground truth).")
def command(a: str, b: str, gt_dir: str | None, resamples: int, seed: int, condition: str | None,
            condition_b: str | None, allow_partial: bool, allow_few_episodes: bool, out: str | None,
            as_json: bool, phases: bool, common_seeds: bool) -> None:
    """Hierarchical paired bootstrap of A - B over seeds and validation episodes.

    OUT must not be A, B or the bundle (nor lie in their folders, a ground-truth bundle or a data root); an
    existing OUT is replaced only when it is an earlier compare report.
    """
    if out is not None:
        check_compare_output(out, (a, b, gt_dir))  # before the bootstrap
    run = compare_with_phases if phases else compare
    result = run(a, b, gt_dir=gt_dir, resamples=resamples, seed=seed, condition=condition, condition_b=condition_b,
                 allow_partial=allow_partial, allow_few_episodes=allow_few_episodes, out=out, common_seeds=common_seeds)
    click.echo(json.dumps(result, indent=2, sort_keys=True) if as_json else compare_table(result))
    if phases and not as_json:
        click.echo("\n" + compare_groups_table(result))
    if out is not None and not as_json:
        click.echo(f"wrote {out}")
