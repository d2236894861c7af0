"""Additional Information-Source Controls: SPOT without its first frame and history
(``information-source-controls``), and with another observation encoder (``observation-encoder-control``)."""

from __future__ import annotations

from ..forms import SIMILAR, every, rel, stated
from ..model import Claim, Diff, Expect, Ref
from .vocabulary import INFORMATION_SOURCES, OBSERVATION_ENCODER

SECTION = "Additional Information-Source Controls"

_sources = {"np_fde": Ref(INFORMATION_SOURCES, "No prompt", "FDE (cm)"),
            "rgb_fde": Ref(INFORMATION_SOURCES, "Current RGB only", "FDE (cm)"),
            "np_s10": Ref(INFORMATION_SOURCES, "No prompt", "S@2/5/10 (%)", 2),
            "rgb_s10": Ref(INFORMATION_SOURCES, "Current RGB only", "S@2/5/10 (%)", 2)}
_encoders = {f"{r}|{col}": Ref(OBSERVATION_ENCODER, r, col) for r in ("DINOv2 (default)", "pi0.5 SigLIP")
             for col in ("Pos. L2 (cm)", "FDE (cm)", "Rot6D L2", "Grip. L1 (cm)")}

CLAIMS = (
    Claim(
        "is-rgb-only", INFORMATION_SOURCES, SECTION,
        "removing both the unmarked first frame and recorded history raises FDE by 2.40 cm and lowers S@10 by 3.98 "
        "percentage points",
        "Current RGB only has a higher FDE and a lower S@10 than No prompt", _sources, stated("2.40", "3.98"),
        compute=lambda v: [v["rgb_fde"] - v["np_fde"], v["np_s10"] - v["rgb_s10"]],
        holds=lambda v: v["rgb_fde"] > v["np_fde"] and v["rgb_s10"] < v["np_s10"],
        diffs=(Diff("rgb_fde", "np_fde", Expect.HIGHER), Diff("rgb_s10", "np_s10", Expect.LOWER))),
    Claim(
        "oe-siglip-tower", OBSERVATION_ENCODER, SECTION,
        "replacing only the current-frame observation encoder with the pi0.5 SigLIP tower leaves translation and "
        "rotation nearly unchanged and increases gripper error",
        f"Pos. L2, FDE and Rot6D L2 change by less than {100 * SIMILAR:.0f}% and Grip. L1 rises", _encoders,
        holds=lambda v: every([*((abs(rel(v[f"pi0.5 SigLIP|{col}"], v[f"DINOv2 (default)|{col}"])) <=
                                  100 * SIMILAR, f"{col} changes by more than {100 * SIMILAR:.0f}%")
                                 for col in ("Pos. L2 (cm)", "FDE (cm)", "Rot6D L2")),
                               (v["pi0.5 SigLIP|Grip. L1 (cm)"] > v["DINOv2 (default)|Grip. L1 (cm)"],
                                "Grip. L1 does not rise")])),
)
