"""One Markdown report of a set of results: every paper table they fill, the claims' verdicts, provenance.

``write_report`` is what ``spvtp-bench report`` runs: ``OUT/report.md`` (tables in Markdown, the claims, the
protocol ids and tool version), ``OUT/tables/<label>.tex`` (the same tables as LaTeX) and, with matplotlib (the
``[plots]`` extra), ``OUT/figures/horizon.png/.pdf`` (the error against future step h of every score output that
has ``all/horizon.csv``); all written atomically. The report says when figures are left out, and why.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ... import __version__
from ...errors import ConfigError, OutputError
from ...io import atomic_write_json, atomic_write_text, check_output_path, ensure_dir, refuse_protected_output

if TYPE_CHECKING:
    from .results import Results

#: what the report says when it draws no figure because matplotlib is missing
NO_MATPLOTLIB = ('figures left out: matplotlib is not installed (install the plots extra: '
                 'pip install "spvtp-bench[plots]")')


def horizon_curve(path: Path, condition: str = "correct") -> Any:
    """(H, 3) mean Pos.L2 cm, Rot.geo deg, Grip.L1 mm at each future step, from ``score``'s ``horizon.csv``
    (group ``all``, stat ``mean``), or None when the file has no such rows or an impossible value."""
    import csv

    import numpy as np

    from ...analysis.phase_scoring import HORIZON_METRICS

    rows = []
    try:
        with path.open(encoding="utf-8", newline="") as f:
            for r in csv.DictReader(f):
                if r.get("condition") == condition and r.get("group") == "all" and r.get("stat") == "mean":
                    rows.append((int(r["h"]), [float(r[m]) if r[m] not in ("", None) else np.nan
                                               for m in HORIZON_METRICS]))
    except (OSError, UnicodeDecodeError, KeyError, ValueError, csv.Error):
        return None
    if not rows:
        return None
    rows.sort()
    arr = np.array([v for _, v in rows], dtype=np.float64)
    if [h for h, _ in rows] != list(range(1, len(rows) + 1)) or np.any(np.isinf(arr)) or np.any(arr < 0):
        return None
    return arr


def write_figures(results: Sequence[Results], folder: Path) -> tuple[list[Path], list[str]]:
    """``FOLDER/horizon.png`` and ``.pdf`` from the results' horizon curves; returns the files and what was left
    out (and why), one line each."""
    from .. import figures as plots

    with_curves = [r for r in results if r.horizon is not None]
    if not with_curves:
        return [], ["no figures: none of the results has all/horizon.csv (written by `spvtp-bench score` with "
                    "its default --phases)"]
    if not plots.available():
        return [], [NO_MATPLOTLIB]
    curves, notes = {}, []
    for r in with_curves:
        assert r.horizon is not None
        c = horizon_curve(r.horizon)
        if c is None:
            notes.append(f"{r.name}: left out of the horizon figure (no correct-prompt mean rows in its horizon.csv)")
        else:
            curves[r.name] = c
    if not curves:
        return [], notes
    fig = plots.horizon_figure(curves)
    try:
        return plots.save_figure(fig, folder, "horizon"), notes
    finally:
        plots.close(fig)


def write_report(results: Sequence[str], out: str | Path, reference: str | None = None,
                 gt_dir: str | Path | None = None, paper: bool = True, resamples: int = 10_000, seed: int = 0,
                 allow_mixed_protocols: bool = False) -> dict[str, Any]:
    """Write the report of ``results`` (``[NAME=]PATH`` each) into ``out``; returns what was written."""
    from . import claims as cl
    from .render import build_table, render_latex, render_markdown
    from .results import ReferenceRows, load_results, split_spec
    from .tables import TABLE_LABELS, load_paper_table, md_escape

    if not results:
        raise ConfigError("no results to report on", fix="pass --results [NAME=]PATH (repeatable)")
    from ...io import refuse_output_over_inputs
    from ...paths import REFERENCE_ROOT

    # never into (or over) what it reads: a --results path, the bundle, reference_results/
    refuse_protected_output(out, "report")
    refuse_output_over_inputs(out, [*(split_spec(r)[1] for r in results), gt_dir, REFERENCE_ROOT], "report")
    folder = check_output_path(out, folder=True)
    previous = folder / "claims.json"
    if previous.exists():
        try:
            ours = cl.is_claims_output(json.loads(previous.read_text(encoding="utf-8")))
        except (OSError, ValueError):
            ours = False
        if not ours:
            raise OutputError("refusing to overwrite claims.json: it is not the claims file of an earlier report",
                              where=str(previous),
                              fix="choose another --out folder (a new one, or an earlier report's)")
    loaded = [load_results(spec, gt_dir=gt_dir) for spec in results]
    names = [r.name for r in loaded]
    if len(set(names)) != len(names):
        raise ConfigError("two results share a name", fix="name each one: --results NAME=PATH")
    rows, notes = cl.check_results(loaded, resamples=resamples, seed=seed, allow_mixed_protocols=allow_mixed_protocols,
                                   gt_dir=gt_dir)
    refs = ReferenceRows(reference) if reference is not None else None
    ref_notes: list[str] = []  # those of the tables shown
    filled, empty = [], []
    for label in TABLE_LABELS:  # each table with the reference rows it takes (the encoder table: one per encoder)
        ref, notes_of_table = refs(label) if refs is not None else ([], [])
        view = build_table(load_paper_table(label), paper=paper, results=[*ref, *loaded],
                           allow_mixed_protocols=allow_mixed_protocols, only_fitting=True)
        if any(r.origin in names for p in view.parts for g in p.groups for r in g.rows):
            filled.append(view)
            ref_notes += [n for n in notes_of_table if n not in ref_notes]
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
    lines += [f"- {md_escape(r.describe())}" for r in loaded]
    lines += ["", "Protocol ids: " + (", ".join(f"`{p}`" for p in pids) or "none recorded"), ""]
    lines += ["## Tables", "", f"{len(filled)} of the paper's {len(TABLE_LABELS)} tables take rows from these results; "
              "LaTeX versions are in `tables/`.", ""]
    for v in filled:
        lines += [render_markdown(v), ""]
    if empty:
        lines += ["Tables these results cannot fill:", ""]
        for label, why in empty:
            mine = [n for n in why if any(n.startswith(f"{name}:") for name in names)]
            lines.append(f"- `{label}`" + (f": {md_escape(mine[0])}" if mine else ""))
        lines.append("")
    figures, figure_notes = write_figures(loaded, folder / "figures")
    lines += ["## Figures", ""]
    lines += [f"![error against future step h, correct prompt](figures/{p.name})" for p in figures if p.suffix == ".png"]
    lines += [f"- {md_escape(n)}" for n in figure_notes]
    lines.append("")
    lines += ["## Claims", "", "Each claim of the paper, checked in its qualitative form on these results "
              "(`spvtp-bench claims --results ...`); intervals are hierarchical paired bootstrap 95% intervals "
              f"({resamples} resamples, seed {seed}).", "", cl.results_report(rows, notes, markdown=True), ""]
    if ref_notes:
        lines += ["## Notes", "", *(f"- {md_escape(n)}" for n in ref_notes), ""]
    report = folder / "report.md"
    atomic_write_text(report, "\n".join(lines).rstrip() + "\n")
    claims_json = folder / "claims.json"
    atomic_write_json(claims_json, {"tool_version": __version__, "protocol_ids": pids, "claims": rows,
                                    "notes": notes})
    return {"report": report, "tables": written, "claims": claims_json, "figures": figures,
            "figure_notes": figure_notes, "verdicts": {r["id"]: r["verdict"] for r in rows}}
