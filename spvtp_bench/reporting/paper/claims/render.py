"""The claims reports: ``check_paper``'s rows as ``claims --paper`` prints them (``paper_report``), and
``check_results``' as ``claims --results`` and the report print them (``results_report``, ``render_results``),
as text, Markdown or JSON."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

from ..tables import fmt, md_escape
from .model import VERDICT_MEANING, Kind, PaperRow, ResultRow, Verdict
from .on_results import applicable, seeds_text


def _md(text: Any) -> str:
    """A Markdown table cell: a claim id in backquotes as it is, anything else escaped (``md_escape``)."""
    t = str(text)
    return t if re.fullmatch(r"`[a-z0-9-]+`", t) else md_escape(t)


def _counts(rows: Sequence[Mapping[str, Any]], field_name: str) -> str:
    counts: dict[str, int] = {}
    for r in rows:
        counts[r[field_name]] = counts.get(r[field_name], 0) + 1
    return f"{len(rows)} claims: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def _where(r: PaperRow) -> str:
    """The table, figure or (the dataset claims) the paper's dataset text a claim row is about."""
    return str(r["table"] or r.get("figure") or ("dataset text" if r.get("kind") == Kind.DATASET else ""))


def _holds_text(h: bool | None) -> str:
    return "" if h is None else ("yes" if h else "NO")


def paper_report(rows: Sequence[PaperRow], markdown: bool = False) -> str:
    """The ``claims --paper`` report: per claim its statement, stated and recomputed values, agreement and
    whether its qualitative form holds on the paper's data."""
    if markdown:
        head = ["claim", "table", "statement", "stated", "recomputed", "agreement", "form holds", "detail"]
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            out.append("| " + " | ".join(_md(x) for x in (
                f"`{r['id']}`", _where(r), r["text"], ", ".join(r["stated"]),
                ", ".join(r["recomputed"]), r["agreement"], _holds_text(r["holds"]), r["detail"])) + " |")
        return "\n".join(out) + f"\n\n{_counts(rows, 'agreement')}\n"
    out = []
    for r in rows:
        out.append(f"{r['id']}  [{_where(r)}]  {r['agreement'].upper()}")
        out.append(f"    {r['text']}")
        facts = []
        if r["stated"]:
            facts.append(f"stated {', '.join(r['stated'])}")
        if r["recomputed"]:
            facts.append(f"recomputed {', '.join(r['recomputed'])}")
        if r["holds"] is not None:
            facts.append(f"form holds: {_holds_text(r['holds'])} ({r['form']})")
        if facts:
            out.append("    " + "; ".join(facts))
        if r["detail"]:
            out.append(f"    detail: {r['detail']}")
    return "\n".join(out) + f"\n\n{_counts(rows, 'agreement')}"


def _intervals_text(r: ResultRow) -> str:
    return "; ".join(f"{fmt(iv['delta'], 3, True)} [{fmt(iv['ci_low'], 3, True)}, {fmt(iv['ci_high'], 3, True)}]"
                     if "delta" in iv else iv["note"] for iv in r["intervals"])


def _row_seeds(r: ResultRow) -> str:
    """The seeds a verdict rests on, as the reports print them (none for a claim whose inputs are missing)."""
    if r["verdict"] == Verdict.MISSING:
        return ""
    return seeds_text(r.get("seeds") or [])


def verdict_counts(rows: Sequence[ResultRow], left_out: int = 0) -> str:
    """The summary line of a results report: the claims checked first, by verdict, then those whose inputs are
    missing (``left_out``: rows of such claims left out of the report, ``--applicable``)."""
    counts = {v: sum(r["verdict"] == v for r in rows) for v in Verdict}
    missing = counts.pop(Verdict.MISSING) + left_out
    checked = sum(counts.values())
    by = ", ".join(f"{n} {v}" for v, n in counts.items() if n)
    total = len(rows) + left_out
    line = f"{total} claim{'s' if total != 1 else ''}: {checked} checked on these results" + (f" ({by})" if by else "")
    if missing:
        line += f", {missing} inputs missing" + (" (left out: --applicable)" if left_out else "")
    return line


def verdict_legend(markdown: bool = False) -> str:
    """What each verdict means, one line each."""
    if markdown:
        return "\n".join(f"- **{v}**: {md_escape(VERDICT_MEANING[v])}" for v in Verdict)
    return "\n".join(f"  {v}: {VERDICT_MEANING[v]}" for v in Verdict)


def results_report(rows: Sequence[ResultRow], notes: Sequence[str] = (), markdown: bool = False,
                   left_out: int = 0) -> str:
    """The ``claims --results`` report: per claim the verdict, the form checked, the intervals, the seeds it rests
    on and why; then the counts (``verdict_counts``), the verdicts' legend and the notes."""
    if markdown:
        head = ["claim", "verdict", "form checked", "intervals (95%)", "seeds", "detail"]
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            out.append("| " + " | ".join(_md(x) for x in (f"`{r['id']}`", r["verdict"], r["form"], _intervals_text(r),
                                                           _row_seeds(r), r["detail"])) + " |")
        return ("\n".join(out) + f"\n\n{verdict_counts(rows, left_out)}\n\nVerdicts:\n\n{verdict_legend(True)}\n"
                + "".join(f"\nnote: {md_escape(n)}" for n in notes))
    out = []
    for r in rows:
        out.append(f"{r['id']}  [{r['table'] or 'figure'}]  {r['verdict'].upper()}")
        out.append(f"    {r['text']}")
        out.append(f"    checked: {r['form']}")
        if _row_seeds(r):
            out.append(f"    on: {_row_seeds(r)}")
        if r["intervals"]:
            out.append(f"    intervals (95%): {_intervals_text(r)}")
        if r["detail"]:
            out.append(f"    detail: {r['detail']}")
    tail = "".join(f"\nnote: {n}" for n in notes)
    return "\n".join(out) + f"\n\n{verdict_counts(rows, left_out)}\nverdicts:\n{verdict_legend()}" + tail


def render_results(rows: Sequence[ResultRow], notes: Sequence[str] = (), fmt_name: str = "text",
                   only_applicable: bool = False) -> str:
    """``check_results``' rows as ``claims --results`` prints them (``text``, ``markdown`` or ``json``), all of them
    or (``only_applicable``) those of the claims the results can check, the others counted in the summary line.
    The JSON is ``{"claims", "notes", "summary", "verdicts"}`` (``verdicts``: the legend)."""
    shown = applicable(rows) if only_applicable else list(rows)
    left_out = len(rows) - len(shown)
    if fmt_name == "json":
        return json.dumps({"claims": shown, "notes": list(notes), "summary": verdict_counts(shown, left_out),
                           "verdicts": {str(v): VERDICT_MEANING[v] for v in Verdict}}, indent=2) + "\n"
    return results_report(shown, notes, markdown=fmt_name == "markdown", left_out=left_out)

