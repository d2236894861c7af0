"""Score predictions files: every metric overall, per scene and per condition, over seeds; compare two sets.

``score`` is what ``spvtp-bench score`` calls and ``compare`` what ``spvtp-bench compare`` calls (the pairing of
seeds and samples is ``stats.pairing``, the paired bootstrap arithmetic ``stats.bootstrap``). Both read files
through ``expand_paths``, ``resolve_gt`` and ``validated``, and score a condition through ``condition_values``.

Outputs of ``score`` are groups written by ``write_outputs``: per scope (``all`` and each scene) a
``summary.json`` and a ``metrics.csv``, and one ``per_sample.parquet``. A further group (per phase, say) is a
function of the ``ScoreResult`` called from ``write_outputs``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import ConfigError, OutputError, SubmissionError
from .io import (
    atomic_path,
    atomic_write_json,
    check_output_path,
    ensure_dir,
    loads_json,
    refuse_output_over_inputs,
    refuse_protected_output,
)
from .metrics.core import (
    METRIC_KEYS,
    VALUE_KEYS,
    episode_balanced_weights,
    per_sample_errors,
    summarize,
    values_from_errors,
)
from .stats.bootstrap import BootstrapResult, paired_bootstrap
from .stats.pairing import (
    PairedValues,
    SeedSet,
    UnpairedSeeds,
    UnpairedSeedsError,
    common_rows,
    episode_index,
    pair,
    row_positions,
    seed_list,
)
from .stats.seeds import mean_std_over_seeds
from .submission import (
    DEFAULT_CONDITION,
    DRAWN_VARIANTS,
    META_NOTES,
    GroundTruth,
    Predictions,
    load_gt,
    lookup_gt,
    read_protocol_id,
    validate_predictions,
)
from .values import quote
from .wording import SUMMARY_SCHEMA

SUMMARY_VERSION = 2
#: what ``+-`` / ``±`` means wherever a mean over seeds is shown
STD_NOTE = "a ± b: mean and sample standard deviation (ddof = 1) over seeds; no ± with one seed"
#: ``compare`` refuses fewer resamples than this (the paper uses 10,000)
MIN_RESAMPLES = 1000
#: ... and more than this: the resample draws are held in memory (about 12 bytes per resample and episode)
MAX_RESAMPLES = 1_000_000
#: ``compare`` refuses (unless told to flag instead) an interval over fewer validation episodes than this:
#: with a handful of episodes the percentile interval of an episode bootstrap is too narrow to trust
MIN_EPISODES = 10
#: the files ``score`` writes into its output folder, never read back as predictions
OUTPUT_FILES = ("per_sample.parquet",)


# ----------------------------------------------------------------------------------------------------------
# reading predictions


def resolve_gt(paths: Sequence[str | Path], gt_dir: str | Path | None) -> GroundTruth:
    """Load ``gt_dir``, or the bundle registered for the first file's protocol id."""
    if gt_dir is not None:
        return load_gt(gt_dir)
    pid = read_protocol_id(paths[0])
    if pid is None:
        raise SubmissionError("file has no readable spvtp.protocol_id, so its ground truth cannot be found",
                              where=str(paths[0]), fix="pass --gt GT_DIR (and run `spvtp-bench validate`)")
    return load_gt(lookup_gt(pid))


def _is_score_output(p: Path, out: Path | None) -> bool:
    """A file that ``score`` wrote: an ``OUTPUT_FILES`` name in ``out``, or one stamped as a score output."""
    if p.name not in OUTPUT_FILES:
        return False
    if out is not None and p.parent.resolve() == out.resolve():
        return True
    import pyarrow.parquet as pq

    try:
        return b"spvtp.coverage" in (pq.read_schema(p).metadata or {})
    except Exception:
        return False


def expand_paths(paths: Sequence[str | Path], out: str | Path | None = None) -> list[Path]:
    """Files as given (``~`` expanded); a directory stands for its ``*.parquet`` files, sorted.

    A directory's files that ``score`` wrote itself (``per_sample.parquet``) are left out, so
    ``score DIR --out DIR`` never reads its own outputs back.
    """
    outp = Path(out).expanduser() if out is not None else None
    files: list[Path] = []
    for p in (Path(x).expanduser() for x in paths):
        if p.is_dir():
            found = [f for f in sorted(p.glob("*.parquet")) if not _is_score_output(f, outp)]
            if not found:
                raise SubmissionError("folder holds no predictions (.parquet) files", where=str(p),
                                      fix="point at predictions files")
            files += found
        elif not p.exists():
            raise SubmissionError("file not found", where=str(p), fix="check the path")
        else:
            files.append(p)
    return files


def validated(paths: Sequence[Path], gt: GroundTruth, allow_partial: bool) -> Predictions:
    """Validate, raising one clear error (the first issue, and how many more) when not clean."""
    report = validate_predictions(paths, gt, allow_partial=allow_partial)
    if not report.ok:
        first = report.issues[0]
        more = f" (+{len(report.issues) - 1} more; run `spvtp-bench validate` for all)" if len(report.issues) > 1 else ""
        raise SubmissionError(first.line().split(": ", 1)[1] + more, where=first.file)
    assert report.predictions is not None
    return report.predictions


#: the rules a predictions file's ``spvtp.notes`` records that decide its values beyond the model: the prompt
#: rendering of a visual variant (``harness.prompts.RENDERING``) and SPOT's evaluation-noise seed
RULE_NOTES = {"rendering": "prompt rendering version", "spot_noise_seed": "SPOT evaluation-noise seed"}


def _file_rules(path: Path) -> dict[str, str]:
    """The rules one file was made under, by ``RULE_NOTES`` key; ``unrecorded`` where it should say and does not
    (a visual variant's file without ``rendering``, a SPOT file without ``spot_noise_seed``)."""
    import pyarrow.parquet as pq

    try:
        raw = (pq.read_schema(path).metadata or {}).get(META_NOTES.encode())
        notes = loads_json(raw) if raw else {}
    except (OSError, ValueError, ConfigError):
        return {}
    if not isinstance(notes, dict):
        return {}
    out = {}
    if notes.get("variant") in DRAWN_VARIANTS:
        out["rendering"] = str(notes.get("rendering", "unrecorded (before 3)"))
    if "spot_noise_seed" in notes or any(str(k).startswith("spot_trained") for k in notes):
        out["spot_noise_seed"] = str(notes.get("spot_noise_seed", "unrecorded"))
    return out


def rule_notes(files: Sequence[Path]) -> list[str]:
    """One line per ``RULE_NOTES`` rule on which the files of one score or comparison differ, naming the files of
    each value (results made under two rules are not comparable)."""
    by_rule: dict[str, dict[str, list[str]]] = {}
    for f in files:
        for rule, value in _file_rules(Path(f)).items():
            by_rule.setdefault(rule, {}).setdefault(value, []).append(Path(f).name)
    out = []
    for rule, values in sorted(by_rule.items()):
        if len(values) > 1:
            parts = "; ".join(f"{quote(v, 40)} in {', '.join(names[:3])}{' ...' if len(names) > 3 else ''}"
                              for v, names in sorted(values.items()))
            out.append(f"the files differ in their {RULE_NOTES[rule]} ({parts}): their values are not comparable")
    return out


@dataclass
class ConditionValues:
    """Per-sample values of one condition: ``values`` (S, n, 14) on the GT rows ``rows`` for ``seeds``."""

    condition: str
    seeds: list[int | None]
    rows: np.ndarray
    values: np.ndarray
    errors: list[dict[str, np.ndarray]]


def condition_values(preds: Predictions, gt: GroundTruth, condition: str) -> ConditionValues:
    """Score every seed of one condition on the samples all its seeds cover (``rows``, sorted)."""
    seeds = preds.seeds(condition)
    rows = common_rows(*(preds.groups[(condition, s)][0] for s in seeds))
    vals, errs = [], []
    for s in seeds:
        r, acts = preds.groups[(condition, s)]
        err = per_sample_errors(acts[row_positions(r, rows)], gt.actions[rows])
        errs.append(err)
        vals.append(values_from_errors(err))
    return ConditionValues(condition, seeds, rows, np.stack(vals), errs)


def primary_condition(conditions: list[str]) -> str:
    return DEFAULT_CONDITION if DEFAULT_CONDITION in conditions else conditions[0]


def _coverage(n_scored: int, n_total: int) -> dict[str, Any]:
    return {"n_scored": int(n_scored), "n_total": int(n_total), "fraction": float(n_scored / n_total) if n_total else 0.0}


# ----------------------------------------------------------------------------------------------------------
# score


@dataclass
class ScoreResult:
    """Everything ``score`` computed: summaries per scope, per-condition values, the inputs."""

    summaries: dict[str, dict[str, Any]]
    conditions: list[ConditionValues]
    predictions: Predictions
    gt: GroundTruth


def scope_masks(gt: GroundTruth) -> dict[str, np.ndarray]:
    """(N,) bool masks over the GT rows: ``"all"`` and one per scene of the protocol."""
    scopes = {"all": np.ones(len(gt.sample_ids), bool)}
    for scene in gt.protocol["scenes"]:
        scopes[str(scene)] = gt.scenes == scene
    return scopes


def _scope_summary(cv: ConditionValues, scope_mask: np.ndarray, gt: GroundTruth | None = None) -> dict[str, Any]:
    """Metrics of one condition in one scope; with ``gt``, episode-balanced (every episode weighs one)."""
    in_scope = scope_mask[cv.rows]
    w = in_scope.astype(np.float64)
    if gt is not None:
        ep = episode_index(gt.episode_keys[cv.rows])
        w = episode_balanced_weights(ep, in_scope)
    per_seed = [summarize(v, w) for v in cv.values]
    mean, std = mean_std_over_seeds(per_seed)
    return {
        "seeds": cv.seeds,
        "coverage": _coverage(int(in_scope.sum()), int(scope_mask.sum())),
        "metrics": mean,
        "metrics_std": std,
        "per_seed": [{"seed": s, "metrics": m} for s, m in zip(cv.seeds, per_seed)],
    }


def summaries_for(scopes: dict[str, np.ndarray], conds: list[ConditionValues], preds: Predictions, gt: GroundTruth,
                  allow_partial: bool, episode_balanced: bool = False) -> dict[str, dict[str, Any]]:
    """One ``summary.json`` (see ``summary.schema.json``) per named (N,) mask over the GT rows.

    ``episode_balanced``: every metric is the mean over episodes of per-episode means (``aggregation`` says so).
    """
    primary = primary_condition(preds.conditions)
    out: dict[str, dict[str, Any]] = {}
    for scope, mask in scopes.items():
        per_cond = {cv.condition: _scope_summary(cv, mask, gt if episode_balanced else None) for cv in conds}
        main = per_cond[primary]
        out[scope] = {
            "schema": SUMMARY_SCHEMA, "version": SUMMARY_VERSION, "tool_version": __version__,
            "protocol_id": gt.protocol_id, "model": preds.model, "variant": preds.variant,
            "predictor_options": preds.predictor_options, "scope": scope, "condition": primary,
            "conditions": preds.conditions, "seeds": main["seeds"], "coverage": main["coverage"],
            "partial": bool(allow_partial and main["coverage"]["fraction"] < 1.0),
            "metrics": main["metrics"], "metrics_std": main["metrics_std"], "metrics_std_note": STD_NOTE,
            "per_seed": main["per_seed"], "per_condition": per_cond,
            "aggregation": "episode-balanced" if episode_balanced else "sample",
        }
    return out


def score_predictions(preds: Predictions, gt: GroundTruth, allow_partial: bool = False,
                      episode_balanced: bool = False) -> ScoreResult:
    """Score validated predictions (no files written)."""
    conds = [condition_values(preds, gt, c) for c in preds.conditions]
    return ScoreResult(summaries_for(scope_masks(gt), conds, preds, gt, allow_partial, episode_balanced), conds, preds,
                       gt)


def score_paths(paths: Sequence[str | Path], gt_dir: str | Path | None, out: str | Path | None, allow_partial: bool,
                episode_balanced: bool) -> ScoreResult:
    """Validate and score the files of ``paths`` (``out`` left out of a folder's files); the result's notes say
    where the files differ in a rule that decides their values (``rule_notes``). The common start of ``score``
    and ``analysis.report.score_with_phases``; nothing is written."""
    files = expand_paths(paths, out=out)
    gt = resolve_gt(list(files), gt_dir)
    result = score_predictions(validated(files, gt, allow_partial), gt, allow_partial, episode_balanced)
    result.predictions.notes.extend(rule_notes(files))
    return result


def score(paths: Sequence[str | Path], gt_dir: str | Path | None = None, out: str | Path | None = None,
          allow_partial: bool = False, episode_balanced: bool = False) -> dict[str, dict[str, Any]]:
    """Score predictions; returns the summary of every scope (``"all"`` and each scene) and writes outputs.

    The phase groups (per phase, pick/place, horizon curves) are ``analysis.report.score_with_phases``, which
    ``spvtp-bench score`` runs.
    """
    if out is not None:
        check_score_output(out)  # fail before the work, not after it
    result = score_paths(paths, gt_dir, out, allow_partial, episode_balanced)
    if out is not None:
        write_outputs(Path(out).expanduser(), result)
    return result.summaries


# ----------------------------------------------------------------------------------------------------------
# score outputs


def check_score_output(out: str | Path) -> Path:
    """Check, before any work, that ``score`` may write its output folder ``out``.

    Raises:
        OutputError: ``out`` lies in a ground-truth bundle or an EgoSPT data root (no command writes there),
            or cannot be written.
    """
    refuse_protected_output(out, "score outputs")
    return check_output_path(out, folder=True)


#: keys every ``compare`` report holds: an existing --out is replaced only when it has them all
COMPARE_REPORT_KEYS = ("difference", "metrics", "model_a", "model_b", "protocol_id", "label_a", "label_b")


def is_compare_report(path: Path) -> bool:
    """Whether the file ``path`` is a JSON ``compare`` report (an object with every ``COMPARE_REPORT_KEYS`` key)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("difference") == "A - B" and all(k in doc for k in COMPARE_REPORT_KEYS)


def check_compare_output(out: str | Path, inputs: Sequence[str | Path | None] = ()) -> Path:
    """Check, before any work, that ``compare`` may write its JSON report to the file ``out``.

    Raises:
        OutputError: ``out`` is one of ``inputs`` (A, B, the bundle) or lies in an input folder, lies in a
            ground-truth bundle or a data root, is an existing file that is not a compare report, or cannot be
            written.
    """
    refuse_protected_output(out, "comparison report")
    refuse_output_over_inputs(out, inputs, "comparison report")
    p = check_output_path(out, folder=False)
    if p.exists() and not is_compare_report(p):
        kind = "a parquet file" if p.suffix == ".parquet" or _magic(p) == b"PAR1" else "a file"
        raise OutputError(f"refusing to overwrite {kind} that is not a compare report", where=str(p),
                          fix="choose another --out path (a new file, or an earlier compare report)")
    return p


def _magic(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(4)
    except OSError:
        return b""

#: provenance columns at the end of every metrics.csv row
PROVENANCE_COLUMNS = ("model", "variant", "protocol_id", "tool_version")


def metrics_rows(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows of metrics.csv: per condition, one row per seed, then mean and std; with coverage and provenance."""
    prov = {"model": summary["model"], "variant": summary.get("variant") or "", "protocol_id": summary["protocol_id"],
            "tool_version": summary["tool_version"]}
    rows = []
    for cond, s in summary["per_condition"].items():
        cov = f"{s['coverage']['n_scored']}/{s['coverage']['n_total']}"
        for ps in s["per_seed"]:
            seed = "" if ps["seed"] is None else ps["seed"]
            rows.append({"condition": cond, "seed": seed, "stat": "value", "coverage": cov, **ps["metrics"], **prov})
        rows.append({"condition": cond, "seed": "", "stat": "mean", "coverage": cov, **s["metrics"], **prov})
        std = {k: ("" if v is None else v) for k, v in s["metrics_std"].items()}
        rows.append({"condition": cond, "seed": "", "stat": "std", "coverage": cov, **std, **prov})
    return rows


def write_scope_outputs(out: Path, summaries: dict[str, dict[str, Any]]) -> None:
    """``OUT/<scope>/summary.json`` and ``OUT/<scope>/metrics.csv``."""
    import pandas as pd

    for scope, summary in summaries.items():
        d = ensure_dir(out / scope)
        atomic_write_json(d / "summary.json", summary)
        df = pd.DataFrame(metrics_rows(summary),
                          columns=["condition", "seed", "stat", "coverage", *METRIC_KEYS, *PROVENANCE_COLUMNS])
        with atomic_path(d / "metrics.csv", suffix=".csv") as tmp:
            df.to_csv(tmp, index=False, float_format="%.6f")


def write_per_sample(out: Path, result: ScoreResult) -> None:
    """``OUT/per_sample.parquet``: per-step errors and per-sample values, every condition and seed."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    gt = result.gt
    H = gt.horizon
    tables = []
    for cv in result.conditions:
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
    first = result.summaries["all"]
    meta = {"spvtp.protocol_id": gt.protocol_id, "spvtp.tool_version": __version__, "spvtp.model": str(first["model"]),
            "spvtp.coverage": json.dumps({c: s["coverage"] for c, s in first["per_condition"].items()}, sort_keys=True)}
    if first["variant"] is not None:
        meta["spvtp.variant"] = str(first["variant"])
    table = pa.concat_tables(tables).replace_schema_metadata(meta)
    with atomic_path(out / "per_sample.parquet", suffix=".parquet") as tmp:
        pq.write_table(table, tmp)


def write_outputs(out: Path, result: ScoreResult) -> None:
    """Every output group of ``score``, each file written atomically."""
    ensure_dir(out)
    write_scope_outputs(out, result.summaries)
    write_per_sample(out, result)


# ----------------------------------------------------------------------------------------------------------
# compare: the hierarchical paired bootstrap of two sets of predictions


def check_bootstrap_options(resamples: int, seed: int) -> None:
    """Refuse a bootstrap that is too small to give a 95% interval or too large to hold in memory, or a seed
    numpy cannot take."""
    if isinstance(resamples, bool) or not isinstance(resamples, (int, np.integer)):
        raise ConfigError(f"--resamples must be an integer, got {quote(resamples, 60)}",
                          fix=f"pass --resamples {MIN_RESAMPLES} or more (the paper uses 10000)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ConfigError(f"--seed must be an integer, got {quote(seed, 60)}", fix="pass e.g. --seed 0")
    if resamples < MIN_RESAMPLES:
        raise ConfigError(f"--resamples {quote(resamples, 40)} is below the minimum of {MIN_RESAMPLES} for a 95% "
                          "interval", fix=f"pass --resamples {MIN_RESAMPLES} or more (the paper uses 10000)")
    if resamples > MAX_RESAMPLES:
        raise ConfigError(f"--resamples {quote(resamples, 40)} is above the maximum of {MAX_RESAMPLES:,} (the draws "
                          "are held in memory)", fix=f"pass --resamples between {MIN_RESAMPLES} and {MAX_RESAMPLES} "
                          "(the paper uses 10000)")
    if seed < 0:
        raise ConfigError(f"--seed {quote(seed, 40)} is negative; bootstrap seeds are integers >= 0",
                          fix="pass e.g. --seed 0")


def _unsigned_zero(x: Any) -> float:
    """``float(x)`` with a negative zero made positive, so no report shows ``-0.00`` for an exact zero."""
    return float(x) + 0.0


@dataclass(frozen=True)
class ComparedSides:
    """The two sides of a comparison, validated: each side's files, predictions and condition."""

    gt: GroundTruth
    files_a: list[Path]
    files_b: list[Path]
    preds_a: Predictions
    preds_b: Predictions
    condition_a: str
    condition_b: str


def compared_sides(a: str | Path, b: str | Path, gt_dir: str | Path | None, condition: str | None,
                   condition_b: str | None, allow_partial: bool) -> ComparedSides:
    """Read and validate both sides of ``compare`` and choose their conditions (see ``compare``'s arguments).

    Raises:
        SubmissionError: a side without rows for its condition, or the same predictions under the same condition.
    """
    files_a, files_b = expand_paths([a]), expand_paths([b])
    gt = resolve_gt(list(files_a), gt_dir)
    pa_, pb_ = validated(files_a, gt, allow_partial), validated(files_b, gt, allow_partial)
    cond_a = condition or primary_condition(pa_.conditions)
    cond_b = condition_b or (condition if condition else primary_condition(pb_.conditions))
    for name, p, c, path in (("A", pa_, cond_a, a), ("B", pb_, cond_b, b)):
        if c not in p.conditions:
            raise SubmissionError(f"{name} has no rows for condition {c!r} (it has {', '.join(p.conditions)})",
                                  where=str(path), fix="pass --condition (A) / --condition-b (B) naming one it has")
    if [str(f) for f in files_a] == [str(f) for f in files_b] and cond_a == cond_b:
        raise SubmissionError(f"A and B are the same predictions under the same condition {cond_a!r}",
                              where=str(a), fix="compare two models, or two conditions with --condition-b")
    return ComparedSides(gt, files_a, files_b, pa_, pb_, cond_a, cond_b)


def pair_conditions(cva: ConditionValues, cvb: ConditionValues,
                    common_seeds: bool) -> tuple[PairedValues, list[str]]:
    """A's and B's values paired by ``stats.pairing.pair`` (the same seeds, or with ``common_seeds`` the seeds both
    have; the samples both cover), and the warning that names the seeds left out (empty when none is).

    Raises:
        SubmissionError: the seeds differ (without ``common_seeds``) or share none.
    """
    unpaired = UnpairedSeeds.COMMON if common_seeds else UnpairedSeeds.REFUSE
    try:
        paired = pair(SeedSet(tuple(cva.seeds), cva.rows, cva.values), SeedSet(tuple(cvb.seeds), cvb.rows, cvb.values),
                      unpaired)
    except UnpairedSeedsError as exc:
        raise SubmissionError(
            exc.what, fix="give both models predictions for the same seed values (the seed column or one file per seed)"
            + ("" if common_seeds or not exc.common else f", or pass --common-seeds to compare at {seed_list(exc.common)} "
               "only")) from None
    if set(cva.seeds) == set(cvb.seeds):
        return paired, []
    both = set(paired.seeds or ())
    return paired, [f"compared at the seeds both have, {seed_list(both)} (A also has "
                    f"{seed_list(set(cva.seeds) - both) or 'none'}, B also has {seed_list(set(cvb.seeds) - both) or 'none'})"]


def shared_episodes(gt: GroundTruth, rows: np.ndarray, allow_few_episodes: bool) -> tuple[np.ndarray, int, bool]:
    """(n,) episode index (0..E-1) of each of the compared ``rows``, E, and whether E < ``MIN_EPISODES``.

    Raises:
        SubmissionError: fewer than ``MIN_EPISODES`` episodes, unless ``allow_few_episodes``.
    """
    ep_idx = episode_index(gt.episode_keys[rows])
    n_episodes = int(ep_idx.max() + 1)
    few = n_episodes < MIN_EPISODES
    if few and not allow_few_episodes:
        raise SubmissionError(
            f"only {n_episodes} validation episodes are shared; an episode bootstrap needs at least {MIN_EPISODES} "
            "for a trustworthy interval",
            fix="compare on a larger validation split, or pass --allow-few-episodes to get a flagged interval")
    return ep_idx, n_episodes, few


def interval_metrics(r: BootstrapResult, few_episodes: bool) -> dict[str, dict[str, Any]]:
    """Every metric's ``delta``, 95% interval, ``zero_width`` and ``excludes_zero`` from one bootstrap.

    A group over fewer than ``MIN_EPISODES`` episodes (``few_episodes``) is never called significant: with one or
    two episodes the resampled interval collapses onto the point estimate; a zero-width interval never is
    (``BootstrapResult.excludes_zero``), the overall one included.
    """
    return {k: {"delta": _unsigned_zero(r.point[j]), "ci_low": _unsigned_zero(r.lo[j]),
                "ci_high": _unsigned_zero(r.hi[j]), "zero_width": bool(r.zero_width[j]),
                "excludes_zero": bool(r.excludes_zero[j]) and not few_episodes} for j, k in enumerate(VALUE_KEYS)}


def group_intervals(masks: dict[str, np.ndarray], paired: PairedValues, ep_idx: np.ndarray, resamples: int,
                    seed: int) -> dict[str, Any]:
    """One bootstrap per named (N,) mask over the GT rows, on the paired samples in it (flagged when few)."""
    out: dict[str, Any] = {}
    for name, mask in masks.items():
        sel = np.asarray(mask, dtype=bool)[paired.rows]
        if not sel.any():
            out[name] = {"n_samples": 0, "n_episodes": 0, "few_episodes": True, "metrics": None}
            continue
        _, g_ep = np.unique(ep_idx[sel], return_inverse=True)
        g_res = paired_bootstrap(paired.a[:, sel], paired.b[:, sel], g_ep, n_resamples=resamples, seed=seed)
        g_few = bool(g_ep.max() + 1 < MIN_EPISODES)
        out[name] = {"n_samples": int(sel.sum()), "n_episodes": int(g_ep.max() + 1), "few_episodes": g_few,
                     "metrics": interval_metrics(g_res, g_few)}
    return out


def compare_warnings(n_episodes: int, n_samples: int, n_total: int, metrics: dict[str, dict[str, Any]]) -> list[str]:
    """The warnings of a comparison about its size: few episodes, partial coverage, zero-width intervals."""
    warnings = []
    if n_episodes < MIN_EPISODES:
        warnings.append(f"interval over {n_episodes} validation episodes, fewer than the minimum of {MIN_EPISODES}: "
                        "not trustworthy")
    if n_samples < n_total:
        warnings.append(f"partial: compared on {n_samples} of {n_total} samples (those both A and B cover)")
    flat = [k for k, m in metrics.items() if m["zero_width"] and (m["ci_low"] > 0 or m["ci_high"] < 0)]
    if flat:
        warnings.append(f"zero-width interval for {', '.join(flat)}: every resample gave the same difference (e.g. one "
                        "episode under one seed), so it is never marked as excluding zero")
    return warnings


def distinguishing_parts(a: Path, b: Path) -> tuple[str, str]:
    """The first component where two different paths differ, for each (``…/`` after it where more follows):
    ``spot-cpu-finetune/…`` and ``spot-cpu-pretrained/…`` for two files of the same name in two folders (give
    both resolved, or both as written: a relative and an absolute spelling differ from the first part)."""
    pa, pb = a.parts, b.parts
    i = next((k for k, (x, y) in enumerate(zip(pa, pb)) if x != y), min(len(pa), len(pb)))

    def tag(parts: tuple[str, ...]) -> str:
        if i >= len(parts):
            return str(Path(*parts)) if parts else "."
        return parts[i] + ("/…" if i + 1 < len(parts) else "")

    return tag(pa), tag(pb)


def compare(a: str | Path, b: str | Path, gt_dir: str | Path | None = None, resamples: int = 10_000, seed: int = 0,
            condition: str | None = None, condition_b: str | None = None, allow_partial: bool = False,
            allow_few_episodes: bool = False, out: str | Path | None = None,
            groups: Callable[[GroundTruth], dict[str, np.ndarray]] | None = None,
            common_seeds: bool = False) -> dict[str, Any]:
    """Bootstrap every metric's A - B difference over seeds and validation episodes.

    Args:
        a, b: predictions files or folders of per-seed files (the same path twice to pair two conditions).
        condition: A's condition (default: ``correct`` when A has it), and B's unless ``condition_b``.
        condition_b: B's condition, e.g. ``correct`` to measure what an intervention costs.
        allow_partial: compare on the samples both cover; the coverage is stated in the result.
        allow_few_episodes: give an interval over fewer than ``MIN_EPISODES`` episodes, flagged, instead of
            refusing it.
        out: also write the result as JSON to this file.
        groups: given the bundle, named (N,) masks over its rows (the phase groups of ``analysis``): each gets
            its own bootstrap on the shared samples in it, under ``result["groups"]``.
        common_seeds: where A and B were run at different seeds, compare them at the seeds both have (named in
            a warning) instead of refusing them as unpaired.

    The stages: ``compared_sides`` (read, validate), ``condition_values`` (score), ``pair_conditions`` (the
    pairing rule of ``stats.pairing``), ``shared_episodes``, ``paired_bootstrap`` overall and per group
    (``group_intervals``), ``compare_warnings``.
    """
    check_bootstrap_options(resamples, seed)
    if out is not None:
        check_compare_output(out, (a, b, gt_dir))
    sides = compared_sides(a, b, gt_dir, condition, condition_b, allow_partial)
    gt, pa_, pb_, cond_a, cond_b = sides.gt, sides.preds_a, sides.preds_b, sides.condition_a, sides.condition_b
    cva, cvb = condition_values(pa_, gt, cond_a), condition_values(pb_, gt, cond_b)
    rules = rule_notes([*sides.files_a, *sides.files_b])
    paired, seed_note = pair_conditions(cva, cvb, common_seeds)
    common = paired.rows
    if len(common) == 0:
        raise SubmissionError("A and B share no scored samples", fix="score both on the same protocol")
    ep_idx, n_episodes, few = shared_episodes(gt, common, allow_few_episodes)
    res = paired_bootstrap(paired.a, paired.b, ep_idx, n_resamples=resamples, seed=seed)
    metrics = interval_metrics(res, False)  # the overall interval: refused when few unless asked for, then flagged
    n_total = len(gt.sample_ids)
    label_a, label_b = f"{pa_.label} [{cond_a}]", f"{pb_.label} [{cond_b}]"
    if label_a == label_b and Path(a).resolve() != Path(b).resolve():  # two models of one name (SPOT with two
        tag_a, tag_b = distinguishing_parts(Path(a).resolve(), Path(b).resolve())  # encoders): where each is from
        label_a, label_b = f"{label_a} from {tag_a}", f"{label_b} from {tag_b}"
    result = {
        "tool_version": __version__, "protocol_id": gt.protocol_id,
        "model_a": pa_.model, "model_b": pb_.model, "variant_a": pa_.variant, "variant_b": pb_.variant,
        "label_a": label_a, "label_b": label_b,
        "condition": cond_a if cond_a == cond_b else f"{cond_a} vs {cond_b}", "condition_a": cond_a,
        "condition_b": cond_b, "seeds": list(paired.seeds or ()),
        "n_samples": int(len(common)), "n_episodes": n_episodes, "min_episodes": MIN_EPISODES, "few_episodes": few,
        "coverage": _coverage(len(common), n_total),
        "coverage_a": _coverage(len(cva.rows), n_total), "coverage_b": _coverage(len(cvb.rows), n_total),
        "partial": len(common) < n_total,
        "warnings": compare_warnings(n_episodes, len(common), n_total, metrics) + seed_note + rules,
        "resamples": resamples, "seed": seed, "level": 0.95, "difference": "A - B", "metrics": metrics,
    }
    if groups is not None:
        result["groups"] = group_intervals(groups(gt), paired, ep_idx, resamples, seed)
    if out is not None:
        atomic_write_json(Path(out).expanduser(), result)
    return result
