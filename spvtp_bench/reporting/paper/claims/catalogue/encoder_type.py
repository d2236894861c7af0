"""Additional Architecture Ablations, on the type of the frozen vision encoder (``ablation-vision-encoder-type``)."""

from __future__ import annotations

from ..forms import SIMILAR, Check, best, best_checks, every, grid, key, rel, stated, strictly
from ..model import Claim, Values
from .vocabulary import ENCODER_COLUMNS, ENCODER_SCOPES, ENCODER_TYPE

SECTION = "Additional Architecture Ablations"
ENCODERS = ("PE-Base", "SigLIP-Base", "SAM-Base", "EVA2-Base", "DINOv2-Base")

_encoders = grid(ENCODER_TYPE, ENCODERS, ENCODER_COLUMNS, ENCODER_SCOPES)


def _spread(v: Values, scope: str) -> float:
    """The FDE spread over the encoders in one scope (max - min)."""
    xs = [v[key(r, "FDE (cm)", scope)] for r in ENCODERS]
    return max(xs) - min(xs)


def _dominance(v: Values) -> Check:
    found = [f"{r} is best in every column in {s}" for s in ENCODER_SCOPES for r in ENCODERS
             if all(best(v, key(r, col, s), [key(o, col, s) for o in ENCODERS], "lower") for col in ENCODER_COLUMNS)]
    return (not found, "; ".join(found))


CLAIMS = (
    Claim(
        "et-dinov2-best-translation", ENCODER_TYPE, SECTION, "DINOv2 has the best overall FDE/Pos. L2 (11.47/6.99 cm)",
        "DINOv2-Base has the lowest FDE and Pos. L2 over all scenes", _encoders, stated("11.47", "6.99", unit=" cm"),
        compute=lambda v: [v[key("DINOv2-Base", "FDE (cm)", "All")], v[key("DINOv2-Base", "Pos. L2 (cm)", "All")]],
        holds=lambda v: best_checks(v, ENCODERS, "DINOv2-Base", [("FDE (cm)", 0, "lower"),
                                                                 ("Pos. L2 (cm)", 0, "lower")], ("All",)),
        partial=True),
    Claim(
        "et-siglip-best-pose", ENCODER_TYPE, SECTION, "whereas SigLIP has the best Rot. geo./Grip. L1 (9.58°/9.21 mm)",
        "SigLIP-Base has the lowest Rot. geo. and Grip. L1 over all scenes", _encoders, stated("9.58", "9.21"),
        compute=lambda v: [v[key("SigLIP-Base", "Rot. geo. (deg)", "All")],
                           v[key("SigLIP-Base", "Grip. L1 (mm)", "All")]],
        holds=lambda v: best_checks(v, ENCODERS, "SigLIP-Base", [("Rot. geo. (deg)", 0, "lower"),
                                                                 ("Grip. L1 (mm)", 0, "lower")], ("All",)),
        partial=True),
    Claim(
        "et-sam-decoupling", ENCODER_TYPE, SECTION,
        "SAM reinforces this decoupling: it has the worst FDE but nearly matches SigLIP on gripper error",
        f"SAM-Base has the highest FDE over all scenes and a Grip. L1 within {100 * SIMILAR:.0f}% of SigLIP-Base's",
        _encoders,
        holds=lambda v: every([(best(v, key("SAM-Base", "FDE (cm)", "All"),
                                     [key(r, "FDE (cm)", "All") for r in ENCODERS], "higher"), "SAM is not the worst"),
                               (abs(rel(v[key("SAM-Base", "Grip. L1 (mm)", "All")],
                                        v[key("SigLIP-Base", "Grip. L1 (mm)", "All")])) <= 100 * SIMILAR,
                                "SAM is not close to SigLIP in Grip. L1")])),
    Claim(
        "et-spread-grows", ENCODER_TYPE, SECTION,
        "Encoder differences also grow with scene complexity: the FDE spread increases from 3.35 cm in Scene 1 to "
        "8.66 cm in Scene 3", "the FDE spread over encoders grows from Scene 1 to 2 to 3", _encoders,
        stated("3.35", "8.66", unit=" cm"), compute=lambda v: [_spread(v, "Scene 1"), _spread(v, "Scene 3")],
        holds=lambda v: (strictly([_spread(v, s) for s in ENCODER_SCOPES[1:]], "up"),
                         "spread Scene 1/2/3 = " + "/".join(f"{_spread(v, s):.2f}" for s in ENCODER_SCOPES[1:])
                         + " cm")),
    Claim(
        "et-dinov2-siglip-scenes-2-3", ENCODER_TYPE, SECTION,
        "DINOv2 leads translation in Scenes 2/3, while SigLIP leads their rotation errors",
        "in Scenes 2 and 3, DINOv2-Base has the lowest FDE and Pos. L2, SigLIP-Base the lowest Rot. geo.", _encoders,
        holds=lambda v: every([best_checks(v, ENCODERS, "DINOv2-Base", [("FDE (cm)", 0, "lower"),
                                                                        ("Pos. L2 (cm)", 0, "lower")],
                                           ("Scene 2", "Scene 3")),
                               best_checks(v, ENCODERS, "SigLIP-Base", [("Rot. geo. (deg)", 0, "lower")],
                                           ("Scene 2", "Scene 3"))]), partial=True),
    Claim(
        "et-no-dominance", ENCODER_TYPE, SECTION, "no encoder dominates every control variable",
        "in no split is one encoder best in all four columns", _encoders, holds=_dominance),
)
