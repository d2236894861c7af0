"""``spvtp-bench compare A B --gt GT_DIR``."""

from __future__ import annotations

import json

import click

from ..reporting.tables import compare_table
from ..stats.compare import compare


@click.command("compare")
@click.argument("a", type=click.Path())
@click.argument("b", type=click.Path())
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground-truth bundle (default: registered one).")
@click.option("--resamples", default=10_000, show_default=True)
@click.option("--seed", default=0, show_default=True, help="Bootstrap seed.")
@click.option("--condition", default=None, help="Condition to compare (default: correct).")
@click.option("--allow-partial", is_flag=True)
@click.option("--json", "as_json", is_flag=True)
def command(a: str, b: str, gt_dir: str | None, resamples: int, seed: int, condition: str | None,
            allow_partial: bool, as_json: bool) -> None:
    """Hierarchical paired bootstrap of A - B over seeds and validation episodes."""
    result = compare(a, b, gt_dir=gt_dir, resamples=resamples, seed=seed, condition=condition,
                     allow_partial=allow_partial)
    click.echo(json.dumps(result, indent=2, sort_keys=True) if as_json else compare_table(result))
