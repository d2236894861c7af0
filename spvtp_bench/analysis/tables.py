"""Plain-text tables of the phase analysis, in the form of the paper's Tables ``phase-analysis``,
``pick-place-analysis`` and ``pick-place-high-confidence``; and the segmentation diagnostics. Numbers go through
``wording.fmt_num`` (never a signed zero), conditions are in the paper's order."""

from __future__ import annotations

from typing import Any

from ..wording import condition_order, fmt_num, metric_column, render
from .five_phase import PHASE_LABELS, PHASES


def _cell(m: dict[str, Any], sd: dict[str, Any], key: str, dec: int = 2) -> str:
    v, s = m.get(key), sd.get(key)
    if v is None:
        return "--"
    return fmt_num(v, dec) if s is None else f"{fmt_num(v, dec)}±{fmt_num(s, dec)}"


def phase_table(five: dict[str, Any], scope: str = "all", metric: str = "fde_cm") -> str:
    """One row per condition: the metric (default FDE, cm) per endpoint phase, then the chunk counts."""
    rows = []
    for cond in condition_order(five["scopes"][scope]):
        per_phase = five["scopes"][scope][cond]
        rows.append([cond, *[_cell(per_phase[p]["metrics"], per_phase[p]["metrics_std"], metric) for p in PHASES]])
    counts = five["scopes"][scope][five["condition"]]
    rows.append(["(chunks)", *[str(counts[p]["metrics"]["n_samples"]) for p in PHASES]])
    d = five["diagnostics"]
    head = (f"five-phase endpoint analysis ({scope}, {metric}; {five['aggregation']} means): {d['line']}")
    return head + "\n" + render(rows, ["condition", *PHASE_LABELS])


def _s_triplet(block: dict[str, Any]) -> str:
    m = block["metrics"]
    if m.get("s2_pct") is None:
        return "--"
    return "/".join("--" if m.get(k) is None else fmt_num(m[k], 1) for k in ("s2_pct", "s5_pct", "s10_pct"))


def pick_place_table(pp: dict[str, Any], subset: str = "all") -> str:
    """The paper's pick/place table: per split and condition, Pick/Place FDE (cm) and S@2/5/10 (%).

    With ``subset="high_confidence"``: FDE and S@10 only, as the paper's high-confidence table.
    """
    rows = []
    high = subset == "high_confidence"
    for split, label in (("task_half", "Task half"), ("contact_window", "Contact +-15")):
        per_cond = pp["subsets"][subset][split]
        for cond in condition_order(per_cond):
            st = per_cond[cond]
            pick, place = st["pick"], st["place"]
            fde = [_cell(b["metrics"], b["metrics_std"], "fde_cm") for b in (pick, place)]
            if high:
                s = [_cell(b["metrics"], b["metrics_std"], "s10_pct", 1) for b in (pick, place)]
            else:
                s = [_s_triplet(b) for b in (pick, place)]
            rows.append([label, cond, *fde, *s])
    n = pp["n_episodes"][subset]
    cols = ["Pick S@10", "Place S@10"] if high else ["Pick S@2/5/10", "Place S@2/5/10"]
    head = f"pick/place endpoint analysis, {'high-confidence' if high else 'all'} episodes ({n}; episode-balanced)"
    return head + "\n" + render(rows, ["split", "condition", "Pick FDE", "Place FDE", *cols])


def segmentation_text(diag: dict[str, Any]) -> str:
    """The diagnostics of ``spvtp-bench phases`` as a few lines."""
    f, p, o = diag["five_phase"], diag["pick_place"], diag["order_checks"]
    q = p["confidence_quantiles"]
    lines = [
        f"episodes: {diag['n_episodes']}",
        f"five-phase: {f['line']}; release rule {f['release_rule']}; order enforcement moved {f['order_adjusted']}",
        f"pick/place: gripper path {p['gripper']}, position-only fallback {p['position']} {p['fallback_reasons'] or ''}".rstrip(),
        f"pick/place: {p['line']}; confidence p10/p50/p90 "
        + ("/".join(f"{q[k]:.2f}" for k in ("p10", "p50", "p90")) if q else "--"),
        f"order checks: five-phase {o['five_phase_ok']}/{diag['n_episodes']} ordered, contacts "
        f"{o['contacts_ok']}/{diag['n_episodes']} pick < apex < place",
    ]
    return "\n".join(lines)


def compare_groups_table(result: dict[str, Any], metrics: tuple[str, ...] = ("fde_cm", "s10_pct")) -> str:
    """``compare``'s phase groups: per group the A - B difference and its 95% interval; * excludes zero."""
    rows = []
    for name, g in result.get("groups", {}).items():
        cells = []
        for k in metrics:
            r = None if g["metrics"] is None else g["metrics"][k]
            dec = 2
            cells.append("--" if r is None else
                         f"{fmt_num(r['delta'], dec, True)} [{fmt_num(r['ci_low'], dec, True)}, "
                         f"{fmt_num(r['ci_high'], dec, True)}]{'*' if r['excludes_zero'] else ''}")
        rows.append([name, f"{g['n_episodes']}{' (few)' if g['few_episodes'] else ''}", str(g["n_samples"]), *cells])
    labels = {k: metric_column(k).delta_header for k in ("fde_cm", "s10_pct", "pos_l2_cm")}
    head = "per group (chunks by endpoint; * the 95% interval excludes zero)"
    return head + "\n" + render(rows, ["group", "episodes", "chunks", *[labels.get(k, k) for k in metrics]])


def flagged_episodes_text(seg: Any, limit: int = 40) -> str:
    """One line per episode that took a fallback or has low contact confidence (the ones to inspect first)."""
    lines = []
    for key, e in seg.episodes.items():
        notes = []
        if e.five.path == "fallback":
            notes.append(f"five-phase fallback ({e.five.reason})")
        if e.contacts.path == "position":
            notes.append(f"contacts from position only ({e.contacts.reason})")
        if not e.contacts.high_confidence:
            weak = min(e.contacts.parts, key=e.contacts.parts.get)
            notes.append(f"confidence {e.contacts.confidence:.2f} (weakest: {weak})")
        if notes:
            lines.append(f"  {key}: " + "; ".join(notes))
    if not lines:
        return "every episode: detector path, gripper contacts, high confidence"
    more = f"\n  ... {len(lines) - limit} more (see episodes.csv)" if len(lines) > limit else ""
    return f"episodes to inspect ({len(lines)}):\n" + "\n".join(lines[:limit]) + more
