"""``spvtp-bench leaderboard SUBMISSIONS_DIR [--gt GT_DIR] --out site/``."""

from __future__ import annotations

import click

from ..reporting.leaderboard import DEFAULT_METRIC, build_leaderboard, check_site_out, default_build_time, write_site
from ..scoring import MIN_RESAMPLES


@click.command("leaderboard")
@click.argument("submissions", type=click.Path())
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground-truth bundle (default: registered one).")
@click.option("--out", type=click.Path(file_okay=False), default="site", show_default=True,
              help="Output folder: index.html and leaderboard.json.")
@click.option("--metric", default=DEFAULT_METRIC, show_default=True, help="Primary metric that ranks (e.g. s10_pct).")
@click.option("--resamples", default=10_000, show_default=True, help=f"Bootstrap resamples (at least {MIN_RESAMPLES}).")
@click.option("--seed", default=0, show_default=True, help="Bootstrap seed (an integer >= 0).")
@click.option("--cache-dir", type=click.Path(file_okay=False), default=None,
              help="Scored-submission cache (default $SPVTP_CACHE_DIR/leaderboard).")
@click.option("--no-figures", is_flag=True, help="Leave the figures out of the detail sections.")
@click.option("--no-build-time", is_flag=True,
              help="Leave the build time out of the footer (the page bytes then depend only on the inputs).")
def command(submissions: str, gt_dir: str | None, out: str, metric: str, resamples: int, seed: int,
            cache_dir: str | None, no_figures: bool, no_build_time: bool) -> None:
    """Validate, score and rank every submission folder; write one self-contained page.

    Each sub-folder of SUBMISSIONS is a submission: submission.json (the model card) and its predictions
    files. Invalid submissions are listed on the page with their errors (see `spvtp-bench submit-check`).
    """
    check_site_out(out, submissions)  # before any scoring: not into a bundle, a data root or SUBMISSIONS
    build_time = None if no_build_time else default_build_time()
    board = build_leaderboard(submissions, gt_dir=gt_dir, metric=metric, resamples=resamples, seed=seed,
                              cache_dir=cache_dir, figures=not no_figures,
                              build_time=build_time, progress=click.echo)
    page, data = write_site(board, out)
    n_ok, n_bad = len(board.data["entries"]), len(board.data["invalid"])
    click.echo(f"{n_ok} ranked, {n_bad} not ranked ({board.n_cached} scored variant(s) reused from the cache)")
    click.echo(f"wrote {page} and {data}")
