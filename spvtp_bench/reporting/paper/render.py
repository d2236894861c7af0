"""The paper's tables with new rows, as LaTeX, Markdown or CSV.

``build_table`` puts the paper's rows and rows from score outputs (``paper.results.Results``, through
``paper.rows``) into one ``TableView`` in the paper's layout: mean +- std over seeds, the per-scene parts, the
change in FDE against the correct prompt, the phase and pick/place tables, the bootstrap table from ``compare``,
with the paper's rounding. ``render`` writes a view as LaTeX, Markdown or CSV; every view says where each of its
rows comes from.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from ... import __version__
from ...errors import ConfigError
from .results import Results
from .tables import (
    FORMATS,
    TABLE_LABELS,
    Cell,
    Column,
    Group,
    Num,
    PaperTable,
    Part,
    Row,
    _bold_pass,
    _latex_escape,
    check_labels,
    fmt,
    latex_comment,
    load_paper_table,
    md_escape,
)


@dataclass(frozen=True)
class TableView:
    """A table ready to render: the paper's layout, with its rows (the paper's and added ones), a caption (LaTeX:
    the paper's, detached from the paper's references once rows are added, plus ``caption_note``, plain text, on
    where added rows come from), ``sources`` (one line per origin) and ``notes`` (rows that could not be built,
    and why)."""

    table: PaperTable
    parts: tuple[Part, ...]
    caption: str
    sources: tuple[str, ...]
    notes: tuple[str, ...]
    added: bool
    caption_note: str = ""

    @property
    def label(self) -> str:
        return self.table.label

    @property
    def verbatim(self) -> bool:
        """The paper's table as printed: its rows only, its caption and its ``\\label``."""
        return not self.added and self.caption_note == ""

    @property
    def latex_label(self) -> str:
        """The paper's label for the paper's table; ``tab:spvtp-<label>`` for a table with other rows, so the
        output never redefines the paper's labels in a document that cites the paper's tables."""
        return self.table.latex_label if self.verbatim else f"tab:spvtp-{self.table.label}"


def detach_caption(latex: str) -> str:
    """A paper caption without references into the paper: ``Table~\\ref{tab:x}`` becomes "the paper's Table x",
    ``Appendix~\\ref{sec:y}`` "the paper's appendix (y)", citations are dropped (they are undefined in any other
    document)."""
    s = re.sub(r"(?:Appendix\s+)?Table~\\ref\{tab:([^}]*)\}", lambda m: "the paper's Table " + _latex_escape(m[1]),
               latex)
    s = re.sub(r"Appendix~\\ref\{sec:([^}]*)\}", lambda m: "the paper's appendix (" + _latex_escape(m[1]) + ")", s)
    s = re.sub(r"~?\\cite\{[^}]*\}", "", s)
    return re.sub(r"\\(?:ref|eqref|label)\{[^}]*\}", "", s)


def build_table(table: PaperTable, paper: bool = True, results: Sequence[Results] = (),
                allow_mixed_protocols: bool = False, only_fitting: bool = False) -> TableView:
    """The table in the paper's layout: the paper's rows (unless ``paper`` is False) and, for each of ``results``
    (score outputs, reference summaries or compare reports), its rows built as the table's own rows are; with
    ``only_fitting``, only for the results that fit what the table compares (``rows.fit_reason``).

    With added rows, the paper's rows keep the paper's bold and the added rows are bolded among themselves (the
    best added cell of each column, within a group, at the printed precision, also in the tables the paper
    prints without bold; for the bootstrap table, the intervals that exclude zero): the two are not comparable.

    Raises:
        ConfigError: added rows come from more than one protocol id and ``allow_mixed_protocols`` is False.
    """
    from .rows import fit_reason, rows_for

    notes: list[str] = []
    if only_fitting:
        reasons = [(r, fit_reason(table, r)) for r in results]
        results = [r for r, why in reasons if why is None]
        notes = [why for _, why in reasons if why is not None]
    pids = {r.protocol_id: r for r in results if r.protocol_id}
    if len(pids) > 1 and not allow_mixed_protocols:
        listed = "; ".join(f"{r.name}: {pid[:12]}" for pid, r in pids.items())
        raise ConfigError(f"table {table.label}: rows from different protocols ({listed})",
                          fix="score every model on one protocol, or pass --mix-protocols if you mean to mix them")
    parts: list[Part] = []
    any_added = False
    used: dict[str, Results] = {}
    for part in table.parts:
        added = False
        groups = [replace(g, rows=g.rows if paper else ()) for g in part.groups]
        n_paper = [len(g.rows) for g in groups]  # the paper's rows keep the paper's bold
        for res in results:
            if table.user_into == "new_group":
                rows, why = rows_for(table, part, None, res)
                if rows:
                    groups.append(Group(res.name, _latex_escape(res.name), {}, tuple(rows)))
                    added = True
                    used[res.name] = res
                notes += why
                continue
            targets = range(len(groups)) if table.user_into == "each_group" else [len(groups) - 1]
            for gi in targets:
                rows, why = rows_for(table, part, groups[gi], res)
                if rows:
                    groups[gi] = replace(groups[gi], rows=groups[gi].rows + tuple(rows))
                    added = True
                    used[res.name] = res
                notes += why
        if added and not parts and table.inputs != "compare":
            part, groups, loop_note = _with_closed_loop(table, part, groups, n_paper, used)
            notes += loop_note
        if added:
            groups = _bold_pass(table, groups, part.columns, n_paper)
            any_added = True
        groups = [g for g in groups if g.rows]
        parts.append(replace(part, groups=tuple(groups)))
    shown = list(used.values())
    sources = _sources(table, paper, shown)
    caption, note = table.caption, ""
    if any_added or not paper:
        note = _caption_note(table, paper, shown)
        caption = detach_caption(table.caption) + " " + _latex_escape(note)
    return TableView(table, tuple(parts), caption, tuple(sources), tuple(dict.fromkeys(notes)), any_added, note)


#: the column added to a table's first part where a reference row has a closed-loop success (not the paper's; not
#: bolded: a supplement to the paper's columns)
LOOP_COLUMN = Column(label="CL success (%)", kind="value", metrics=("closed_loop_success",), unit="%",
                     better=None, where={}, scale=100.0, decimals=(1,))


def _whole(where: dict[str, str]) -> bool:
    """Whether cells at ``where`` are over every validation sample (no scene, phase, split or subset)."""
    return all(k == "scope" and v == "all" for k, v in where.items())


def _with_closed_loop(table: PaperTable, part: Part, groups: list[Group], n_paper: Sequence[int],
                      used: dict[str, Results]) -> tuple[Part, list[Group], list[str]]:
    """``part`` with :data:`LOOP_COLUMN` as its last column when an added row's results carry the closed-loop
    success of that very row (``Results.closed_loop``: the same checkpoints under the row's prompt condition):
    the paper's rows, the rows without one and the groups of one scene, split or subset (the success is over
    every episode) print --. A part with a header of several lines, or whose columns are of a phase, a scene or a
    split (the phase and pick/place tables), keeps its layout. Returns the part, its groups and the note that
    says what the column is."""
    if not all(_whole(c.where) for c in part.columns):
        return part, groups, []
    whole = [_whole({**table.where, **g.where}) for g in groups]

    def loop(row: Row, gi: int) -> tuple[float, tuple[int, ...]] | None:
        if not whole[gi]:
            return None
        res = used.get(str(row.source.get("results")))
        hit = [x for x in (res.closed_loop if res else ()) if x[0] == row.source.get("condition")]
        return (hit[0][1], hit[0][2]) if hit else None

    # each added row's value, once: (group, row) -> (success, seeds); the paper's rows (the first n_paper) take none
    values = {(i, k): x for i, g in enumerate(groups) for k, r in enumerate(g.rows)
              if k >= (n_paper[i] if i < len(n_paper) else 0) and (x := loop(r, i)) is not None}
    if not values or len(part.header_latex) != 1:
        return part, groups, []
    looped = [(groups[i].rows[k], x) for (i, k), x in values.items()]
    head = part.header_latex[0].rstrip().removesuffix("\\\\").rstrip()
    part = replace(part, colspec=part.colspec + "c", header_latex=(head + " & CL success (\\%) \\\\",),
                   columns=(*part.columns, LOOP_COLUMN))
    out = [replace(g, rows=tuple(replace(r, cells=(*r.cells, (None,) if (i, k) not in values else
                                                   (Num(100.0 * values[i, k][0], LOOP_COLUMN.decimals[0]),)))
                                 for k, r in enumerate(g.rows)))
           for i, g in enumerate(groups)]
    seeds = "; ".join(dict.fromkeys(f"{r.name} s{'/'.join(map(str, x[1]))}" for r, x in looped))
    note = ("CL success (%): closed-loop task success in the synthetic twin (the scale's closed-loop/ reference "
            "folder, `spvtp-bench closed-loop reference`), not a metric of the paper (its rows: --); shown where the "
            "closed loop rolled out the very checkpoints of the row (their open-loop FDE equal at every seed rolled out), the "
            f"mean over the seeds rolled out: {seeds}")
    return part, out, [note]


def _synthetic(res: Results) -> bool:
    from .results import known_synthetic_protocols

    return res.protocol_id in known_synthetic_protocols()


def _caption_note(table: PaperTable, paper: bool, results: Sequence[Results]) -> str:
    shown = list(results)
    parts = []
    if shown:
        by_origin: dict[tuple[str, str], list[str]] = {}
        for r in shown:  # no paths: a caption is published, the rows' comments and notes say where they came from
            where = "results given" if r.origin == "results" else r.origin
            by_origin.setdefault((where, (r.protocol_id or "?")[:12]), []).append(r.name)
        parts.append("Rows added by spvtp-bench " + __version__ + ": " + "; ".join(
            f"{', '.join(names)} ({where}, protocol {pid})" for (where, pid), names in by_origin.items()) + ".")
    synth = [r for r in shown if _synthetic(r)]
    unknown = [r for r in shown if r.protocol_id and not _synthetic(r)]
    if paper and synth:
        parts.append("This table mixes the paper's rows (real EgoSPT validation split) with rows on synthetic "
                     "EgoSPT (" + ", ".join(sorted({r.protocol_id[:12] for r in synth if r.protocol_id})) +
                     "); the two are not comparable.")
    if paper and unknown:
        parts.append("Rows on protocol " + ", ".join(sorted({r.protocol_id[:12] for r in unknown if r.protocol_id}))
                     + " are not the paper's runs; compare them with the paper's rows only if it is the paper's split.")
    if not paper:
        parts.append("The paper's own rows are left out.")
    return " ".join(parts)


def _sources(table: PaperTable, paper: bool, results: Sequence[Results]) -> list[str]:
    out = []
    if paper:
        seeds = "/".join(map(str, table.seeds)) if table.seeds else "not stated"
        n = f"{table.n_samples:,} samples" if table.n_samples else "samples not stated"
        ep = f", {table.n_episodes} episodes" if table.n_episodes else ""
        out.append(f"paper: {table.data}; seeds {seeds}; {n}{ep}; {table.aggregation} "
                   f"(reference_results/paper/{table.label}.json)")
    for r in results:
        out.append(r.describe())
    return out


def _latex_cell(cell: Cell, c: Column) -> str:
    if all(n is None for n in cell):
        return "--"
    if c.kind == "mean_std":
        n = cell[0]
        assert n is not None
        body = n.text() if n.std is None else f"{n.text()}\\!\\pm\\!{fmt(n.std, n.decimals)}"
        return f"$\\mathbf{{{body}}}$" if n.bold else f"${body}$"
    if c.kind == "delta_ci":
        n = cell[0]
        assert n is not None and n.ci_low is not None and n.ci_high is not None
        body = f"${n.text(signed=True)}$ [${fmt(n.ci_low, n.decimals)},{fmt(n.ci_high, n.decimals)}$]"
        return f"\\textbf{{{body}}}" if n.bold else body
    signed = c.kind == "change_pct"
    texts = ["--" if n is None else n.text(signed) for n in cell]
    sep = c.separator or ""
    if len(cell) > 1 and all(n is not None and n.bold for n in cell):
        return f"\\textbf{{{sep.join(texts)}}}"
    return sep.join(f"\\textbf{{{t}}}" if n is not None and n.bold else t for n, t in zip(cell, texts))


def _plain_cell(cell: Cell, c: Column, markdown: bool) -> str:
    if all(n is None for n in cell):
        return "--"
    out = []
    for n in cell:
        if n is None:
            out.append("--")
            continue
        if c.kind == "mean_std":
            t = n.text() if n.std is None else f"{n.text()} ± {fmt(n.std, n.decimals)}"
        elif c.kind == "delta_ci":
            assert n.ci_low is not None and n.ci_high is not None
            t = f"{n.text(signed=True)} [{fmt(n.ci_low, n.decimals)}, {fmt(n.ci_high, n.decimals)}]"
        else:
            t = n.text(signed=c.kind == "change_pct")
        out.append(f"**{t}**" if markdown and n.bold else t)
    return (c.separator or "/").join(out)


def part_latex(part: Part) -> str:
    """One ``tabular``: the header as the paper prints it, then the rows (multirow labels for groups)."""
    lines = [f"\\begin{{tabular}}{{{part.colspec}}}", "  \\toprule", *(f"  {h}" for h in part.header_latex),
             "  \\midrule"]
    for gi, g in enumerate(part.groups):
        if gi:
            lines.append("  \\midrule")
        for ri, r in enumerate(g.rows):
            cells = [r.latex, *(_latex_cell(cell, c) for cell, c in zip(r.cells, part.columns))]
            if g.name is not None:
                cells.insert(0, f"\\multirow{{{len(g.rows)}}}{{*}}{{{g.latex}}}" if ri == 0 else "")
            lines.append("  " + " & ".join(cells) + " \\\\")
    lines += ["  \\bottomrule", "\\end{tabular}"]
    return "\n".join(lines)


def render_latex(view: TableView) -> str:
    """A ``table`` environment: the paper's caption (plus where added rows come from), label and tabulars."""
    env = "table*" if len(view.parts[0].columns) > 6 or len(view.parts) > 1 else "table"
    lines = [f"% spvtp-bench {__version__} tables: {view.label}",
             *(f"% rows: {latex_comment(s)}" for s in view.sources), *(f"% note: {latex_comment(n)}" for n in view.notes),
             f"\\begin{{{env}}}[t]", "  \\centering", f"  \\caption{{{view.caption}}}", f"  \\label{{{view.latex_label}}}"]
    for i, part in enumerate(view.parts):
        if i:
            lines.append("  \\vspace{2pt}")
        lines.append("  \\resizebox{\\linewidth}{!}{%")
        lines += ["  " + line for line in part_latex(part).split("\n")]
        lines.append("  }")
    lines.append(f"\\end{{{env}}}")
    return "\n".join(lines) + "\n"


def latex_to_text(text: str) -> str:
    """A caption or header in plain text (Markdown, CSV, the terminal)."""
    s = re.sub(r"Table~\\ref\{tab:([^}]*)\}", r"Table \1", text)
    s = re.sub(r"Appendix~\\ref\{sec:([^}]*)\}", r"Appendix (\1)", s)
    s = re.sub(r"~?\\cite\{[^}]*\}", "", s)
    for a, b in ((r"$\pm$", "±"), (r"$^\circ$", "°"), (r"^\circ", "°"), (r"\%", "%"), (r"\pi", "π"), (r"\leq", "≤"),
                 (r"\!", ""), (r"\_", "_"), (r"\&", "&"), (r"\#", "#"), ("~", " "), (r"\textbf", ""), (r"\mathbf", "")):
        s = s.replace(a, b)
    s = s.replace("$", "").replace("{", "").replace("}", "")
    return re.sub(r" {2,}", " ", s).strip()


def render_markdown(view: TableView) -> str:
    """A pipe table per part, bold as ``**``, with the caption above and the sources and notes below."""
    caption = md_escape(latex_to_text(view.caption if view.verbatim else detach_caption(view.table.caption)))
    if view.caption_note:
        caption += " " + md_escape(view.caption_note)
    out = [f"**Table `{view.label}`** ({md_escape(view.table.section)}). {caption}", ""]
    for part in view.parts:
        if len(view.parts) > 1:
            out.append(f"*{md_escape(part.name)}*")
            out.append("")
        head = [md_escape(x) for x in (*part.stub, *(c.label for c in part.columns))]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        for g in part.groups:
            for ri, r in enumerate(g.rows):
                cells = [md_escape(r.name), *(_plain_cell(cell, c, True) for cell, c in zip(r.cells, part.columns))]
                if g.name is not None:
                    cells.insert(0, md_escape(g.name) if ri == 0 else "")
                out.append("| " + " | ".join(cells) + " |")
        out.append("")
    out += ["Rows:", *(f"- {md_escape(s)}" for s in view.sources)]
    if view.notes:
        out += ["", "Notes:", *(f"- {md_escape(n)}" for n in view.notes)]
    return "\n".join(out) + "\n"


def csv_columns(part: Part) -> list[str]:
    cols = ["table", "part", *(["group"] if part.groups and part.groups[0].name is not None else []), "row", "origin",
            "protocol_id"]
    for c in part.columns:
        for m in c.metrics:
            base = c.label if len(c.metrics) == 1 else f"{c.label} [{m}]"
            cols.append(base)
            if c.kind == "mean_std":
                cols.append(f"{base} std")
            if c.kind == "delta_ci":
                cols += [f"{base} ci_low", f"{base} ci_high"]
    return cols


def part_csv_rows(view: TableView, part: Part) -> list[list[str]]:
    grouped = bool(part.groups) and part.groups[0].name is not None
    rows = []
    for g in part.groups:
        for r in g.rows:
            line = [view.label, part.name, *([g.name or ""] if grouped else []), r.name, r.origin, r.protocol_id or ""]
            for cell, c in zip(r.cells, part.columns):
                for n in cell:
                    line.append("" if n is None else n.text(signed=c.kind in ("change_pct", "delta_ci")))
                    if c.kind == "mean_std":
                        line.append("" if n is None or n.std is None else fmt(n.std, n.decimals))
                    if c.kind == "delta_ci":
                        line += ["", ""] if n is None or n.ci_low is None or n.ci_high is None else \
                            [fmt(n.ci_low, n.decimals), fmt(n.ci_high, n.decimals)]
            rows.append(line)
    return rows


def render_csv_parts(view: TableView) -> dict[str, str]:
    """One CSV text per part (header line, then a line per row, values as printed), by part name."""
    import csv
    import io

    out = {}
    for part in view.parts:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(csv_columns(part))
        w.writerows(part_csv_rows(view, part))
        out[part.name] = buf.getvalue()
    return out


def render(view: TableView, fmt_name: str) -> str:
    """The view as ``latex``, ``markdown`` or ``csv`` (parts of a CSV one after the other, each with its header)."""
    if fmt_name == "latex":
        return render_latex(view)
    if fmt_name == "markdown":
        return render_markdown(view)
    if fmt_name == "csv":
        return "\n".join(render_csv_parts(view).values())
    raise ConfigError(f"unknown format {fmt_name!r}", fix=f"use one of {', '.join(FORMATS)}")


def output_files(view: TableView, fmt_name: str) -> dict[str, str]:
    """File name -> text of the view in ``fmt_name`` (a CSV part per file: ``<label>.<part>.csv``)."""
    if fmt_name == "csv":
        parts = render_csv_parts(view)
        if len(parts) == 1:
            return {f"{view.label}.csv": next(iter(parts.values()))}
        return {f"{view.label}.{name}.csv": text for name, text in parts.items()}
    ext = {"latex": "tex", "markdown": "md"}[fmt_name]
    return {f"{view.label}.{ext}": render(view, fmt_name)}


def make_tables(labels: Sequence[str] = (), paper: bool = True, rows: Sequence[str] = (), reference: str | None = None,
                gt_dir: str | Path | None = None, allow_mixed_protocols: bool = False,
                results: Sequence[Results] = (), reference_root: str | Path | None = None) -> list[TableView]:
    """The tables of ``labels`` (all by default; with ``rows`` or ``reference`` and no labels, those that get a
    row), each with the paper's rows (unless ``paper`` is False), the synthetic reference rows of ``reference``
    (a scale: tiny, small, full; read from ``reference_root``, by default the repository's) as that table takes
    them (:class:`~.results.ReferenceRows`: the encoder table one row per encoder) and one set of rows per
    ``NAME=RESULTS`` of ``rows``.

    Raises:
        ConfigError: an unknown label, nothing to show, or rows from several protocols without
            ``allow_mixed_protocols``.
    """
    from ...paths import REFERENCE_ROOT
    from .results import ReferenceRows, load_results

    chosen = check_labels(labels) if labels else list(TABLE_LABELS)
    loaded = [*results, *(load_results(spec, gt_dir=gt_dir) for spec in rows)]
    names = [r.name for r in loaded]
    if len(set(names)) != len(names):
        raise ConfigError(f"two row sets share a name ({', '.join(sorted({n for n in names if names.count(n) > 1}))})",
                          fix="name each --row differently: NAME=RESULTS")
    if not paper and not loaded and reference is None:
        raise ConfigError("nothing to show: --no-paper and no --row or --reference",
                          fix="pass --row NAME=RESULTS, --reference SCALE, or drop --no-paper")
    refs = ReferenceRows(reference, reference_root or REFERENCE_ROOT) if reference is not None else None
    views = []
    for label in chosen:  # tables chosen for the results take only the results that fit them
        ref, ref_notes = refs(label) if refs is not None else ([], [])
        clash = sorted({r.name for r in ref} & set(names))
        if clash:  # a row set is found by its name (the closed-loop column among others): one name, one set
            raise ConfigError(f"--row {clash[0]!r} is named like a reference row of --reference {reference}",
                              fix="name your --row differently: NAME=RESULTS")
        shown = [*ref, *loaded]
        view = build_table(load_paper_table(label), paper=paper, results=shown,
                           allow_mixed_protocols=allow_mixed_protocols, only_fitting=bool(shown) and not labels)
        if ref_notes:
            view = replace(view, notes=view.notes + tuple(ref_notes))
        views.append(view)
    if (loaded or refs is not None) and not labels:
        views = [v for v in views if v.added]
        if not views:
            raise ConfigError("none of the paper's tables can take a row from the given results",
                              fix="check the results folders (`spvtp-bench tables --table LABEL --row ...` says why)")
    if not paper and not any(v.added for v in views):
        raise ConfigError("nothing to show: --no-paper, and no --row or --reference row fits "
                          f"{', '.join(v.label for v in views)}", fix="pass other results or tables, or drop --no-paper")
    return views


def check_tables_output(out: str | Path, inputs: Sequence[str | Path | None] = ()) -> Path:
    """Check, before any work, that ``tables`` may write its files into the folder ``out``.

    ``inputs``: the ``--row`` paths and the ``--gt`` bundle; ``reference_results/`` (the paper's tables and the
    synthetic reference rows) always counts as one.

    Raises:
        OutputError: ``out`` is (or lies in) an input folder or is an input file, lies in a ground-truth bundle or
            a data root, or cannot be written.
    """
    from ...io import check_output_path, refuse_output_over_inputs, refuse_protected_output
    from ...paths import REFERENCE_ROOT

    refuse_protected_output(out, "tables")
    refuse_output_over_inputs(out, [*inputs, REFERENCE_ROOT], "tables")
    return check_output_path(out, folder=True)


def write_tables(views: Sequence[TableView], fmt_name: str, out: str | Path,
                 inputs: Sequence[str | Path | None] = ()) -> list[Path]:
    """Each view as ``OUT/<label>.<ext>`` (a CSV per part), written atomically; returns the paths.

    ``out`` is checked with ``check_tables_output(out, inputs)`` first.
    """
    from ...io import atomic_write_text, ensure_dir

    check_tables_output(out, inputs)
    folder = ensure_dir(Path(out).expanduser())
    written = []
    for v in views:
        for name, text in output_files(v, fmt_name).items():
            atomic_write_text(folder / name, text)
            written.append(folder / name)
    return written
