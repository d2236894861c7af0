"""Comparison with External VLA Baselines: SPOT against the VLAs (``external-baselines``)."""

from __future__ import annotations

from ..forms import Check, Direction, best_checks, every, grid, stated, strictly, values_of
from ..model import Claim, Diff, Expect, Ref, Values
from .vocabulary import EXTERNAL_BASELINES, LOWER_IS_BETTER

SECTION = "Comparison with External VLA Baselines"
#: the methods of the table, SPOT last
METHODS = ("pi0.5", "SmolVLA", "OpenVLA-OFT", "GR00T N1.6", "SPOT")
_MAIN = ("Pos. L2 (cm)", "FDE (cm)", "S@2 (%)", "S@5 (%)", "S@10 (%)")
#: from Scene 1 to 3, errors rise and S@10 falls
_HARDER: tuple[tuple[str, Direction], ...] = (("Pos. (cm)", "up"), ("FDE (cm)", "up"), ("S@10 (%)", "down"))

_main = grid(EXTERNAL_BASELINES, METHODS, _MAIN)
_scene_fde = {f"{m}{k}": Ref(EXTERNAL_BASELINES, m, f"Scene {k} FDE (cm)") for m in ("OpenVLA-OFT", "SPOT")
              for k in (1, 2, 3)}
_scene_s10 = {f"{m}{k}": Ref(EXTERNAL_BASELINES, m, f"Scene {k} S@10 (%)") for m in ("OpenVLA-OFT", "SPOT")
              for k in (1, 2, 3)}
_pose = {f"{m}|{col}": Ref(EXTERNAL_BASELINES, m, col) for m in ("OpenVLA-OFT", "SPOT")
         for col in ("Rot. geo. (deg)", "Grip. L1 (mm)")}
_scenes = {f"{m}|{what}{k}": Ref(EXTERNAL_BASELINES, m, f"Scene {k} {what}") for m in METHODS
           for what in ("Pos. (cm)", "FDE (cm)", "S@10 (%)") for k in (1, 2, 3)}


def _hierarchy(v: Values) -> Check:
    checks: list[Check] = []
    for m in METHODS:
        for what, d in _HARDER:
            xs = values_of(v, [f"{m}|{what}{k}" for k in (1, 2, 3)])
            if xs is not None:
                checks.append((strictly(xs, d), f"{m} {what}: Scene 1/2/3 = " + "/".join(f"{x:.2f}" for x in xs)))
    return every(checks) if checks else (None, "no method given")


CLAIMS = (
    Claim(
        "ext-spot-best-translation", EXTERNAL_BASELINES, SECTION,
        "SPOT has the best overall translation performance and the highest S@2/5/10 scores.",
        "SPOT has the lowest Pos. L2 and FDE and the highest S@2, S@5 and S@10 of the methods given", _main,
        holds=lambda v: best_checks(v, METHODS, "SPOT", [(k, 0, "lower" if k in LOWER_IS_BETTER else "higher")
                                                         for k in _MAIN]),
        partial=True),
    Claim(
        "ext-fde-margin-grows", EXTERNAL_BASELINES, SECTION,
        "compared to OpenVLA-OFT, the FDE margin increases from 0.39 cm in Scene 1 to 6.60 and 7.64 cm in Scenes 2 "
        "and 3, respectively", "OpenVLA-OFT's FDE minus SPOT's is positive in every scene and grows from Scene 1 to 3",
        _scene_fde, stated("0.39", "6.60", "7.64", unit=" cm"),
        compute=lambda v: [v[f"OpenVLA-OFT{k}"] - v[f"SPOT{k}"] for k in (1, 2, 3)],
        holds=lambda v: (lambda m: m[0] > 0 and strictly(m, "up"))(
            [v[f"OpenVLA-OFT{k}"] - v[f"SPOT{k}"] for k in (1, 2, 3)]),
        diffs=tuple(Diff(f"SPOT{k}", f"OpenVLA-OFT{k}", Expect.LOWER) for k in (1, 2, 3))),
    Claim(
        "ext-s10-margin-grows", EXTERNAL_BASELINES, SECTION,
        "while the S@10 margin increases from 4.99% to 14.78% and 18.63%",
        "SPOT's S@10 minus OpenVLA-OFT's is positive in every scene and grows from Scene 1 to 3", _scene_s10,
        stated("4.99", "14.78", "18.63", unit=" pp"),
        compute=lambda v: [v[f"SPOT{k}"] - v[f"OpenVLA-OFT{k}"] for k in (1, 2, 3)],
        holds=lambda v: (lambda m: m[0] > 0 and strictly(m, "up"))(
            [v[f"SPOT{k}"] - v[f"OpenVLA-OFT{k}"] for k in (1, 2, 3)]),
        diffs=tuple(Diff(f"SPOT{k}", f"OpenVLA-OFT{k}", Expect.HIGHER) for k in (1, 2, 3))),
    Claim(
        "ext-openvla-pose", EXTERNAL_BASELINES, SECTION,
        "OpenVLA-OFT retains better Rot. geo. and Grip. L1 performance",
        "OpenVLA-OFT's Rot. geo. and Grip. L1 are lower than SPOT's", _pose,
        holds=lambda v: every([(v["OpenVLA-OFT|" + k] < v["SPOT|" + k], f"not lower in {k}")
                               for k in ("Rot. geo. (deg)", "Grip. L1 (mm)")]),
        diffs=(Diff("OpenVLA-OFT|Rot. geo. (deg)", "SPOT|Rot. geo. (deg)", Expect.LOWER),
               Diff("OpenVLA-OFT|Grip. L1 (mm)", "SPOT|Grip. L1 (mm)", Expect.LOWER))),
    Claim(
        "ext-scene-hierarchy", EXTERNAL_BASELINES, SECTION,
        "Results across three scenes also reveal a clear difficulty hierarchy: Scene 3 has the most complex layout, "
        "followed by Scenes 2 and 1.",
        "for every method given, Pos. and FDE rise and S@10 falls from Scene 1 to 2 to 3", _scenes, holds=_hierarchy,
        partial=True),
)
