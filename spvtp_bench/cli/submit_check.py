"""``spvtp-bench submit-check DIR [--gt GT_DIR]``."""

from __future__ import annotations

import json

import click

from ..reporting.leaderboard import check_folder


@click.command("submit-check")
@click.argument("directory", type=click.Path())
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground-truth bundle (default: registered one).")
@click.option("--cache-dir", type=click.Path(file_okay=False), default=None,
              help="Scored-submission cache shared with `leaderboard` (default $SPVTP_CACHE_DIR/leaderboard).")
@click.option("--json", "as_json", is_flag=True, help="Print the verdict as JSON.")
def command(directory: str, gt_dir: str | None, cache_dir: str | None, as_json: bool) -> None:
    """Run everything the leaderboard runs on one submission folder; print exactly what it would refuse.

    Exit 0 only when the submission would be ranked.
    """
    chk = check_folder(directory, gt_dir=gt_dir, cache_dir=cache_dir)
    if as_json:
        click.echo(json.dumps(chk.to_dict(), indent=2, sort_keys=True))
    else:
        for line in chk.lines():
            click.echo(line)
        for line in chk.summary_lines():
            click.echo(line)
        click.echo("accepted: the leaderboard would rank this submission" if chk.ok else
                   f"refused: {len(chk.issues)} problem(s); the leaderboard would list it as not ranked", err=not chk.ok)
    if not chk.ok:
        raise click.exceptions.Exit(1)
