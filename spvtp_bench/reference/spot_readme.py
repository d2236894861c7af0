"""The README's SPOT blocks, rendered from a scale's committed SPOT folders (``reference.spot`` writes them): one
table per encoder preset with the closed-loop success where it rolled out the same checkpoints, the finding
sentence under it (the paired bootstraps, the phases, the interventions), and the encoders side by side.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import wording
from ..analysis.five_phase import PHASES
from ..errors import ConfigError
from ..paths import REFERENCE_ROOT
from ..reporting.paper.results import NOT_ROLLED_OUT, closed_loop_rates, closed_loop_text
from .baselines import intervention_changes, scale_dir
from .spot import (
    BASELINE,
    ENCODER_LABELS,
    INTERVENTION_RUN,
    PRESET_RUNS,
    PROMPTED,
    UNPROMPTED,
    VARIANT_LABELS,
    is_complete,
    reference_folder,
    run_name,
)

#: the README SPOT tables' columns: (metric key, header, decimals), from the shared wording
COLUMNS = [(c.key, c.header, c.decimals) for c in wording.metric_columns(
    ("pos_l2_cm", "fde_cm", "rot_geo_deg", "grip_l1_mm", "s10_pct", "combined10_pct"))]


def load_spot(folder: Path, preset: str = "cpu") -> dict[str, Any]:
    """The committed SPOT summaries of one encoder preset in a scale folder: variants, compares, interventions,
    runs."""
    spot = folder / reference_folder(preset)
    out: dict[str, Any] = {"variants": {}, "compare": {}, "interventions": {}}
    if not is_complete(spot):
        out["runs"] = None
        return out
    for v in VARIANT_LABELS:
        f = spot / v / "all" / "summary.json"
        if f.is_file():
            out["variants"][v] = json.loads(f.read_text(encoding="utf-8"))
    for f in sorted((spot / "compare").glob("*.json")):
        out["compare"][f.stem] = json.loads(f.read_text(encoding="utf-8"))
    for f in sorted((spot / "interventions").glob("*.json")):
        out["interventions"][f.stem] = json.loads(f.read_text(encoding="utf-8"))
    out["runs"] = json.loads((spot / "runs.json").read_text(encoding="utf-8")) if (spot / "runs.json").is_file() else None
    return out


def _cell(m: dict[str, float], sd: dict[str, float] | None, key: str, d: int) -> str:
    if sd and sd.get(key) is not None:
        return f"{m[key]:.{d}f} ± {sd[key]:.{d}f}"
    return f"{m[key]:.{d}f}"


def spot_table(folder: Path, preset: str = "cpu") -> str:
    """The README's SPOT table of one encoder preset: each variant (mean ± std over seeds) and the best simple
    baseline."""
    s = load_spot(folder, preset)
    if not s["variants"]:
        raise ConfigError(f"no SPOT reference summaries in {folder / reference_folder(preset)}",
                          fix=f"run `spvtp-bench spot reference --preset {preset}`")
    # the closed-loop success of each row where the scale has a closed-loop reference: a number only where the
    # closed loop rolled out the very checkpoints this table scored (their open-loop FDE equal at every seed); no
    # column for a preset the closed loop has not rolled out
    rates = closed_loop_rates(folder)
    rows = [(label, doc["seeds"], doc["metrics"], doc.get("metrics_std"),
             closed_loop_text(rates, f"spot-{preset}-{v}", doc)) for v, label in VARIANT_LABELS.items() if (doc := s["variants"].get(v)) is not None]
    looped = any(r[-1] != NOT_ROLLED_OUT for r in rows)
    base = folder / f"{BASELINE}.json"
    if base.is_file():
        doc = json.loads(base.read_text(encoding="utf-8"))
        rows.append((f"{BASELINE} (best simple baseline)", doc["seeds"], doc["metrics"], None,
                     closed_loop_text(rates, BASELINE, doc)))
    any_doc = next(iter(s["variants"].values()))
    head = (f"{any_doc['metrics']['n_samples']:,} validation samples, protocol `{any_doc['protocol_id'][:12]}`, "
            f"correct prompt, `{preset}` preset ({ENCODER_LABELS.get(preset, 'backbone as configured')}); "
            "mean ± standard deviation over seeds:")
    return head + "\n\n" + metrics_table(rows, looped) + _training_times(folder / reference_folder(preset))


def metrics_table(rows: Sequence[tuple[str, Sequence[Any], dict[str, Any], dict[str, Any] | None, str]],
                  looped: bool) -> str:
    """A README table of models: each row (label, seeds, metrics, their std or None, its closed-loop cell) in
    :data:`COLUMNS`, and the closed-loop column when ``looped``."""
    lines = ["| model | seeds | " + " | ".join(label for _, label, _ in COLUMNS) + " |"
             + (" closed-loop success % (seeds) |" if looped else ""),
             "|---|---|" + "---|" * (len(COLUMNS) + looped)]
    for label, seeds, m, sd, loop in rows:
        lines.append(f"| {label} | {', '.join(str(x) for x in seeds)} | "
                     + " | ".join(_cell(m, sd, k, d) for k, _, d in COLUMNS) + " |" + (f" {loop} |" if looped else ""))
    return "\n".join(lines)


def _training_times(folder: Path) -> str:
    """The sentence under a SPOT table: how many trainings the folder holds, how long they took and the rendering
    versions of its visual runs (from runs.json). A run's time is its ``train_s`` (training only, summed over
    resumed processes) where its checkpoint recorded it, else its ``wall_s`` from start to finish, which counts
    the pause of a run resumed later: the sentence says which."""
    try:
        runs = json.loads((folder / "runs.json").read_text(encoding="utf-8")).get("runs") or []
    except (OSError, ValueError, AttributeError):
        return ""
    runs = [r for r in runs if isinstance(r, dict)]
    timed = [r for r in runs if isinstance(r.get("train_s"), (int, float))]
    spans = [r for r in runs if r not in timed and isinstance(r.get("wall_s"), (int, float))]
    if not timed and not spans:
        return ""
    from ..submission import DRAWN_VARIANTS

    renders = sorted({str(r.get("rendering", 1)) for r in runs if r.get("variant") in DRAWN_VARIANTS})
    drawn = f"; the visual variants drawn under rendering version {' and '.join(renders)}" if renders else ""
    def span(minutes: list[float]) -> str:
        lo, hi = f"{min(minutes):.1f}", f"{max(minutes):.1f}"
        return lo if lo == hi else f"{lo}-{hi}"

    pause = "(a training resumed in a later session counts the pause)"
    where = f"on the machine that ran them, one core each, two at a time{drawn}."
    head = f"\n\n{len(runs)} trainings (`runs.json`)"
    if timed and spans:  # each kind counted and named
        return (f"{head}: {len(timed)} timed in training alone, {span([r['train_s'] / 60 for r in timed])} min each; "
                f"{len(spans)} recorded before training time was, {span([r['wall_s'] / 60 for r in spans])} min each "
                f"from start to finish {pause}; {where}")
    if timed:
        return f"{head}, {span([r['train_s'] / 60 for r in timed])} min of training each, {where}"
    return f"{head}, {span([r['wall_s'] / 60 for r in spans])} min each from start to finish {pause}, {where}"


def encoder_table(folder: Path) -> str | None:
    """The README's encoder table: SPOT with BBox + visual and with no prompt under each encoder preset whose
    folder is complete (None with fewer than two)."""
    rows = []
    for preset in PRESET_RUNS:
        s = load_spot(folder, preset)
        for v in (PROMPTED, UNPROMPTED):
            if v in s["variants"]:
                doc = s["variants"][v]
                rows.append(f"| {ENCODER_LABELS[preset]} (`{preset}`) | {VARIANT_LABELS[v].split(', ', 1)[1]} | "
                            f"{', '.join(str(x) for x in doc['seeds'])} | "
                            + " | ".join(_cell(doc["metrics"], doc.get("metrics_std"), k, d) for k, _, d in COLUMNS)
                            + " |")
    if len({r.split(" | ", 1)[0] for r in rows}) < 2:
        return None
    return "\n".join(["| encoder | prompt | seeds | " + " | ".join(label for _, label, _ in COLUMNS) + " |",
                      "|---|---|---|" + "---|" * len(COLUMNS), *rows])


def _delta(c: dict[str, Any], key: str, scale: float = 1.0, unit: str = " cm") -> str:
    r = c["metrics"][key]
    return (f"{r['delta'] * scale:+.2f}{unit} [{r['ci_low'] * scale:+.2f}, {r['ci_high'] * scale:+.2f}]")


def spot_finding(folder: Path, preset: str = "cpu") -> str:
    """The README's sentences on the finding: the paired bootstraps and the interventions."""
    s = load_spot(folder, preset)
    parts = []
    key = f"{PROMPTED}-vs-{UNPROMPTED}"
    if key in s["compare"]:
        c = s["compare"][key]
        r = c["metrics"]["fde_cm"]
        verdict = "excludes zero" if r["excludes_zero"] else "does NOT exclude zero"
        parts.append(f"Prompted minus no-prompt SPOT: FDE {_delta(c, 'fde_cm')} (95% interval, {verdict}), "
                     f"Pos.L2 {_delta(c, 'pos_l2_cm')}, C@10 {_delta(c, 'combined10_pct', unit=' points')}, "
                     f"hierarchical paired bootstrap over seeds {', '.join(str(x) for x in c.get('seeds', []))} and "
                     f"{c['n_episodes']} validation episodes.")
        groups = c.get("groups") or {}
        phase = {g.split("/", 1)[1]: v for g, v in groups.items() if g.startswith("phase/") and v.get("metrics")}
        if phase:
            best = min(phase, key=lambda g: phase[g]["metrics"]["fde_cm"]["delta"])
            parts.append("By phase (chunk endpoint): " + ", ".join(
                f"{g.replace('_', '-')} {phase[g]['metrics']['fde_cm']['delta']:+.2f} cm" for g in PHASES if g in phase) +
                f"; the largest reduction is in {best.replace('_', '-')}.")
    for a, b, what in (("vision_bbox", UNPROMPTED, "Visual prompt alone minus no prompt"),
                       (PROMPTED, "bbox", "BBox + visual minus BBox alone")):
        c = s["compare"].get(f"{a}-vs-{b}")
        if c is not None:
            verdict = "excludes zero" if c["metrics"]["fde_cm"]["excludes_zero"] else "does NOT exclude zero"
            parts.append(f"{what}: FDE {_delta(c, 'fde_cm')} ({verdict}), C@10 "
                         f"{_delta(c, 'combined10_pct', unit=' points')}.")
    key = f"{PROMPTED}-vs-{BASELINE}"
    if key in s["compare"]:
        c = s["compare"][key]
        parts.append(f"Prompted SPOT minus {BASELINE} (the same seeds): FDE {_delta(c, 'fde_cm')}, C@10 "
                     f"{_delta(c, 'combined10_pct', unit=' points')}.")
    name = run_name(*INTERVENTION_RUN)
    if name in s["interventions"]:
        parts.append(f"Interventions on the seed-{INTERVENTION_RUN[1]} checkpoint: "
                     f"{intervention_changes(s['interventions'][name])}")
    return " ".join(parts)


def spot_blocks(reference_root: str | Path = REFERENCE_ROOT, scales: Sequence[str] = ("small",)) -> dict[str, str]:
    """The README's SPOT blocks, by name, from the committed JSON (none before the folder exists)."""
    blocks = {}
    for scale in scales:
        folder = scale_dir(scale, reference_root)
        for preset in PRESET_RUNS:
            if is_complete(folder / reference_folder(preset)):
                name = scale if preset == "cpu" else f"{preset}-{scale}"
                blocks[f"spot-{name}"] = spot_table(folder, preset)
                blocks[f"spot-finding-{name}"] = spot_finding(folder, preset)
        table = encoder_table(folder)
        if table is not None:
            blocks[f"spot-encoders-{scale}"] = table
    return blocks
