"""``spvtp-bench validate PRED... --gt GT_DIR``."""

from __future__ import annotations

import json

import click

from ..scoring import expand_paths, resolve_gt
from ..submission import validate_predictions


@click.command("validate")
@click.argument("predictions", nargs=-1, required=True, type=click.Path())
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground-truth bundle (default: registered one).")
@click.option("--allow-partial", is_flag=True, help="Accept predictions for a subset of the samples.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def command(predictions: tuple[str, ...], gt_dir: str | None, allow_partial: bool, as_json: bool) -> None:
    """Check predictions against the contract; exit 0 only when clean."""
    files = expand_paths(list(predictions))
    gt = resolve_gt(list(files), gt_dir)
    report = validate_predictions(list(files), gt, allow_partial=allow_partial)
    if as_json:
        click.echo(json.dumps(report.to_dict(), indent=2, sort_keys=True))
    else:
        for issue in report.issues:
            click.echo(issue.line())
        for note in report.notes:
            click.echo(f"note: {note}")
        for label, c in report.coverage.items():
            click.echo(f"{label}: {c['n_scored']}/{c['n_total']} samples ({100 * c['fraction']:.1f}%)")
        if report.predictions is not None:
            p = report.predictions
            click.echo(f"model {p.model}, variant {p.variant or '(not recorded)'}")
        click.echo("valid" if report.ok else f"{len(report.issues)} problem(s)", err=not report.ok)
    if not report.ok:
        raise click.exceptions.Exit(1)
