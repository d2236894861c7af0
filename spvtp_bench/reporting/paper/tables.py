"""The paper's tables as data: ``reference_results/paper/<label>.json``, loaded into ``PaperTable`` records.

Each file holds every numeric table of the paper by its LaTeX label (schema ``paper-table.schema.json``): each
cell as printed (value, std or interval, decimals shown, bold), what each row and column means in the toolkit's
terms (model, variant, condition; metric key, scope, phase, stage), and the seeds and sample counts of the
caption. ``<label>.tex`` beside it is the paper's own LaTeX of the table; the tests render the data back to LaTeX
(``paper.render``) and compare it with that file (``normalize_latex``). The escapes and the bold rule live here,
with the data they apply to.
"""

from __future__ import annotations

import difflib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import Any

from ...errors import ConfigError
from ...paths import REFERENCE_ROOT
from ...values import control_characters
from ...wording import fmt_num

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

    from ...data.layout import load_schema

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


def visible(text: str) -> str:
    """``text`` on one line: each control or format character (newline, NUL, U+2028, a bidi override ...)
    shown as ``[U+000A]``, so no value can start a new line in any output."""
    bad = set(control_characters(text))
    return "".join(f"[U+{ord(c):04X}]" if c in bad else c for c in text) if bad else text


def _latex_escape(text: str) -> str:
    """Plain text as LaTeX text: every special character escaped, control characters shown (``visible``)."""
    # brackets in braces: after a row's `\\` a `[...]` would be read as the row's vertical space
    return re.sub(r"([\\&%$#_{}~^\[\]])", lambda m: {"\\": r"\textbackslash{}", "~": r"\textasciitilde{}",
                                                    "^": r"\textasciicircum{}", "[": "{[}", "]": "{]}"}.get(
        m[1], "\\" + m[1]), visible(text))


def latex_comment(text: str) -> str:
    """Plain text for a ``%`` comment line: one line (``visible``), so nothing after it is live LaTeX."""
    return visible(text)


#: what starts markup inside a line (a cell, a caption, a list item): emphasis, code, links, strike, math, pipes
_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~$#])")  # `#` too: a row named "# h" is no heading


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


def _bold_pass(table: PaperTable, groups: list[Group], columns: tuple[Column, ...],
               n_paper: Sequence[int] = ()) -> list[Group]:
    """Bold the best cell of each column among the added rows of each group (its rows after the first
    ``n_paper[i]``, the paper's, which keep the paper's bold), for every table with a direction per column (also
    the tables the paper prints without bold): added rows are not comparable with the paper's, so neither takes
    the other's bold. The bootstrap table keeps "the interval excludes zero"."""
    if table.bold == "excludes_zero":
        return groups
    out = []
    for i, g in enumerate(groups):
        n = n_paper[i] if i < len(n_paper) else 0
        out.append(replace(g, rows=tuple(list(g.rows[:n]) + _best_bold(list(g.rows[n:]), columns))))
    return out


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
