"""The paper's tables as data, and the same tables with new rows, as LaTeX, Markdown or CSV.

``reference_results/paper/<label>.json`` holds every numeric table of the paper by its LaTeX label (schema
``paper-table.schema.json``): each cell as printed (value, std or interval, decimals shown, bold), what each row
and column means in the toolkit's terms (model, variant, condition; metric key, scope, phase, stage), and the
seeds and sample counts of the caption. ``<label>.tex`` beside it is the paper's own LaTeX of the table; the tests
render the data back to LaTeX and compare it with that file (``normalize_latex``).

``build_table`` puts the paper's rows and rows from score outputs (``reporting.results.Results``) into one
``TableView`` in the paper's layout: mean +- std over seeds, the per-scene parts, the change in FDE against the
correct prompt, the phase and pick/place tables, the bootstrap table from ``compare``, with the paper's rounding.
``render`` writes a view as LaTeX, Markdown or CSV; every view says where each of its rows comes from.
"""

from __future__ import annotations

import difflib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import __version__
from ..errors import ConfigError
from ..values import control_characters
from .reference import REFERENCE_ROOT
from .tables import fmt_num

if TYPE_CHECKING:
    from .results import Results

PAPER_DIR = REFERENCE_ROOT / "paper"
PAPER_TABLE_SCHEMA = "spvtp-paper-table"
#: every numeric table of the paper, in the paper's order
TABLE_LABELS = (
    "external-baselines", "baseline-results", "prompt-interventions", "phase-analysis", "pick-place-analysis",
    "pick-place-high-confidence", "baseline-confidence-intervals", "prompt-noise", "additional-prompt-metrics",
    "information-source-controls", "observation-encoder-control", "vla-instance-id-diagnostic",
    "openvla-history-diagnostic", "ablation-vision-encoder-type", "ablation-vision-encoder-size",
)
FORMATS = ("latex", "markdown", "csv")
KINDS = ("mean_std", "value", "delta_ci", "change_pct")
#: how a prompt condition is named in a new row's label
CONDITION_LABELS = {
    "correct": "correct", "shuffle-object": "shuffled object", "shuffle-target": "shuffled target",
    "swap": "role swap", "jitter-0.02": "jitter 2%", "jitter-0.05": "jitter 5%", "jitter-0.10": "jitter 10%",
    "jitter-0.20": "jitter 20%", "scale-0.8": "scale 0.8", "scale-0.9": "scale 0.9", "scale-1.1": "scale 1.1",
    "scale-1.2": "scale 1.2", "missing-object": "missing object", "missing-target": "missing target",
}
PAPER_ORIGIN = "paper"


# ----------------------------------------------------------------------------------------------------------
# the data


@dataclass(frozen=True)
class Num:
    """One printed number: ``value`` (a mean, a value, or A - B) with ``decimals`` shown, bold or not; a mean
    +- std cell also has ``std``, an A - B cell its interval ``ci_low`` .. ``ci_high``."""

    value: float
    decimals: int
    bold: bool = False
    std: float | None = None
    ci_low: float | None = None
    ci_high: float | None = None

    def text(self, signed: bool = False) -> str:
        return fmt(self.value, self.decimals, signed)

    def half_unit(self) -> float:
        """Half a unit of the last printed digit: how far the unrounded value can be from the printed one."""
        return 0.5 * 10.0 ** -self.decimals


#: one cell: a number per metric of its column (None where the paper prints --)
Cell = tuple["Num | None", ...]


def fmt(value: float, decimals: int, signed: bool = False) -> str:
    """``value`` with ``decimals`` (a ``+`` sign when ``signed``); never a signed zero such as ``-0.00``."""
    return fmt_num(value, decimals, signed)


@dataclass(frozen=True)
class Column:
    """A printed column: ``metrics`` (toolkit keys, one per printed value) at ``where`` (scope/phase/stage),
    printed as toolkit value * ``scale`` with ``decimals``; ``better`` is lower, higher or None."""

    label: str
    kind: str
    metrics: tuple[str, ...]
    unit: str
    better: str | None
    where: dict[str, str]
    scale: float
    decimals: tuple[int, ...]
    separator: str | None = None
    reference: dict[str, str] | None = None


@dataclass(frozen=True)
class Row:
    """A printed row: ``cells`` in column order. ``origin`` says where it comes from (``paper``, a reference
    folder, a results name); ``protocol_id`` is None for the paper's rows."""

    name: str
    latex: str
    source: dict[str, Any]
    cells: tuple[Cell, ...]
    origin: str = PAPER_ORIGIN
    protocol_id: str | None = None


@dataclass(frozen=True)
class Group:
    """Rows under one multirow label (``name`` None in an ungrouped part); ``where`` applies to all its cells."""

    name: str | None
    latex: str | None
    where: dict[str, str]
    rows: tuple[Row, ...]


@dataclass(frozen=True)
class Part:
    """One ``tabular`` of a table (the external-baselines and bootstrap tables have two)."""

    name: str
    colspec: str
    header_latex: tuple[str, ...]
    stub: tuple[str, ...]
    columns: tuple[Column, ...]
    groups: tuple[Group, ...]

    def column_index(self, label: str) -> int:
        labels = [c.label for c in self.columns]
        if label not in labels:
            raise ConfigError(f"no column {label!r} in part {self.name!r}", fix=f"use one of {', '.join(labels)}")
        return labels.index(label)


@dataclass(frozen=True)
class PaperTable:
    """One table of the paper (see ``paper-table.schema.json`` for every field)."""

    label: str
    latex_label: str
    section: str
    caption: str
    data: str
    rows_are: str
    bold: str
    inputs: str
    seeds: tuple[int, ...] | None
    n_samples: int | None
    n_episodes: int | None
    aggregation: str
    where: dict[str, str]
    user_conditions: tuple[str, ...]
    user_into: str
    parts: tuple[Part, ...]
    counts: dict[str, int] = field(default_factory=dict)
    notes: str | None = None
    resamples: int | None = None

    def find(self, row: str, group: str | None = None, part: str | None = None) -> tuple[Part, Group, Row]:
        """The (part, group, row) of the row named ``row`` (in ``group`` / ``part`` when given)."""
        for p in self.parts:
            if part is not None and p.name != part:
                continue
            for g in p.groups:
                if group is not None and g.name != group:
                    continue
                for r in g.rows:
                    if r.name == row:
                        return p, g, r
        raise ConfigError(f"table {self.label} has no row {row!r}" + (f" in group {group!r}" if group else ""),
                          where=str(PAPER_DIR / f"{self.label}.json"))

    def part_with_column(self, label: str, part: str | None = None) -> Part:
        for p in self.parts:
            if (part is None or p.name == part) and any(c.label == label for c in p.columns):
                return p
        raise ConfigError(f"table {self.label} has no column {label!r}", where=str(PAPER_DIR / f"{self.label}.json"))


def _num(d: dict[str, Any] | None) -> Num | None:
    if d is None:
        return None
    return Num(float(d["value"]), int(d["decimals"]), bool(d["bold"]), d.get("std"), d.get("ci_low"), d.get("ci_high"))


def _check(cond: bool, what: str, where: str) -> None:
    if not cond:
        raise ConfigError(what, where=where, fix="correct the file (see protocols/paper-table.schema.json)")


def table_from_dict(doc: dict[str, Any], where: str = "<paper table>") -> PaperTable:
    """A ``PaperTable`` from its JSON form, validated against the schema and for internal consistency."""
    import jsonschema

    from ..data.layout import load_schema

    errors = sorted(jsonschema.Draft202012Validator(load_schema("paper-table.schema.json")).iter_errors(doc),
                    key=lambda e: list(e.path))
    if errors:
        e = errors[0]
        raise ConfigError(f"not a valid paper table: {e.message} (at {'/'.join(map(str, e.path)) or 'top level'})",
                          where=where, fix="correct the file (see protocols/paper-table.schema.json)")
    parts = []
    for p in doc["parts"]:
        cols = tuple(Column(c["label"], c["kind"], tuple(c["metrics"]), c["unit"], c["better"], dict(c["where"]),
                            float(c["scale"]), tuple(c["decimals"]), c.get("separator"), c.get("reference"))
                     for c in p["columns"])
        groups = []
        for g in p["groups"]:
            rows = []
            for r in g["rows"]:
                cells = tuple(tuple(_num(x) for x in cell) for cell in r["cells"])
                at = f"{where}: part {p['name']}, row {r['name']!r}"
                _check(len(cells) == len(cols), f"{len(cells)} cells for {len(cols)} columns", at)
                for cell, c in zip(cells, cols):
                    _check(len(cell) == len(c.metrics), f"column {c.label!r}: {len(cell)} values for "
                           f"{len(c.metrics)} metrics", at)
                    for n, d in zip(cell, c.decimals):
                        if n is None:
                            continue
                        _check(n.decimals == d, f"column {c.label!r}: {n.decimals} decimals, the column shows {d}", at)
                        _check((n.std is not None) == (c.kind == "mean_std"), f"column {c.label!r}: std only in "
                               "mean_std columns", at)
                        _check((n.ci_low is not None and n.ci_high is not None) == (c.kind == "delta_ci"),
                               f"column {c.label!r}: an interval only (and always) in delta_ci columns", at)
                rows.append(Row(r["name"], r["latex"], dict(r["source"]), cells))
            groups.append(Group(g["name"], g["latex"], dict(g["where"]), tuple(rows)))
        _check(len(p["stub"]) == (2 if groups[0].name is not None else 1), "a grouped part has two stub headers, "
               "an ungrouped one one", f"{where}: part {p['name']}")
        parts.append(Part(p["name"], p["colspec"], tuple(p["header_latex"]), tuple(p["stub"]), cols, tuple(groups)))
    return PaperTable(
        label=doc["label"], latex_label=doc["latex_label"], section=doc["section"], caption=doc["caption"],
        data=doc["data"], rows_are=doc["rows_are"], bold=doc["bold"], inputs=doc["inputs"],
        seeds=None if doc["seeds"] is None else tuple(doc["seeds"]), n_samples=doc["n_samples"],
        n_episodes=doc["n_episodes"], aggregation=doc["aggregation"], where=dict(doc["where"]),
        user_conditions=tuple(doc["user_rows"]["conditions"]), user_into=doc["user_rows"]["into"], parts=tuple(parts),
        counts=dict(doc.get("counts", {})), notes=doc.get("notes"), resamples=doc.get("resamples"),
    )


def check_labels(labels: Sequence[str]) -> list[str]:
    """The labels, each checked against ``TABLE_LABELS`` (a ``tab:`` prefix is dropped), with a did-you-mean."""
    out = []
    for raw in labels:
        label = raw[4:] if raw.startswith("tab:") else raw
        if label not in TABLE_LABELS:
            close = difflib.get_close_matches(label, TABLE_LABELS, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigError(f"unknown table {raw!r}", fix=f"{hint}use one of {', '.join(TABLE_LABELS)}")
        out.append(label)
    return out


@cache
def _load_cached(path: str) -> PaperTable:
    p = Path(path)
    if not p.is_file():
        raise ConfigError("the paper's table data is missing", where=path,
                          fix="run from a checkout of spvtp-bench, which ships reference_results/paper/")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"not valid JSON ({exc.msg}, line {exc.lineno})", where=path,
                          fix="correct the file") from None
    return table_from_dict(doc, where=path)


def load_paper_table(label: str, paper_dir: str | Path = PAPER_DIR) -> PaperTable:
    """The paper's table ``label`` (e.g. ``baseline-results``) from ``reference_results/paper/``."""
    (label,) = check_labels([label])
    return _load_cached(str(Path(paper_dir).expanduser().resolve() / f"{label}.json"))


def paper_latex(label: str, paper_dir: str | Path = PAPER_DIR) -> str:
    """The paper's LaTeX of table ``label`` (its tabulars, verbatim), kept beside the data."""
    (label,) = check_labels([label])
    return (Path(paper_dir) / f"{label}.tex").read_text(encoding="utf-8")


def normalize_latex(text: str) -> str:
    """LaTeX with layout-only differences removed: runs of whitespace (indentation, line breaks, the alignment
    spaces before ``&``) become one space, and a cell that is a bare brace group around a number (``{9.42}``)
    loses its braces. Two texts equal after this typeset the same table."""
    s = re.sub(r"%\s*$", "", text.strip(), flags=re.M)
    s = re.sub(r"\s+", " ", s)
    s = re.sub(r"\s*&\s*", " & ", s)
    s = re.sub(r"\s*\\\\\s*", r" \\\\ ", s)
    s = re.sub(r"(?<=& )\{([-+0-9./ ]+)\}(?= &| \\\\)", r"\1", s)
    return s.strip()


# ----------------------------------------------------------------------------------------------------------
# a table with rows from anywhere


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


def visible(text: str) -> str:
    """``text`` on one line: each control or format character (newline, NUL, U+2028, a bidi override ...)
    shown as ``[U+000A]``, so no value can start a new line in any output."""
    bad = set(control_characters(text))
    return "".join(f"[U+{ord(c):04X}]" if c in bad else c for c in text) if bad else text


def _latex_escape(text: str) -> str:
    """Plain text as LaTeX text: every special character escaped, control characters shown (``visible``)."""
    return re.sub(r"([\\&%$#_{}~^])", lambda m: {"\\": r"\textbackslash{}", "~": r"\textasciitilde{}",
                                                  "^": r"\textasciicircum{}"}.get(m[1], "\\" + m[1]), visible(text))


def latex_comment(text: str) -> str:
    """Plain text for a ``%`` comment line: one line (``visible``), so nothing after it is live LaTeX."""
    return visible(text)


#: what starts markup inside a line (a cell, a caption, a list item): emphasis, code, links, strike, math, pipes
_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~$])")


def md_escape(text: str) -> str:
    """Plain text as Markdown inline text (a table cell, a caption, a list item): backslash escapes for the
    punctuation that starts inline markup (``|``, ``*``, ``_``, backquotes, brackets, ``~``, ``$``), HTML
    entities for ``&``, ``<``, ``>``, control characters shown (``visible``), so a value can neither break a
    table nor carry markup or HTML."""
    s = _MD_SPECIAL.sub(r"\\\1", visible(text))
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _best_bold(rows: list[Row], columns: tuple[Column, ...]) -> list[Row]:
    """Bold the best cell of each column (each value of a multi-value cell on its own), ties included, compared at
    the printed precision."""
    new_cells = [list(r.cells) for r in rows]
    for j, c in enumerate(columns):
        for i in range(len(c.metrics)):
            nums = [r.cells[j][i] for r in rows]
            vals = [(k, round(n.value, c.decimals[i])) for k, n in enumerate(nums) if n is not None]
            best = None
            if c.better and vals:
                pick = min if c.better == "lower" else max
                best = pick(v for _, v in vals)
            for k, r in enumerate(rows):
                n = r.cells[j][i]
                if n is None:
                    continue
                on = best is not None and round(n.value, c.decimals[i]) == best
                cell = list(new_cells[k][j])
                cell[i] = replace(n, bold=on)
                new_cells[k][j] = tuple(cell)
    return [replace(r, cells=tuple(cells)) for r, cells in zip(rows, new_cells)]


def _bold_pass(table: PaperTable, groups: list[Group], columns: tuple[Column, ...]) -> list[Group]:
    """Bold the best cell of each column within each group, for every table with a direction per column (also the
    tables the paper prints without bold); the bootstrap table keeps "the interval excludes zero"."""
    if table.bold == "excludes_zero":
        return groups
    return [replace(g, rows=tuple(_best_bold(list(g.rows), columns))) for g in groups]


def build_table(table: PaperTable, paper: bool = True, results: Sequence[Results] = (),
                allow_mixed_protocols: bool = False, only_fitting: bool = False) -> TableView:
    """The table in the paper's layout: the paper's rows (unless ``paper`` is False) and, for each of ``results``
    (score outputs, reference summaries or compare reports), its rows built as the table's own rows are; with
    ``only_fitting``, only for the results that fit what the table compares (``results.fit_reason``).

    With added rows, bold is recomputed (the best cell of each column, within a group, at the printed precision,
    also in the tables the paper prints without bold; for the bootstrap table, the intervals that exclude zero);
    the paper's rows alone keep the paper's bold.

    Raises:
        ConfigError: added rows come from more than one protocol id and ``allow_mixed_protocols`` is False.
    """
    from .results import fit_reason, rows_for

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
    parts = []
    any_added = False
    used: dict[str, Results] = {}
    for part in table.parts:
        added = False
        groups = [replace(g, rows=g.rows if paper else ()) for g in part.groups]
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
        if added:
            groups = _bold_pass(table, groups, part.columns)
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


# ----------------------------------------------------------------------------------------------------------
# rendering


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


def bold_mismatches(table: PaperTable) -> list[str]:
    """Cells whose printed bold differs from "best of its column (group)" at the printed precision (tables whose
    bold marks the best), or from "the interval excludes zero" (the bootstrap table)."""
    out = []
    for part in table.parts:
        for g in part.groups:
            if table.bold == "best":
                expected = _best_bold(list(g.rows), part.columns)
            elif table.bold == "excludes_zero":
                expected = [replace(r, cells=tuple(tuple(None if n is None else replace(
                    n, bold=bool(n.ci_low is not None and n.ci_high is not None and (n.ci_low > 0 or n.ci_high < 0)))
                    for n in cell) for cell in r.cells)) for r in g.rows]
            else:
                expected = [replace(r, cells=tuple(tuple(None if n is None else replace(n, bold=False) for n in cell)
                                                   for cell in r.cells)) for r in g.rows]
            for r, e in zip(g.rows, expected):
                for c, cell, ecell in zip(part.columns, r.cells, e.cells):
                    for i, (n, en) in enumerate(zip(cell, ecell)):
                        if n is not None and en is not None and n.bold != en.bold:
                            what = "printed bold but not" if n.bold else "not bold but"
                            crit = "the best of its column" if table.bold == "best" else (
                                "an interval that excludes zero" if table.bold == "excludes_zero" else "bold")
                            sub = f" [{c.metrics[i]}]" if len(c.metrics) > 1 else ""
                            grp = f"{g.name}, " if g.name else ""
                            out.append(f"{grp}{r.name}, {c.label}{sub} = {n.text()}: {what} {crit}")
    return out


# ----------------------------------------------------------------------------------------------------------
# what `spvtp-bench tables` runs


def make_tables(labels: Sequence[str] = (), paper: bool = True, rows: Sequence[str] = (), reference: str | None = None,
                gt_dir: str | Path | None = None, allow_mixed_protocols: bool = False,
                results: Sequence[Results] = ()) -> list[TableView]:
    """The tables of ``labels`` (all by default; with ``rows`` or ``reference`` and no labels, those that get a
    row), each with the paper's rows (unless ``paper`` is False), the synthetic reference rows of ``reference``
    (a scale: tiny, small, full) and one set of rows per ``NAME=RESULTS`` of ``rows``.

    Raises:
        ConfigError: an unknown label, nothing to show, or rows from several protocols without
            ``allow_mixed_protocols``.
    """
    from .results import load_results, reference_results

    chosen = check_labels(labels) if labels else list(TABLE_LABELS)
    loaded = [*results, *(load_results(spec, gt_dir=gt_dir) for spec in rows)]
    names = [r.name for r in loaded]
    if len(set(names)) != len(names):
        raise ConfigError(f"two row sets share a name ({', '.join(sorted({n for n in names if names.count(n) > 1}))})",
                          fix="name each --row differently: NAME=RESULTS")
    extra_notes: list[str] = []
    if reference is not None:
        ref, extra_notes = reference_results(reference)
        loaded = [*ref, *loaded]
    if not paper and not loaded:
        raise ConfigError("nothing to show: --no-paper and no --row or --reference",
                          fix="pass --row NAME=RESULTS, --reference SCALE, or drop --no-paper")
    views = []
    for label in chosen:  # tables chosen for the results take only the results that fit them
        view = build_table(load_paper_table(label), paper=paper, results=loaded,
                           allow_mixed_protocols=allow_mixed_protocols, only_fitting=bool(loaded) and not labels)
        if extra_notes:
            view = replace(view, notes=view.notes + tuple(extra_notes))
        views.append(view)
    if loaded and not labels:
        views = [v for v in views if v.added]
        if not views:
            raise ConfigError("none of the paper's tables can take a row from the given results",
                              fix="check the results folders (`spvtp-bench tables --table LABEL --row ...` says why)")
    return views


def write_tables(views: Sequence[TableView], fmt_name: str, out: str | Path) -> list[Path]:
    """Each view as ``OUT/<label>.<ext>`` (a CSV per part), written atomically; returns the paths."""
    from ..io import atomic_write_text, ensure_dir, refuse_protected_output

    refuse_protected_output(out, "tables")
    folder = ensure_dir(Path(out).expanduser())
    written = []
    for v in views:
        for name, text in output_files(v, fmt_name).items():
            atomic_write_text(folder / name, text)
            written.append(folder / name)
    return written
