"""Architecture Ablations, stated on figures whose values the paper does not print: the trajectory head, the
history horizon and backbone tuning. Results for them are named after the figures' roles (``FIGURE_ROLES``)."""

from __future__ import annotations

from collections.abc import Sequence

from ..forms import best, every, key, rel, stated
from ..model import Claim, Diff, Expect, Ref

SECTION = "Architecture Ablations (figures)"
#: the roles of the ablation figures (results are named after them: --results flow=DIR)
FIGURE_ROLES = ("diffusion", "flow", "K=0", "K=4", "K=8", "K=12", "frozen", "fine-tuned")
#: the four metrics each figure shows, as summary keys
FIGURE_METRICS = ("fde_cm", "pos_l2_cm", "rot_geo_deg", "grip_l1_mm")
_HISTORIES = ("K=0", "K=4", "K=8", "K=12")


def figure_refs(roles: Sequence[str]) -> dict[str, Ref]:
    """The refs of every (role, metric) of ``roles``: ``ROLE|METRIC``."""
    return {key(r, m): Ref(None, r, m) for r in roles for m in FIGURE_METRICS}


_all = figure_refs(FIGURE_ROLES)

CLAIMS = (
    Claim(
        "fig-head-flow", None, SECTION,
        "Compared with diffusion, flow matching reduces FDE and Pos. L2 by 49.7% and 42.8%, respectively, while "
        "lowering Rot. geo. and Grip. L1",
        "the flow head has a lower FDE, Pos. L2, Rot. geo. and Grip. L1 than the diffusion head",
        figure_refs(("diffusion", "flow")), stated("49.7", "42.8", unit="%"),
        compute=lambda v: [-rel(v["flow|fde_cm"], v["diffusion|fde_cm"]),
                           -rel(v["flow|pos_l2_cm"], v["diffusion|pos_l2_cm"])],
        holds=lambda v: every([(v[f"flow|{m}"] < v[f"diffusion|{m}"], m) for m in FIGURE_METRICS]),
        diffs=tuple(Diff(f"flow|{m}", f"diffusion|{m}", Expect.LOWER) for m in FIGURE_METRICS),
        figure="fig:ablation-head-full"),
    Claim(
        "fig-head-largest", None, SECTION, "the choice of trajectory head has the largest effect",
        "the head changes FDE by more (in percent) than the history horizon (K=0 vs 4) and backbone tuning do",
        {k: _all[k] for k in ("diffusion|fde_cm", "flow|fde_cm", "K=0|fde_cm", "K=4|fde_cm", "frozen|fde_cm",
                              "fine-tuned|fde_cm")},
        holds=lambda v: abs(rel(v["flow|fde_cm"], v["diffusion|fde_cm"])) > max(
            abs(rel(v["K=4|fde_cm"], v["K=0|fde_cm"])), abs(rel(v["frozen|fde_cm"], v["fine-tuned|fde_cm"]))),
        figure="fig:ablation-head-full"),
    Claim(
        "fig-history-k4", None, SECTION, "Moving from K=0 to 4 lowers FDE by 7.3% and Grip. L1 by 26.7%",
        "K=4 has a lower FDE and Grip. L1 than K=0", figure_refs(("K=0", "K=4")), stated("7.3", "26.7", unit="%"),
        compute=lambda v: [-rel(v["K=4|fde_cm"], v["K=0|fde_cm"]), -rel(v["K=4|grip_l1_mm"], v["K=0|grip_l1_mm"])],
        holds=lambda v: v["K=4|fde_cm"] < v["K=0|fde_cm"] and v["K=4|grip_l1_mm"] < v["K=0|grip_l1_mm"],
        diffs=(Diff("K=4|fde_cm", "K=0|fde_cm", Expect.LOWER), Diff("K=4|grip_l1_mm", "K=0|grip_l1_mm", Expect.LOWER)),
        figure="fig:ablation-history-full"),
    Claim(
        "fig-history-k8", None, SECTION, "K=8 worsens all four metrics", "K=8 is worse than K=4 in all four metrics",
        figure_refs(("K=4", "K=8")),
        holds=lambda v: every([(v[f"K=8|{m}"] > v[f"K=4|{m}"], m) for m in FIGURE_METRICS]),
        diffs=tuple(Diff(f"K=8|{m}", f"K=4|{m}", Expect.HIGHER) for m in FIGURE_METRICS),
        figure="fig:ablation-history-full"),
    Claim(
        "fig-history-k12", None, SECTION,
        "while K=12 recovers rotation and gives the best Grip. L1 but remains worse than K=4 in translation",
        "K=12 has a lower Rot. geo. than K=8, the lowest Grip. L1 of K=0/4/8/12, and a higher FDE and Pos. L2 than "
        "K=4", figure_refs(_HISTORIES),
        holds=lambda v: every([(v["K=12|rot_geo_deg"] < v["K=8|rot_geo_deg"], "rotation not recovered"),
                               (best(v, "K=12|grip_l1_mm", [f"{k}|grip_l1_mm" for k in _HISTORIES], "lower"),
                                "Grip. L1 not the best"),
                               (v["K=12|fde_cm"] > v["K=4|fde_cm"] and v["K=12|pos_l2_cm"] > v["K=4|pos_l2_cm"],
                                "not worse than K=4 in translation")]),
        figure="fig:ablation-history-full"),
    Claim(
        "fig-backbone-frozen", None, SECTION,
        "freezing DINOv2 improves FDE, Pos. L2, and Grip. L1 by 33.1%, 21.7%, and 17.3%; fine-tuning improves Rot. "
        "geo. by only 0.07°",
        "the frozen backbone has a lower FDE, Pos. L2 and Grip. L1 than the fine-tuned one, which is better in Rot. "
        "geo. by less than 0.5°", figure_refs(("frozen", "fine-tuned")),
        stated("33.1", "21.7", "17.3", "0.07"),
        compute=lambda v: [*(-rel(v[f"frozen|{m}"], v[f"fine-tuned|{m}"]) for m in ("fde_cm", "pos_l2_cm",
                                                                                    "grip_l1_mm")),
                           v["frozen|rot_geo_deg"] - v["fine-tuned|rot_geo_deg"]],
        holds=lambda v: every([*((v[f"frozen|{m}"] < v[f"fine-tuned|{m}"], m) for m in ("fde_cm", "pos_l2_cm",
                                                                                         "grip_l1_mm")),
                               (0 < v["frozen|rot_geo_deg"] - v["fine-tuned|rot_geo_deg"] < 0.5,
                                "the fine-tuned Rot. geo. is not slightly better")]),
        diffs=tuple(Diff(f"frozen|{m}", f"fine-tuned|{m}", Expect.LOWER) for m in ("fde_cm", "pos_l2_cm",
                                                                                    "grip_l1_mm")),
        figure="fig:ablation-dinov2-base-tuning-full"),
)
