"""One Markdown report of a set of results: every paper table they fill, the claims' verdicts, provenance.

``write_report`` is what ``spvtp-bench report`` runs: ``OUT/report.md`` (tables in Markdown, the claims, the
protocol ids and tool version) and ``OUT/tables/<label>.tex`` (the same tables as LaTeX), all written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import ConfigError
from ..io import atomic_write_json, atomic_write_text, check_output_path, ensure_dir


def write_report(results: Sequence[str], out: str | Path, reference: str | None = None,
                 gt_dir: str | Path | None = None, paper: bool = True, resamples: int = 10_000, seed: int = 0,
                 allow_mixed_protocols: bool = False) -> dict[str, Any]:
    """Write the report of ``results`` (``[NAME=]PATH`` each) into ``out``; returns what was written."""
    from . import claims as cl
    from .paper_tables import TABLE_LABELS, build_table, load_paper_table, render_latex, render_markdown
    from .results import load_results, reference_results

    if not results:
        raise ConfigError("no results to report on", fix="pass --results [NAME=]PATH (repeatable)")
    folder = check_output_path(out, folder=True)
    loaded = [load_results(spec, gt_dir=gt_dir) for spec in results]
    names = [r.name for r in loaded]
    if len(set(names)) != len(names):
        raise ConfigError("two results share a name", fix="name each one: --results NAME=PATH")
    rows, notes = cl.check_results(loaded, resamples=resamples, seed=seed, allow_mixed_protocols=allow_mixed_protocols)
    shown = list(loaded)
    ref_notes: list[str] = []
    if reference is not None:
        ref, ref_notes = reference_results(reference)
        shown = [*ref, *loaded]
    filled, empty = [], []
    for label in TABLE_LABELS:
        view = build_table(load_paper_table(label), paper=paper, results=shown,
                           allow_mixed_protocols=allow_mixed_protocols)
        if any(r.origin in names for p in view.parts for g in p.groups for r in g.rows):
            filled.append(view)
        else:
            empty.append((label, view.notes))
    ensure_dir(folder / "tables")
    written = []
    for v in filled:
        path = folder / "tables" / f"{v.label}.tex"
        atomic_write_text(path, render_latex(v))
        written.append(path)
    pids = sorted({r.protocol_id for r in loaded if r.protocol_id})
    lines = ["# spvtp-bench report", "", f"Written by spvtp-bench {__version__}.", "", "## Results", ""]
    lines += [f"- {r.describe()}" for r in loaded]
    lines += ["", "Protocol ids: " + (", ".join(f"`{p}`" for p in pids) or "none recorded"), ""]
    lines += ["## Tables", "", f"{len(filled)} of the paper's {len(TABLE_LABELS)} tables take rows from these results; "
              "LaTeX versions are in `tables/`.", ""]
    for v in filled:
        lines += [render_markdown(v), ""]
    if empty:
        lines += ["Tables these results cannot fill:", ""]
        for label, why in empty:
            mine = [n for n in why if any(n.startswith(f"{name}:") for name in names)]
            lines.append(f"- `{label}`" + (f": {mine[0]}" if mine else ""))
        lines.append("")
    lines += ["## Claims", "", "Each claim of the paper, checked in its qualitative form on these results "
              "(`spvtp-bench claims --results ...`); intervals are hierarchical paired bootstrap 95% intervals "
              f"({resamples} resamples, seed {seed}).", "", cl.results_report(rows, notes, markdown=True), ""]
    if ref_notes:
        lines += ["## Notes", "", *(f"- {n}" for n in ref_notes), ""]
    report = folder / "report.md"
    atomic_write_text(report, "\n".join(lines).rstrip() + "\n")
    claims_json = folder / "claims.json"
    atomic_write_json(claims_json, {"tool_version": __version__, "protocol_ids": pids, "claims": rows,
                                    "notes": notes})
    return {"report": report, "tables": written, "claims": claims_json,
            "verdicts": {r["id"]: r["verdict"] for r in rows}}
