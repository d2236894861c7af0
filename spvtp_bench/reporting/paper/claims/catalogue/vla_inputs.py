"""External VLA Input Diagnostics: the VLAs without object indices (``vla-instance-id-diagnostic``) and
OpenVLA-OFT without history (``openvla-history-diagnostic``)."""

from __future__ import annotations

from ..forms import Check, every, grid, key, rel, stated
from ..model import Claim, Ref, Values
from .vocabulary import OPENVLA_HISTORY, VLA_INSTANCE_ID

SECTION = "External VLA Input Diagnostics"
#: the language-conditioned VLAs (the groups of the instance-id table)
MODELS = ("SmolVLA", "OpenVLA-OFT", "GR00T N1.6")

_instance_id = grid(VLA_INSTANCE_ID, ("Indexed", "Object-ID removed", "Category"), ("FDE (cm)", "S@10 (%)"), MODELS)
_history = {f"{r}|{col}": Ref(OPENVLA_HISTORY, r, col) for r in ("K=4", "K=0")
            for col in ("Pos. L2 (cm)", "FDE (cm)", "Grip. L1 (mm)")}


def _degrades(v: Values, a: str, b: str) -> Check:
    """For every model given, prompt ``b`` has a higher FDE and a lower S@10 than ``a``."""
    checks: list[Check] = []
    for m in MODELS:
        fa, fb = v.get(key(a, "FDE (cm)", m)), v.get(key(b, "FDE (cm)", m))
        sa, sb = v.get(key(a, "S@10 (%)", m)), v.get(key(b, "S@10 (%)", m))
        if fa is None or fb is None or sa is None or sb is None:
            continue
        checks.append((fb > fa and sb < sa, f"{m}: {b} is not worse than {a}"))
    return every(checks) if checks else (None, "no model given")


CLAIMS = (
    Claim(
        "vla-object-id", VLA_INSTANCE_ID, SECTION,
        "Removing only the object index degrades all three language-conditioned VLAs",
        "for every model, Object-ID removed has a higher FDE and a lower S@10 than Indexed", _instance_id,
        holds=lambda v: _degrades(v, "Indexed", "Object-ID removed"), partial=True),
    Claim(
        "vla-both-ids", VLA_INSTANCE_ID, SECTION, "and removing both indices degrades them further",
        "for every model, Category has a higher FDE and a lower S@10 than Object-ID removed", _instance_id,
        holds=lambda v: _degrades(v, "Object-ID removed", "Category"), partial=True),
    Claim(
        "vla-history-gripper", OPENVLA_HISTORY, SECTION,
        "history has a modest effect on OpenVLA-OFT translation but a large effect on gripper prediction: removing "
        "history increases Grip. L1 from 7.98 to 13.83 mm",
        "without history Pos. L2 and FDE rise by less than 10% and Grip. L1 by more than 50%", _history,
        stated("7.98", "13.83", unit=" mm"), compute=lambda v: [v["K=4|Grip. L1 (mm)"], v["K=0|Grip. L1 (mm)"]],
        holds=lambda v: every([*((abs(rel(v[f"K=0|{col}"], v[f"K=4|{col}"])) < 10.0, f"{col} changes by 10% or more")
                                 for col in ("Pos. L2 (cm)", "FDE (cm)")),
                               (rel(v["K=0|Grip. L1 (mm)"], v["K=4|Grip. L1 (mm)"]) > 50.0,
                                "Grip. L1 rises by 50% or less")])),
)
