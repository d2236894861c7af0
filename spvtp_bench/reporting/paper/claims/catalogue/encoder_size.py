"""Additional Architecture Ablations, on the size of the DINOv2 encoder (``ablation-vision-encoder-size``)."""

from __future__ import annotations

from ..forms import best, best_checks, grid, key, stated, strictly
from ..model import Claim
from .vocabulary import ENCODER_COLUMNS, ENCODER_SCOPES, ENCODER_SIZE

SECTION = "Additional Architecture Ablations"
SIZES = ("DINOv2-Small", "DINOv2-Base", "DINOv2-Large")

_sizes = grid(ENCODER_SIZE, SIZES, ENCODER_COLUMNS, ENCODER_SCOPES)

CLAIMS = (
    Claim(
        "es-fde-saturates", ENCODER_SIZE, SECTION,
        "the overall FDE spread is only 0.18 cm and Small is marginally best",
        "DINOv2-Small has the lowest FDE over all scenes", _sizes, stated("0.18", unit=" cm"),
        compute=lambda v: [max(v[key(r, "FDE (cm)", "All")] for r in SIZES) -
                           min(v[key(r, "FDE (cm)", "All")] for r in SIZES)],
        holds=lambda v: best(v, key("DINOv2-Small", "FDE (cm)", "All"),
                             [key(r, "FDE (cm)", "All") for r in SIZES], "lower")),
    Claim(
        "es-large-pose", ENCODER_SIZE, SECTION, "Large improves Rot. geo. and Grip. L1 over Base by 0.56° and 0.52 mm",
        "DINOv2-Large has a lower Rot. geo. and Grip. L1 than Base over all scenes", _sizes, stated("0.56", "0.52"),
        compute=lambda v: [v[key("DINOv2-Base", c_, "All")] - v[key("DINOv2-Large", c_, "All")]
                           for c_ in ("Rot. geo. (deg)", "Grip. L1 (mm)")],
        holds=lambda v: all(v[key("DINOv2-Large", c_, "All")] < v[key("DINOv2-Base", c_, "All")]
                            for c_ in ("Rot. geo. (deg)", "Grip. L1 (mm)"))),
    Claim(
        "es-large-scene2-fde", ENCODER_SIZE, SECTION, "but its Scene-2 FDE is 1.87 cm worse than Small",
        "DINOv2-Large has a higher Scene-2 FDE than Small", _sizes, stated("1.87", unit=" cm"),
        compute=lambda v: [v[key("DINOv2-Large", "FDE (cm)", "Scene 2")] -
                           v[key("DINOv2-Small", "FDE (cm)", "Scene 2")]],
        holds=lambda v: v[key("DINOv2-Large", "FDE (cm)", "Scene 2")] >
        v[key("DINOv2-Small", "FDE (cm)", "Scene 2")]),
    Claim(
        "es-large-scene3-gripper", ENCODER_SIZE, SECTION,
        "in the hardest scene, where Large reduces gripper error by 12.20 mm relative to Small",
        "DINOv2-Large has a lower Scene-3 Grip. L1 than Small", _sizes, stated("12.20", unit=" mm"),
        compute=lambda v: [v[key("DINOv2-Small", "Grip. L1 (mm)", "Scene 3")] -
                           v[key("DINOv2-Large", "Grip. L1 (mm)", "Scene 3")]],
        holds=lambda v: v[key("DINOv2-Large", "Grip. L1 (mm)", "Scene 3")] <
        v[key("DINOv2-Small", "Grip. L1 (mm)", "Scene 3")]),
    Claim(
        "es-base-scene3", ENCODER_SIZE, SECTION, "yet Base still has the best Scene-3 FDE/Pos. L2",
        "DINOv2-Base has the lowest Scene-3 FDE and Pos. L2", _sizes,
        holds=lambda v: best_checks(v, SIZES, "DINOv2-Base", [("FDE (cm)", 0, "lower"),
                                                              ("Pos. L2 (cm)", 0, "lower")], ("Scene 3",)),
        partial=True),
    Claim(
        "es-size-pose", ENCODER_SIZE, SECTION,
        "Increasing DINOv2 size mainly improves orientation and gripper prediction, while endpoint accuracy saturates",
        "over all scenes, Rot. geo. and Grip. L1 fall from Small to Base to Large", _sizes,
        holds=lambda v: all(strictly([v[key(r, col, "All")] for r in SIZES], "down")
                            for col in ("Rot. geo. (deg)", "Grip. L1 (mm)"))),
)
