"""Spatial Prompt Dependence and Robustness: SPOT under the prompt interventions (``prompt-interventions``)."""

from __future__ import annotations

from ..forms import every, rel, stated
from ..model import Claim, Diff, Expect, Ref
from .vocabulary import PROMPT_INTERVENTIONS

SECTION = "Spatial Prompt Dependence and Robustness"
#: the interventions' rows, and the names of their FDE cells in ``_fde``
_INTERVENTIONS = ("Shuffled object", "Shuffled target", "Object/target swap")
_FDE_OF = dict(zip(_INTERVENTIONS, ("so", "st", "sw")))

_fde = {"so": Ref(PROMPT_INTERVENTIONS, "Shuffled object", "FDE (cm)"),
        "st": Ref(PROMPT_INTERVENTIONS, "Shuffled target", "FDE (cm)"),
        "sw": Ref(PROMPT_INTERVENTIONS, "Object/target swap", "FDE (cm)"),
        "c": Ref(PROMPT_INTERVENTIONS, "Correct BBox + visual", "FDE (cm)")}
_rotation = {**_fde, **{f"rot|{r}": Ref(PROMPT_INTERVENTIONS, r, "Rot. geo. (deg)")
                        for r in (*_INTERVENTIONS, "Correct BBox + visual")}}
_gripper = {**_fde, **{f"g|{r}": Ref(PROMPT_INTERVENTIONS, r, "G-end (%)")
                       for r in (*_INTERVENTIONS, "Correct BBox + visual")}}

CLAIMS = (
    Claim(
        "pi-shuffle-raises-fde", PROMPT_INTERVENTIONS, SECTION,
        "shuffling the object/target raises FDE by 20.74%/61.04%, which indicates that target placement is "
        "substantially more challenging than object pickup",
        "both shuffles raise FDE, the shuffled target more than the shuffled object",
        {k: _fde[k] for k in ("so", "st", "c")}, stated("20.74", "61.04", unit="%"),
        compute=lambda v: [rel(v["so"], v["c"]), rel(v["st"], v["c"])],
        holds=lambda v: v["c"] < v["so"] < v["st"],
        diffs=(Diff("so", "c", Expect.HIGHER), Diff("st", "c", Expect.HIGHER), Diff("st", "so", Expect.HIGHER))),
    Claim(
        "pi-swap-largest", PROMPT_INTERVENTIONS, SECTION,
        "Swapping the object and target roles produces an even larger FDE increase of 92.60%. This degradation "
        "exceeds that caused by either shuffle",
        "the role swap raises FDE more than either shuffle", _fde, stated("92.60", unit="%"),
        compute=lambda v: [rel(v["sw"], v["c"])],
        holds=lambda v: v["sw"] > max(v["so"], v["st"]) and v["sw"] > v["c"],
        diffs=(Diff("sw", "c", Expect.HIGHER), Diff("sw", "so", Expect.HIGHER), Diff("sw", "st", Expect.HIGHER))),
    Claim(
        "pi-rotation-small", PROMPT_INTERVENTIONS, SECTION, "By contrast, Rot. geo. changes by at most 1.28°",
        "every intervention changes Rot. geo. by a smaller fraction than it changes FDE", _rotation,
        stated("1.28", unit="°"),
        compute=lambda v: [max(abs(v[f"rot|{r}"] - v["rot|Correct BBox + visual"]) for r in _INTERVENTIONS)],
        holds=lambda v: every([(abs(rel(v[f"rot|{r}"], v["rot|Correct BBox + visual"])) <
                                abs(rel(v[_FDE_OF[r]], v["c"])), r) for r in _INTERVENTIONS])),
    Claim(
        "pi-gripper-small", PROMPT_INTERVENTIONS, SECTION,
        "and G-end changes by only 1.70%, suggesting that prompt corruption redirects the overall trajectory much "
        "more strongly than it affects local pose or gripper state",
        "every intervention changes G-end by a smaller fraction than it changes FDE", _gripper,
        stated("1.70", unit=" pp"),
        compute=lambda v: [max(abs(v[f"g|{r}"] - v["g|Correct BBox + visual"]) for r in _INTERVENTIONS)],
        holds=lambda v: every([(abs(rel(v[f"g|{r}"], v["g|Correct BBox + visual"])) <
                                abs(rel(v[_FDE_OF[r]], v["c"])), r) for r in _INTERVENTIONS])),
)
