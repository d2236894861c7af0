"""The phase groups of ``score``: five-phase, pick/place and horizon-curve results of a ``ScoreResult``, over
seeds, with the segmentation stamp; and the files they are written to.

``phase_report`` computes (pure), ``write_phase_outputs`` writes (atomic), ``score_with_phases`` is ``score``
with every phase output, what ``spvtp-bench score`` runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..io import atomic_path, atomic_write_json, ensure_dir
from ..metrics.core import METRIC_KEYS
from ..scoring import (
    ScoreResult,
    check_compare_output,
    check_score_output,
    compare,
    scope_masks,
    score_paths,
    write_outputs,
)
from ..stats.seeds import mean_std_over_seeds
from ..wording import PHASE_SCHEMA, PICK_PLACE_SCHEMA
from .five_phase import FIVE_PHASE_VERSION, PHASE_LABELS, PHASES
from .phase_scoring import HORIZON_METRICS, horizon_curves, phase_metrics, stage_metrics
from .pick_place import PICK_PLACE_VERSION
from .segmentation import STAGES, BundleSegmentation, SampleLabels, segment_bundle

REPORT_VERSION = 1
SPLITS = ("task_half", "contact_window")
SUBSETS = ("all", "high_confidence")
ASSIGNMENT = ("five phases: endpoint metrics by the phase of the endpoint t+H, per-step metrics (Pos.L2, Rot.geo, "
              "Grip.L1, Rot6D L2) by the phase of each future step; pick/place: every metric by the stage of the "
              "endpoint, averaged within episode then across episodes")


def _seed_stats(per_seed: list[dict[str, Any]], seeds: list[int | None], extra: Sequence[str]) -> dict[str, Any]:
    metrics = [{k: d[k] for k in METRIC_KEYS} for d in per_seed]
    mean, std = mean_std_over_seeds(metrics)
    out: dict[str, Any] = {"metrics": mean, "metrics_std": std,
                           "per_seed": [{"seed": s, "metrics": m} for s, m in zip(seeds, metrics)]}
    for k in extra:
        out[k] = per_seed[0][k]
    return out


def _labels_for_rows(labels: SampleLabels, rows: np.ndarray) -> SampleLabels:
    return SampleLabels(*(np.asarray(getattr(labels, f))[rows] for f in SampleLabels.__dataclass_fields__))


def phase_report(result: ScoreResult, seg: BundleSegmentation | None = None,
                 episode_balanced: bool = False) -> dict[str, Any]:
    """Five-phase, pick/place and horizon results of every condition, mean and std over seeds (no files)."""
    gt = result.gt
    seg = seg or segment_bundle(gt)
    H = gt.horizon
    all_labels = seg.sample_labels(gt.episode_keys, np.asarray(gt.t), H)
    masks = scope_masks(gt)
    five: dict[str, dict[str, Any]] = {scope: {} for scope in masks}
    horizon: dict[str, dict[str, Any]] = {scope: {} for scope in masks}
    pick_place: dict[str, dict[str, dict[str, Any]]] = {sub: {sp: {} for sp in SPLITS} for sub in SUBSETS}
    for cv in result.conditions:
        lab = _labels_for_rows(all_labels, cv.rows)
        for scope, mask in masks.items():
            in_scope = mask[cv.rows]
            m = slice(None) if in_scope.all() else in_scope  # a view, not a copy, when the scope is every row
            ep = lab.episode_idx[m]
            bal = ep if episode_balanced else None
            per_seed = []
            curves, counts = [], []
            for vals, err in zip(cv.values, cv.errors):
                e = {k: v[m] for k, v in err.items()}
                per_seed.append(phase_metrics(vals[m], e, lab.endpoint_phase[m], lab.step_phase[m], len(PHASES), bal))
                overall = np.zeros((int(in_scope.sum()), H), dtype=np.int64)
                c_all, n_all = horizon_curves(e, overall, 1, bal)
                c_ph, n_ph = horizon_curves(e, lab.step_phase[m], len(PHASES), bal)
                curves.append(np.concatenate([c_all, c_ph]))
                counts.append(np.concatenate([n_all, n_ph]))
            five[scope][cv.condition] = {
                name: _seed_stats([ps[k] for ps in per_seed], cv.seeds, ("n_steps",)) for k, name in enumerate(PHASES)
            }
            stack = np.stack(curves)  # (S, 1 + phases, H, 3)
            horizon[scope][cv.condition] = {
                "groups": ["all", *PHASES], "h": list(range(1, H + 1)), "metrics": list(HORIZON_METRICS),
                "per_seed": stack, "mean": stack.mean(axis=0),
                "std": stack.std(axis=0, ddof=1) if len(stack) > 1 else None, "n_steps": counts[0],
            }
        for sub in SUBSETS:
            keep = np.ones(len(cv.rows), bool) if sub == "all" else lab.high_confidence
            for split, stage in (("task_half", lab.half), ("contact_window", lab.window)):
                per_seed = [stage_metrics(vals[keep], stage[keep], lab.episode_idx[keep]) for vals in cv.values]
                pick_place[sub][split][cv.condition] = {
                    name: _seed_stats([ps[k] for ps in per_seed], cv.seeds, ("n_episodes",))
                    for k, name in enumerate(STAGES)
                }
    diag = seg.diagnostics()
    first = result.summaries["all"]
    head = {"tool_version": __version__, "protocol_id": gt.protocol_id, "model": first["model"],
            "variant": first.get("variant"), "condition": first["condition"], "conditions": first["conditions"],
            "seeds": first["seeds"], "aggregation": "episode-balanced" if episode_balanced else "sample",
            "segmentation": seg.stamp()}
    n_high = int(sum(e.contacts.high_confidence for e in seg.episodes.values()))
    return {
        "five_phase": {"schema": PHASE_SCHEMA, "version": REPORT_VERSION, **head, "assignment": ASSIGNMENT,
                       "phases": list(PHASES), "phase_labels": list(PHASE_LABELS),
                       "diagnostics": diag["five_phase"], "scopes": five},
        "pick_place": {"schema": PICK_PLACE_SCHEMA, "version": REPORT_VERSION, **head, "aggregation": "episode-balanced",
                       "assignment": ASSIGNMENT, "stages": list(STAGES),
                       "n_episodes": {"all": len(seg.episodes), "high_confidence": n_high},
                       "diagnostics": diag["pick_place"], "subsets": pick_place},
        "horizon": horizon,
        "segmentation": seg,
    }


def _segmenter_label() -> str:
    return f"five-phase v{FIVE_PHASE_VERSION}, pick-place v{PICK_PLACE_VERSION}"


def _csv(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    import pandas as pd

    df = pd.DataFrame(rows, columns=columns)
    with atomic_path(path, suffix=".csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.6f")


def _stat_rows(prefix: dict[str, Any], block: dict[str, Any], extra: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for ps in block["per_seed"]:
        rows.append({**prefix, "seed": "" if ps["seed"] is None else ps["seed"], "stat": "value", **extra, **ps["metrics"]})
    rows.append({**prefix, "seed": "", "stat": "mean", **extra, **block["metrics"]})
    rows.append({**prefix, "seed": "", "stat": "std", **extra,
                 **{k: ("" if v is None else v) for k, v in block["metrics_std"].items()}})
    return rows


def write_segmentation(out: Path, seg: BundleSegmentation) -> None:
    """``OUT/episodes.csv`` (one row per episode) and ``OUT/segmentation.json`` (stamp, diagnostics, episodes)."""
    ensure_dir(out)
    rows = [e.to_row() for e in seg.episodes.values()]
    _csv(out / "episodes.csv", rows, list(rows[0]) if rows else ["episode_key"])
    atomic_write_json(out / "segmentation.json", {
        "schema": "spvtp-segmentation", "version": REPORT_VERSION, **seg.stamp(), "diagnostics": seg.diagnostics(),
        "episodes": {k: {"scene": e.scene, "five_phase": e.five.to_dict(), "pick_place": e.contacts.to_dict()}
                     for k, e in seg.episodes.items()},
    })


def write_phase_outputs(out: Path, report: dict[str, Any]) -> None:
    """``OUT/phases/`` (summary.json, metrics.csv, episodes.csv, segmentation.json), ``OUT/pick_place/``
    (summary.json, metrics.csv) and ``OUT/<scope>/horizon.csv``; every file atomic, every one stamped."""
    label = _segmenter_label()
    prov = {"segmenter": label, "protocol_id": report["five_phase"]["protocol_id"]}
    five = report["five_phase"]
    d = ensure_dir(out / "phases")
    atomic_write_json(d / "summary.json", five)
    rows = []
    for scope, per_cond in five["scopes"].items():
        for cond, per_phase in per_cond.items():
            for phase, block in per_phase.items():
                rows += _stat_rows({"scope": scope, "condition": cond, "phase": phase}, block,
                                   {"n_steps": block["n_steps"]})
    _csv(d / "metrics.csv", [{**r, **prov} for r in rows],
         ["scope", "condition", "phase", "seed", "stat", "n_steps", *METRIC_KEYS, "segmenter", "protocol_id"])
    write_segmentation(d, report["segmentation"])

    pp = report["pick_place"]
    d = ensure_dir(out / "pick_place")
    atomic_write_json(d / "summary.json", pp)
    rows = []
    for sub, per_split in pp["subsets"].items():
        for split, per_cond in per_split.items():
            for cond, per_stage in per_cond.items():
                for stage, block in per_stage.items():
                    rows += _stat_rows({"subset": sub, "split": split, "condition": cond, "stage": stage}, block,
                                       {"n_episodes": block["n_episodes"]})
    _csv(d / "metrics.csv", [{**r, **prov} for r in rows],
         ["subset", "split", "condition", "stage", "seed", "stat", "n_episodes", *METRIC_KEYS, "segmenter", "protocol_id"])

    for scope, per_cond in report["horizon"].items():
        rows = []
        for cond, hz in per_cond.items():
            seeds = five["scopes"][scope][cond]["approach"]["per_seed"]
            blocks = [(str("" if ps["seed"] is None else ps["seed"]), "value", arr)
                      for ps, arr in zip(seeds, hz["per_seed"])]
            blocks.append(("", "mean", hz["mean"]))
            if hz["std"] is not None:
                blocks.append(("", "std", hz["std"]))
            n_steps = np.asarray(hz["n_steps"]).tolist()
            for seed, stat, arr in blocks:
                values = np.asarray(arr, dtype=np.float64).tolist()  # (groups, H, metrics) as Python floats
                for gi, group in enumerate(hz["groups"]):
                    for hi, h in enumerate(hz["h"]):
                        vals = {m: (x if math.isfinite(x) else None) for m, x in zip(hz["metrics"], values[gi][hi])}
                        rows.append({"condition": cond, "group": group, "seed": seed, "stat": stat, "h": h, **vals,
                                     "n_steps": int(n_steps[gi][hi]), **prov})
        _csv(ensure_dir(out / scope) / "horizon.csv", rows,
             ["condition", "group", "seed", "stat", "h", *HORIZON_METRICS, "n_steps", "segmenter", "protocol_id"])


def score_with_phases(paths: Sequence[str | Path], gt_dir: str | Path | None = None, out: str | Path | None = None,
                      allow_partial: bool = False, episode_balanced: bool = False,
                      phases: bool = True) -> tuple[ScoreResult, dict[str, Any] | None]:
    """``scoring.score`` plus the phase groups: returns the score result and the phase report (None without).

    ``out`` is refused, before any work, inside a ground-truth bundle or a data root (``check_score_output``).
    """
    if out is not None:
        check_score_output(out)
    result = score_paths(paths, gt_dir, out, allow_partial, episode_balanced)
    report = phase_report(result, episode_balanced=episode_balanced) if phases else None
    if out is not None:
        outp = Path(out).expanduser()
        write_outputs(outp, result)
        if report is not None:
            write_phase_outputs(outp, report)
    return result, report


def phase_masks(gt: Any, seg: BundleSegmentation | None = None) -> dict[str, np.ndarray]:
    """(N,) masks over the bundle's rows for ``compare``: each endpoint phase, and each pick/place stage of both
    definitions for all and for high-confidence episodes (chunks assigned by their endpoint)."""
    seg = seg or segment_bundle(gt)
    lab = seg.sample_labels(gt.episode_keys, np.asarray(gt.t), gt.horizon)
    masks = {f"phase/{name}": lab.endpoint_phase == k for k, name in enumerate(PHASES)}
    for sub in SUBSETS:
        keep = np.ones(len(lab.half), bool) if sub == "all" else lab.high_confidence
        for split, stage in (("task_half", lab.half), ("contact_window", lab.window)):
            for k, name in enumerate(STAGES):
                masks[f"{sub}/{split}/{name}"] = keep & (stage == k)
    return masks


def compare_with_phases(a: str | Path, b: str | Path, out: str | Path | None = None, **options: Any) -> dict[str, Any]:
    """``scoring.compare`` with a bootstrap per phase group (``phase_masks``) and the segmentation stamp.

    Group intervals pair the same chunks as the whole-set interval, assigned by their endpoint and weighted by
    sample; the score's pick/place tables average within episode first, so their point values can differ.
    """
    stamp: dict[str, Any] = {}

    def groups(gt: Any) -> dict[str, np.ndarray]:
        seg = segment_bundle(gt)
        stamp.update(seg.stamp())
        return phase_masks(gt, seg)

    if out is not None:
        check_compare_output(out)  # refused inside a bundle or a data root, before the bootstrap
    result = compare(a, b, groups=groups, **options)
    result["segmentation"] = stamp
    if out is not None:
        atomic_write_json(Path(out).expanduser(), result)
    return result
