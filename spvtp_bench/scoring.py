"""Score predictions files: every metric overall, per scene and per condition, over seeds.

``score`` is what ``spvtp-bench score`` calls; ``load_scored_values`` is the shared path used by ``compare``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import SubmissionError
from .io import atomic_path, atomic_write_json
from .metrics.core import METRIC_KEYS, VALUE_KEYS, per_sample_errors, summarize, values_from_errors
from .stats.seeds import mean_std_over_seeds
from .submission import (
    DEFAULT_CONDITION,
    GroundTruth,
    Predictions,
    load_gt,
    lookup_gt,
    read_protocol_id,
    validate_predictions,
)

SUMMARY_SCHEMA = "spvtp-summary"
SUMMARY_VERSION = 1


def resolve_gt(paths: list[str | Path], gt_dir: str | Path | None) -> GroundTruth:
    """Load ``gt_dir``, or the bundle registered for the first file's protocol id."""
    if gt_dir is not None:
        return load_gt(gt_dir)
    pid = read_protocol_id(paths[0])
    if pid is None:
        raise SubmissionError("file has no readable spvtp.protocol_id, so its ground truth cannot be found",
                              where=str(paths[0]), fix="pass --gt GT_DIR (and run `spvtp-bench validate`)")
    return load_gt(lookup_gt(pid))


def expand_paths(paths: list[str | Path]) -> list[Path]:
    """Files as given; a directory stands for its ``*.parquet`` files, sorted."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files = sorted(p.glob("*.parquet"))
            if not files:
                raise SubmissionError("folder holds no .parquet files", where=str(p), fix="point at predictions files")
            out += files
        elif not p.exists():
            raise SubmissionError("file not found", where=str(p), fix="check the path")
        else:
            out.append(p)
    return out


def validated(paths: list[Path], gt: GroundTruth, allow_partial: bool) -> Predictions:
    """Validate, raising one clear error (the first issue, and how many more) when not clean."""
    report = validate_predictions(paths, gt, allow_partial=allow_partial)
    if not report.ok:
        first = report.issues[0]
        more = f" (+{len(report.issues) - 1} more; run `spvtp-bench validate` for all)" if len(report.issues) > 1 else ""
        raise SubmissionError(first.line().split(": ", 1)[1] + more, where=first.file)
    assert report.predictions is not None
    return report.predictions


@dataclass
class ConditionValues:
    """Per-sample values of one condition: ``values`` (S, n, 14) on the GT rows ``rows`` for ``seeds``."""

    condition: str
    seeds: list[int | None]
    rows: np.ndarray
    values: np.ndarray
    errors: list[dict[str, np.ndarray]]


def condition_values(preds: Predictions, gt: GroundTruth, condition: str) -> ConditionValues:
    """Score every seed of one condition on the samples all its seeds cover."""
    seeds = preds.seeds(condition)
    row_sets = [preds.groups[(condition, s)][0] for s in seeds]
    rows = np.array(sorted(set.intersection(*(set(r.tolist()) for r in row_sets))), dtype=np.int64)
    vals, errs = [], []
    for s in seeds:
        r, acts = preds.groups[(condition, s)]
        pos = {int(x): i for i, x in enumerate(r)}
        aligned = acts[[pos[int(x)] for x in rows]]
        err = per_sample_errors(aligned, gt.actions[rows])
        errs.append(err)
        vals.append(values_from_errors(err))
    return ConditionValues(condition, seeds, rows, np.stack(vals), errs)


def _scope_summary(cv: ConditionValues, gt: GroundTruth, scope_mask: np.ndarray) -> dict[str, Any]:
    w = scope_mask[cv.rows].astype(np.float64)
    per_seed = [summarize(v, w) for v in cv.values]
    mean, std = mean_std_over_seeds(per_seed)
    n_total = int(scope_mask.sum())
    return {
        "seeds": cv.seeds,
        "coverage": {"n_scored": int(w.sum()), "n_total": n_total, "fraction": float(w.sum() / n_total) if n_total else 0.0},
        "metrics": mean,
        "metrics_std": std,
        "per_seed": [{"seed": s, "metrics": m} for s, m in zip(cv.seeds, per_seed)],
    }


def primary_condition(conditions: list[str]) -> str:
    return DEFAULT_CONDITION if DEFAULT_CONDITION in conditions else conditions[0]


def score(paths: list[str | Path], gt_dir: str | Path | None = None, out: str | Path | None = None,
          allow_partial: bool = False) -> dict[str, dict[str, Any]]:
    """Score predictions; returns the summary of every scope (``"all"`` and each scene) and writes outputs."""
    files = expand_paths(paths)
    gt = resolve_gt(list(files), gt_dir)
    preds = validated(files, gt, allow_partial)
    conds = [condition_values(preds, gt, c) for c in preds.conditions]
    primary = primary_condition(preds.conditions)
    scopes = {"all": np.ones(len(gt.sample_ids), bool)}
    for scene in gt.protocol["scenes"]:
        scopes[scene] = gt.scenes == scene
    summaries: dict[str, dict[str, Any]] = {}
    for scope, mask in scopes.items():
        per_cond = {cv.condition: _scope_summary(cv, gt, mask) for cv in conds}
        main = per_cond[primary]
        summaries[scope] = {
            "schema": SUMMARY_SCHEMA, "version": SUMMARY_VERSION, "tool_version": __version__,
            "protocol_id": gt.protocol_id, "model": preds.model, "scope": scope, "condition": primary,
            "conditions": preds.conditions, "seeds": main["seeds"], "coverage": main["coverage"],
            "partial": bool(allow_partial and main["coverage"]["fraction"] < 1.0),
            "metrics": main["metrics"], "metrics_std": main["metrics_std"], "per_seed": main["per_seed"],
            "per_condition": per_cond,
        }
    if out is not None:
        write_outputs(Path(out), summaries, conds, gt)
    return summaries


def metrics_rows(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows of metrics.csv: per condition, one row per seed, then mean and std."""
    rows = []
    for cond, s in summary["per_condition"].items():
        cov = f"{s['coverage']['n_scored']}/{s['coverage']['n_total']}"
        for ps in s["per_seed"]:
            seed = "" if ps["seed"] is None else ps["seed"]
            rows.append({"condition": cond, "seed": seed, "stat": "value", "coverage": cov, **ps["metrics"]})
        rows.append({"condition": cond, "seed": "", "stat": "mean", "coverage": cov, **s["metrics"]})
        std = {k: ("" if v is None else v) for k, v in s["metrics_std"].items()}
        rows.append({"condition": cond, "seed": "", "stat": "std", "coverage": cov, **std})
    return rows


def write_outputs(out: Path, summaries: dict[str, dict[str, Any]], conds: list[ConditionValues], gt: GroundTruth) -> None:
    """summary.json and metrics.csv per scope, and per_sample.parquet; all written atomically."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    for scope, summary in summaries.items():
        d = out / scope
        d.mkdir(parents=True, exist_ok=True)
        atomic_write_json(d / "summary.json", summary)
        df = pd.DataFrame(metrics_rows(summary), columns=["condition", "seed", "stat", "coverage", *METRIC_KEYS])
        with atomic_path(d / "metrics.csv", suffix=".csv") as tmp:
            df.to_csv(tmp, index=False, float_format="%.6f")
    tables = []
    H = gt.horizon
    for cv in conds:
        for s, vals, err in zip(cv.seeds, cv.values, cv.errors):
            n = len(cv.rows)
            cols: dict[str, Any] = {
                "condition": pa.array([cv.condition] * n, pa.string()),
                "seed": pa.array([s] * n, pa.int64()),
                "sample_id": pa.array(gt.sample_ids[cv.rows].tolist(), pa.string()),
                "episode_key": pa.array(gt.episode_keys[cv.rows].tolist(), pa.string()),
                "scene": pa.array(gt.scenes[cv.rows].tolist(), pa.string()),
                "endpoint_step": pa.array(gt.endpoint_step[cv.rows], pa.int32()),
            }
            for name, arr, scale in (("pos_err_cm", err["pos_err_m"], 100.0), ("rot_err_deg", err["rot_err_deg"], 1.0),
                                     ("grip_err_mm", err["grip_err_m"], 1000.0), ("rot6d_l2", err["rot6d_l2"], 1.0)):
                cols[f"{name}_steps"] = pa.FixedSizeListArray.from_arrays(pa.array((arr * scale).reshape(-1)), H)
            cols["pred_end_grip_mm"] = pa.array(err["pred_end_grip_m"] * 1000.0)
            cols["gt_end_grip_mm"] = pa.array(err["gt_end_grip_m"] * 1000.0)
            for j, k in enumerate(VALUE_KEYS):
                cols[k] = pa.array(vals[:, j])
            tables.append(pa.table(cols))
    table = pa.concat_tables(tables).replace_schema_metadata(
        {"spvtp.protocol_id": gt.protocol_id, "spvtp.tool_version": __version__,
         "spvtp.model": str(summaries["all"]["model"]),
         "spvtp.coverage": json.dumps({c: s["coverage"] for c, s in summaries["all"]["per_condition"].items()}, sort_keys=True)})
    with atomic_path(out / "per_sample.parquet", suffix=".parquet") as tmp:
        pq.write_table(table, tmp)
