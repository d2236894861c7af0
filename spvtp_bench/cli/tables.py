"""``spvtp-bench tables [--table LABEL ...] [--paper/--no-paper] [--row NAME=RESULTS ...] --format F [--out DIR]``."""

from __future__ import annotations

import click

from ..reporting.paper.tables import FORMATS, TABLE_LABELS


@click.command("tables")
@click.option("--table", "labels", multiple=True, metavar="LABEL",
              help=f"A table by its LaTeX label (repeatable; default: all). One of: {', '.join(TABLE_LABELS)}.")
@click.option("--paper/--no-paper", default=True, show_default=True,
              help="Include the paper's own rows (reference_results/paper/).")
@click.option("--row", "rows", multiple=True, metavar="NAME=RESULTS",
              help="Add rows from a score output folder, a folder of per-seed predictions (scored here), or a "
                   "`compare --out` report (the bootstrap table). Repeatable.")
@click.option("--reference", type=click.Choice(["tiny", "small", "full"]), default=None,
              help="Add the synthetic reference rows of reference_results/synthetic-SCALE/.")
@click.option("--gt", "gt_dir", type=click.Path(), default=None,
              help="Ground-truth bundle for predictions folders (default: the registered one).")
@click.option("--mix-protocols", is_flag=True, help="Allow rows from different protocol ids in one table.")
@click.option("--format", "fmt_name", type=click.Choice(FORMATS), default="latex", show_default=True)
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Write one file per table here (<label>.tex/.md, <label>[.<part>].csv) instead of printing.")
def command(labels: tuple[str, ...], paper: bool, rows: tuple[str, ...], reference: str | None, gt_dir: str | None,
            mix_protocols: bool, fmt_name: str, out: str | None) -> None:
    """The paper's tables in the paper's layout, with the paper's rows and your model's as new rows.

    Each table says where every row comes from; with --row and no --table, only the tables your results fill.
    """
    from ..reporting.paper.render import check_tables_output, make_tables, render, write_tables
    from ..reporting.paper.results import split_spec

    inputs = [*(split_spec(r)[1] for r in rows), gt_dir]
    if out is not None:  # never into a --row folder or reference_results/, a bundle or a data root: before scoring
        check_tables_output(out, inputs)
    views = make_tables(labels, paper=paper, rows=rows, reference=reference, gt_dir=gt_dir,
                        allow_mixed_protocols=mix_protocols)
    if out is not None:
        for path in write_tables(views, fmt_name, out, inputs):
            click.echo(f"wrote {path}")
        return
    click.echo("\n".join(render(v, fmt_name) for v in views), nl=False)
