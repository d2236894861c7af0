"""The records of the claims: a cell (``Ref``), a printed number (``Stated``), a difference (``Diff``), a claim
(``Claim``), their enums (``Kind``, ``Expect``, ``Agreement``, ``Verdict``) and the rows the checks give
(``PaperRow``, ``ResultRow``, ``DifferenceInterval``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, NotRequired, TypedDict

from ....errors import ConfigError
from ..tables import fmt

#: a claim's cells: ref name -> value (None, or absent, where a partial claim lacks it)
Values = Mapping[str, Any]
#: a claim's qualitative form on its cells: holds, fails or is unknown (None), with what failed
Holds = Callable[[Values], "bool | None | tuple[bool | None, str]"]
#: the numbers a claim's sentence states, recomputed from its cells
Compute = Callable[[Values], Sequence[float]]


class Kind(StrEnum):
    """What a claim checks."""

    SENTENCE = "sentence"  # a quantitative sentence of the paper
    CONSISTENCY = "consistency"  # the paper against itself: a quantity it prints in two places
    BOLD = "bold"  # what bold marks in one table
    DATASET = "dataset"  # the dataset text against the statistics


class Expect(StrEnum):
    """The sign a difference ``a - b`` is expected to have."""

    LOWER = "<0"
    HIGHER = ">0"
    SAME = "~0"  # no difference: the interval includes zero


class Agreement(StrEnum):
    """A stated value against the one recomputed from the paper's cells (``claims --paper``)."""

    AGREES = "agrees"
    WITHIN_ROUNDING = "agrees within the cells' rounding"
    DISAGREES = "disagrees"
    NO_TABLE = "no table data"  # stated on a figure, whose values the paper does not print
    QUALITATIVE = "qualitative"  # the sentence states no number


class Verdict(StrEnum):
    """A claim's verdict on the user's results (``check_claim_on_results``; ``VERDICT_MEANING`` says each)."""

    REPRODUCED = "reproduced"
    PARTLY = "partly checked"
    NOT_REPRODUCED = "not reproduced"
    NOT_ENOUGH = "not enough data"
    MISSING = "inputs missing"


#: the legend of every results report
VERDICT_MEANING: dict[Verdict, str] = {
    Verdict.REPRODUCED: "the form holds on every cell of the claim, at the seeds all its rows share, and every "
                        "difference it makes has a paired interval that agrees",
    Verdict.PARTLY: "the form holds (with every interval it has) on the cells these results fill, but they fill only "
                    "N of the claim's M cells",
    Verdict.NOT_REPRODUCED: "the form fails, or a \"no difference\" interval excludes zero",
    Verdict.NOT_ENOUGH: "the rows share no seed; a difference has no interval, or one that includes zero or rests on "
                        "too few episodes; a phase or pick/place group has too few episodes; a cell has no samples; "
                        "or a claim on the spread over seeds has fewer than two seeds in common",
    Verdict.MISSING: "no results were given for a row the claim needs",
}


@dataclass(frozen=True)
class Ref:
    """One value of a table cell: ``table`` (None for a figure's role), ``row``, ``column`` label (a metric key for
    a figure role), ``index`` into a multi-value cell, ``group``, and ``stat`` (value, std, ci_low, ci_high)."""

    table: str | None
    row: str
    column: str
    index: int = 0
    group: str | None = None
    stat: str = "value"

    def label(self) -> str:
        g = f"{self.group}/" if self.group else ""
        s = f" ({self.stat})" if self.stat != "value" else ""
        sub = f"[{self.index}]" if self.index else ""
        return f"{self.table or 'figure'}: {g}{self.row}, {self.column}{sub}{s}"


@dataclass(frozen=True)
class Stated:
    """A number the sentence prints, with its decimals and unit. A count prints with thousands separators; a
    round figure ("about 50", "roughly 110K") has negative ``decimals``: agreement within half a unit of its last
    significant digit (5 steps, 5K samples)."""

    value: float
    decimals: int
    unit: str = ""

    def text(self) -> str:
        if self.decimals < 0:
            return f"about {self.value:,.0f}{self.unit}"
        if self.decimals == 0:
            return f"{self.value:,.0f}{self.unit}"
        return fmt(self.value, self.decimals) + self.unit


@dataclass(frozen=True)
class Diff:
    """A difference the claim makes: ``a - b`` of two of its refs, with the sign it is expected to have."""

    a: str
    b: str
    expect: Expect


@dataclass(frozen=True)
class Claim:
    """One quantitative statement of the paper, tied to the cells it is computed from.

    ``refs`` names its cells; ``stated`` the numbers its sentence prints and ``compute`` how to recompute them
    from the cells; ``holds`` its qualitative form (a direction, an ordering, "the best", "most of the gain");
    ``diffs`` the differences it makes, each given a paired interval on results. A ``partial`` claim is checked on
    the cells the results fill (a "best of the methods given"); a ``paper_only`` one is not checked on results.

    A consistency check (``Kind.CONSISTENCY``) compares with the cells its ``printed`` refs print, in that order,
    rather than with numbers of a sentence; ``rescale`` puts a ref's printed value in the units of the place it is
    compared with (ref name -> factor: 10 for a length printed in cm against one printed in mm).
    """

    id: str
    table: str | None
    section: str
    text: str
    form: str
    refs: dict[str, Ref]
    stated: tuple[Stated, ...] = ()
    compute: Compute | None = None
    holds: Holds | None = None
    diffs: tuple[Diff, ...] = ()
    figure: str | None = None
    paper_only: bool = False
    partial: bool = False
    kind: Kind = Kind.SENTENCE
    printed: tuple[str, ...] = ()
    rescale: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        named = [d.a for d in self.diffs] + [d.b for d in self.diffs] + list(self.printed) + list(self.rescale)
        unknown = [k for k in named if k not in self.refs]
        if unknown:
            raise ConfigError(f"claim {self.id} names cells it has no ref for: {', '.join(unknown)}",
                              fix="name only keys of its refs in diffs, printed and rescale")

    def evaluate(self, values: Values) -> tuple[bool | None, str]:
        """Whether the qualitative form holds on ``values`` (None: unknown, e.g. a cell it needs is missing),
        with what failed."""
        if self.holds is None:
            return None, ""
        try:
            out = self.holds(values)
        except (TypeError, KeyError):  # a cell the form needs is missing
            return None, "some cells are missing"
        if isinstance(out, tuple):
            return out[0], out[1]
        return (None if out is None else bool(out)), ""


# ----------------------------------------------------------------------------------------------------------
# the rows of the checks (what ``claims --format json`` and a report's claims.json hold)


class PaperRow(TypedDict):
    """One claim checked on the paper's own numbers (``check_claim_on_paper``)."""

    id: str
    table: str | None
    section: str
    kind: Kind
    text: str
    form: str
    figure: str | None
    stated: list[str]
    recomputed: list[str]
    agreement: Agreement
    per_value: NotRequired[list[Agreement]]  # the agreement of each stated value, where it has recomputed ones
    holds: bool | None
    detail: str


class PairedInterval(TypedDict):
    """The hierarchical paired bootstrap interval of a difference of two cells (``paired_interval``)."""

    delta: float
    ci_low: float
    ci_high: float
    n_episodes: int
    n_samples: int
    seeds: list[int]
    few_episodes: bool


class DifferenceInterval(TypedDict):
    """One difference of a claim on results: its interval (the fields of ``PairedInterval``), or why it has
    none (``note``)."""

    difference: str
    expect: Expect
    note: NotRequired[str]
    delta: NotRequired[float]
    ci_low: NotRequired[float]
    ci_high: NotRequired[float]
    n_episodes: NotRequired[int]
    n_samples: NotRequired[int]
    seeds: NotRequired[list[int]]
    few_episodes: NotRequired[bool]


class ResultRow(TypedDict):
    """One claim checked on the user's results (``check_claim_on_results``)."""

    id: str
    table: str | None
    section: str
    kind: Kind
    text: str
    form: str
    verdict: Verdict
    seeds: list[Any]  # the seeds the verdict rests on (None: a seed not recorded)
    values: dict[str, Any]  # cell label -> the value compared
    intervals: list[DifferenceInterval]
    detail: str
