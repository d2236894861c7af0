"""``spvtp-bench claims (--paper | --results [NAME=]PATH ... [--applicable]) [--claim ID ...] [--format F] [--out FILE]``."""

from __future__ import annotations

import json

import click


@click.command("claims")
@click.option("--paper", is_flag=True, help="Recompute every claim from the paper's own table data.")
@click.option("--results", "results", multiple=True, metavar="[NAME=]PATH",
              help="Results to check the claims on: a score output folder, a folder of predictions, or a compare "
                   "report, named after the table row it stands for (e.g. 'No prompt=eval_none/') or found by its "
                   "prompt variant. Repeatable.")
@click.option("--claim", "ids", multiple=True, metavar="ID", help="Only these claims (repeatable).")
@click.option("--applicable", is_flag=True,
              help="List only the claims these results can check (every verdict but 'inputs missing').")
@click.option("--gt", "gt_dir", type=click.Path(), default=None,
              help="Ground truth for predictions folders, and to count each phase's episodes where a phase summary "
                   "does not record them (default: the bundle registered for the results' protocol, if any).")
@click.option("--resamples", default=10_000, show_default=True, help="Bootstrap resamples for the intervals.")
@click.option("--seed", default=0, show_default=True, help="Bootstrap seed.")
@click.option("--mix-protocols", is_flag=True, help="Allow results from different protocol ids.")
@click.option("--format", "fmt_name", type=click.Choice(["text", "markdown", "json"]), default="text",
              show_default=True)
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="Also write the report to this file.")
def command(paper: bool, results: tuple[str, ...], applicable: bool, ids: tuple[str, ...], gt_dir: str | None,
            resamples: int, seed: int, mix_protocols: bool, fmt_name: str, out: str | None) -> None:
    """The paper's quantitative claims: recomputed from its tables (--paper), or checked on your results.

    OUT must not be (or lie in) a --results path, the bundle or reference_results/, nor lie in a ground-truth
    bundle or a data root; an existing JSON or parquet OUT is replaced only when it is an earlier claims output.
    """
    from ..errors import ConfigError
    from ..io import atomic_write_text
    from ..paths import REFERENCE_ROOT
    from ..reporting.paper import claims as cl
    from ..reporting.paper.results import load_results, split_spec

    if paper == bool(results):
        raise ConfigError("pass exactly one of --paper and --results", fix="e.g. `spvtp-bench claims --paper`")
    if applicable and paper:
        raise ConfigError("--applicable lists the claims your results can check: pass it with --results",
                          fix="drop --applicable, or check --results")
    if out is not None:  # never over an input, in a bundle or a data root, or over a JSON that is no claims output
        cl.check_claims_output(out, [*(split_spec(r)[1] for r in results), gt_dir, REFERENCE_ROOT])
    if paper:
        paper_rows = cl.check_paper(ids or None)
        text = (json.dumps(paper_rows, indent=2) + "\n" if fmt_name == "json" else
                cl.paper_report(paper_rows, markdown=fmt_name == "markdown"))
    else:
        loaded = [load_results(spec, gt_dir=gt_dir) for spec in results]
        rows, notes = cl.check_results(loaded, ids or None, resamples=resamples, seed=seed,
                                       allow_mixed_protocols=mix_protocols, gt_dir=gt_dir)
        text = cl.render_results(rows, notes, fmt_name, only_applicable=applicable)
    click.echo(text, nl=not text.endswith("\n"))
    if out is not None:
        atomic_write_text(out, text if text.endswith("\n") else text + "\n")
        click.echo(f"wrote {out}", err=True)
