"""The paper's quantitative sentences as checkable statements, each tied to the table cells it is computed from.

A ``Claim`` names its cells (``Ref``: table, row, column), the numbers its sentence states, how to recompute
them from the cells (``compute``) and its qualitative form (``holds``: a direction, an ordering, "the best",
"most of the gain"). Two checks use it:

- ``check_paper`` recomputes every claim from the paper's own table data and reports the stated value, the
  recomputed one and whether they agree at the printed precision (or only within the rounding of the cells the
  sentence is computed from), so an inconsistency in the paper is a row, not silence. It also checks the paper's
  tables against each other (rows printed twice, the derived columns, what bold marks).
- ``check_results`` evaluates each claim's qualitative form on the user's results (score outputs found for the
  table rows by name, or by prompt variant), at the seeds all the claim's rows share (each cell the mean of its
  per-seed values over them), with the hierarchical paired bootstrap interval where the claim is a difference,
  and says reproduced / partly checked / not reproduced / not enough data / inputs missing (``Verdict``) and on
  which seeds.

Claims on the architecture ablations are stated on figures, whose numbers are not in the paper: ``check_paper``
lists them without a recomputed value, ``check_results`` checks them on results named after the figure's roles
(``diffusion``, ``flow``, ``K=0`` ... ``K=12``, ``frozen``, ``fine-tuned``).
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ConfigError
from .episodes import EpisodeCounter
from .results import Results, block_seeds
from .rows import cell_for, compared_settings, metric_block
from .tables import TABLE_LABELS, PaperTable, bold_mismatches, fmt, load_paper_table, md_escape

V = Mapping[str, Any]  # ref name -> value (None where a partial claim lacks it)
Holds = Callable[[V], "bool | None | tuple[bool | None, str]"]


class Verdict(StrEnum):
    """A claim's verdict on the user's results (``check_claim_on_results``; ``VERDICT_MEANING`` says each)."""

    REPRODUCED = "reproduced"
    PARTLY = "partly checked"
    NOT_REPRODUCED = "not reproduced"
    NOT_ENOUGH = "not enough data"
    MISSING = "inputs missing"


REPRODUCED, PARTLY, NOT_REPRODUCED = Verdict.REPRODUCED, Verdict.PARTLY, Verdict.NOT_REPRODUCED
NOT_ENOUGH, MISSING = Verdict.NOT_ENOUGH, Verdict.MISSING
#: the legend of every results report
VERDICT_MEANING: dict[Verdict, str] = {
    REPRODUCED: "the form holds on every cell of the claim, at the seeds all its rows share, and every difference "
                "it makes has a paired interval that agrees",
    PARTLY: "the form holds (with every interval it has) on the cells these results fill, but they fill only N of "
            "the claim's M cells",
    NOT_REPRODUCED: "the form fails, or a \"no difference\" interval excludes zero",
    NOT_ENOUGH: "the rows share no seed; a difference has no interval, or one that includes zero or rests on too "
                "few episodes; a phase or pick/place group has too few episodes; a cell has no samples; or a "
                "claim on the spread over seeds has fewer than two seeds in common",
    MISSING: "no results were given for a row the claim needs",
}
#: agreement of a stated value with the one recomputed from the paper's cells
AGREES, WITHIN_ROUNDING, DISAGREES = "agrees", "agrees within the cells' rounding", "disagrees"
NO_TABLE, QUALITATIVE = "no table data", "qualitative"
#: "similar", "nearly unchanged", "close": a relative change below this
SIMILAR = 0.05

EB, BR, PI, PH = "external-baselines", "baseline-results", "prompt-interventions", "phase-analysis"
PP, HC, CI, PN = "pick-place-analysis", "pick-place-high-confidence", "baseline-confidence-intervals", "prompt-noise"
AP, IS, OE = "additional-prompt-metrics", "information-source-controls", "observation-encoder-control"
VLA, OH, ET, ES = ("vla-instance-id-diagnostic", "openvla-history-diagnostic", "ablation-vision-encoder-type",
                   "ablation-vision-encoder-size")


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
    """A difference the claim makes, ``a - b`` of two refs, expected ``<0``, ``>0`` or ``~0`` (no difference)."""

    a: str
    b: str
    expect: str


@dataclass(frozen=True)
class Claim:
    """One quantitative statement of the paper (see the module docstring)."""

    id: str
    table: str | None
    section: str
    text: str
    form: str
    refs: dict[str, Ref]
    stated: tuple[Stated, ...] = ()
    compute: Callable[[V], Sequence[float]] | None = None
    holds: Holds | None = None
    diffs: tuple[Diff, ...] = ()
    figure: str | None = None
    paper_only: bool = False
    partial: bool = False
    kind: str = "sentence"  # sentence | consistency | bold


# ----------------------------------------------------------------------------------------------------------
# small helpers for the claim list


def R(table: str | None, row: str, column: str, index: int = 0, group: str | None = None, stat: str = "value") -> Ref:
    return Ref(table, row, column, index, group, stat)


def S(*values: str, unit: str = "") -> tuple[Stated, ...]:
    """Stated numbers from their printed text (``"2.49"`` has 2 decimals)."""
    return tuple(Stated(float(v), len(v.split(".")[1]) if "." in v else 0, unit) for v in values)


def rel(a: float, b: float) -> float:
    """100 * (a / b - 1): a's change against b, in percent (NaN against zero, so no comparison holds)."""
    return 100.0 * (a / b - 1.0) if b else float("nan")


def _vals(v: V, keys: Sequence[str]) -> list[float] | None:
    out = [v.get(k) for k in keys]
    return None if any(x is None for x in out) else [float(x) for x in out if x is not None]


def best(v: V, subject: str, others: Sequence[str], better: str) -> bool | None:
    """The subject is (or ties) the best of itself and the others that are known; None when it or all of them
    are unknown."""
    s = v.get(subject)
    known = [v[k] for k in others if k != subject and v.get(k) is not None]
    if s is None or not known:
        return None
    return s <= min(known) if better == "lower" else s >= max(known)


def strictly(values: Sequence[float], direction: str) -> bool:
    pairs = list(zip(values, values[1:]))
    return all(b > a for a, b in pairs) if direction == "up" else all(b < a for a, b in pairs)


def every(checks: Sequence[tuple[bool | None, str]]) -> tuple[bool | None, str]:
    """All of ``(ok, what)``: False with the failing ``what``s, None when some are unknown and none failed."""
    failed = [w for ok, w in checks if ok is False]
    if failed:
        return False, "; ".join(failed)
    if any(ok is None for ok, _ in checks):
        return None, "some cells are missing"
    return True, ""


def lower_than(v: V, subjects: Sequence[str], other: Callable[[str], str]) -> tuple[bool | None, str]:
    """Each known subject is below its ``other(subject)``."""
    checks: list[tuple[bool | None, str]] = [(v[k] < v[other(k)], f"{k.replace('|', ': ')} is not lower")
                                             for k in subjects if v.get(k) is not None and v.get(other(k)) is not None]
    return every(checks) if checks else (None, "no prompt variant given")


def key(row: str, column: str, group: str | None = None, index: int = 0) -> str:
    return "|".join(x for x in (group, row, column, str(index) if index else None) if x)


def grid(table: str, rows: Sequence[str], columns: Sequence[str | tuple[str, int]],
         groups: Sequence[str | None] = (None,)) -> dict[str, Ref]:
    out = {}
    for g in groups:
        for r in rows:
            for c in columns:
                col, idx = (c, 0) if isinstance(c, str) else c
                out[key(r, col, g, idx)] = R(table, r, col, idx, g)
    return out


def best_checks(v: V, rows: Sequence[str], subject: str, columns: Sequence[tuple[str, int, str]],
                groups: Sequence[str | None] = (None,)) -> tuple[bool | None, str]:
    """``subject`` is the best row of each (column, index, better) in every group."""
    checks = []
    for g in groups:
        for col, idx, better in columns:
            ok = best(v, key(subject, col, g, idx), [key(r, col, g, idx) for r in rows], better)
            checks.append((ok, f"{g + ': ' if g else ''}{subject} is not the best in {col}"
                                + (f" [{idx}]" if idx else "")))
    return every(checks)


# ----------------------------------------------------------------------------------------------------------
# the claims, in the paper's order

PROMPT_ROWS = ("No prompt", "Target only", "Visual", "BBox", "BBox + visual")
MAIN_COLS = ("Pos. L2 (cm)", "FDE (cm)", "Rot. geo. (deg)", "Grip. L1 (mm)", "S@2 (%)", "S@5 (%)", "S@10 (%)")
LOWER = {"Pos. L2 (cm)", "FDE (cm)", "Rot. geo. (deg)", "Grip. L1 (mm)"}
VLAS = ("pi0.5", "SmolVLA", "OpenVLA-OFT", "GR00T N1.6", "SPOT")
PHASES = ("Approach FDE (cm)", "Pre-grasp FDE (cm)", "Grasp/occl. FDE (cm)", "Transport FDE (cm)",
          "Placement FDE (cm)")
SPLITS = ("Task half", "Contact +-15")
PP_ROWS = ("No prompt", "Target only", "BBox + visual")
NOISE = ("Jitter 2%", "Jitter 5%", "Jitter 10%", "Jitter 20%", "Scale 0.8", "Scale 0.9", "Scale 1.1", "Scale 1.2",
         "Missing object", "Missing target")
SCALES = ("Scale 0.8", "Scale 0.9", "Scale 1.1", "Scale 1.2")
JITTERS = ("Jitter 2%", "Jitter 5%", "Jitter 10%", "Jitter 20%")
AP_ROWS = ("No prompt", "Object only", "Target only", "Point prompt", "BBox prompt", "Visual prompt", "BBox + visual",
           "Shuffled object", "Shuffled target", "Role swap")
ENC_TYPES = ("PE-Base", "SigLIP-Base", "SAM-Base", "EVA2-Base", "DINOv2-Base")
ENC_SIZES = ("DINOv2-Small", "DINOv2-Base", "DINOv2-Large")
ENC_COLS = ("FDE (cm)", "Pos. L2 (cm)", "Rot. geo. (deg)", "Grip. L1 (mm)")
SCOPES = ("All", "Scene 1", "Scene 2", "Scene 3")
#: the roles of the ablation figures (results are named after them: --results flow=DIR)
FIGURE_ROLES = ("diffusion", "flow", "K=0", "K=4", "K=8", "K=12", "frozen", "fine-tuned")
FIG4 = ("fde_cm", "pos_l2_cm", "rot_geo_deg", "grip_l1_mm")


def _fig(roles: Sequence[str]) -> dict[str, Ref]:
    return {key(r, m): R(None, r, m) for r in roles for m in FIG4}


def _claims() -> list[Claim]:
    c: list[Claim] = []
    sec = "Comparison with External VLA Baselines"
    eb_main = grid(EB, VLAS, ("Pos. L2 (cm)", "FDE (cm)", "S@2 (%)", "S@5 (%)", "S@10 (%)"))
    c.append(Claim(
        "ext-spot-best-translation", EB, sec,
        "SPOT has the best overall translation performance and the highest S@2/5/10 scores.",
        "SPOT has the lowest Pos. L2 and FDE and the highest S@2, S@5 and S@10 of the methods given", eb_main,
        holds=lambda v: best_checks(v, VLAS, "SPOT", [(k, 0, "lower" if k in LOWER else "higher") for k in
                                                      ("Pos. L2 (cm)", "FDE (cm)", "S@2 (%)", "S@5 (%)", "S@10 (%)")]),
        partial=True))
    fde_sc = {f"{m}{k}": R(EB, m, f"Scene {k} FDE (cm)") for m in ("OpenVLA-OFT", "SPOT") for k in (1, 2, 3)}
    c.append(Claim(
        "ext-fde-margin-grows", EB, sec,
        "compared to OpenVLA-OFT, the FDE margin increases from 0.39 cm in Scene 1 to 6.60 and 7.64 cm in Scenes 2 "
        "and 3, respectively", "OpenVLA-OFT's FDE minus SPOT's is positive in every scene and grows from Scene 1 to 3",
        fde_sc, S("0.39", "6.60", "7.64", unit=" cm"),
        compute=lambda v: [v[f"OpenVLA-OFT{k}"] - v[f"SPOT{k}"] for k in (1, 2, 3)],
        holds=lambda v: (lambda m: m[0] > 0 and strictly(m, "up"))(
            [v[f"OpenVLA-OFT{k}"] - v[f"SPOT{k}"] for k in (1, 2, 3)]),
        diffs=tuple(Diff(f"SPOT{k}", f"OpenVLA-OFT{k}", "<0") for k in (1, 2, 3))))
    s10_sc = {f"{m}{k}": R(EB, m, f"Scene {k} S@10 (%)") for m in ("OpenVLA-OFT", "SPOT") for k in (1, 2, 3)}
    c.append(Claim(
        "ext-s10-margin-grows", EB, sec, "while the S@10 margin increases from 4.99% to 14.78% and 18.63%",
        "SPOT's S@10 minus OpenVLA-OFT's is positive in every scene and grows from Scene 1 to 3", s10_sc,
        S("4.99", "14.78", "18.63", unit=" pp"),
        compute=lambda v: [v[f"SPOT{k}"] - v[f"OpenVLA-OFT{k}"] for k in (1, 2, 3)],
        holds=lambda v: (lambda m: m[0] > 0 and strictly(m, "up"))(
            [v[f"SPOT{k}"] - v[f"OpenVLA-OFT{k}"] for k in (1, 2, 3)]),
        diffs=tuple(Diff(f"SPOT{k}", f"OpenVLA-OFT{k}", ">0") for k in (1, 2, 3))))
    pose = {f"{m}|{col}": R(EB, m, col) for m in ("OpenVLA-OFT", "SPOT") for col in ("Rot. geo. (deg)", "Grip. L1 (mm)")}
    c.append(Claim(
        "ext-openvla-pose", EB, sec, "OpenVLA-OFT retains better Rot. geo. and Grip. L1 performance",
        "OpenVLA-OFT's Rot. geo. and Grip. L1 are lower than SPOT's", pose,
        holds=lambda v: every([(v["OpenVLA-OFT|" + k] < v["SPOT|" + k], f"not lower in {k}")
                               for k in ("Rot. geo. (deg)", "Grip. L1 (mm)")]),
        diffs=(Diff("OpenVLA-OFT|Rot. geo. (deg)", "SPOT|Rot. geo. (deg)", "<0"),
               Diff("OpenVLA-OFT|Grip. L1 (mm)", "SPOT|Grip. L1 (mm)", "<0"))))
    hier = {f"{m}|{what}{k}": R(EB, m, f"Scene {k} {what}") for m in VLAS for what in ("Pos. (cm)", "FDE (cm)",
                                                                                       "S@10 (%)") for k in (1, 2, 3)}

    def hierarchy(v: V) -> tuple[bool | None, str]:
        checks: list[tuple[bool | None, str]] = []
        for m in VLAS:
            for what, d in (("Pos. (cm)", "up"), ("FDE (cm)", "up"), ("S@10 (%)", "down")):
                xs = _vals(v, [f"{m}|{what}{k}" for k in (1, 2, 3)])
                if xs is not None:
                    checks.append((strictly(xs, d), f"{m} {what}: Scene 1/2/3 = " + "/".join(f"{x:.2f}" for x in xs)))
        return every(checks) if checks else (None, "no method given")
    c.append(Claim(
        "ext-scene-hierarchy", EB, sec,
        "Results across three scenes also reveal a clear difficulty hierarchy: Scene 3 has the most complex layout, "
        "followed by Scenes 2 and 1.",
        "for every method given, Pos. and FDE rise and S@10 falls from Scene 1 to 2 to 3", hier, holds=hierarchy,
        partial=True))

    sec = "Prompting Baselines"
    br = grid(BR, PROMPT_ROWS, MAIN_COLS)
    c.append(Claim(
        "pb-bbv-lowers-pos-fde", BR, sec,
        "Compared with No Prompt, BBox+Visual lowers Pos. L2 and FDE by 2.49 cm and 6.61 cm, respectively",
        "BBox + visual has lower Pos. L2 and FDE than No prompt",
        {k: br[k] for k in (key("No prompt", "Pos. L2 (cm)"), key("BBox + visual", "Pos. L2 (cm)"),
                            key("No prompt", "FDE (cm)"), key("BBox + visual", "FDE (cm)"))},
        S("2.49", "6.61", unit=" cm"),
        compute=lambda v: [v["No prompt|Pos. L2 (cm)"] - v["BBox + visual|Pos. L2 (cm)"],
                           v["No prompt|FDE (cm)"] - v["BBox + visual|FDE (cm)"]],
        holds=lambda v: (v["BBox + visual|Pos. L2 (cm)"] < v["No prompt|Pos. L2 (cm)"]
                         and v["BBox + visual|FDE (cm)"] < v["No prompt|FDE (cm)"]),
        diffs=(Diff("BBox + visual|Pos. L2 (cm)", "No prompt|Pos. L2 (cm)", "<0"),
               Diff("BBox + visual|FDE (cm)", "No prompt|FDE (cm)", "<0"))))
    c.append(Claim(
        "pb-bbv-improves-s10", BR, sec, "and improves S@10 by 13.95%", "BBox + visual has a higher S@10 than No prompt",
        {k: br[k] for k in (key("No prompt", "S@10 (%)"), key("BBox + visual", "S@10 (%)"))}, S("13.95", unit=" pp"),
        compute=lambda v: [v["BBox + visual|S@10 (%)"] - v["No prompt|S@10 (%)"]],
        holds=lambda v: v["BBox + visual|S@10 (%)"] > v["No prompt|S@10 (%)"],
        diffs=(Diff("BBox + visual|S@10 (%)", "No prompt|S@10 (%)", ">0"),)))
    c.append(Claim(
        "pb-s2-unchanged", BR, sec, "while leaving S@2 largely unchanged",
        "BBox + visual's S@2 is within 1 pp of No prompt's (and the interval includes zero)",
        {k: br[k] for k in (key("No prompt", "S@2 (%)"), key("BBox + visual", "S@2 (%)"))},
        holds=lambda v: abs(v["BBox + visual|S@2 (%)"] - v["No prompt|S@2 (%)"]) < 1.0,
        diffs=(Diff("BBox + visual|S@2 (%)", "No prompt|S@2 (%)", "~0"),)))

    def best_count(v: V, subject: str) -> list[str]:
        return [col for col in MAIN_COLS if best(v, key(subject, col), [key(r, col) for r in PROMPT_ROWS],
                                                 "lower" if col in LOWER else "higher")]
    c.append(Claim(
        "pb-visual-best-several", BR, sec, "Visual Prompt achieves the best performance on several mean metrics",
        "Visual is the best prompt in at least two of the seven metrics", br,
        holds=lambda v: (len(best_count(v, "Visual")) >= 2, "best in: " + (", ".join(best_count(v, "Visual")) or
                                                                           "none"))))
    c.append(Claim(
        "pb-bbox-weaker", BR, sec, "whereas BBox alone is generally weaker",
        "BBox is worse than Visual and than BBox + visual in at least four of the seven metrics", br,
        holds=lambda v: every([(sum((v[key("BBox", col)] > v[key(o, col)]) if col in LOWER
                                    else (v[key("BBox", col)] < v[key(o, col)]) for col in MAIN_COLS) >= 4,
                                f"BBox is not worse than {o} in most metrics") for o in ("Visual", "BBox + visual")])))
    c.append(Claim(
        "pb-bbv-highest-s10", BR, sec, "BBox+Visual achieves the highest S@10", "BBox + visual has the highest S@10",
        grid(BR, PROMPT_ROWS, ("S@10 (%)",)),
        holds=lambda v: best(v, key("BBox + visual", "S@10 (%)"), [key(r, "S@10 (%)") for r in PROMPT_ROWS], "higher"),
        partial=True))
    c.append(Claim(
        "pb-bbv-stabler", BR, sec,
        "and reduces the across-seed standard deviation from 3.17% to 0.41% relative to Visual Prompt",
        "BBox + visual's S@10 standard deviation over seeds is below Visual's",
        {"visual": R(BR, "Visual", "S@10 (%)", stat="std"), "bbv": R(BR, "BBox + visual", "S@10 (%)", stat="std")},
        S("3.17", "0.41", unit=" pp"), compute=lambda v: [v["visual"], v["bbv"]],
        holds=lambda v: v["bbv"] < v["visual"]))
    c.append(Claim(
        "pb-target-most-fde", BR, sec, "Target only captures most of the FDE improvement",
        "(No prompt - Target only) is more than half of (No prompt - BBox + visual) in FDE",
        {k: br[k] for k in (key("No prompt", "FDE (cm)"), key("Target only", "FDE (cm)"), key("BBox + visual",
                                                                                              "FDE (cm)"))},
        holds=lambda v: (lambda n, t, b: (n - t) > 0.5 * (n - b) and n > b)(
            v["No prompt|FDE (cm)"], v["Target only|FDE (cm)"], v["BBox + visual|FDE (cm)"])))
    further = [("Pos. L2 (cm)", "<0"), ("S@5 (%)", ">0"), ("S@10 (%)", ">0")]
    c.append(Claim(
        "pb-full-prompt-further", BR, sec, "while the full prompt further improves Pos. L2 and S@5/10",
        "BBox + visual beats Target only in Pos. L2, S@5 and S@10",
        {key(r, col): br[key(r, col)] for r in ("Target only", "BBox + visual") for col, _ in further},
        holds=lambda v: every([((v[key("BBox + visual", col)] - v[key("Target only", col)]) *
                                (1 if d == ">0" else -1) > 0, f"not better in {col}") for col, d in further]),
        diffs=tuple(Diff(key("BBox + visual", col), key("Target only", col), d) for col, d in further)))
    prompts = ("Target only", "Visual", "BBox", "BBox + visual")
    c.append(Claim(
        "abstract-prompting-reduces-errors", BR, "Abstract",
        "Across three training seeds, spatial prompting consistently reduces translation and endpoint errors "
        "relative to a no-prompt baseline",
        "every spatial prompt has lower Pos. L2 and FDE than No prompt", grid(BR, PROMPT_ROWS, ("Pos. L2 (cm)",
                                                                                                 "FDE (cm)")),
        holds=lambda v: lower_than(v, [key(p, col) for p in prompts for col in ("Pos. L2 (cm)", "FDE (cm)")],
                                   lambda k: "No prompt|" + k.split("|")[1]),
        diffs=tuple(Diff(key(p, col), key("No prompt", col), "<0") for p in prompts for col in ("Pos. L2 (cm)",
                                                                                               "FDE (cm)")),
        partial=True))
    c.append(Claim(
        "conclusion-complementary", BR, "Conclusion",
        "with Visual and BBox+Visual prompts offering complementary advantages",
        "Visual beats BBox + visual in some metric and BBox + visual beats Visual in another",
        grid(BR, ("Visual", "BBox + visual"), MAIN_COLS),
        holds=lambda v: (lambda wins: wins[0] > 0 and wins[1] > 0)(
            [sum(((v[key(a, col)] < v[key(b, col)]) if col in LOWER else
                  (v[key(a, col)] > v[key(b, col)])) for col in MAIN_COLS)
             for a, b in (("Visual", "BBox + visual"), ("BBox + visual", "Visual"))])))

    sec = "Spatial Prompt Dependence and Robustness"
    pi = {"so": R(PI, "Shuffled object", "FDE (cm)"), "st": R(PI, "Shuffled target", "FDE (cm)"),
          "sw": R(PI, "Object/target swap", "FDE (cm)"), "c": R(PI, "Correct BBox + visual", "FDE (cm)")}
    c.append(Claim(
        "pi-shuffle-raises-fde", PI, sec, "shuffling the object/target raises FDE by 20.74%/61.04%, which indicates "
        "that target placement is substantially more challenging than object pickup",
        "both shuffles raise FDE, the shuffled target more than the shuffled object",
        {k: pi[k] for k in ("so", "st", "c")}, S("20.74", "61.04", unit="%"),
        compute=lambda v: [rel(v["so"], v["c"]), rel(v["st"], v["c"])],
        holds=lambda v: v["c"] < v["so"] < v["st"],
        diffs=(Diff("so", "c", ">0"), Diff("st", "c", ">0"), Diff("st", "so", ">0"))))
    c.append(Claim(
        "pi-swap-largest", PI, sec, "Swapping the object and target roles produces an even larger FDE increase of "
        "92.60%. This degradation exceeds that caused by either shuffle",
        "the role swap raises FDE more than either shuffle", pi, S("92.60", unit="%"),
        compute=lambda v: [rel(v["sw"], v["c"])],
        holds=lambda v: v["sw"] > max(v["so"], v["st"]) and v["sw"] > v["c"],
        diffs=(Diff("sw", "c", ">0"), Diff("sw", "so", ">0"), Diff("sw", "st", ">0"))))
    ivs = ("Shuffled object", "Shuffled target", "Object/target swap")
    rot = {**pi, **{f"rot|{r}": R(PI, r, "Rot. geo. (deg)") for r in (*ivs, "Correct BBox + visual")}}
    fdek = dict(zip(ivs, ("so", "st", "sw")))
    c.append(Claim(
        "pi-rotation-small", PI, sec, "By contrast, Rot. geo. changes by at most 1.28°",
        "every intervention changes Rot. geo. by a smaller fraction than it changes FDE", rot, S("1.28", unit="°"),
        compute=lambda v: [max(abs(v[f"rot|{r}"] - v["rot|Correct BBox + visual"]) for r in ivs)],
        holds=lambda v: every([(abs(rel(v[f"rot|{r}"], v["rot|Correct BBox + visual"])) <
                                abs(rel(v[fdek[r]], v["c"])), r) for r in ivs])))
    gend = {**pi, **{f"g|{r}": R(PI, r, "G-end (%)") for r in (*ivs, "Correct BBox + visual")}}
    c.append(Claim(
        "pi-gripper-small", PI, sec, "and G-end changes by only 1.70%, suggesting that prompt corruption redirects "
        "the overall trajectory much more strongly than it affects local pose or gripper state",
        "every intervention changes G-end by a smaller fraction than it changes FDE", gend, S("1.70", unit=" pp"),
        compute=lambda v: [max(abs(v[f"g|{r}"] - v["g|Correct BBox + visual"]) for r in ivs)],
        holds=lambda v: every([(abs(rel(v[f"g|{r}"], v["g|Correct BBox + visual"])) <
                                abs(rel(v[fdek[r]], v["c"])), r) for r in ivs])))

    sec = "Role-Specific Effects Across Execution"
    ph = grid(PH, ("No prompt", "Shuffled object", "Shuffled target", "Role swap", "Target only", "BBox + visual"),
              PHASES)
    early, late = PHASES[:3], PHASES[3:]
    c.append(Claim(
        "ph-early-similar", PH, sec, "BBox+Visual performs similarly to No Prompt during the early phases",
        f"in Approach, Pre-grasp and Grasp, BBox + visual's FDE is within {100 * SIMILAR:.0f}% of No prompt's",
        {key(r, p): ph[key(r, p)] for r in ("No prompt", "BBox + visual") for p in early},
        holds=lambda v: every([(abs(rel(v[key("BBox + visual", p)], v[key("No prompt", p)])) <= 100 * SIMILAR,
                                f"{p}: {rel(v[key('BBox + visual', p)], v[key('No prompt', p)]):+.1f}%")
                               for p in early])))
    c.append(Claim(
        "ph-bbv-late", PH, sec, "but reduces FDE during Transport and Placement by 21.4% and 49.5%, respectively",
        "BBox + visual has a lower FDE than No prompt in Transport and Placement",
        {key(r, p): ph[key(r, p)] for r in ("No prompt", "BBox + visual") for p in late}, S("21.4", "49.5", unit="%"),
        compute=lambda v: [-rel(v[key("BBox + visual", p)], v[key("No prompt", p)]) for p in late],
        holds=lambda v: all(v[key("BBox + visual", p)] < v[key("No prompt", p)] for p in late)))

    def mean_rel(v: V, row: str, phases: Sequence[str]) -> float:
        return float(np.mean([rel(v[key(row, p)], v[key("BBox + visual", p)]) for p in phases]))
    c.append(Claim(
        "ph-shuffled-object-early", PH, sec,
        "Shuffling the object prompt primarily degrades performance during the first three phases",
        "the shuffled object's FDE increase over BBox + visual is larger in each of the first three phases than in "
        "either of the last two",
        {key(r, p): ph[key(r, p)] for r in ("Shuffled object", "BBox + visual") for p in PHASES},
        holds=lambda v: min(rel(v[key("Shuffled object", p)], v[key("BBox + visual", p)]) for p in early) >
        max(rel(v[key("Shuffled object", p)], v[key("BBox + visual", p)]) for p in late)))
    c.append(Claim(
        "ph-shuffled-target-late", PH, sec,
        "while shuffling the target prompt increases Transport and Placement FDE by 35.8% and 112.1%, respectively",
        "the shuffled target has a higher FDE than BBox + visual in Transport and Placement",
        {key(r, p): ph[key(r, p)] for r in ("Shuffled target", "BBox + visual") for p in late},
        S("35.8", "112.1", unit="%"),
        compute=lambda v: [rel(v[key("Shuffled target", p)], v[key("BBox + visual", p)]) for p in late],
        holds=lambda v: all(v[key("Shuffled target", p)] > v[key("BBox + visual", p)] for p in late)))
    phase_rows = ("No prompt", "Shuffled object", "Shuffled target", "Role swap", "Target only", "BBox + visual")
    c.append(Claim(
        "ph-target-only-placement", PH, sec, "Target Only performs best during Placement",
        "Target only has the lowest Placement FDE", grid(PH, phase_rows, ("Placement FDE (cm)",)),
        holds=lambda v: best(v, key("Target only", "Placement FDE (cm)"),
                             [key(r, "Placement FDE (cm)") for r in phase_rows], "lower"), partial=True))
    c.append(Claim(
        "ph-object-acquisition-target-delivery", PH, sec,
        "Overall, object cues primarily guide acquisition, whereas target cues guide delivery (Conclusion: "
        "interventions localize object-cue effects to approach/grasp and target-cue effects to transport/placement)",
        "over BBox + visual, the shuffled object's mean FDE increase is larger in the first three phases than in the "
        "last two, and the shuffled target's the other way round",
        {key(r, p): ph[key(r, p)] for r in ("Shuffled object", "Shuffled target", "BBox + visual") for p in PHASES},
        holds=lambda v: every([(mean_rel(v, "Shuffled object", early) > mean_rel(v, "Shuffled object", late),
                                "shuffled object: not concentrated in the early phases"),
                               (mean_rel(v, "Shuffled target", late) > mean_rel(v, "Shuffled target", early),
                                "shuffled target: not concentrated in the late phases")])))

    pp = grid(PP, PP_ROWS, ("Pick FDE (cm)", "Place FDE (cm)", *(("Pick S@2/5/10 (%)", i) for i in range(3)),
                            *(("Place S@2/5/10 (%)", i) for i in range(3))), SPLITS)
    c.append(Claim(
        "pp-bbv-pick", PP, sec, "BBox+Visual achieves the lowest Pick FDE and the highest Pick S@10",
        "under both stage definitions, BBox + visual has the lowest Pick FDE and the highest Pick S@10", pp,
        holds=lambda v: best_checks(v, PP_ROWS, "BBox + visual", [("Pick FDE (cm)", 0, "lower"),
                                                                  ("Pick S@2/5/10 (%)", 2, "higher")], SPLITS),
        partial=True))
    c.append(Claim(
        "pp-noprompt-pick-s2-s5", PP, sec, "whereas No Prompt retains the highest Pick S@2/5",
        "under both stage definitions, No prompt has the highest Pick S@2 and S@5", pp,
        holds=lambda v: best_checks(v, PP_ROWS, "No prompt", [("Pick S@2/5/10 (%)", 0, "higher"),
                                                              ("Pick S@2/5/10 (%)", 1, "higher")], SPLITS),
        partial=True))
    c.append(Claim(
        "pp-bbv-place-half", PP, sec, "During Place, BBox+Visual reduces the No Prompt FDE by nearly half under both "
        "splits", "under both stage definitions, BBox + visual's Place FDE is 40-60% below No prompt's", pp,
        holds=lambda v: every([(40.0 <= -rel(v[key("BBox + visual", "Place FDE (cm)", g)],
                                              v[key("No prompt", "Place FDE (cm)", g)]) <= 60.0,
                                f"{g}: {-rel(v[key('BBox + visual', 'Place FDE (cm)', g)], v[key('No prompt', 'Place FDE (cm)', g)]):.1f}% lower")
                               for g in SPLITS])))
    c.append(Claim(
        "pp-target-only-place", PP, sec, "while Target Only achieves the best overall performance",
        "under both stage definitions, Target only has the lowest Place FDE and the highest Place S@2, S@5 and S@10",
        pp, holds=lambda v: best_checks(v, PP_ROWS, "Target only", [("Place FDE (cm)", 0, "lower"),
                                                                    *(("Place S@2/5/10 (%)", i, "higher")
                                                                      for i in range(3))], SPLITS), partial=True))

    sec = "Pick/Place Boundary Analysis"
    hc = grid(HC, PP_ROWS, ("Pick FDE (cm)", "Place FDE (cm)", "Pick S@10 (%)", "Place S@10 (%)"), SPLITS)
    c.append(Claim(
        "hc-roles", HC, sec, "Under both boundary definitions, BBox+Visual remains strongest for Pick FDE/S@10, "
        "Target Only remains strongest for Place FDE/S@10",
        "on the high-confidence episodes, BBox + visual is best in Pick FDE and Pick S@10 and Target only in Place "
        "FDE and Place S@10, under both definitions", hc,
        holds=lambda v: every([best_checks(v, PP_ROWS, "BBox + visual", [("Pick FDE (cm)", 0, "lower"),
                                                                         ("Pick S@10 (%)", 0, "higher")], SPLITS),
                               best_checks(v, PP_ROWS, "Target only", [("Place FDE (cm)", 0, "lower"),
                                                                       ("Place S@10 (%)", 0, "higher")], SPLITS)]),
        partial=True))
    c.append(Claim(
        "hc-noprompt-gap", HC, sec, "and No Prompt retains the largest Pick--Place gap",
        "on the high-confidence episodes, Place FDE minus Pick FDE is largest for No prompt, under both definitions",
        hc, holds=lambda v: every([(max(PP_ROWS, key=lambda r: v[key(r, "Place FDE (cm)", g)] -
                                        v[key(r, "Pick FDE (cm)", g)]) == "No prompt", g) for g in SPLITS])))
    both = {**{f"all|{k}": r for k, r in grid(PP, PP_ROWS, ("Pick FDE (cm)", "Place FDE (cm)", ("Pick S@2/5/10 (%)", 2),
                                                              ("Place S@2/5/10 (%)", 2)), SPLITS).items()},
            **{f"hc|{k}": r for k, r in hc.items()}}
    pairs = (("Pick FDE (cm)", 0, "Pick FDE (cm)", 0, "lower"), ("Place FDE (cm)", 0, "Place FDE (cm)", 0, "lower"),
             ("Pick S@2/5/10 (%)", 2, "Pick S@10 (%)", 0, "higher"),
             ("Place S@2/5/10 (%)", 2, "Place S@10 (%)", 0, "higher"))

    def winners_agree(v: V) -> tuple[bool | None, str]:
        checks: list[tuple[bool | None, str]] = []
        for g in SPLITS:
            for ca, ia, ch, ih, better in pairs:
                rows = [r for r in PP_ROWS if v.get(f"all|{key(r, ca, g, ia)}") is not None
                        and v.get(f"hc|{key(r, ch, g, ih)}") is not None]
                if len(rows) < 2:
                    continue
                pick = min if better == "lower" else max
                wa = pick(rows, key=lambda r: v[f"all|{key(r, ca, g, ia)}"])
                wh = pick(rows, key=lambda r: v[f"hc|{key(r, ch, g, ih)}"])
                checks.append((wa == wh, f"{g} {ch}: best is {wa} on all episodes, {wh} on high-confidence ones"))
        return every(checks) if checks else (None, "fewer than two rows given")
    c.append(Claim(
        "hc-agrees-with-all", HC, sec, "The conclusions match the all-episode results in Table "
        "pick-place-analysis (caption); the agreement with the all-episode analysis indicates that the "
        "role-specific result is not driven by low-confidence contact boundaries",
        "the best row of Pick/Place FDE and Pick/Place S@10 is the same on the high-confidence subset as on all "
        "episodes, under both definitions", both, holds=winners_agree, partial=True))

    sec = "Additional Prompt Analyses"
    pn = grid(PN, ("Correct prompt", *NOISE), ("FDE (cm)", "Rot. geo. (deg)", ("Combined@5/10 (%)", 1)))
    cf = key("Correct prompt", "FDE (cm)")
    c.append(Claim(
        "pn-center-monotonic", PN, sec, "Center perturbations cause monotonic degradation",
        "FDE rises and Combined@10 falls with every step of jitter (0, 2, 5, 10, 20%)", pn,
        holds=lambda v: strictly([v[key(r, "FDE (cm)")] for r in ("Correct prompt", *JITTERS)], "up")
        and strictly([v[key(r, "Combined@5/10 (%)", None, 1)] for r in ("Correct prompt", *JITTERS)], "down"),
        diffs=(Diff(key("Jitter 20%", "FDE (cm)"), cf, ">0"),)))
    c.append(Claim(
        "pn-scale-little-effect", PN, sec, "whereas moderate box scaling has little effect",
        "every box scale changes FDE by less than 5% jitter does", pn,
        holds=lambda v: max(abs(rel(v[key(s, "FDE (cm)")], v[cf])) for s in SCALES) <
        abs(rel(v[key("Jitter 5%", "FDE (cm)")], v[cf]))))
    c.append(Claim(
        "pn-missing-target-worse", PN, sec, "Missing-target performance is substantially worse than missing-object "
        "performance", "FDE without the target is higher than without the object", pn,
        holds=lambda v: v[key("Missing target", "FDE (cm)")] > v[key("Missing object", "FDE (cm)")],
        diffs=(Diff(key("Missing target", "FDE (cm)"), key("Missing object", "FDE (cm)"), ">0"),)))
    c.append(Claim(
        "pn-correct-fde", PN, sec, "Relative to the correct-prompt FDE of 11.47 cm", "a value (no direction)",
        {cf: pn[cf]}, S("11.47", unit=" cm"), compute=lambda v: [v[cf]], paper_only=True))
    c.append(Claim(
        "pn-jitter-dose-response", PN, sec, "2% jitter changes FDE by only +2.03%, but 5%, 10%, and 20% jitter "
        "increase it by 7.90%, 23.87%, and 52.80%, respectively",
        "FDE's change against the correct prompt grows with jitter and is positive from 5% on", pn,
        S("2.03", "7.90", "23.87", "52.80", unit="%"),
        compute=lambda v: [rel(v[key(j, "FDE (cm)")], v[cf]) for j in JITTERS],
        holds=lambda v: (lambda d: strictly(d, "up") and d[1] > 0)(
            [rel(v[key(j, "FDE (cm)")], v[cf]) for j in JITTERS]),
        diffs=tuple(Diff(key(j, "FDE (cm)"), cf, ">0") for j in JITTERS[1:])))
    c10 = [key(r, "Combined@5/10 (%)", None, 1) for r in ("Correct prompt", *JITTERS)]
    c.append(Claim(
        "pn-combined-falls", PN, sec, "Combined@10 correspondingly falls from 38.67% to 38.06%, 35.01%, 27.86%, and "
        "24.95%", "Combined@10 falls with every step of jitter", {k: pn[k] for k in c10},
        S("38.67", "38.06", "35.01", "27.86", "24.95", unit="%"),
        compute=lambda v: [v[k] for k in c10],
        holds=lambda v: strictly([v[k] for k in c10], "down"),
        diffs=(Diff(c10[-1], c10[0], "<0"),)))
    c.append(Claim(
        "pn-scale-fde-range", PN, sec, "Changing box scale from 0.8x to 1.2x has a much smaller effect: FDE remains "
        "within -1.10% to +1.39% of the correct-prompt value",
        "every box scale changes FDE by less than 5% jitter does", pn, S("-1.10", "1.39", unit="%"),
        compute=lambda v: [min(rel(v[key(s, "FDE (cm)")], v[cf]) for s in SCALES),
                           max(rel(v[key(s, "FDE (cm)")], v[cf]) for s in SCALES)],
        holds=lambda v: max(abs(rel(v[key(s, "FDE (cm)")], v[cf])) for s in SCALES) <
        abs(rel(v[key("Jitter 5%", "FDE (cm)")], v[cf]))))
    cc10 = key("Correct prompt", "Combined@5/10 (%)", None, 1)
    c.append(Claim(
        "pn-scale-combined-range", PN, sec, "and Combined@10 remains between 36.88% and 38.93%",
        "every box scale moves Combined@10 less than 10% jitter does", pn, S("36.88", "38.93", unit="%"),
        compute=lambda v: [min(v[key(s, "Combined@5/10 (%)", None, 1)] for s in SCALES),
                           max(v[key(s, "Combined@5/10 (%)", None, 1)] for s in SCALES)],
        holds=lambda v: max(abs(v[key(s, "Combined@5/10 (%)", None, 1)] - v[cc10]) for s in SCALES) <
        abs(v[key("Jitter 10%", "Combined@5/10 (%)", None, 1)] - v[cc10])))
    c.append(Claim(
        "pn-missing-fde", PN, sec, "Finally, removing the target increases FDE by 59.25%, compared with 15.49% when "
        "removing the object", "removing either prompt raises FDE, removing the target more", pn,
        S("59.25", "15.49", unit="%"),
        compute=lambda v: [rel(v[key("Missing target", "FDE (cm)")], v[cf]),
                           rel(v[key("Missing object", "FDE (cm)")], v[cf])],
        holds=lambda v: v[key("Missing target", "FDE (cm)")] > v[key("Missing object", "FDE (cm)")] > v[cf],
        diffs=(Diff(key("Missing object", "FDE (cm)"), cf, ">0"), Diff(key("Missing target", "FDE (cm)"), cf, ">0"))))
    mt, mo = key("Missing target", "Combined@5/10 (%)", None, 1), key("Missing object", "Combined@5/10 (%)", None, 1)
    c.append(Claim(
        "pn-missing-combined", PN, sec, "and reduces Combined@10 to 29.14% rather than 31.74%",
        "Combined@10 is lower without the target than without the object", {mt: pn[mt], mo: pn[mo]},
        S("29.14", "31.74", unit="%"), compute=lambda v: [v[mt], v[mo]],
        holds=lambda v: v[mt] < v[mo], diffs=(Diff(mt, mo, "<0"),)))
    cr = key("Correct prompt", "Rot. geo. (deg)")
    c.append(Claim(
        "pn-rotation-range", PN, sec, "Rotation changes are comparatively modest (mean Rot. geo. stays between 9.77° "
        "and 11.28° across all perturbations), so prompt corruption primarily redirects translation",
        "the largest relative change of Rot. geo. over the perturbations is smaller than the largest of FDE", pn,
        S("9.77", "11.28", unit="°"),
        compute=lambda v: [min(v[key(r, "Rot. geo. (deg)")] for r in NOISE),
                           max(v[key(r, "Rot. geo. (deg)")] for r in NOISE)],
        holds=lambda v: max(abs(rel(v[key(r, "Rot. geo. (deg)")], v[cr])) for r in NOISE) <
        max(abs(rel(v[key(r, "FDE (cm)")], v[cf])) for r in NOISE)))

    ap = grid(AP, AP_ROWS, ("FDE (cm)", ("Rot. geo. mean/end (deg)", 0), ("Rot. geo. mean/end (deg)", 1),
                            ("R@10/20 (%)", 0), ("R@10/20 (%)", 1), "G-end (%)", ("C@5/10 (%)", 0), ("C@5/10 (%)", 1)))
    c.append(Claim(
        "ap-target-explains-gain", AP, sec, "Object Only remains close to No Prompt, whereas Target Only explains most "
        "of the endpoint gain",
        f"Object only's FDE is within {100 * SIMILAR:.0f}% of No prompt's, and (No prompt - Target only) is more "
        "than half of (No prompt - BBox + visual)",
        {k: ap[k] for k in (key(r, "FDE (cm)") for r in ("No prompt", "Object only", "Target only", "BBox + visual"))},
        holds=lambda v: every([(abs(rel(v["Object only|FDE (cm)"], v["No prompt|FDE (cm)"])) <= 100 * SIMILAR,
                                "Object only is not close to No prompt"),
                               ((v["No prompt|FDE (cm)"] - v["Target only|FDE (cm)"]) >
                                0.5 * (v["No prompt|FDE (cm)"] - v["BBox + visual|FDE (cm)"]),
                                "Target only does not explain most of the gain")])))
    rot_cols = [("Rot. geo. mean/end (deg)", 0, "lower"), ("Rot. geo. mean/end (deg)", 1, "lower"),
                ("R@10/20 (%)", 0, "higher"), ("R@10/20 (%)", 1, "higher"), ("C@5/10 (%)", 0, "higher")]
    c.append(Claim(
        "ap-visual-best-rotation", AP, sec, "Visual Prompt gives the best rotation and Combined@5 results",
        "Visual prompt is best in mean and endpoint Rot. geo., R@10, R@20 and C@5", ap,
        holds=lambda v: best_checks(v, AP_ROWS, "Visual prompt", rot_cols), partial=True))
    c.append(Claim(
        "ap-bbv-best-c10", AP, sec, "while BBox+Visual gives the best Combined@10 result",
        "BBox + visual has the highest C@10", ap,
        holds=lambda v: best_checks(v, AP_ROWS, "BBox + visual", [("C@5/10 (%)", 1, "higher")]), partial=True))
    corr = ("Shuffled object", "Shuffled target", "Role swap")
    c.append(Claim(
        "ap-corruption-spares-gripper", AP, sec, "Prompt corruption affects FDE and combined success much more "
        "strongly than endpoint gripper state",
        "each corruption changes G-end by a smaller fraction than it changes FDE and C@10",
        {k: ap[k] for k in (key(r, col, None, i) for r in (*corr, "BBox + visual")
                            for col, i in (("FDE (cm)", 0), ("G-end (%)", 0), ("C@5/10 (%)", 1)))},
        holds=lambda v: every([(abs(rel(v[key(r, "G-end (%)")], v[key("BBox + visual", "G-end (%)")])) <
                                min(abs(rel(v[key(r, "FDE (cm)")], v[key("BBox + visual", "FDE (cm)")])),
                                    abs(rel(v[key(r, "C@5/10 (%)", None, 1)],
                                            v[key("BBox + visual", "C@5/10 (%)", None, 1)]))), r)
                               for r in corr])))

    sec = "Additional Information-Source Controls"
    isc = {"np_fde": R(IS, "No prompt", "FDE (cm)"), "rgb_fde": R(IS, "Current RGB only", "FDE (cm)"),
           "np_s10": R(IS, "No prompt", "S@2/5/10 (%)", 2), "rgb_s10": R(IS, "Current RGB only", "S@2/5/10 (%)", 2)}
    c.append(Claim(
        "is-rgb-only", IS, sec, "removing both the unmarked first frame and recorded history raises FDE by 2.40 cm "
        "and lowers S@10 by 3.98 percentage points",
        "Current RGB only has a higher FDE and a lower S@10 than No prompt", isc, S("2.40", "3.98"),
        compute=lambda v: [v["rgb_fde"] - v["np_fde"], v["np_s10"] - v["rgb_s10"]],
        holds=lambda v: v["rgb_fde"] > v["np_fde"] and v["rgb_s10"] < v["np_s10"],
        diffs=(Diff("rgb_fde", "np_fde", ">0"), Diff("rgb_s10", "np_s10", "<0"))))
    oe = {f"{r}|{col}": R(OE, r, col) for r in ("DINOv2 (default)", "pi0.5 SigLIP")
          for col in ("Pos. L2 (cm)", "FDE (cm)", "Rot6D L2", "Grip. L1 (cm)")}
    c.append(Claim(
        "oe-siglip-tower", OE, sec, "replacing only the current-frame observation encoder with the pi0.5 SigLIP tower "
        "leaves translation and rotation nearly unchanged and increases gripper error",
        f"Pos. L2, FDE and Rot6D L2 change by less than {100 * SIMILAR:.0f}% and Grip. L1 rises", oe,
        holds=lambda v: every([*((abs(rel(v[f"pi0.5 SigLIP|{col}"], v[f"DINOv2 (default)|{col}"])) <=
                                  100 * SIMILAR, f"{col} changes by more than {100 * SIMILAR:.0f}%")
                                 for col in ("Pos. L2 (cm)", "FDE (cm)", "Rot6D L2")),
                               (v["pi0.5 SigLIP|Grip. L1 (cm)"] > v["DINOv2 (default)|Grip. L1 (cm)"],
                                "Grip. L1 does not rise")])))

    sec = "External VLA Input Diagnostics"
    vla_models = ("SmolVLA", "OpenVLA-OFT", "GR00T N1.6")
    vla = grid(VLA, ("Indexed", "Object-ID removed", "Category"), ("FDE (cm)", "S@10 (%)"), vla_models)

    def degrades(v: V, a: str, b: str) -> tuple[bool | None, str]:
        checks: list[tuple[bool | None, str]] = []
        for m in vla_models:
            fa, fb = v.get(key(a, "FDE (cm)", m)), v.get(key(b, "FDE (cm)", m))
            sa, sb = v.get(key(a, "S@10 (%)", m)), v.get(key(b, "S@10 (%)", m))
            if fa is None or fb is None or sa is None or sb is None:
                continue
            checks.append((fb > fa and sb < sa, f"{m}: {b} is not worse than {a}"))
        return every(checks) if checks else (None, "no model given")
    c.append(Claim(
        "vla-object-id", VLA, sec, "Removing only the object index degrades all three language-conditioned VLAs",
        "for every model, Object-ID removed has a higher FDE and a lower S@10 than Indexed", vla,
        holds=lambda v: degrades(v, "Indexed", "Object-ID removed"), partial=True))
    c.append(Claim(
        "vla-both-ids", VLA, sec, "and removing both indices degrades them further",
        "for every model, Category has a higher FDE and a lower S@10 than Object-ID removed", vla,
        holds=lambda v: degrades(v, "Object-ID removed", "Category"), partial=True))
    oh = {f"{r}|{col}": R(OH, r, col) for r in ("K=4", "K=0") for col in ("Pos. L2 (cm)", "FDE (cm)", "Grip. L1 (mm)")}
    c.append(Claim(
        "vla-history-gripper", OH, sec, "history has a modest effect on OpenVLA-OFT translation but a large effect on "
        "gripper prediction: removing history increases Grip. L1 from 7.98 to 13.83 mm",
        "without history Pos. L2 and FDE rise by less than 10% and Grip. L1 by more than 50%", oh,
        S("7.98", "13.83", unit=" mm"), compute=lambda v: [v["K=4|Grip. L1 (mm)"], v["K=0|Grip. L1 (mm)"]],
        holds=lambda v: every([*((abs(rel(v[f"K=0|{col}"], v[f"K=4|{col}"])) < 10.0, f"{col} changes by 10% or more")
                                 for col in ("Pos. L2 (cm)", "FDE (cm)")),
                               (rel(v["K=0|Grip. L1 (mm)"], v["K=4|Grip. L1 (mm)"]) > 50.0,
                                "Grip. L1 rises by 50% or less")])))

    sec = "Additional Architecture Ablations"
    et = grid(ET, ENC_TYPES, ENC_COLS, SCOPES)
    c.append(Claim(
        "et-dinov2-best-translation", ET, sec, "DINOv2 has the best overall FDE/Pos. L2 (11.47/6.99 cm)",
        "DINOv2-Base has the lowest FDE and Pos. L2 over all scenes", et, S("11.47", "6.99", unit=" cm"),
        compute=lambda v: [v[key("DINOv2-Base", "FDE (cm)", "All")], v[key("DINOv2-Base", "Pos. L2 (cm)", "All")]],
        holds=lambda v: best_checks(v, ENC_TYPES, "DINOv2-Base", [("FDE (cm)", 0, "lower"),
                                                                  ("Pos. L2 (cm)", 0, "lower")], ("All",)),
        partial=True))
    c.append(Claim(
        "et-siglip-best-pose", ET, sec, "whereas SigLIP has the best Rot. geo./Grip. L1 (9.58°/9.21 mm)",
        "SigLIP-Base has the lowest Rot. geo. and Grip. L1 over all scenes", et, S("9.58", "9.21"),
        compute=lambda v: [v[key("SigLIP-Base", "Rot. geo. (deg)", "All")],
                           v[key("SigLIP-Base", "Grip. L1 (mm)", "All")]],
        holds=lambda v: best_checks(v, ENC_TYPES, "SigLIP-Base", [("Rot. geo. (deg)", 0, "lower"),
                                                                  ("Grip. L1 (mm)", 0, "lower")], ("All",)),
        partial=True))
    c.append(Claim(
        "et-sam-decoupling", ET, sec, "SAM reinforces this decoupling: it has the worst FDE but nearly matches SigLIP "
        "on gripper error", f"SAM-Base has the highest FDE over all scenes and a Grip. L1 within {100 * SIMILAR:.0f}% "
        "of SigLIP-Base's", et,
        holds=lambda v: every([(best(v, key("SAM-Base", "FDE (cm)", "All"),
                                     [key(r, "FDE (cm)", "All") for r in ENC_TYPES], "higher"), "SAM is not the worst"),
                               (abs(rel(v[key("SAM-Base", "Grip. L1 (mm)", "All")],
                                        v[key("SigLIP-Base", "Grip. L1 (mm)", "All")])) <= 100 * SIMILAR,
                                "SAM is not close to SigLIP in Grip. L1")])))

    def spread(v: V, scope: str) -> float:
        xs = [v[key(r, "FDE (cm)", scope)] for r in ENC_TYPES]
        return max(xs) - min(xs)
    c.append(Claim(
        "et-spread-grows", ET, sec, "Encoder differences also grow with scene complexity: the FDE spread increases from "
        "3.35 cm in Scene 1 to 8.66 cm in Scene 3", "the FDE spread over encoders grows from Scene 1 to 2 to 3", et,
        S("3.35", "8.66", unit=" cm"), compute=lambda v: [spread(v, "Scene 1"), spread(v, "Scene 3")],
        holds=lambda v: (strictly([spread(v, s) for s in SCOPES[1:]], "up"),
                         "spread Scene 1/2/3 = " + "/".join(f"{spread(v, s):.2f}" for s in SCOPES[1:]) + " cm")))
    c.append(Claim(
        "et-dinov2-siglip-scenes-2-3", ET, sec, "DINOv2 leads translation in Scenes 2/3, while SigLIP leads their "
        "rotation errors", "in Scenes 2 and 3, DINOv2-Base has the lowest FDE and Pos. L2, SigLIP-Base the lowest "
        "Rot. geo.", et,
        holds=lambda v: every([best_checks(v, ENC_TYPES, "DINOv2-Base", [("FDE (cm)", 0, "lower"),
                                                                         ("Pos. L2 (cm)", 0, "lower")],
                                           ("Scene 2", "Scene 3")),
                               best_checks(v, ENC_TYPES, "SigLIP-Base", [("Rot. geo. (deg)", 0, "lower")],
                                           ("Scene 2", "Scene 3"))]), partial=True))

    def dominance(v: V) -> tuple[bool | None, str]:
        found = [f"{r} is best in every column in {s}" for s in SCOPES for r in ENC_TYPES
                 if all(best(v, key(r, col, s), [key(o, col, s) for o in ENC_TYPES], "lower") for col in ENC_COLS)]
        return (not found, "; ".join(found))
    c.append(Claim(
        "et-no-dominance", ET, sec, "no encoder dominates every control variable",
        "in no split is one encoder best in all four columns", et, holds=dominance))
    es = grid(ES, ENC_SIZES, ENC_COLS, SCOPES)
    c.append(Claim(
        "es-fde-saturates", ES, sec, "the overall FDE spread is only 0.18 cm and Small is marginally best",
        "DINOv2-Small has the lowest FDE over all scenes", es, S("0.18", unit=" cm"),
        compute=lambda v: [max(v[key(r, "FDE (cm)", "All")] for r in ENC_SIZES) -
                           min(v[key(r, "FDE (cm)", "All")] for r in ENC_SIZES)],
        holds=lambda v: best(v, key("DINOv2-Small", "FDE (cm)", "All"),
                             [key(r, "FDE (cm)", "All") for r in ENC_SIZES], "lower")))
    c.append(Claim(
        "es-large-pose", ES, sec, "Large improves Rot. geo. and Grip. L1 over Base by 0.56° and 0.52 mm",
        "DINOv2-Large has a lower Rot. geo. and Grip. L1 than Base over all scenes", es, S("0.56", "0.52"),
        compute=lambda v: [v[key("DINOv2-Base", c_, "All")] - v[key("DINOv2-Large", c_, "All")]
                           for c_ in ("Rot. geo. (deg)", "Grip. L1 (mm)")],
        holds=lambda v: all(v[key("DINOv2-Large", c_, "All")] < v[key("DINOv2-Base", c_, "All")]
                            for c_ in ("Rot. geo. (deg)", "Grip. L1 (mm)"))))
    c.append(Claim(
        "es-large-scene2-fde", ES, sec, "but its Scene-2 FDE is 1.87 cm worse than Small",
        "DINOv2-Large has a higher Scene-2 FDE than Small", es, S("1.87", unit=" cm"),
        compute=lambda v: [v[key("DINOv2-Large", "FDE (cm)", "Scene 2")] -
                           v[key("DINOv2-Small", "FDE (cm)", "Scene 2")]],
        holds=lambda v: v[key("DINOv2-Large", "FDE (cm)", "Scene 2")] >
        v[key("DINOv2-Small", "FDE (cm)", "Scene 2")]))
    c.append(Claim(
        "es-large-scene3-gripper", ES, sec, "in the hardest scene, where Large reduces gripper error by 12.20 mm "
        "relative to Small", "DINOv2-Large has a lower Scene-3 Grip. L1 than Small", es, S("12.20", unit=" mm"),
        compute=lambda v: [v[key("DINOv2-Small", "Grip. L1 (mm)", "Scene 3")] -
                           v[key("DINOv2-Large", "Grip. L1 (mm)", "Scene 3")]],
        holds=lambda v: v[key("DINOv2-Large", "Grip. L1 (mm)", "Scene 3")] <
        v[key("DINOv2-Small", "Grip. L1 (mm)", "Scene 3")]))
    c.append(Claim(
        "es-base-scene3", ES, sec, "yet Base still has the best Scene-3 FDE/Pos. L2",
        "DINOv2-Base has the lowest Scene-3 FDE and Pos. L2", es,
        holds=lambda v: best_checks(v, ENC_SIZES, "DINOv2-Base", [("FDE (cm)", 0, "lower"),
                                                                  ("Pos. L2 (cm)", 0, "lower")], ("Scene 3",)),
        partial=True))
    c.append(Claim(
        "es-size-pose", ES, sec, "Increasing DINOv2 size mainly improves orientation and gripper prediction, while "
        "endpoint accuracy saturates", "over all scenes, Rot. geo. and Grip. L1 fall from Small to Base to Large",
        es, holds=lambda v: all(strictly([v[key(r, col, "All")] for r in ENC_SIZES], "down")
                                for col in ("Rot. geo. (deg)", "Grip. L1 (mm)"))))

    sec = "Architecture Ablations (figures)"
    head = _fig(("diffusion", "flow"))
    c.append(Claim(
        "fig-head-flow", None, sec, "Compared with diffusion, flow matching reduces FDE and Pos. L2 by 49.7% and "
        "42.8%, respectively, while lowering Rot. geo. and Grip. L1",
        "the flow head has a lower FDE, Pos. L2, Rot. geo. and Grip. L1 than the diffusion head", head,
        S("49.7", "42.8", unit="%"),
        compute=lambda v: [-rel(v["flow|fde_cm"], v["diffusion|fde_cm"]),
                           -rel(v["flow|pos_l2_cm"], v["diffusion|pos_l2_cm"])],
        holds=lambda v: every([(v[f"flow|{m}"] < v[f"diffusion|{m}"], m) for m in FIG4]),
        diffs=tuple(Diff(f"flow|{m}", f"diffusion|{m}", "<0") for m in FIG4), figure="fig:ablation-head-full"))
    allfig = _fig(FIGURE_ROLES)
    c.append(Claim(
        "fig-head-largest", None, sec, "the choice of trajectory head has the largest effect",
        "the head changes FDE by more (in percent) than the history horizon (K=0 vs 4) and backbone tuning do",
        {k: allfig[k] for k in ("diffusion|fde_cm", "flow|fde_cm", "K=0|fde_cm", "K=4|fde_cm", "frozen|fde_cm",
                                "fine-tuned|fde_cm")},
        holds=lambda v: abs(rel(v["flow|fde_cm"], v["diffusion|fde_cm"])) > max(
            abs(rel(v["K=4|fde_cm"], v["K=0|fde_cm"])), abs(rel(v["frozen|fde_cm"], v["fine-tuned|fde_cm"]))),
        figure="fig:ablation-head-full"))
    c.append(Claim(
        "fig-history-k4", None, sec, "Moving from K=0 to 4 lowers FDE by 7.3% and Grip. L1 by 26.7%",
        "K=4 has a lower FDE and Grip. L1 than K=0", _fig(("K=0", "K=4")), S("7.3", "26.7", unit="%"),
        compute=lambda v: [-rel(v["K=4|fde_cm"], v["K=0|fde_cm"]), -rel(v["K=4|grip_l1_mm"], v["K=0|grip_l1_mm"])],
        holds=lambda v: v["K=4|fde_cm"] < v["K=0|fde_cm"] and v["K=4|grip_l1_mm"] < v["K=0|grip_l1_mm"],
        diffs=(Diff("K=4|fde_cm", "K=0|fde_cm", "<0"), Diff("K=4|grip_l1_mm", "K=0|grip_l1_mm", "<0")),
        figure="fig:ablation-history-full"))
    c.append(Claim(
        "fig-history-k8", None, sec, "K=8 worsens all four metrics", "K=8 is worse than K=4 in all four metrics",
        _fig(("K=4", "K=8")), holds=lambda v: every([(v[f"K=8|{m}"] > v[f"K=4|{m}"], m) for m in FIG4]),
        diffs=tuple(Diff(f"K=8|{m}", f"K=4|{m}", ">0") for m in FIG4), figure="fig:ablation-history-full"))
    ks = ("K=0", "K=4", "K=8", "K=12")
    c.append(Claim(
        "fig-history-k12", None, sec, "while K=12 recovers rotation and gives the best Grip. L1 but remains worse "
        "than K=4 in translation", "K=12 has a lower Rot. geo. than K=8, the lowest Grip. L1 of K=0/4/8/12, and a "
        "higher FDE and Pos. L2 than K=4", _fig(ks),
        holds=lambda v: every([(v["K=12|rot_geo_deg"] < v["K=8|rot_geo_deg"], "rotation not recovered"),
                               (best(v, "K=12|grip_l1_mm", [f"{k}|grip_l1_mm" for k in ks], "lower"),
                                "Grip. L1 not the best"),
                               (v["K=12|fde_cm"] > v["K=4|fde_cm"] and v["K=12|pos_l2_cm"] > v["K=4|pos_l2_cm"],
                                "not worse than K=4 in translation")]),
        figure="fig:ablation-history-full"))
    bb = _fig(("frozen", "fine-tuned"))
    c.append(Claim(
        "fig-backbone-frozen", None, sec, "freezing DINOv2 improves FDE, Pos. L2, and Grip. L1 by 33.1%, 21.7%, and "
        "17.3%; fine-tuning improves Rot. geo. by only 0.07°",
        "the frozen backbone has a lower FDE, Pos. L2 and Grip. L1 than the fine-tuned one, which is better in Rot. geo. "
        "by less than 0.5°", bb,
        S("33.1", "21.7", "17.3", "0.07"),
        compute=lambda v: [*(-rel(v[f"frozen|{m}"], v[f"fine-tuned|{m}"]) for m in ("fde_cm", "pos_l2_cm",
                                                                                    "grip_l1_mm")),
                           v["frozen|rot_geo_deg"] - v["fine-tuned|rot_geo_deg"]],
        holds=lambda v: every([*((v[f"frozen|{m}"] < v[f"fine-tuned|{m}"], m) for m in ("fde_cm", "pos_l2_cm",
                                                                                         "grip_l1_mm")),
                               (0 < v["frozen|rot_geo_deg"] - v["fine-tuned|rot_geo_deg"] < 0.5,
                                "the fine-tuned Rot. geo. is not slightly better")]),
        diffs=tuple(Diff(f"frozen|{m}", f"fine-tuned|{m}", "<0") for m in ("fde_cm", "pos_l2_cm", "grip_l1_mm")),
        figure="fig:ablation-dinov2-base-tuning-full"))
    return c + _consistency() + _dataset_claims()


def _same(cid: str, text: str, pairs: Sequence[tuple[Ref, Ref]]) -> Claim:
    """The paper prints the same quantity twice: the second ref's printed values (stated) against the first's."""
    refs = {f"a{i}": a for i, (a, _) in enumerate(pairs)} | {f"b{i}": b for i, (_, b) in enumerate(pairs)}
    return Claim(cid, pairs[0][0].table, "consistency", text, "the same values in both places", refs,
                 compute=lambda v: [v[f"a{i}"] for i in range(len(pairs))],
                 paper_only=True, kind="consistency")


def _consistency() -> list[Claim]:
    out = []
    out.append(_same("cons-spot-is-bbv", "external-baselines' SPOT row is baseline-results' BBox + visual row",
                     [(R(EB, "SPOT", col), R(BR, "BBox + visual", col)) for col in MAIN_COLS]))
    out.append(_same("cons-correct-prompt", "prompt-noise's correct prompt is prompt-interventions' correct row",
                     [(R(PN, "Correct prompt", "FDE (cm)"), R(PI, "Correct BBox + visual", "FDE (cm)")),
                      (R(PN, "Correct prompt", "Rot. geo. (deg)"), R(PI, "Correct BBox + visual", "Rot. geo. (deg)")),
                      (R(PN, "Correct prompt", "Combined@5/10 (%)", 1),
                       R(PI, "Correct BBox + visual", "Combined@10 (%)"))]))
    pairs = [(R(PI, "Correct BBox + visual", "FDE (cm)"), R(AP, "BBox + visual", "FDE (cm)")),
             (R(PI, "Correct BBox + visual", "Rot. geo. (deg)"), R(AP, "BBox + visual", "Rot. geo. mean/end (deg)")),
             (R(PI, "Correct BBox + visual", "G-end (%)"), R(AP, "BBox + visual", "G-end (%)")),
             (R(PI, "Correct BBox + visual", "Combined@10 (%)"), R(AP, "BBox + visual", "C@5/10 (%)", 1)),
             (R(PN, "Correct prompt", "Combined@5/10 (%)", 0), R(AP, "BBox + visual", "C@5/10 (%)", 0))]
    for a, b in (("Shuffled object", "Shuffled object"), ("Shuffled target", "Shuffled target"),
                 ("Object/target swap", "Role swap")):
        pairs += [(R(PI, a, "FDE (cm)"), R(AP, b, "FDE (cm)")),
                  (R(PI, a, "Rot. geo. (deg)"), R(AP, b, "Rot. geo. mean/end (deg)")),
                  (R(PI, a, "G-end (%)"), R(AP, b, "G-end (%)")),
                  (R(PI, a, "Combined@10 (%)"), R(AP, b, "C@5/10 (%)", 1))]
    out.append(_same("cons-interventions-seed42", "prompt-interventions' rows are additional-prompt-metrics' "
                     "BBox + visual, shuffled and role-swap rows (both seed 42)", pairs))
    out.append(_same("cons-no-prompt-seed42", "information-source-controls' No prompt is additional-prompt-metrics' "
                     "No prompt (both seed 42)",
                     [(R(IS, "No prompt", "FDE (cm)"), R(AP, "No prompt", "FDE (cm)")),
                      (R(IS, "No prompt", "Grip. L1 (mm)"), R(AP, "No prompt", "Grip. L1 (mm)"))]))
    out.append(_same("cons-vla-category", "vla-instance-id-diagnostic's Category rows are external-baselines' means",
                     [(R(VLA, "Category", col, group=m), R(EB, m, col)) for m in ("SmolVLA", "OpenVLA-OFT",
                                                                                  "GR00T N1.6")
                      for col in ("FDE (cm)", "S@10 (%)")]))
    out.append(_same("cons-dinov2-default", "observation-encoder-control's DINOv2 (default) is the default SPOT of "
                     "ablation-vision-encoder-type (All; Grip. L1 printed in cm there)",
                     [(R(OE, "DINOv2 (default)", "Pos. L2 (cm)"), R(ET, "DINOv2-Base", "Pos. L2 (cm)", group="All")),
                      (R(OE, "DINOv2 (default)", "FDE (cm)"), R(ET, "DINOv2-Base", "FDE (cm)", group="All")),
                      (R(OE, "DINOv2 (default)", "Grip. L1 (cm)"), R(ET, "DINOv2-Base", "Grip. L1 (mm)",
                                                                     group="All"))]))
    out.append(_same("cons-dinov2-base-ablations", "ablation-vision-encoder-size's DINOv2-Base rows are "
                     "ablation-vision-encoder-type's", [(R(ES, "DINOv2-Base", col, group=s),
                                                         R(ET, "DINOv2-Base", col, group=s))
                                                        for s in SCOPES for col in ENC_COLS]))
    out.append(_same("cons-dinov2-base-is-bbv", "the encoder ablations' DINOv2-Base (All) is additional-prompt-metrics' "
                     "BBox + visual (seed 42)",
                     [(R(ET, "DINOv2-Base", "FDE (cm)", group="All"), R(AP, "BBox + visual", "FDE (cm)")),
                      (R(ET, "DINOv2-Base", "Rot. geo. (deg)", group="All"),
                       R(AP, "BBox + visual", "Rot. geo. mean/end (deg)")),
                      (R(ET, "DINOv2-Base", "Grip. L1 (mm)", group="All"), R(AP, "BBox + visual", "Grip. L1 (mm)"))]))
    for other in ("No prompt", "Target only", "Visual", "BBox"):
        refs: dict[str, Ref] = {}
        cols = [("dPos. L2 (cm) [95% CI]", "Pos. L2 (cm)"), ("dFDE (cm) [95% CI]", "FDE (cm)"),
                ("dS@2 (pp) [95% CI]", "S@2 (%)"), ("dS@5 (pp) [95% CI]", "S@5 (%)"),
                ("dS@10 (pp) [95% CI]", "S@10 (%)")]
        for i, (ci_col, col) in enumerate(cols):
            refs[f"b{i}"] = R(CI, f"vs. {other}", ci_col)
            refs[f"bbv{i}"] = R(BR, "BBox + visual", col)
            refs[f"o{i}"] = R(BR, other, col)
        out.append(Claim(
            f"cons-bootstrap-vs-{re.sub(r'[^a-z]+', '-', other.lower())}", CI, "consistency",
            f"the bootstrap point estimates of BBox+Visual minus {other} are the differences of baseline-results' means",
            "the same values in both places", refs,
            compute=lambda v: [v[f"bbv{i}"] - v[f"o{i}"] for i in range(5)],
            paper_only=True, kind="consistency"))
    out.append(Claim(
        "cons-noise-delta-column", PN, "consistency", "prompt-noise's dFDE column is 100 (FDE / FDE_correct - 1)",
        "the same values in both places", {"c": R(PN, "Correct prompt", "FDE (cm)"),
                                           **{f"f{i}": R(PN, r, "FDE (cm)") for i, r in enumerate(NOISE)},
                                           **{f"d{i}": R(PN, r, "dFDE (%)") for i, r in enumerate(NOISE)}},
        compute=lambda v: [rel(v[f"f{i}"], v["c"]) for i in range(len(NOISE))],
        paper_only=True, kind="consistency"))
    for label in TABLE_LABELS:
        out.append(Claim(f"bold-{label}", label, "consistency", f"what bold marks in {label}", "", {},
                         paper_only=True, kind="bold"))
    return out


#: the paper's dataset numbers (``DATASET_SOURCE`` refs): name -> (value as printed, half a unit of its last printed
#: digit: 0 for a count or a design number, which are exact), from Section 3 ("EgoSPT"), the Experiments' setup
#: and Appendix A ("Preprocessing and scale", "Scene and task coverage": the statistics)
DATASET_SOURCE = "dataset"
DATASET: dict[str, tuple[float, float]] = {
    "combinations": (45, 0.0), "episodes_per_combination_s1": (20, 0.0), "episodes_per_combination_s2": (20, 0.0),
    "subscenes_s3": (22, 0.0), "episodes_per_combination_s3": (1, 0.0),
    "episodes": (2841, 0.0), "episodes_s1": (931, 0.0), "episodes_s2": (919, 0.0), "episodes_s3": (991, 0.0),
    "samples": (112_856, 0.0), "samples_s1": (43_972, 0.0), "samples_s2": (35_902, 0.0), "samples_s3": (32_982, 0.0),
    "train_episodes": (2584, 0.0), "val_episodes": (257, 0.0), "train_samples": (102_832, 0.0),
    "val_samples": (10_024, 0.0), "mean_episode_steps": (59.7, 0.05), "mean_samples_per_episode": (39.7, 0.05),
    "horizon": (16, 0.0), "history": (4, 0.0), "video_seconds": (5, 0.0), "video_fps": (30, 0.0),
    "stride": (3, 0.0),
}


def _D(*names: str) -> dict[str, Ref]:
    return {n: R(DATASET_SOURCE, "statistics", n) for n in names}


def _dataset_claims() -> list[Claim]:
    """The dataset paragraph against the statistics (``claims --paper`` only: results have no dataset numbers)."""
    sec, app = "EgoSPT (Section 3)", "Dataset Documentation (Appendix A)"
    design = ("combinations", "episodes_per_combination_s1", "episodes_per_combination_s2", "subscenes_s3",
              "episodes_per_combination_s3")

    def per_scene(v: V) -> list[float]:
        return [v["combinations"] * v["episodes_per_combination_s1"], v["combinations"] * v["episodes_per_combination_s2"],
                v["subscenes_s3"] * v["combinations"] * v["episodes_per_combination_s3"]]

    def stated(*names: str) -> tuple[Stated, ...]:
        return tuple(Stated(DATASET[n][0], 1 if DATASET[n][1] else 0) for n in names)

    c = [Claim(
        "ds-design-episodes", None, sec,
        "Scene 1 contains structured layouts with 45 object--target combinations and 20 episodes per combination [...] "
        "Scene 2 uses [...] the same 45 combinations and 20 episodes per combination [...] Scene 3 contains 22 "
        "randomly cluttered subscenes, each covering the 45 combinations with one episode per combination; against "
        "the 2,841 episodes (931 / 919 / 991 in Scenes 1 / 2 / 3) of the abstract and the statistics",
        "45 x 20 + 45 x 20 + 22 x 45 x 1 episodes, and per scene, are the statistics' counts",
        _D(*design), stated("episodes", "episodes_s1", "episodes_s2", "episodes_s3"),
        compute=lambda v: [sum(per_scene(v)), *per_scene(v)], paper_only=True, kind="dataset")]
    c.append(Claim(
        "ds-scene-episodes-total", None, app,
        "The full dataset contains 931 episodes [...] from Scene 1, 919 episodes [...] from Scene 2, and 991 "
        "episodes [...] from Scene 3; EgoSPT contains 2,841 egocentric pick-and-place episodes",
        "the scenes' episodes add up to the total", _D("episodes_s1", "episodes_s2", "episodes_s3"),
        stated("episodes"), compute=lambda v: [v["episodes_s1"] + v["episodes_s2"] + v["episodes_s3"]],
        paper_only=True, kind="dataset"))
    c.append(Claim(
        "ds-split-episodes-total", None, app,
        "102,832 training samples from 2,584 episodes and 10,024 validation samples from 257 episodes; 2,841 episodes",
        "the splits' episodes add up to the total", _D("train_episodes", "val_episodes"), stated("episodes"),
        compute=lambda v: [v["train_episodes"] + v["val_episodes"]], paper_only=True, kind="dataset"))
    c.append(Claim(
        "ds-scene-samples-total", None, app,
        "931 episodes / 43,972 samples from Scene 1, 919 episodes / 35,902 samples from Scene 2, and 991 episodes / "
        "32,982 samples from Scene 3; 112,856 sliding-window trajectory samples in total",
        "the scenes' samples add up to the total", _D("samples_s1", "samples_s2", "samples_s3"), stated("samples"),
        compute=lambda v: [v["samples_s1"] + v["samples_s2"] + v["samples_s3"]], paper_only=True, kind="dataset"))
    c.append(Claim(
        "ds-split-samples-total", None, app,
        "112,856 sliding-window trajectory samples in total, including 102,832 training samples [...] and 10,024 "
        "validation samples", "the splits' samples add up to the total", _D("train_samples", "val_samples"),
        stated("samples"), compute=lambda v: [v["train_samples"] + v["val_samples"]], paper_only=True,
        kind="dataset"))
    c.append(Claim(
        "ds-samples-per-episode", None, app, "each episode yields 39.7 trajectory samples on average",
        "samples / episodes", _D("samples", "episodes"), stated("mean_samples_per_episode"),
        compute=lambda v: [v["samples"] / v["episodes"]], paper_only=True, kind="dataset"))
    c.append(Claim(
        "ds-samples-from-length", None, app,
        "The mean episode length after preprocessing is 59.7 trajectory steps, and each episode yields 39.7 "
        "trajectory samples on average", "an episode of M steps gives M - H - K samples (H = 16, K = 4)",
        _D("mean_episode_steps", "horizon", "history"), stated("mean_samples_per_episode"),
        compute=lambda v: [v["mean_episode_steps"] - v["horizon"] - v["history"]], paper_only=True, kind="dataset"))
    c.append(Claim(
        "ds-steps-about-50", None, sec,
        "Each video is approximately five seconds long at 30 fps and is downsampled to 10 fps, yielding about 50 "
        "trajectory steps per episode; against a mean episode length of 59.7 steps in the statistics",
        "5 s x 30 fps / stride 3, and the statistics' mean episode length, are about 50 steps",
        _D("video_seconds", "video_fps", "stride", "mean_episode_steps"), (Stated(50, -1), Stated(50, -1)),
        compute=lambda v: [v["video_seconds"] * v["video_fps"] / v["stride"], v["mean_episode_steps"]],
        paper_only=True, kind="dataset"))
    c.append(Claim(
        "ds-samples-about-110k", None, sec,
        "Sliding-window training with horizon H=16 produces roughly 110K trajectory prediction samples",
        "the statistics' 112,856 samples are about 110K", _D("samples"), (Stated(110, -1, "K"),),
        compute=lambda v: [v["samples"] / 1000.0], paper_only=True, kind="dataset"))
    return c


_CLAIMS: list[Claim] | None = None


def claims() -> list[Claim]:
    """Every claim, in the paper's order (sentences first, then the consistency checks)."""
    global _CLAIMS
    if _CLAIMS is None:
        _CLAIMS = _claims()
        ids = [c.id for c in _CLAIMS]
        assert len(ids) == len(set(ids)), "claim ids must be unique"
    return _CLAIMS


# ----------------------------------------------------------------------------------------------------------
# evaluating a claim on the paper's data


def paper_value(ref: Ref) -> tuple[float, float] | None:
    """(printed value, half a unit of its last digit) of a paper cell; None for a figure's role."""
    if ref.table is None:
        return None
    if ref.table == DATASET_SOURCE:
        return DATASET[ref.column]
    t = load_paper_table(ref.table)
    part = t.part_with_column(ref.column)
    _, _, row = t.find(ref.row, ref.group, part.name)
    n = row.cells[part.column_index(ref.column)][ref.index]
    if n is None:
        return None
    v = {"value": n.value, "std": n.std, "ci_low": n.ci_low, "ci_high": n.ci_high}[ref.stat]
    if v is None:
        raise ConfigError(f"{ref.label()}: the paper prints no {ref.stat} there")
    return float(v), n.half_unit()


def _stated_of(claim: Claim) -> tuple[Stated, ...]:
    """What the claim compares with: its sentence's numbers, or (consistency) the second place's printed cells."""
    if claim.stated or claim.kind != "consistency":
        return claim.stated
    if claim.id.startswith("cons-bootstrap"):
        names = sorted((k for k in claim.refs if re.fullmatch(r"b\d+", k)), key=lambda k: int(k[1:]))
    elif claim.id == "cons-noise-delta-column":
        names = sorted((k for k in claim.refs if k.startswith("d")), key=lambda k: int(k[1:]))
    else:
        names = sorted((k for k in claim.refs if k.startswith("b")), key=lambda k: int(k[1:]))
    out = []
    for k in names:
        ref = claim.refs[k]
        assert ref.table is not None
        t = load_paper_table(ref.table)
        part = t.part_with_column(ref.column)
        _, _, row = t.find(ref.row, ref.group, part.name)
        n = row.cells[part.column_index(ref.column)][ref.index]
        assert n is not None
        out.append(Stated(n.value, n.decimals))
    return tuple(out)


def _unit_fix(claim: Claim, values: dict[str, float]) -> dict[str, float]:
    """Put the first place's values in the second place's units where the paper prints them differently."""
    if claim.id == "cons-dinov2-default":
        values = dict(values)
        values["a2"] = values["a2"] * 10.0  # Grip. L1: cm in observation-encoder-control, mm elsewhere
    return values


def _holds(claim: Claim, v: V) -> tuple[bool | None, str]:
    if claim.holds is None:
        return None, ""
    try:
        out = claim.holds(v)
    except (TypeError, KeyError):  # a cell the form needs is missing
        return None, "some cells are missing"
    if isinstance(out, tuple):
        return out[0], out[1]
    return (None if out is None else bool(out)), ""


def check_claim_on_paper(claim: Claim) -> dict[str, Any]:
    """Stated against recomputed values (and the qualitative form) on the paper's own table data."""
    base = {"id": claim.id, "table": claim.table, "section": claim.section, "kind": claim.kind, "text": claim.text,
            "form": claim.form, "figure": claim.figure}
    if claim.kind == "bold":
        assert claim.table is not None
        t = load_paper_table(claim.table)
        bad = bold_mismatches(t)
        what = {"best": "the best cell of each column (within a group)", "excludes_zero": "intervals that exclude "
                "zero", "none": "nothing (no cell is bold)"}[t.bold]
        return {**base, "text": f"bold in {claim.table} marks {what}", "stated": [], "recomputed": [],
                "agreement": AGREES if not bad else DISAGREES, "holds": None, "detail": "; ".join(bad)}
    stated = _stated_of(claim)
    if claim.figure is not None:
        return {**base, "stated": [s.text() for s in stated], "recomputed": [], "agreement": NO_TABLE, "holds": None,
                "detail": f"stated on {claim.figure}, whose values the paper does not print"}
    looked = {k: paper_value(r) for k, r in claim.refs.items()}
    values = _unit_fix(claim, {k: x[0] for k, x in looked.items() if x is not None})
    halves = {k: x[1] for k, x in looked.items() if x is not None}
    if claim.id == "cons-dinov2-default":
        halves["a2"] *= 10.0
    ok, detail = _holds(claim, values)
    if claim.compute is None:
        return {**base, "stated": [], "recomputed": [], "agreement": QUALITATIVE, "holds": ok, "detail": detail}
    rec = [float(x) for x in claim.compute(values)]
    lo, hi = _rounding_range(claim, values, halves, len(rec))
    agree = []
    for s, r, a, b in zip(stated, rec, lo, hi):
        hu = 0.5 * 10.0 ** -s.decimals if s.decimals else 0.0  # a count agrees only when equal
        if abs(r - s.value) <= hu + 1e-9:
            agree.append(AGREES)
        elif a - hu - 1e-9 <= s.value <= b + hu + 1e-9:
            agree.append(WITHIN_ROUNDING)
        else:
            agree.append(DISAGREES)
    overall = DISAGREES if DISAGREES in agree else (WITHIN_ROUNDING if WITHIN_ROUNDING in agree else AGREES)
    return {**base, "stated": [s.text() for s in stated],
            "recomputed": [_recomputed_text(r, s) for s, r in zip(stated, rec)], "agreement": overall,
            "per_value": agree, "holds": ok, "detail": detail}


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


def check_paper(ids: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Every claim (or those of ``ids``) recomputed from the paper's table data."""
    return [check_claim_on_paper(c) for c in select(ids)]


def select(ids: Sequence[str] | None) -> list[Claim]:
    import difflib

    all_claims = claims()
    if not ids:
        return all_claims
    by_id = {c.id: c for c in all_claims}
    out = []
    for i in ids:
        if i not in by_id:
            close = difflib.get_close_matches(i, list(by_id), n=1)
            raise ConfigError(f"unknown claim {i!r}", fix=(f"did you mean {close[0]!r}? " if close else "") +
                              "list them with `spvtp-bench claims --paper`")
        out.append(by_id[i])
    return out


# ----------------------------------------------------------------------------------------------------------
# evaluating a claim on the user's results


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9=]+", "", text.lower())


#: source keys that make a row more than "SPOT with this prompt variant and condition"
_SETTINGS = ("inputs", "observation_encoder", "encoder", "history", "instruction")


def is_spot(res: Results) -> bool:
    """Results of SPOT itself: the model its summary records is ``spot`` or ``spot-<variant>`` (the SPOT
    predictor's name)."""
    model = res.model.lower()
    return model == "spot" or model.startswith("spot-")


@dataclass
class Matcher:
    """Finds the results for a table row: a results named after the row (``--results "Visual=DIR"``, also
    ``GROUP/ROW`` and a non-SPOT row's model), else SPOT rows by the prompt variant the results record; in a
    table of models (SPOT against other models), only SPOT's own results (``is_spot``) stand for SPOT's row by
    its variant, so no other model is filed as SPOT. Notes name results by the path given."""

    results: Sequence[Results]
    notes: list[str] = field(default_factory=list)
    #: the results that hold a claim's intervention conditions: its correct-prompt row comes from them too
    #: (see :func:`paired_matcher`)
    paired: Results | None = None

    def for_row(self, table: PaperTable, group: str | None, row: str) -> Results | None:
        _, g, r = table.find(row, group)
        names = {_norm(row)}
        if g.name:
            names.add(_norm(f"{g.name}/{row}"))
        model = r.source.get("model")
        if model and model != "SPOT":
            names.add(_norm(str(model)))
        for res in self.results:
            if _norm(res.name) in names:
                return res
        if model == "SPOT" and "variant" in r.source and not any(k in r.source for k in _SETTINGS):
            hits = [res for res in self.results if res.variant == r.source["variant"] and res.compare is None]
            if "model" in compared_settings(table):  # SPOT against other models: SPOT's own results only
                for res in hits:
                    if not is_spot(res):
                        self.notes.append(f"{res.path}: model {res.model} is not SPOT, so it does not stand for "
                                          f"SPOT's row of {table.label}, a table of models (pass --results "
                                          f"'SPOT={res.path}' to check SPOT's claims there on it all the same)")
                hits = [res for res in hits if is_spot(res)]
            cond = str(r.source.get("condition", "correct"))
            if self.paired is not None and cond in self.paired.conditions \
                    and any(res is self.paired for res in hits):  # the claim's interventions' own folder
                return self.paired
            # stable: those with the row's condition first; in a table of one checkpoint's prompt conditions,
            # the results holding most of them, so every row of a claim comes from one paired folder
            one_checkpoint = compared_settings(table) == ["condition"]
            hits.sort(key=lambda res: (cond not in res.conditions,
                                       -sum(c in res.conditions for c in table.user_conditions) if one_checkpoint
                                       else 0))
            if len(hits) > 1 and cond in hits[1].conditions:
                self.notes.append(f"several results have variant {r.source['variant']}: used {hits[0].path}")
            if hits:
                return hits[0]
        return None

    def for_role(self, role: str) -> Results | None:
        for res in self.results:
            if _norm(res.name) == _norm(role):
                return res
        return None


def paired_matcher(claim: Claim, m: Matcher) -> Matcher:
    """``m`` for one claim: where the claim sets SPOT's prompt interventions (rows of a condition other than the
    correct prompt) against a correct-prompt row, and one results holds every intervention row and the correct
    condition too, that row is taken from those results: an intervention's effect is measured on its own
    checkpoint and seeds, never against the mean of other seeds. Otherwise ``m`` as it is."""
    held: list[Results] = []
    correct_row = False
    for ref in claim.refs.values():
        if ref.table is None:
            continue
        t = load_paper_table(ref.table)
        _, _, r = t.find(ref.row, ref.group)
        if r.source.get("model") != "SPOT":
            continue
        if str(r.source.get("condition", "correct")) == "correct":
            correct_row = True
            continue
        res = m.for_row(t, ref.group, ref.row)
        if res is not None and not any(res is h for h in held):
            held.append(res)
    if correct_row and len(held) == 1 and "correct" in held[0].conditions:
        return Matcher(m.results, m.notes, held[0])
    return m


@dataclass(frozen=True)
class Located:
    """Where a ref's value sits in the user's results: ``seeds`` it averages over, and for a phase or pick/place
    cell its ``group`` (``Approach``, ``Task half pick``) with the samples and (where recorded) episodes of it."""

    results: Results
    table: PaperTable | None
    condition: str
    metric: str
    scope: str
    value: float | None
    std: float | None
    seeds: tuple[Any, ...] = ()
    where: Mapping[str, str] = field(default_factory=dict)
    group: str | None = None
    n_samples: int | None = None
    n_episodes: int | None = None

    @property
    def inputs(self) -> str | None:
        return None if self.table is None else self.table.inputs


def locate(ref: Ref, m: Matcher) -> Located | str:
    """The user's value for ``ref``, or why there is none."""
    if ref.table is None:
        res = m.for_role(ref.row)
        if res is None:
            return f"no results named {ref.row!r} (pass --results '{ref.row}=DIR')"
        return locate_in(ref, res)
    t = load_paper_table(ref.table)
    _, _, r = t.find(ref.row, ref.group, t.part_with_column(ref.column).name)
    res = m.for_row(t, ref.group, ref.row)
    if res is None:
        variant = r.source.get("variant") if not any(k in r.source for k in _SETTINGS) else None
        own = "SPOT's own " if "model" in compared_settings(t) else ""
        how = f" or {own}results of prompt variant {variant}" if variant and r.source.get("model") == "SPOT" else ""
        return f"no results for {ref.table} row {ref.row!r} (pass --results '{ref.row}=DIR'{how})"
    return locate_in(ref, res)


def locate_in(ref: Ref, res: Results) -> Located | str:
    """The value of ``ref`` in ``res`` (the results that stand for its row), or why there is none."""
    if ref.table is None:
        s = res.summary("all")
        correct = None if s is None else s.get("per_condition", {}).get("correct")
        if correct is None:
            return f"{res.name}: no correct condition in {res.path}"
        return Located(res, None, "correct", ref.column, "all", correct["metrics"].get(ref.column),
                       (correct.get("metrics_std") or {}).get(ref.column), block_seeds(correct, res.seeds))
    t = load_paper_table(ref.table)
    part = t.part_with_column(ref.column)
    _, g, r = t.find(ref.row, ref.group, part.name)
    col = part.columns[part.column_index(ref.column)]
    cond = str(r.source.get("condition", "correct"))
    cell, why = cell_for(t, col, g, res, cond)
    if cell is None:
        return why or "missing"
    n = cell[ref.index]
    where = {**t.where, **g.where, **col.where}
    if t.inputs == "compare":
        block: Mapping[str, Any] = {"seeds": list((res.compare or {}).get("seeds") or [])}
    else:
        block = metric_block(t, where, res, cond)[0] or {}
    count = (block.get("metrics") or {}).get("n_samples")
    episodes = block.get("n_episodes")
    return Located(res, t, cond, col.metrics[ref.index], where.get("scope", "all") if t.inputs == "summary" else "",
                   None if n is None else n.value, None if n is None else n.std, block_seeds(block, res.seeds),
                   where, _group_label(t, g.name, where, res),
                   None if count is None else int(count), None if episodes is None else int(episodes))


def _group_label(t: PaperTable, group: str | None, where: Mapping[str, str], res: Results) -> str | None:
    """The phase (``Approach``, ``Pre-grasp (scene2)``) or pick/place stage (``Task half pick``, ``... (high-confidence
    episodes)``) a cell averages over; None for a cell over a whole scope."""
    if t.inputs == "phases":
        phase = where["phase"]
        doc = res.phases or {}
        keys, labels = list(doc.get("phases") or []), list(doc.get("phase_labels") or [])
        label = labels[keys.index(phase)] if phase in keys and len(labels) == len(keys) else phase
        scope = where.get("scope", "all")
        return label if scope == "all" else f"{label} ({scope})"
    if t.inputs == "pick_place":
        label = f"{group or where['split']} {where['stage']}"
        return label + (" (high-confidence episodes)" if where.get("subset") == "high_confidence" else "")
    return None


@lru_cache(maxsize=8)
def _per_sample(path: str) -> Any:
    import pandas as pd
    import pyarrow.parquet as pq

    from ...metrics.core import VALUE_KEYS

    cols = ["condition", "seed", "sample_id", "episode_key", "scene", *VALUE_KEYS]
    df: pd.DataFrame = pq.read_table(path, columns=cols).to_pandas()
    df["seed"] = df["seed"].fillna(-1).astype("int64")
    return df


def paired_interval(a: Located, b: Located, resamples: int, seed: int) -> dict[str, Any] | str:
    """The hierarchical paired bootstrap interval of ``a - b`` from the two results' ``per_sample.parquet``, at
    the seeds the two cells average over (``Located.seeds``; all the file holds where they are not given)."""
    from ...scoring import MIN_EPISODES
    from ...stats.bootstrap import paired_bootstrap

    if not a.scope or not b.scope:
        return "no interval: phase and pick/place cells have no per-sample file to resample"
    if a.results.per_sample is None or b.results.per_sample is None:
        return "no interval: per_sample.parquet missing (point values only)"
    if a.metric != b.metric:
        return "no interval: different metrics"
    frames = []
    for loc in (a, b):
        df = _per_sample(str(loc.results.per_sample))
        df = df[df["condition"] == loc.condition]
        if loc.seeds:  # the claim's common seeds only (a seed not recorded is -1 in the per-sample file)
            df = df[df["seed"].isin([-1 if x is None else int(x) for x in loc.seeds])]
        if loc.scope != "all":
            k = int(loc.scope.split(":")[1])
            scenes = loc.results.scenes
            if k > len(scenes):
                return f"no interval: {loc.results.name} has no scene {k}"
            df = df[df["scene"] == scenes[k - 1]]
        frames.append(df)
    da, db = frames
    seeds = sorted(int(x) for x in set(da["seed"]))
    if seeds != sorted(int(x) for x in set(db["seed"])):
        return f"no interval: unpaired seeds ({sorted(set(da['seed']))} vs {sorted(set(db['seed']))})"
    common: set[str] | None = None
    for df in (da, db):
        for s in seeds:
            have = set(df.loc[df["seed"] == s, "sample_id"])
            common = have if common is None else common & have
    if not common:
        return "no interval: no samples in common"
    ids = sorted(common)

    def stack(df: Any) -> np.ndarray:
        rows = []
        for s in seeds:
            d = df[df["seed"] == s].set_index("sample_id").loc[ids]
            rows.append(d[[a.metric]].to_numpy(np.float64))
        return np.stack(rows)

    eps = da[da["seed"] == seeds[0]].set_index("sample_id").loc[ids, "episode_key"].astype(str).to_numpy()
    _, ep_idx = np.unique(eps, return_inverse=True)
    scale = 1.0
    if a.table is not None:
        for p in a.table.parts:
            for c in p.columns:
                if a.metric in c.metrics:
                    scale = c.scale
    r = paired_bootstrap(stack(da) * scale, stack(db) * scale, ep_idx, n_resamples=resamples, seed=seed)
    n_ep = int(ep_idx.max()) + 1
    return {"delta": float(r.point[0]), "ci_low": float(r.lo[0]), "ci_high": float(r.hi[0]), "n_episodes": n_ep,
            "n_samples": len(ids), "seeds": seeds, "few_episodes": n_ep < MIN_EPISODES}


def check_claim_on_results(claim: Claim, m: Matcher, resamples: int = 10_000, seed: int = 0,
                           episodes: EpisodeCounter | None = None) -> dict[str, Any]:
    """The claim's qualitative form on the user's results, at the seeds all its rows share, with bootstrap
    intervals for its differences.

    Every cell is compared at the claim's common seeds: it is the mean over those seeds of the per-seed values
    its results hold (``at_common_seeds``), every interval resamples those seeds only, and the row's ``seeds``
    names them. Verdicts (``Verdict``; ``VERDICT_MEANING`` is the legend):

    - ``inputs missing``: no results for a row the claim needs (or for every row of a claim checked on the rows
      given);
    - ``not enough data``: the rows share no seed, a cell has no samples, fewer than two common seeds for a claim
      on the spread over seeds, a phase or pick/place group of fewer than ``MIN_EPISODES`` validation episodes
      (whatever the form gives), or the form holds but a difference has no interval, or one that includes zero
      or rests on fewer than ``MIN_EPISODES`` episodes;
    - ``not reproduced``: the form fails, or a "no difference" interval excludes zero;
    - ``partly checked``: the form holds, with every interval it has, on the cells the results fill, but they
      fill only N of the claim's M cells;
    - ``reproduced``: the form holds on every cell and every difference has its interval.

    The details name the user's results, never the paper's row they stand for alone: ``mine (as SPOT)``.
    """
    base = {"id": claim.id, "table": claim.table, "section": claim.section, "kind": claim.kind, "text": claim.text,
            "form": claim.form}
    m = paired_matcher(claim, m)
    located, missing = _locate_all(claim, m)
    if missing and (not claim.partial or not located):
        return _result(base, MISSING, detail="; ".join(dict.fromkeys(missing)))
    own = _own_names(claim, located)
    located, seeds, why = at_common_seeds(claim, located)
    if why is not None:
        return _result(base, NOT_ENOUGH, seeds, detail=why)
    values = {k: loc.std if claim.refs[k].stat == "std" else loc.value for k, loc in located.items()}
    if any(claim.refs[k].stat == "std" and values[k] is None for k in located):
        return _result(base, NOT_ENOUGH, seeds, detail="the claim is about the spread over seeds: give results "
                       "with two or more seeds in common")
    counter = episodes if episodes is not None else EpisodeCounter()
    if any(v is None for v in values.values()) and not claim.partial:
        thin = _thin_groups(located, counter)  # an empty phase is one of too few episodes: say which
        return _result(base, NOT_ENOUGH, seeds, detail=_thin_note(thin) if thin else "a cell has no samples")
    ok, detail = _holds(claim, values)
    shown = {own(claim.refs[k].label()): v for k, v in values.items()}
    notes = [own(detail)] if detail else []
    n_checked = sum(v is not None for v in values.values())
    if n_checked < len(claim.refs):
        notes.append(f"checked on {n_checked} of {len(claim.refs)} cells")
    if ok is None:
        return _result(base, MISSING if missing else NOT_ENOUGH, seeds, shown,
                       detail="; ".join(notes + list(dict.fromkeys(missing))))
    thin = _thin_groups(located, counter)
    intervals, flags, iv_notes = _intervals(claim, located, own, resamples, seed)
    verdict, why_notes = _verdict(ok, flags, thin, partly=n_checked < len(claim.refs))
    notes += iv_notes + why_notes
    if verdict == PARTLY:
        notes += list(dict.fromkeys(missing))
    return _result(base, verdict, seeds, shown, intervals, "; ".join(dict.fromkeys(notes)))


def _result(base: Mapping[str, Any], verdict: Verdict, seeds: Sequence[Any] = (), values: Mapping[str, Any] | None = None,
            intervals: Sequence[Mapping[str, Any]] = (), detail: str = "") -> dict[str, Any]:
    """One claim's row of ``check_results``."""
    return {**base, "verdict": verdict, "seeds": list(seeds), "values": dict(values or {}),
            "intervals": [dict(iv) for iv in intervals], "detail": detail}


def _locate_all(claim: Claim, m: Matcher) -> tuple[dict[str, Located], list[str]]:
    """The claim's cells in the results (ref name -> where), and why each of the others has none."""
    located: dict[str, Located] = {}
    missing: list[str] = []
    for k, ref in claim.refs.items():
        loc = locate(ref, m)
        if isinstance(loc, str):
            missing.append(loc)
        else:
            located[k] = loc
    return located, missing


def _seed_key(s: Any) -> tuple[bool, str, int]:
    return (s is None, "" if s is None or isinstance(s, int) else str(s), s if isinstance(s, int) else 0)


def seeds_text(seeds: Sequence[Any]) -> str:
    """``seeds 0, 1, 42`` (a seed not recorded: ``unrecorded``); ``no seeds recorded`` for none."""
    if not seeds:
        return "no seeds recorded"
    return "seeds " + ", ".join("unrecorded" if s is None else str(s) for s in sorted(seeds, key=_seed_key))


def at_common_seeds(claim: Claim, located: Mapping[str, Located]
                    ) -> tuple[dict[str, Located], tuple[Any, ...], str | None]:
    """The cells at the seeds all of them have: each cell whose results hold other seeds too is read again from
    those results reduced to the common seeds (``Results.at_seeds``: the mean of its per-seed values over them).

    Returns the cells, the common seeds (sorted) and, where they cannot be compared, why: no seed in common
    (naming each results' seeds), or results without per-seed values for a cell that needs reducing. A cell
    whose results record no seeds is taken as it is."""
    known = {k: set(loc.seeds) for k, loc in located.items() if loc.seeds}
    if not known:
        return dict(located), (), None
    common = set.intersection(*known.values())
    if not common:
        have = dict.fromkeys(f"{_stands_for(claim, located, loc.results)} has {seeds_text(loc.seeds)}"
                             for k, loc in located.items() if k in known)
        return dict(located), (), "no seed in common: " + "; ".join(have)
    seeds = tuple(sorted(common, key=_seed_key))
    out: dict[str, Located] = {}
    reduced: dict[int, Results] = {}
    for k, loc in located.items():
        if k not in known or known[k] == common:
            out[k] = loc
            continue
        if id(loc.results) not in reduced:
            reduced[id(loc.results)] = loc.results.at_seeds(seeds)
        again = locate_in(claim.refs[k], reduced[id(loc.results)])
        if isinstance(again, str) or set(again.seeds) != common:
            return dict(located), seeds, (f"{loc.results.name}: {loc.results.path} holds no per-seed values to "
                                          f"compare at {seeds_text(seeds)}, the seeds the claim's rows share")
        out[k] = again
    return out, seeds, None


def _stands_for(claim: Claim, located: Mapping[str, Located], res: Results) -> str:
    """``NAME (as ROW, ROW)``: a results and the rows of the claim it stands for under another name."""
    rows = dict.fromkeys(claim.refs[k].row for k, loc in located.items() if loc.results is res
                         and claim.refs[k].table is not None and _norm(res.name) != _norm(claim.refs[k].row))
    return res.name + (f" (as {', '.join(rows)})" if rows else "")


def _thin_groups(located: Mapping[str, Located], counter: EpisodeCounter) -> list[str]:
    """The phase and pick/place groups of the claim's cells with fewer than ``MIN_EPISODES`` validation
    episodes, each as ``Approach: 1 episode``."""
    from ...scoring import MIN_EPISODES

    thin: dict[str, None] = {}
    for loc in located.values():
        size = counter.size(loc)
        if size is not None and size.too_few(MIN_EPISODES):
            thin.setdefault(size.text(), None)
    return list(thin)


@dataclass
class _Flags:
    """What the intervals of a claim's differences say, together."""

    inconclusive: bool = False  # a directed difference whose interval does not exclude zero on its side
    contradicted: bool = False  # a "no difference" whose interval excludes zero
    few: bool = False  # an interval over fewer than MIN_EPISODES episodes
    no_interval: bool = False  # a difference without an interval


def _intervals(claim: Claim, located: Mapping[str, Located], own: Callable[[str], str], resamples: int,
               seed: int) -> tuple[list[dict[str, Any]], _Flags, list[str]]:
    """The paired interval of every difference the claim makes between cells it has; with the flags and notes."""
    from ...scoring import MIN_EPISODES

    intervals: list[dict[str, Any]] = []
    flags, notes = _Flags(), []
    for d in claim.diffs:
        if d.a not in located or d.b not in located:
            continue
        iv = paired_interval(located[d.a], located[d.b], resamples, seed)
        label = own(f"{claim.refs[d.a].label()} minus {claim.refs[d.b].label()}")
        if isinstance(iv, str):
            intervals.append({"difference": label, "expect": d.expect, "note": iv})
            flags.no_interval = True
            continue
        lo, hi = iv["ci_low"], iv["ci_high"]
        if d.expect == "~0":
            flags.contradicted |= lo > 0 or hi < 0
        else:
            flags.inconclusive |= not (hi < 0 if d.expect == "<0" else lo > 0)
        if iv["few_episodes"]:
            flags.few = True
            notes.append(f"intervals over {iv['n_episodes']} validation episodes (fewer than {MIN_EPISODES}) are "
                         "not trustworthy")
        intervals.append({"difference": label, "expect": d.expect, **iv})
    return intervals, flags, notes


def _thin_note(thin: Sequence[str]) -> str:
    from ...scoring import MIN_EPISODES

    return f"too few validation episodes in a phase or pick/place group ({'; '.join(thin)}; a group needs {MIN_EPISODES})"


def _verdict(ok: bool, flags: _Flags, thin: Sequence[str], partly: bool) -> tuple[Verdict, list[str]]:
    """The verdict of a claim whose form was evaluated (``ok``), and the notes that say why."""
    if thin:
        return NOT_ENOUGH, [_thin_note(thin)]
    if not ok or (flags.contradicted and not flags.few):
        return NOT_REPRODUCED, []
    if flags.inconclusive or flags.few or flags.no_interval:
        notes = []
        if flags.inconclusive:
            notes.append("the direction holds but an interval includes zero")
        if flags.no_interval:
            notes.append("the direction holds but a difference has no interval, and reproduced needs every "
                         "interval")
        return NOT_ENOUGH, notes
    return (PARTLY if partly else REPRODUCED), []


def _own_names(claim: Claim, located: Mapping[str, Located]) -> Callable[[str], str]:
    """A rewriter of detail text: each paper row name a results folder stands for becomes ``NAME (as ROW)``, so no
    detail calls the user's model by the paper's model (``SPOT``) or prompt rows' names."""
    swap: dict[str, str] = {}
    for k, loc in located.items():
        row = claim.refs[k].row
        if claim.refs[k].table is not None and _norm(loc.results.name) != _norm(row):
            swap.setdefault(row, f"{loc.results.name} (as {row})")
    if not swap:
        return lambda text: text
    for ref in claim.refs.values():  # every row name matches as a whole, so "BBox" never bites "BBox + visual"
        if ref.table is not None:
            swap.setdefault(ref.row, ref.row)
    pattern = re.compile(r"(?<![\w])(" + "|".join(re.escape(r) for r in sorted(swap, key=len, reverse=True)) +
                         r")(?![\w])")
    return lambda text: pattern.sub(lambda m: swap[m[1]], text)


def check_results(results: Sequence[Results], ids: Sequence[str] | None = None, resamples: int = 10_000,
                  seed: int = 0, allow_mixed_protocols: bool = False, gt_dir: str | Path | None = None,
                  ) -> tuple[list[dict[str, Any]], list[str]]:
    """Every sentence claim (not the paper's own consistency checks) on the results; returns rows and notes.

    ``gt_dir``: the ground-truth bundle the phase claims count each phase's episodes on where the results' phase
    summaries do not record them (None: the bundle registered for their protocol, if any; ``EpisodeCounter``).
    """
    from ...scoring import check_bootstrap_options

    check_bootstrap_options(resamples, seed)
    pids = {r.protocol_id for r in results if r.protocol_id}
    if len(pids) > 1 and not allow_mixed_protocols:
        raise ConfigError("results come from different protocols (" + ", ".join(sorted(p[:12] for p in pids)) + ")",
                          fix="score every model on one protocol, or pass --mix-protocols if you mean to mix them")
    m = Matcher(results)
    counter = EpisodeCounter(gt_dir)
    rows = [check_claim_on_results(c, m, resamples, seed, counter) for c in select(ids) if not c.paper_only]
    return rows, list(dict.fromkeys(m.notes + counter.notes))


def applicable(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of the claims the results can check: every verdict but ``inputs missing``."""
    return [r for r in rows if r["verdict"] != MISSING]


# ----------------------------------------------------------------------------------------------------------
# rendering


def _md(text: Any) -> str:
    """A Markdown table cell: a claim id in backquotes as it is, anything else escaped (``md_escape``)."""
    t = str(text)
    return t if re.fullmatch(r"`[a-z0-9-]+`", t) else md_escape(t)


def _counts(rows: Sequence[dict[str, Any]], field_name: str) -> str:
    counts: dict[str, int] = {}
    for r in rows:
        counts[r[field_name]] = counts.get(r[field_name], 0) + 1
    return f"{len(rows)} claims: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def _where(r: Mapping[str, Any]) -> str:
    """The table, figure or (the dataset claims) the paper's dataset text a claim row is about."""
    return str(r["table"] or r.get("figure") or ("dataset text" if r.get("kind") == "dataset" else ""))


def _holds_text(h: bool | None) -> str:
    return "" if h is None else ("yes" if h else "NO")


def paper_report(rows: Sequence[dict[str, Any]], markdown: bool = False) -> str:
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


def _intervals_text(r: dict[str, Any]) -> str:
    return "; ".join(f"{fmt(iv['delta'], 3, True)} [{fmt(iv['ci_low'], 3, True)}, {fmt(iv['ci_high'], 3, True)}]"
                     if "delta" in iv else iv["note"] for iv in r["intervals"])


def _row_seeds(r: Mapping[str, Any]) -> str:
    """The seeds a verdict rests on, as the reports print them (none for a claim whose inputs are missing)."""
    if r["verdict"] == MISSING:
        return ""
    return seeds_text(r.get("seeds") or [])


def verdict_counts(rows: Sequence[Mapping[str, Any]], left_out: int = 0) -> str:
    """The summary line of a results report: the claims checked first, by verdict, then those whose inputs are
    missing (``left_out``: rows of such claims left out of the report, ``--applicable``)."""
    counts = {v: sum(r["verdict"] == v for r in rows) for v in Verdict}
    missing = counts.pop(MISSING) + left_out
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


def results_report(rows: Sequence[dict[str, Any]], notes: Sequence[str] = (), markdown: bool = False,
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


def render_results(rows: Sequence[dict[str, Any]], notes: Sequence[str] = (), fmt_name: str = "text",
                   only_applicable: bool = False) -> str:
    """``check_results``' rows as ``claims --results`` prints them (``text``, ``markdown`` or ``json``), all of them
    or (``only_applicable``) those of the claims the results can check, the others counted in the summary line.
    The JSON is ``{"claims", "notes", "summary", "verdicts"}`` (``verdicts``: the legend)."""
    import json

    shown = applicable(rows) if only_applicable else list(rows)
    left_out = len(rows) - len(shown)
    if fmt_name == "json":
        return json.dumps({"claims": shown, "notes": list(notes), "summary": verdict_counts(shown, left_out),
                           "verdicts": {str(v): VERDICT_MEANING[v] for v in Verdict}}, indent=2) + "\n"
    return results_report(shown, notes, markdown=fmt_name == "markdown", left_out=left_out)


# ----------------------------------------------------------------------------------------------------------
# the claims report file


def is_claims_output(doc: Any) -> bool:
    """A JSON claims output: ``{"claims": [...], ...}`` (``--results``, the report's claims.json) or the list of
    rows of ``--paper``."""
    if isinstance(doc, dict):
        return isinstance(doc.get("claims"), list) and "notes" in doc
    return (isinstance(doc, list) and all(isinstance(r, dict) and "id" in r and "text" in r
                                          and ("agreement" in r or "verdict" in r) for r in doc))


def check_claims_output(out: str | Path, inputs: Sequence[str | Path | None] = ()) -> Path:
    """Check, before any work, that ``claims`` may write its report to the file ``out``.

    ``inputs``: the ``--results`` paths and the ``--gt`` bundle. An existing JSON or parquet file (by its name or
    its content) is replaced only when it is an earlier claims output; another existing file (an earlier text
    or Markdown report) is replaced.

    Raises:
        OutputError: ``out`` is an input or lies in an input folder, lies in a ground-truth bundle or a data
            root, is an existing JSON or parquet file that is not a claims output, or cannot be written.
    """
    import json

    from ...errors import OutputError
    from ...io import check_output_path, refuse_output_over_inputs, refuse_protected_output

    refuse_protected_output(out, "claims report")
    refuse_output_over_inputs(out, inputs, "claims report")
    p = check_output_path(out, folder=False)
    if not p.exists():
        return p
    try:
        with open(p, "rb") as fh:
            data = fh.read()
    except OSError:
        data = b""
    if data[:4] == b"PAR1" or p.suffix.lower() == ".parquet":
        kind: str | None = "a parquet file"
    else:
        try:
            doc = json.loads(data.decode("utf-8"))
            kind = None if is_claims_output(doc) else "a JSON file that is not a claims output"
        except ValueError:
            kind = "a file named .json that is not JSON" if p.suffix.lower() == ".json" else None
    if kind is not None:
        raise OutputError(f"refusing to overwrite {kind}", where=str(p),
                          fix="choose another --out path (a new file, or an earlier claims output)")
    return p
