"""Additional Prompt Analyses, on the additional metrics of each prompt (``additional-prompt-metrics``)."""

from __future__ import annotations

from ..forms import SIMILAR, Better, best_checks, every, grid, key, rel
from ..model import Claim
from .vocabulary import PROMPT_METRICS

SECTION = "Additional Prompt Analyses"
ROWS = ("No prompt", "Object only", "Target only", "Point prompt", "BBox prompt", "Visual prompt", "BBox + visual",
        "Shuffled object", "Shuffled target", "Role swap")
_CORRUPTIONS = ("Shuffled object", "Shuffled target", "Role swap")
#: the rotation columns and Combined@5, with which way is better
_ROTATION: list[tuple[str, int, Better]] = [
    ("Rot. geo. mean/end (deg)", 0, "lower"), ("Rot. geo. mean/end (deg)", 1, "lower"), ("R@10/20 (%)", 0, "higher"),
    ("R@10/20 (%)", 1, "higher"), ("C@5/10 (%)", 0, "higher")]

_metrics = grid(PROMPT_METRICS, ROWS, ("FDE (cm)", ("Rot. geo. mean/end (deg)", 0), ("Rot. geo. mean/end (deg)", 1),
                                       ("R@10/20 (%)", 0), ("R@10/20 (%)", 1), "G-end (%)", ("C@5/10 (%)", 0),
                                       ("C@5/10 (%)", 1)))

CLAIMS = (
    Claim(
        "ap-target-explains-gain", PROMPT_METRICS, SECTION,
        "Object Only remains close to No Prompt, whereas Target Only explains most of the endpoint gain",
        f"Object only's FDE is within {100 * SIMILAR:.0f}% of No prompt's, and (No prompt - Target only) is more "
        "than half of (No prompt - BBox + visual)",
        {k: _metrics[k] for k in (key(r, "FDE (cm)") for r in ("No prompt", "Object only", "Target only",
                                                                "BBox + visual"))},
        holds=lambda v: every([(abs(rel(v["Object only|FDE (cm)"], v["No prompt|FDE (cm)"])) <= 100 * SIMILAR,
                                "Object only is not close to No prompt"),
                               ((v["No prompt|FDE (cm)"] - v["Target only|FDE (cm)"]) >
                                0.5 * (v["No prompt|FDE (cm)"] - v["BBox + visual|FDE (cm)"]),
                                "Target only does not explain most of the gain")])),
    Claim(
        "ap-visual-best-rotation", PROMPT_METRICS, SECTION,
        "Visual Prompt gives the best rotation and Combined@5 results",
        "Visual prompt is best in mean and endpoint Rot. geo., R@10, R@20 and C@5", _metrics,
        holds=lambda v: best_checks(v, ROWS, "Visual prompt", _ROTATION), partial=True),
    Claim(
        "ap-bbv-best-c10", PROMPT_METRICS, SECTION, "while BBox+Visual gives the best Combined@10 result",
        "BBox + visual has the highest C@10", _metrics,
        holds=lambda v: best_checks(v, ROWS, "BBox + visual", [("C@5/10 (%)", 1, "higher")]), partial=True),
    Claim(
        "ap-corruption-spares-gripper", PROMPT_METRICS, SECTION,
        "Prompt corruption affects FDE and combined success much more strongly than endpoint gripper state",
        "each corruption changes G-end by a smaller fraction than it changes FDE and C@10",
        {k: _metrics[k] for k in (key(r, col, None, i) for r in (*_CORRUPTIONS, "BBox + visual")
                                  for col, i in (("FDE (cm)", 0), ("G-end (%)", 0), ("C@5/10 (%)", 1)))},
        holds=lambda v: every([(abs(rel(v[key(r, "G-end (%)")], v[key("BBox + visual", "G-end (%)")])) <
                                min(abs(rel(v[key(r, "FDE (cm)")], v[key("BBox + visual", "FDE (cm)")])),
                                    abs(rel(v[key(r, "C@5/10 (%)", None, 1)],
                                            v[key("BBox + visual", "C@5/10 (%)", None, 1)]))), r)
                               for r in _CORRUPTIONS])),
)
