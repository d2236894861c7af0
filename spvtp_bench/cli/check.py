"""``spvtp-bench check DATA_ROOT``: quality checks, one problem per line."""

from __future__ import annotations

import json

import click

from ..data.check import check_data_root
from .options import config_from, sample_options


@click.command("check")
@click.argument("data_root", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--deep", is_flag=True, help="Also decode every video in full.")
@sample_options
def command(data_root: str, as_json: bool, deep: bool, **kw: object) -> None:
    """Check an EgoSPT data root; exit 0 only when it is clean."""
    report = check_data_root(data_root, config_from(kw), deep=deep)
    if as_json:
        click.echo(json.dumps(report.to_dict(), indent=2, sort_keys=True))
    else:
        for p in report.problems:
            click.echo(p.line())
        status = "clean" if report.ok else f"{len(report.problems)} problem(s)"
        click.echo(f"{report.n_usable}/{report.n_found} episodes usable; {status}", err=not report.ok)
    if not report.ok:
        raise click.exceptions.Exit(1)
