"""The small pieces the catalogue writes claims with: the keys and grids of refs, the printed numbers, and the
predicates of the qualitative forms (``best``, ``strictly``, ``every`` ...), each on a claim's ``Values``.

A predicate returns True or False, or None where the cells it needs are unknown; those that say what failed
return ``(ok, what)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

from .model import Ref, Stated, Values

#: "similar", "nearly unchanged", "close": a relative change below this
SIMILAR = 0.05

Better = Literal["lower", "higher"]
Direction = Literal["up", "down"]
Check = tuple[bool | None, str]  # a predicate's answer and, where it fails, what failed


def key(row: str, column: str, group: str | None = None, index: int = 0) -> str:
    """The name of a cell in a claim's refs: ``GROUP|ROW|COLUMN|INDEX``, the group and a zero index left out."""
    return "|".join(x for x in (group, row, column, str(index) if index else None) if x)


def grid(table: str, rows: Sequence[str], columns: Sequence[str | tuple[str, int]],
         groups: Sequence[str | None] = (None,)) -> dict[str, Ref]:
    """The refs of every (group, row, column) of a table, by ``key``; a column ``(label, i)`` is the i-th value of
    a multi-value cell."""
    out = {}
    for g in groups:
        for r in rows:
            for c in columns:
                col, idx = (c, 0) if isinstance(c, str) else c
                out[key(r, col, g, idx)] = Ref(table, r, col, idx, g)
    return out


def stated(*values: str, unit: str = "") -> tuple[Stated, ...]:
    """Stated numbers from their printed text (``"2.49"`` has 2 decimals)."""
    return tuple(Stated(float(v), len(v.split(".")[1]) if "." in v else 0, unit) for v in values)


def rel(a: float, b: float) -> float:
    """100 * (a / b - 1): a's change against b, in percent (NaN against zero, so no comparison holds)."""
    return 100.0 * (a / b - 1.0) if b else float("nan")


def values_of(v: Values, keys: Sequence[str]) -> list[float] | None:
    """The values of ``keys``, or None when one of them is unknown."""
    out = [v.get(k) for k in keys]
    return None if any(x is None for x in out) else [float(x) for x in out if x is not None]


def best(v: Values, subject: str, others: Sequence[str], better: Better) -> bool | None:
    """The subject is (or ties) the best of itself and the others that are known; None when it or all of them
    are unknown."""
    s = v.get(subject)
    known = [v[k] for k in others if k != subject and v.get(k) is not None]
    if s is None or not known:
        return None
    return s <= min(known) if better == "lower" else s >= max(known)


def strictly(values: Sequence[float], direction: Direction) -> bool:
    """Each value above (``up``) or below (``down``) the one before."""
    pairs = list(zip(values, values[1:]))
    return all(b > a for a, b in pairs) if direction == "up" else all(b < a for a, b in pairs)


def every(checks: Sequence[Check]) -> Check:
    """All of ``(ok, what)``: False with the failing ``what``s, None when some are unknown and none failed."""
    failed = [w for ok, w in checks if ok is False]
    if failed:
        return False, "; ".join(failed)
    if any(ok is None for ok, _ in checks):
        return None, "some cells are missing"
    return True, ""


def lower_than(v: Values, subjects: Sequence[str], other: Callable[[str], str]) -> Check:
    """Each known subject is below its ``other(subject)``."""
    checks: list[Check] = [(v[k] < v[other(k)], f"{k.replace('|', ': ')} is not lower")
                           for k in subjects if v.get(k) is not None and v.get(other(k)) is not None]
    return every(checks) if checks else (None, "no prompt variant given")


def best_checks(v: Values, rows: Sequence[str], subject: str, columns: Sequence[tuple[str, int, Better]],
                groups: Sequence[str | None] = (None,)) -> Check:
    """``subject`` is the best row of each (column, index, better) in every group."""
    checks = []
    for g in groups:
        for col, idx, better in columns:
            ok = best(v, key(subject, col, g, idx), [key(r, col, g, idx) for r in rows], better)
            checks.append((ok, f"{g + ': ' if g else ''}{subject} is not the best in {col}"
                                + (f" [{idx}]" if idx else "")))
    return every(checks)
