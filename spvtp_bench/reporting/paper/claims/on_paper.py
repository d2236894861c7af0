"""Checking the claims on the paper's own numbers (``claims --paper``): each stated value against the one
recomputed from the cells, at the printed precision or within the cells' rounding, and the qualitative form."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from ....errors import ConfigError
from ..tables import Num, bold_mismatches, fmt, load_paper_table
from .catalogue import select
from .catalogue.dataset import DATASET, DATASET_SOURCE
from .model import Agreement, Claim, Kind, PaperRow, Ref, Stated

#: what a table's bold marks, as the bold check says it
_BOLD_MEANING = {"best": "the best cell of each column (within a group)", "excludes_zero": "intervals that exclude "
                 "zero", "none": "nothing (no cell is bold)"}


def _printed(ref: Ref) -> Num | None:
    """The paper's printed number of a table cell (None where the cell is empty)."""
    assert ref.table is not None
    t = load_paper_table(ref.table)
    part = t.part_with_column(ref.column)
    _, _, row = t.find(ref.row, ref.group, part.name)
    return row.cells[part.column_index(ref.column)][ref.index]


def paper_value(ref: Ref) -> tuple[float, float] | None:
    """(printed value, half a unit of its last digit) of a paper cell; None for a figure's role."""
    if ref.table is None:
        return None
    if ref.table == DATASET_SOURCE:
        return DATASET[ref.column]
    n = _printed(ref)
    if n is None:
        return None
    v = {"value": n.value, "std": n.std, "ci_low": n.ci_low, "ci_high": n.ci_high}[ref.stat]
    if v is None:
        raise ConfigError(f"{ref.label()}: the paper prints no {ref.stat} there")
    return float(v), n.half_unit()


def stated_values(claim: Claim) -> tuple[Stated, ...]:
    """What the claim compares with: its sentence's numbers, or (a consistency check) the cells its ``printed``
    refs print, in their order."""
    if not claim.printed:
        return claim.stated
    out = []
    for k in claim.printed:
        n = _printed(claim.refs[k])
        assert n is not None
        out.append(Stated(n.value, n.decimals))
    return tuple(out)


def _row(claim: Claim, stated: list[str], recomputed: list[str], agreement: Agreement, holds: bool | None,
         detail: str, per_value: list[Agreement] | None = None, text: str | None = None) -> PaperRow:
    """A claim's row of ``check_paper`` (``per_value`` where it has recomputed values)."""
    row: dict[str, Any] = {"id": claim.id, "table": claim.table, "section": claim.section, "kind": claim.kind,
                           "text": claim.text if text is None else text, "form": claim.form, "figure": claim.figure,
                           "stated": stated, "recomputed": recomputed, "agreement": agreement}
    if per_value is not None:
        row["per_value"] = per_value
    row.update(holds=holds, detail=detail)
    return cast(PaperRow, row)


def _bold_row(claim: Claim) -> PaperRow:
    """What bold marks in the claim's table, against the table's bold rule."""
    assert claim.table is not None
    t = load_paper_table(claim.table)
    bad = bold_mismatches(t)
    return _row(claim, [], [], Agreement.AGREES if not bad else Agreement.DISAGREES, None, "; ".join(bad),
                text=f"bold in {claim.table} marks {_BOLD_MEANING[t.bold]}")


def _agreement(stated: Stated, recomputed: float, low: float, high: float) -> Agreement:
    """A stated value against the recomputed one, and against its range under the cells' rounding."""
    hu = 0.5 * 10.0 ** -stated.decimals if stated.decimals else 0.0  # a count agrees only when equal
    if abs(recomputed - stated.value) <= hu + 1e-9:
        return Agreement.AGREES
    if low - hu - 1e-9 <= stated.value <= high + hu + 1e-9:
        return Agreement.WITHIN_ROUNDING
    return Agreement.DISAGREES


def check_claim_on_paper(claim: Claim) -> PaperRow:
    """Stated against recomputed values (and the qualitative form) on the paper's own table data."""
    if claim.kind == Kind.BOLD:
        return _bold_row(claim)
    stated = stated_values(claim)
    if claim.figure is not None:
        return _row(claim, [s.text() for s in stated], [], Agreement.NO_TABLE, None,
                    f"stated on {claim.figure}, whose values the paper does not print")
    looked = {k: paper_value(r) for k, r in claim.refs.items()}
    values = {k: x[0] for k, x in looked.items() if x is not None}
    halves = {k: x[1] for k, x in looked.items() if x is not None}
    for k, factor in claim.rescale.items():  # into the units of the place it is compared with
        values[k] = values[k] * factor
        halves[k] *= factor
    ok, detail = claim.evaluate(values)
    if claim.compute is None:
        return _row(claim, [], [], Agreement.QUALITATIVE, ok, detail)
    rec = [float(x) for x in claim.compute(values)]
    lo, hi = _rounding_range(claim, values, halves, len(rec))
    agree = [_agreement(s, r, a, b) for s, r, a, b in zip(stated, rec, lo, hi)]
    overall = (Agreement.DISAGREES if Agreement.DISAGREES in agree else
               Agreement.WITHIN_ROUNDING if Agreement.WITHIN_ROUNDING in agree else Agreement.AGREES)
    return _row(claim, [s.text() for s in stated], [_recomputed_text(r, s) for s, r in zip(stated, rec)], overall,
                ok, detail, per_value=agree)


def _recomputed_text(value: float, stated: Stated) -> str:
    """A recomputed value with one decimal more than the stated one (a whole count as a count)."""
    if stated.decimals <= 0 and float(value).is_integer():
        return f"{value:,.0f}" + (stated.unit if stated.decimals < 0 else "")
    return fmt(value, max(stated.decimals, 0) + 1) + (stated.unit if stated.decimals < 0 else "")


def _rounding_range(claim: Claim, values: dict[str, float], halves: dict[str, float], n: int
                    ) -> tuple[list[float], list[float]]:
    """The range of each recomputed value when every input moves within half a unit of its last printed digit
    (evaluated at the corners of that box; the claims' formulas are monotone in each input)."""
    assert claim.compute is not None
    names = [k for k in values if k in halves]
    used = [k for k in names if _depends(claim, values, k)]
    if len(used) > 12:
        rec = [float(x) for x in claim.compute(values)]
        return rec, rec
    lo, hi = [np.inf] * n, [-np.inf] * n
    for signs in itertools.product((-1.0, 1.0), repeat=len(used)):
        moved = dict(values)
        for k, s in zip(used, signs):
            moved[k] = values[k] + s * halves[k]
        r = claim.compute(moved)
        lo = [min(a, float(b)) for a, b in zip(lo, r)]
        hi = [max(a, float(b)) for a, b in zip(hi, r)]
    return lo, hi


def _depends(claim: Claim, values: dict[str, float], k: str) -> bool:
    assert claim.compute is not None
    moved = dict(values)
    moved[k] = values[k] + 1.0
    return list(claim.compute(moved)) != list(claim.compute(values))


def check_paper(ids: Sequence[str] | None = None) -> list[PaperRow]:
    """Every claim (or those of ``ids``) recomputed from the paper's table data."""
    return [check_claim_on_paper(c) for c in select(ids)]
