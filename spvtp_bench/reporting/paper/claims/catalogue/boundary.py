"""Pick/Place Boundary Analysis: the pick/place stages on the high-confidence episodes
(``pick-place-high-confidence``), against all episodes (``pick-place-analysis``)."""

from __future__ import annotations

from ..forms import Check, best_checks, every, grid, key
from ..model import Claim, Values
from .vocabulary import PICK_PLACE, PICK_PLACE_HIGH_CONFIDENCE, PICK_PLACE_ROWS, STAGE_SPLITS

SECTION = "Pick/Place Boundary Analysis"
#: the columns whose best row is compared: (all-episode column, index, high-confidence column, index, better)
_SAME_BEST = (("Pick FDE (cm)", 0, "Pick FDE (cm)", 0, "lower"), ("Place FDE (cm)", 0, "Place FDE (cm)", 0, "lower"),
              ("Pick S@2/5/10 (%)", 2, "Pick S@10 (%)", 0, "higher"),
              ("Place S@2/5/10 (%)", 2, "Place S@10 (%)", 0, "higher"))

_high = grid(PICK_PLACE_HIGH_CONFIDENCE, PICK_PLACE_ROWS,
             ("Pick FDE (cm)", "Place FDE (cm)", "Pick S@10 (%)", "Place S@10 (%)"), STAGE_SPLITS)
_both = {**{f"all|{k}": r for k, r in grid(PICK_PLACE, PICK_PLACE_ROWS,
                                           ("Pick FDE (cm)", "Place FDE (cm)", ("Pick S@2/5/10 (%)", 2),
                                            ("Place S@2/5/10 (%)", 2)), STAGE_SPLITS).items()},
         **{f"hc|{k}": r for k, r in _high.items()}}


def _winners_agree(v: Values) -> Check:
    checks: list[Check] = []
    for g in STAGE_SPLITS:
        for ca, ia, ch, ih, better in _SAME_BEST:
            rows = [r for r in PICK_PLACE_ROWS if v.get(f"all|{key(r, ca, g, ia)}") is not None
                    and v.get(f"hc|{key(r, ch, g, ih)}") is not None]
            if len(rows) < 2:
                continue
            pick = min if better == "lower" else max
            wa = pick(rows, key=lambda r: v[f"all|{key(r, ca, g, ia)}"])
            wh = pick(rows, key=lambda r: v[f"hc|{key(r, ch, g, ih)}"])
            checks.append((wa == wh, f"{g} {ch}: best is {wa} on all episodes, {wh} on high-confidence ones"))
    return every(checks) if checks else (None, "fewer than two rows given")


CLAIMS = (
    Claim(
        "hc-roles", PICK_PLACE_HIGH_CONFIDENCE, SECTION,
        "Under both boundary definitions, BBox+Visual remains strongest for Pick FDE/S@10, Target Only remains "
        "strongest for Place FDE/S@10",
        "on the high-confidence episodes, BBox + visual is best in Pick FDE and Pick S@10 and Target only in Place "
        "FDE and Place S@10, under both definitions", _high,
        holds=lambda v: every([best_checks(v, PICK_PLACE_ROWS, "BBox + visual", [("Pick FDE (cm)", 0, "lower"),
                                                                                 ("Pick S@10 (%)", 0, "higher")],
                                           STAGE_SPLITS),
                               best_checks(v, PICK_PLACE_ROWS, "Target only", [("Place FDE (cm)", 0, "lower"),
                                                                               ("Place S@10 (%)", 0, "higher")],
                                           STAGE_SPLITS)]),
        partial=True),
    Claim(
        "hc-noprompt-gap", PICK_PLACE_HIGH_CONFIDENCE, SECTION, "and No Prompt retains the largest Pick--Place gap",
        "on the high-confidence episodes, Place FDE minus Pick FDE is largest for No prompt, under both definitions",
        _high, holds=lambda v: every([(max(PICK_PLACE_ROWS, key=lambda r: v[key(r, "Place FDE (cm)", g)] -
                                           v[key(r, "Pick FDE (cm)", g)]) == "No prompt", g) for g in STAGE_SPLITS])),
    Claim(
        "hc-agrees-with-all", PICK_PLACE_HIGH_CONFIDENCE, SECTION,
        "The conclusions match the all-episode results in Table pick-place-analysis (caption); the agreement with the "
        "all-episode analysis indicates that the role-specific result is not driven by low-confidence contact "
        "boundaries",
        "the best row of Pick/Place FDE and Pick/Place S@10 is the same on the high-confidence subset as on all "
        "episodes, under both definitions", _both, holds=_winners_agree, partial=True),
)
