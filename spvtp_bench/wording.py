"""Shared wording: the table of metric columns, the schema names of the summaries, the order of the prompt
conditions and the number formats that every renderer and writer uses.

One table each. ``METRIC_COLUMNS`` names every metric of the paper once (label, unit, precision), and every
heading is derived from it: ``Pos.L2 cm`` in a terminal table (``MetricColumn.header``), ``Pos.L2 (cm)`` on an
axis or the leaderboard page (``metric_label``), ``dPos.L2 (cm)`` in a comparison (``compare_label``). Two
precisions are in use, each on its own outputs: ``UNIFORM_DECIMALS`` (2 for every metric, rates included: the
terminal tables of ``score`` and ``leaderboard``) and a metric's own ``MetricColumn.decimals`` (rates 1,
errors 2, Rot6D 4: the leaderboard page and the README's SPOT table).

Every number goes through ``fmt_num``, so no table prints a signed zero (``-0.00``); prompt conditions are listed
in the paper's order (``condition_order``: correct, shuffles, swap, jitters, scales, missing prompts). This
module sits low (above ``submission``, whose contract lists the conditions), so ``scoring``, ``analysis`` and
``reporting`` use it without importing one another.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from .submission.contract import KNOWN_CONDITIONS

# ----------------------------------------------------------------------------------------------------------
# schema names of the files ``score`` writes

#: ``OUT/<scope>/summary.json`` (``summary.schema.json``)
SUMMARY_SCHEMA = "spvtp-summary"
#: ``OUT/phases/summary.json``
PHASE_SCHEMA = "spvtp-phase-summary"
#: ``OUT/pick_place/summary.json``
PICK_PLACE_SCHEMA = "spvtp-pick-place-summary"


# ----------------------------------------------------------------------------------------------------------
# metric columns


@dataclass(frozen=True)
class MetricColumn:
    """How one metric is named and printed.

    Attributes:
        key: its key in ``summary.json`` (``metrics.core.VALUE_KEYS``).
        label: short name, e.g. ``Pos.L2``, ``S@2``, ``C@10``.
        unit: ``cm``, ``deg``, ``mm``, ``%`` or ``""`` (Rot6D L2 has none).
        decimals: its own precision (rates 1, errors 2, Rot6D 4), where a precision per metric is shown.
        long_label: the name spelled out where there is room (``Combined@10``); ``label`` when empty.
    """

    key: str
    label: str
    unit: str
    decimals: int
    long_label: str = ""

    @property
    def header(self) -> str:
        """Terminal-table heading: ``Pos.L2 cm``, ``S@2 %``."""
        return f"{self.label} {self.unit}" if self.unit else self.label

    @property
    def axis_label(self) -> str:
        """Axis and page label: ``Pos.L2 (cm)``, ``Rot6D L2``."""
        return f"{self.label} ({self.unit})" if self.unit else self.label

    @property
    def delta_unit(self) -> str:
        """The unit of a difference: percentage points for rates, else the metric's unit."""
        return "pp" if self.unit == "%" else self.unit

    @property
    def compare_label(self) -> str:
        """A difference's label in ``compare``'s table: ``dPos.L2 (cm)``, ``dCombined@10 (pp)``."""
        name = f"d{self.long_label or self.label}"
        return f"{name} ({self.delta_unit})" if self.unit else name

    @property
    def delta_header(self) -> str:
        """A difference's terminal-table heading: ``dFDE cm``, ``dS@10 pp``."""
        return f"d{self.label} {self.delta_unit}" if self.unit else f"d{self.label}"


#: every metric of the paper, in table order: the main table's metrics (``N_MAIN_COLUMNS``) first
METRIC_COLUMNS: tuple[MetricColumn, ...] = (
    MetricColumn("pos_l2_cm", "Pos.L2", "cm", 2),
    MetricColumn("fde_cm", "FDE", "cm", 2),
    MetricColumn("rot_geo_deg", "Rot.geo", "deg", 2),
    MetricColumn("grip_l1_mm", "Grip.L1", "mm", 2),
    MetricColumn("s2_pct", "S@2", "%", 1),
    MetricColumn("s5_pct", "S@5", "%", 1),
    MetricColumn("s10_pct", "S@10", "%", 1),
    MetricColumn("g_end_pct", "G-end", "%", 1),
    MetricColumn("combined10_pct", "C@10", "%", 1, "Combined@10"),
    MetricColumn("rot_geo_end_deg", "Rot.geo end", "deg", 2),
    MetricColumn("rot6d_l2", "Rot6D L2", "", 4),
    MetricColumn("r10_pct", "R@10", "%", 1),
    MetricColumn("r20_pct", "R@20", "%", 1),
    MetricColumn("combined5_pct", "C@5", "%", 1, "Combined@5"),
)
#: how many of ``METRIC_COLUMNS`` the main tables show
N_MAIN_COLUMNS = 9
#: the one precision of the terminal tables of ``score`` and ``leaderboard``: every metric with 2 decimals, rates
#: included (the page shows a rate with its own ``MetricColumn.decimals``, 1)
UNIFORM_DECIMALS = 2

_BY_KEY = {c.key: c for c in METRIC_COLUMNS}


def metric_column(key: str) -> MetricColumn:
    """The column of ``key`` (a ``KeyError`` for a key that is not a metric of the paper)."""
    return _BY_KEY[key]


def metric_columns(keys: Iterable[str]) -> tuple[MetricColumn, ...]:
    """The columns of ``keys``, in that order (a README table's chosen metrics, say)."""
    return tuple(_BY_KEY[k] for k in keys)


def metric_label(metric: str) -> str:
    """``Pos.L2 (cm)``: the axis and page label of a metric; an unknown key is shown as it is."""
    return _BY_KEY[metric].axis_label if metric in _BY_KEY else metric


def higher_is_better(metric: str) -> bool:
    """Success rates (``*_pct``) rank high first; errors rank low first."""
    return metric.endswith("_pct")


# ----------------------------------------------------------------------------------------------------------
# prompt conditions


def condition_key(c: str) -> tuple[int, str]:
    """Sort key of a prompt condition: the paper's order (the contract's ``KNOWN_CONDITIONS``, which is
    ``harness.prompts.CONDITIONS``), unknown ones last by name."""
    return (KNOWN_CONDITIONS.index(c) if c in KNOWN_CONDITIONS else len(KNOWN_CONDITIONS), c)


def condition_order(conditions: Iterable[str]) -> list[str]:
    """The conditions in the paper's order (``condition_key``)."""
    return sorted(conditions, key=condition_key)


# ----------------------------------------------------------------------------------------------------------
# numbers and terminal tables


def fmt_num(value: float, decimals: int, signed: bool = False) -> str:
    """``value`` with ``decimals`` decimals (and its sign when ``signed``), never a signed zero: a value that rounds
    to zero prints as ``0.00`` (``+0.00`` when signed), whatever side of zero it lies on."""
    text = f"{value:+.{decimals}f}" if signed else f"{value:.{decimals}f}"
    if text[:1] == "-" and float(text) == 0.0:
        text = ("+" if signed else "") + text[1:]
    return text


def fmt_cell(value: Any, decimals: int) -> str:
    """A leaderboard cell: ``value`` with ``decimals`` decimals, or an en dash when there is none."""
    return "–" if value is None else f"{value:.{decimals}f}"


def render(rows: list[list[str]], header: list[str]) -> str:
    """A terminal table: the first column left-aligned, the others right-aligned, a dashed rule under the header."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([line(header), "  ".join("-" * w for w in widths), *map(line, rows)])
