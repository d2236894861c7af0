"""The terminal tables of ``score``, ``compare``, ``leaderboard`` and ``interventions``.

Their words and formats come from ``spvtp_bench.wording`` (the table of metric columns, ``fmt_num``, the order
of the conditions), whose shared names (``fmt_num``, ``fmt_cell``, ``render``, ``metric_label``,
``higher_is_better``, ``condition_order``, ``condition_key``) this module re-exports; ``MAIN_COLUMNS``, ``METRICS``
and ``COMPARE_LABELS`` are tuple and dict views of ``wording.METRIC_COLUMNS``.
"""

from __future__ import annotations

from typing import Any

from ..metrics.core import VALUE_KEYS
from ..wording import (
    METRIC_COLUMNS,
    N_MAIN_COLUMNS,
    UNIFORM_DECIMALS,
    condition_key,
    condition_order,
    fmt_cell,
    fmt_num,
    higher_is_better,
    metric_column,
    metric_label,
    render,
)

__all__ = [
    "COMPARE_LABELS", "MAIN_COLUMNS", "METRICS", "compare_table", "condition_key", "condition_order", "fmt_cell",
    "fmt_num", "higher_is_better", "intervention_table", "leaderboard_table", "metric_label", "render",
    "score_head", "score_table",
]

#: (summary key, column header, decimals) of the main table's metrics, as the terminal tables print them
MAIN_COLUMNS = tuple((c.key, c.header, UNIFORM_DECIMALS) for c in METRIC_COLUMNS[:N_MAIN_COLUMNS])
#: (key, label, unit, decimals) of every metric of the paper, in table order, with its own precision
METRICS = tuple((c.key, c.label, c.unit, c.decimals) for c in METRIC_COLUMNS)
#: metric key -> the label of its difference in ``compare_table``, in ``VALUE_KEYS`` order (a compare report's)
COMPARE_LABELS = {k: metric_column(k).compare_label for k in VALUE_KEYS}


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
