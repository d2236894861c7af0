"""``spvtp-bench report --results [NAME=]PATH ... --out DIR``."""

from __future__ import annotations

import click


@click.command("report")
@click.option("--results", "results", multiple=True, required=True, metavar="[NAME=]PATH",
              help="A score output folder, a folder of predictions, or a compare report; name it after the paper's "
                   "row it stands for (e.g. 'No prompt=eval_none/') or let its prompt variant place it. Repeatable.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Folder for report.md and tables/.")
@click.option("--reference", type=click.Choice(["tiny", "small", "full"]), default=None,
              help="Also show the synthetic reference rows of this scale in the tables.")
@click.option("--no-paper", is_flag=True, help="Leave the paper's own rows out of the tables.")
@click.option("--gt", "gt_dir", type=click.Path(), default=None, help="Ground truth for predictions folders.")
@click.option("--resamples", default=10_000, show_default=True, help="Bootstrap resamples for the claims.")
@click.option("--seed", default=0, show_default=True, help="Bootstrap seed.")
@click.option("--mix-protocols", is_flag=True, help="Allow results from different protocol ids.")
def command(results: tuple[str, ...], out: str, reference: str | None, no_paper: bool, gt_dir: str | None,
            resamples: int, seed: int, mix_protocols: bool) -> None:
    """One Markdown report: every paper table your results fit, the claims' verdicts, protocol ids, and the
    horizon figure (with matplotlib, the [plots] extra; the report says when it is left out)."""
    from ..reporting.paper.report import write_report

    done = write_report(list(results), out, reference=reference, gt_dir=gt_dir, paper=not no_paper,
                        resamples=resamples, seed=seed, allow_mixed_protocols=mix_protocols)
    counts: dict[str, int] = {}
    for v in done["verdicts"].values():
        counts[v] = counts.get(v, 0) + 1
    figures = [p for p in done["figures"] if p.suffix == ".png"]
    click.echo(f"wrote {done['report']}, {len(done['tables'])} LaTeX tables in {out}/tables, "
               f"{len(figures)} figure{'' if len(figures) == 1 else 's'} in {out}/figures and {done['claims']}")
    for note in done["figure_notes"]:
        click.echo(note)
    click.echo("claims: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1])))
