"""Role-Specific Effects Across Execution: FDE per execution phase (``phase-analysis``) and per pick/place stage
(``pick-place-analysis``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..forms import SIMILAR, best, best_checks, every, grid, key, rel, stated
from ..model import Claim, Values
from .vocabulary import PHASE_ANALYSIS, PICK_PLACE, PICK_PLACE_ROWS, STAGE_SPLITS

SECTION = "Role-Specific Effects Across Execution"
PHASES = ("Approach FDE (cm)", "Pre-grasp FDE (cm)", "Grasp/occl. FDE (cm)", "Transport FDE (cm)",
          "Placement FDE (cm)")
_EARLY, _LATE = PHASES[:3], PHASES[3:]
_ROWS = ("No prompt", "Shuffled object", "Shuffled target", "Role swap", "Target only", "BBox + visual")

_phases = grid(PHASE_ANALYSIS, _ROWS, PHASES)
_stages = grid(PICK_PLACE, PICK_PLACE_ROWS, ("Pick FDE (cm)", "Place FDE (cm)",
                                             *(("Pick S@2/5/10 (%)", i) for i in range(3)),
                                             *(("Place S@2/5/10 (%)", i) for i in range(3))), STAGE_SPLITS)


def _of(rows: Sequence[str], phases: Sequence[str]) -> dict:
    return {key(r, p): _phases[key(r, p)] for r in rows for p in phases}


def _mean_rel(v: Values, row: str, phases: Sequence[str]) -> float:
    """The mean over ``phases`` of the row's FDE change against BBox + visual, in percent."""
    return float(np.mean([rel(v[key(row, p)], v[key("BBox + visual", p)]) for p in phases]))


def _place_cut(v: Values, g: str) -> float:
    """How much lower BBox + visual's Place FDE is than No prompt's, in percent."""
    return -rel(v[key("BBox + visual", "Place FDE (cm)", g)], v[key("No prompt", "Place FDE (cm)", g)])


CLAIMS = (
    Claim(
        "ph-early-similar", PHASE_ANALYSIS, SECTION,
        "BBox+Visual performs similarly to No Prompt during the early phases",
        f"in Approach, Pre-grasp and Grasp, BBox + visual's FDE is within {100 * SIMILAR:.0f}% of No prompt's",
        _of(("No prompt", "BBox + visual"), _EARLY),
        holds=lambda v: every([(abs(rel(v[key("BBox + visual", p)], v[key("No prompt", p)])) <= 100 * SIMILAR,
                                f"{p}: {rel(v[key('BBox + visual', p)], v[key('No prompt', p)]):+.1f}%")
                               for p in _EARLY])),
    Claim(
        "ph-bbv-late", PHASE_ANALYSIS, SECTION,
        "but reduces FDE during Transport and Placement by 21.4% and 49.5%, respectively",
        "BBox + visual has a lower FDE than No prompt in Transport and Placement",
        _of(("No prompt", "BBox + visual"), _LATE), stated("21.4", "49.5", unit="%"),
        compute=lambda v: [-rel(v[key("BBox + visual", p)], v[key("No prompt", p)]) for p in _LATE],
        holds=lambda v: all(v[key("BBox + visual", p)] < v[key("No prompt", p)] for p in _LATE)),
    Claim(
        "ph-shuffled-object-early", PHASE_ANALYSIS, SECTION,
        "Shuffling the object prompt primarily degrades performance during the first three phases",
        "the shuffled object's FDE increase over BBox + visual is larger in each of the first three phases than in "
        "either of the last two",
        _of(("Shuffled object", "BBox + visual"), PHASES),
        holds=lambda v: min(rel(v[key("Shuffled object", p)], v[key("BBox + visual", p)]) for p in _EARLY) >
        max(rel(v[key("Shuffled object", p)], v[key("BBox + visual", p)]) for p in _LATE)),
    Claim(
        "ph-shuffled-target-late", PHASE_ANALYSIS, SECTION,
        "while shuffling the target prompt increases Transport and Placement FDE by 35.8% and 112.1%, respectively",
        "the shuffled target has a higher FDE than BBox + visual in Transport and Placement",
        _of(("Shuffled target", "BBox + visual"), _LATE), stated("35.8", "112.1", unit="%"),
        compute=lambda v: [rel(v[key("Shuffled target", p)], v[key("BBox + visual", p)]) for p in _LATE],
        holds=lambda v: all(v[key("Shuffled target", p)] > v[key("BBox + visual", p)] for p in _LATE)),
    Claim(
        "ph-target-only-placement", PHASE_ANALYSIS, SECTION, "Target Only performs best during Placement",
        "Target only has the lowest Placement FDE", grid(PHASE_ANALYSIS, _ROWS, ("Placement FDE (cm)",)),
        holds=lambda v: best(v, key("Target only", "Placement FDE (cm)"),
                             [key(r, "Placement FDE (cm)") for r in _ROWS], "lower"), partial=True),
    Claim(
        "ph-object-acquisition-target-delivery", PHASE_ANALYSIS, SECTION,
        "Overall, object cues primarily guide acquisition, whereas target cues guide delivery (Conclusion: "
        "interventions localize object-cue effects to approach/grasp and target-cue effects to transport/placement)",
        "over BBox + visual, the shuffled object's mean FDE increase is larger in the first three phases than in the "
        "last two, and the shuffled target's the other way round",
        _of(("Shuffled object", "Shuffled target", "BBox + visual"), PHASES),
        holds=lambda v: every([(_mean_rel(v, "Shuffled object", _EARLY) > _mean_rel(v, "Shuffled object", _LATE),
                                "shuffled object: not concentrated in the early phases"),
                               (_mean_rel(v, "Shuffled target", _LATE) > _mean_rel(v, "Shuffled target", _EARLY),
                                "shuffled target: not concentrated in the late phases")])),
    Claim(
        "pp-bbv-pick", PICK_PLACE, SECTION, "BBox+Visual achieves the lowest Pick FDE and the highest Pick S@10",
        "under both stage definitions, BBox + visual has the lowest Pick FDE and the highest Pick S@10", _stages,
        holds=lambda v: best_checks(v, PICK_PLACE_ROWS, "BBox + visual", [("Pick FDE (cm)", 0, "lower"),
                                                                          ("Pick S@2/5/10 (%)", 2, "higher")],
                                    STAGE_SPLITS),
        partial=True),
    Claim(
        "pp-noprompt-pick-s2-s5", PICK_PLACE, SECTION, "whereas No Prompt retains the highest Pick S@2/5",
        "under both stage definitions, No prompt has the highest Pick S@2 and S@5", _stages,
        holds=lambda v: best_checks(v, PICK_PLACE_ROWS, "No prompt", [("Pick S@2/5/10 (%)", 0, "higher"),
                                                                      ("Pick S@2/5/10 (%)", 1, "higher")],
                                    STAGE_SPLITS),
        partial=True),
    Claim(
        "pp-bbv-place-half", PICK_PLACE, SECTION,
        "During Place, BBox+Visual reduces the No Prompt FDE by nearly half under both splits",
        "under both stage definitions, BBox + visual's Place FDE is 40-60% below No prompt's", _stages,
        holds=lambda v: every([(40.0 <= _place_cut(v, g) <= 60.0, f"{g}: {_place_cut(v, g):.1f}% lower")
                               for g in STAGE_SPLITS])),
    Claim(
        "pp-target-only-place", PICK_PLACE, SECTION, "while Target Only achieves the best overall performance",
        "under both stage definitions, Target only has the lowest Place FDE and the highest Place S@2, S@5 and S@10",
        _stages, holds=lambda v: best_checks(v, PICK_PLACE_ROWS, "Target only",
                                             [("Place FDE (cm)", 0, "lower"),
                                              *(("Place S@2/5/10 (%)", i, "higher") for i in range(3))], STAGE_SPLITS),
        partial=True),
)
