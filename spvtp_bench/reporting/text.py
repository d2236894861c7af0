"""Shared wording of every renderer: metric and condition labels, number formats, and the terminal tables.

The one low module the renderers use (``analysis.tables``, the leaderboard, the figures, the paper's tables), so
no renderer imports another. Every number goes through ``fmt_num``, so no table prints a signed zero
(``-0.00``); prompt conditions are listed in the paper's order (``condition_order``: correct, shuffles, swap,
jitters, scales, missing prompts).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def fmt_num(value: float, decimals: int, signed: bool = False) -> str:
    """``value`` with ``decimals`` decimals (and its sign when ``signed``), never a signed zero: a value that rounds
    to zero prints as ``0.00`` (``+0.00`` when signed), whatever side of zero it lies on."""
    text = f"{value:+.{decimals}f}" if signed else f"{value:.{decimals}f}"
    if text[:1] == "-" and float(text) == 0.0:
        text = ("+" if signed else "") + text[1:]
    return text


def condition_order(conditions: Iterable[str]) -> list[str]:
    """The conditions in the paper's order (``harness.prompts.CONDITIONS``), unknown ones last by name."""
    from ..harness.prompts import CONDITIONS

    return sorted(conditions, key=lambda c: (CONDITIONS.index(c) if c in CONDITIONS else len(CONDITIONS), c))

#: (summary key, column header, decimals)
MAIN_COLUMNS = (
    ("pos_l2_cm", "Pos.L2 cm", 2), ("fde_cm", "FDE cm", 2), ("rot_geo_deg", "Rot.geo deg", 2),
    ("grip_l1_mm", "Grip.L1 mm", 2), ("s2_pct", "S@2 %", 2), ("s5_pct", "S@5 %", 2), ("s10_pct", "S@10 %", 2),
    ("g_end_pct", "G-end %", 2), ("combined10_pct", "C@10 %", 2),
)

COMPARE_LABELS = {
    "pos_l2_cm": "dPos.L2 (cm)", "fde_cm": "dFDE (cm)", "rot_geo_deg": "dRot.geo (deg)",
    "rot_geo_end_deg": "dRot.geo end (deg)", "grip_l1_mm": "dGrip.L1 (mm)", "rot6d_l2": "dRot6D L2",
    "s2_pct": "dS@2 (pp)", "s5_pct": "dS@5 (pp)", "s10_pct": "dS@10 (pp)", "r10_pct": "dR@10 (pp)",
    "r20_pct": "dR@20 (pp)", "g_end_pct": "dG-end (pp)", "combined5_pct": "dCombined@5 (pp)",
    "combined10_pct": "dCombined@10 (pp)",
}


def render(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([line(header), "  ".join("-" * w for w in widths), *map(line, rows)])


def _cell(mean: float | None, std: float | None, dec: int) -> str:
    if mean is None:
        return "--"
    return fmt_num(mean, dec) if std is None else f"{fmt_num(mean, dec)}±{fmt_num(std, dec)}"


def score_head(summaries: dict[str, dict[str, Any]]) -> str:
    """The line above the score tables: model, variant, protocol, seeds and coverage."""
    first = summaries["all"]
    cov = first["coverage"]
    return (f"model {first['model']}  variant {first.get('variant') or '(not recorded)'}  "
            f"protocol {first['protocol_id'][:12]}  seeds {first['seeds']}  "
            f"coverage {cov['n_scored']}/{cov['n_total']} ({100 * cov['fraction']:.1f}%)")


def _seeds_agree(summary: dict[str, Any]) -> bool:
    """Whether every seed of a summary scored the same (every metric's std over seeds is zero)."""
    sd = summary.get("metrics_std") or {}
    return bool(sd) and all(v == 0 for v in sd.values() if isinstance(v, (int, float)))


def score_table(summaries: dict[str, dict[str, Any]], head: bool = True) -> str:
    """One row per (condition, scope), conditions in the paper's order: mean ± std over seeds of the main metrics
    (below ``score_head`` unless ``head`` is False)."""
    rows = []
    first = summaries["all"]
    for cond in condition_order(first["conditions"]):
        for scope, s in summaries.items():
            c = s["per_condition"][cond]
            m, sd = c["metrics"], c["metrics_std"]
            rows.append([f"{cond}/{scope}", str(m["n_samples"]), *[_cell(m[k], sd[k], d) for k, _, d in MAIN_COLUMNS]])
    note = "\n(a±b: mean ± sample std over seeds, ddof 1)" if len(first["seeds"]) > 1 else ""
    if note and _seeds_agree(first):
        note += f"\nnote: the {len(first['seeds'])} seeds give the same values (a deterministic model, or one that ignores " \
                "the seed): the ±0.00 is no measure of seed noise"
    table = render(rows, ["condition/scope", "N", *[h for _, h, _ in MAIN_COLUMNS]]) + note
    return f"{score_head(summaries)}\n{table}" if head else table


def compare_table(result: dict[str, Any]) -> str:
    """Bootstrap comparison in the form of the paper's table; * marks intervals that exclude zero."""
    rows = []
    for k, r in result["metrics"].items():
        dec = 2 if k.endswith("_pct") else 4
        mark = "*" if r["excludes_zero"] else ""
        rows.append([COMPARE_LABELS.get(k, k), fmt_num(r["delta"], dec, True),
                     f"[{fmt_num(r['ci_low'], dec, True)}, {fmt_num(r['ci_high'], dec, True)}]", mark])
    a = result.get("label_a", result["model_a"])
    b = result.get("label_b", result["model_b"])
    cov = result.get("coverage")
    cover = f", coverage {cov['n_scored']}/{cov['n_total']} ({100 * cov['fraction']:.1f}%)" if cov else ""
    head = (f"{a} minus {b}  seeds {result['seeds']}  "
            f"{result['n_episodes']} episodes, {result['n_samples']} samples{cover}, {result['resamples']} resamples, "
            f"seed {result['seed']}")
    warn = "".join(f"\nWARNING: {w}" for w in result.get("warnings", []))
    return head + warn + "\n" + render(rows, ["metric", "delta", "95% CI", "excl. 0"])


def leaderboard_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Models sorted by FDE: the paper's main metrics, mean ± std over seeds."""
    rows = []
    for name, s in sorted(summaries.items(), key=lambda kv: (kv[1]["metrics"]["fde_cm"] is None, kv[1]["metrics"]["fde_cm"] or 0.0)):
        m, sd = s["metrics"], s["metrics_std"]
        rows.append([name, str(m["n_samples"]), *[_cell(m[k], sd[k], d) for k, _, d in MAIN_COLUMNS]])
    return render(rows, ["model", "N", *[h for _, h, _ in MAIN_COLUMNS]])


def intervention_table(summary: dict[str, Any]) -> str:
    """The paper's intervention / prompt-noise table, one row per condition in the paper's order: FDE (cm, 4
    decimals as the paper's prompt-interventions table), the change in FDE against the correct prompt
    (``100 (FDE_condition / FDE_correct - 1)``, %), rotation, G-end and Combined@5/10."""
    pc = summary["per_condition"]
    base = pc.get("correct", {}).get("metrics", {}).get("fde_cm")
    rows = []

    def num(v: float | None, dec: int) -> str:
        return "--" if v is None else fmt_num(v, dec)

    for cond in condition_order(pc):
        m = pc[cond]["metrics"]
        if m["fde_cm"] is None:
            rows.append([cond, "--", "--", "--", "--", "--"])
            continue
        delta = "--" if not base or cond == "correct" else fmt_num(100.0 * (m["fde_cm"] / base - 1.0), 2, True)
        rows.append([cond, fmt_num(m["fde_cm"], 4), delta, num(m["rot_geo_deg"], 2), num(m["g_end_pct"], 2),
                     f"{num(m['combined5_pct'], 2)} / {num(m['combined10_pct'], 2)}"])
    return render(rows, ["condition", "FDE cm", "dFDE %", "Rot.geo deg", "G-end %", "Combined@5/10 %"])


#: (key, label, unit, decimals) of every metric of the paper, in table order: the main table's metrics first
METRICS = (
    ("pos_l2_cm", "Pos.L2", "cm", 2), ("fde_cm", "FDE", "cm", 2), ("rot_geo_deg", "Rot.geo", "deg", 2),
    ("grip_l1_mm", "Grip.L1", "mm", 2), ("s2_pct", "S@2", "%", 1), ("s5_pct", "S@5", "%", 1),
    ("s10_pct", "S@10", "%", 1), ("g_end_pct", "G-end", "%", 1), ("combined10_pct", "C@10", "%", 1),
    ("rot_geo_end_deg", "Rot.geo end", "deg", 2), ("rot6d_l2", "Rot6D L2", "", 4), ("r10_pct", "R@10", "%", 1),
    ("r20_pct", "R@20", "%", 1), ("combined5_pct", "C@5", "%", 1),
)


def higher_is_better(metric: str) -> bool:
    """Success rates (``*_pct``) rank high first; errors rank low first."""
    return metric.endswith("_pct")


def metric_label(metric: str) -> str:
    for k, label, unit, _ in METRICS:
        if k == metric:
            return f"{label} ({unit})" if unit else label
    return metric


def fmt_cell(value: Any, decimals: int) -> str:
    """A leaderboard cell: ``value`` with ``decimals`` decimals, or an en dash when there is none."""
    return "–" if value is None else f"{value:.{decimals}f}"
