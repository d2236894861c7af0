"""Results to put into the paper's tables: score outputs, folders of predictions, compare reports, reference rows.

``load_results("mine=eval/")`` reads what ``spvtp-bench score`` wrote (``all/summary.json``, one
``<scene>/summary.json`` per scene, ``phases/summary.json`` and ``pick_place/summary.json`` when present,
``per_sample.parquet``), scores a folder of per-seed predictions first, or reads a ``compare --out`` report.
``reference_results("small")`` gives the committed synthetic reference rows (``BASELINE_LABELS``: which
baselines a reference folder holds, in the README's order). ``paper.rows`` puts them into a table's layout.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import Any

from ...errors import ConfigError, SubmissionError
from ...paths import REFERENCE_ROOT
from ...values import check_text, quote
from ...wording import PHASE_SCHEMA, PICK_PLACE_SCHEMA, SUMMARY_SCHEMA
from .tables import load_paper_table

#: folders a score output holds that are not scenes
NOT_SCENES = ("all", "phases", "pick_place")
#: the model run under every prompt condition in a reference folder (``interventions/<model>.json``)
INTERVENTION_MODEL = "prompt-retrieval"
#: the baselines of a reference folder (``<baseline>.json``) and their labels, in the README table's order
BASELINE_LABELS = {
    "prompt-retrieval": "prompt-retrieval (history + prompt centres)",
    "mean-chunk": "mean-chunk",
    "nearest-neighbour": "nearest-neighbour (history only)",
    "zero-motion": "zero-motion",
    "constant-velocity": "constant-velocity",
}
_TEMP_DIRS: list[tempfile.TemporaryDirectory[str]] = []  # scored prediction folders live as long as the process


def natural_key(text: str) -> list[Any]:
    """Sort key that orders ``scene2`` before ``scene10``."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


@dataclass(frozen=True)
class Results:
    """One set of results to show as rows: ``summaries`` by scope (``all`` and each scene, in ``scenes`` order),
    the phase and pick/place summaries when ``score`` wrote them, or a ``compare`` report.

    ``origin`` names where it comes from (``results`` for the user's, ``reference synthetic-<scale>``).
    """

    name: str
    path: str
    kind: str  # "score" or "compare"
    summaries: dict[str, dict[str, Any]] = field(default_factory=dict)
    scenes: tuple[str, ...] = ()
    phases: dict[str, Any] | None = None
    pick_place: dict[str, Any] | None = None
    compare: dict[str, Any] | None = None
    per_sample: Path | None = None
    origin: str = "results"
    scored_from: str | None = None
    horizon: Path | None = None  # all/horizon.csv of a score output (the error against future step h)
    #: the settings of the paper's tables this row is known to stand for, beyond what a score output records
    #: (model, variant, condition): ``encoder`` for the encoder table's reference rows
    settings: tuple[str, ...] = ()
    #: one checkpoint under prompt conditions (a reference folder's ``interventions/<run>.json``): shown only in
    #: tables whose rows are prompt conditions, as its correct-prompt row repeats that run's row of its variant
    conditions_of_one_run: bool = False
    #: the closed-loop task success of the same model in the scale's ``closed-loop/`` reference folder, by prompt
    #: condition: (condition, success rate, the seeds rolled out), a reference row's only (:func:`closed_loop_of`)
    closed_loop: tuple[tuple[str, float, tuple[int, ...]], ...] = ()

    @property
    def head(self) -> dict[str, Any]:
        if self.compare is not None:
            return self.compare
        return self.summaries["all"]

    @property
    def protocol_id(self) -> str | None:
        pid = self.head.get("protocol_id")
        return str(pid) if pid else None

    @property
    def model(self) -> str:
        h = self.head
        return str(h.get("model") or f"{h.get('model_a')} - {h.get('model_b')}")

    @property
    def variant(self) -> str | None:
        v = self.head.get("variant")
        return str(v) if v else None

    @property
    def seeds(self) -> list[Any]:
        return list(self.head.get("seeds") or [])

    @property
    def conditions(self) -> list[str]:
        if self.compare is not None:
            return [str(self.compare.get("condition", "correct"))]
        return list(self.summaries["all"].get("per_condition", {}))

    def summary(self, scope: str) -> dict[str, Any] | None:
        """The summary of ``all`` or ``scene:k`` (the k-th scene, 1-based, in natural order)."""
        if scope == "all":
            return self.summaries.get("all")
        k = int(scope.split(":")[1])
        if k < 1 or k > len(self.scenes):
            return None
        return self.summaries.get(self.scenes[k - 1])

    def at_seeds(self, seeds: Sequence[int | None]) -> Results:
        """These results at ``seeds`` only: every metrics block (summaries, phases, pick/place) recomputed from its
        per-seed values as the mean and sample std over those seeds (``restrict_to_seeds``); a compare report as it
        is (its seeds are fixed when it is made)."""
        keep = tuple(seeds)
        if self.compare is not None:
            return self
        return replace(self, summaries={k: restrict_to_seeds(v, keep) for k, v in self.summaries.items()},
                       phases=None if self.phases is None else restrict_to_seeds(self.phases, keep),
                       pick_place=None if self.pick_place is None else restrict_to_seeds(self.pick_place, keep))

    def describe(self) -> str:
        """Where the rows come from: name, path, model, variant, seeds and protocol id."""
        pid = (self.protocol_id or "?")[:12]
        if self.kind == "compare":
            c = self.compare or {}
            what = (f"compare report {self.path} ({c.get('label_a', c.get('model_a'))} minus "
                    f"{c.get('label_b', c.get('model_b'))}, seeds {c.get('seeds')}, {c.get('resamples')} resamples)")
        else:
            what = f"{'reference summary' if self.origin != 'results' else 'score output'} {self.path}"
            if self.scored_from:
                what = f"predictions {self.scored_from} (scored here)"
            what += f" (model {self.model}, variant {self.variant or 'not recorded'}, seeds {self.seeds})"
        return f"{self.name}: {self.origin}: {what}, protocol {pid}"


def block_seeds(block: Mapping[str, Any], default: Sequence[Any] = ()) -> tuple[Any, ...]:
    """The seeds a metrics block (a summary, a condition, a phase or a stage) averages over: those of its per-seed
    values, else its ``seeds``, else ``default``."""
    ps = block.get("per_seed")
    if isinstance(ps, list) and ps and all(isinstance(p, dict) and "seed" in p for p in ps):
        return tuple(p["seed"] for p in ps)
    if isinstance(block.get("seeds"), list):
        return tuple(block["seeds"])
    return tuple(default)


def restrict_to_seeds(doc: Any, seeds: Sequence[Any]) -> Any:
    """``doc`` (a summary, phase or pick/place document) with every block that holds per-seed values reduced to
    ``seeds``: its ``per_seed`` entries of those seeds, its ``metrics`` their mean and its ``metrics_std`` their
    sample std (ddof 1, None for one seed; ``stats.seeds.mean_std_over_seeds``, as ``score`` computes them), its
    ``seeds`` those seeds. A block without per-seed values is kept as it is (``block_seeds`` then tells)."""
    from ...stats.seeds import mean_std_over_seeds

    keep = set(seeds)
    if isinstance(doc, list):
        return [restrict_to_seeds(x, seeds) for x in doc]
    if not isinstance(doc, dict):
        return doc
    out = {k: restrict_to_seeds(v, seeds) for k, v in doc.items()}
    ps = doc.get("per_seed")
    if isinstance(ps, list) and ps and all(isinstance(p, dict) and "seed" in p and isinstance(p.get("metrics"), dict)
                                           for p in ps):
        kept = [p for p in ps if p["seed"] in keep]
        out["per_seed"] = kept
        if kept:
            out["metrics"], out["metrics_std"] = mean_std_over_seeds([p["metrics"] for p in kept])
        else:
            out["metrics"] = {k: None for k in ps[0]["metrics"]}
            out["metrics_std"] = {k: None for k in ps[0]["metrics"]}
        if isinstance(doc.get("seeds"), list):
            out["seeds"] = [s for s in doc["seeds"] if s in keep]
    return out


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise SubmissionError(f"not valid JSON ({exc.msg}, line {exc.lineno})", where=str(path),
                              fix="point at a file spvtp-bench wrote") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SubmissionError(f"cannot read the file ({type(exc).__name__})", where=str(path),
                              fix="point at a file spvtp-bench wrote") from None
    if not isinstance(doc, dict):
        raise SubmissionError("not a JSON object", where=str(path), fix="point at a file spvtp-bench wrote")
    return doc


#: metrics that are errors (never negative) and rates (percent, in [0, 100])
_RATE_SUFFIX = "_pct"
_ROUNDING = 1e-9  # a mean of rates in [0, 100] can come out a float's rounding above 100
_FIX_SUMMARY = "re-run `spvtp-bench score`; never edit its outputs by hand"


def _bad_number(key: str, value: Any, std: bool) -> str | None:
    """Why ``value`` cannot be the metric ``key`` (a mean, or a std over seeds when ``std``), or None."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"is not a number ({quote(value, 40)})"
    if not math.isfinite(value):
        return f"is {value}, not a finite number"
    if value < -_ROUNDING:
        return "is negative" if key == "n_samples" or std else "is negative (an error or a count cannot be)"
    if key.endswith(_RATE_SUFFIX) and value > 100 + _ROUNDING and not std:
        return f"is {value:g}, outside [0, 100] percent"
    if key == "n_samples" and not float(value).is_integer():
        return "is not a whole number"
    return None


def check_metric_blocks(doc: Any, where: str, path: str = "") -> None:
    """Every ``metrics`` / ``metrics_std`` block in ``doc`` (at any depth) holds finite, possible values: errors and
    counts not negative, rates in [0, 100]; and every ``coverage`` fraction is in [0, 1].

    Raises:
        SubmissionError: the first impossible value, with its place in the file.
    """
    if isinstance(doc, dict):
        for k, v in doc.items():
            at = f"{path}/{k}" if path else str(k)
            if k in ("metrics", "metrics_std") and isinstance(v, dict):
                for m, x in v.items():
                    why = _bad_number(str(m), x, k == "metrics_std")
                    if why is not None:
                        raise SubmissionError(f"{m} {why} (at {at}/{m})", where=where, fix=_FIX_SUMMARY)
                continue
            if k == "coverage" and isinstance(v, dict):
                f = v.get("fraction")
                if isinstance(f, (int, float)) and not isinstance(f, bool) and not (
                        math.isfinite(f) and 0.0 <= f <= 1.0):
                    raise SubmissionError(f"coverage fraction {quote(f, 40)} is outside [0, 1] (at {at})",
                                          where=where, fix=_FIX_SUMMARY)
            check_metric_blocks(v, where, at)
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            check_metric_blocks(v, where, f"{path}/{i}")
    elif isinstance(doc, float) and not math.isfinite(doc):
        raise SubmissionError(f"{doc} is not a finite number (at {path or 'top level'})", where=where,
                              fix=_FIX_SUMMARY)


@cache
def _summary_validator() -> Any:
    import jsonschema

    from ...data.layout import load_schema

    return jsonschema.Draft202012Validator(load_schema("summary.schema.json"))


#: the longest model name a summary may hold (``values.check_text``)
MODEL_LIMIT = 200


def check_summary(doc: dict[str, Any], where: str) -> dict[str, Any]:
    """``doc`` as a valid score summary: the summary schema, a model name of at most ``MODEL_LIMIT`` characters
    without control characters, then finite and possible values (``check_metric_blocks``).

    Raises:
        SubmissionError: one line naming the first problem and where it is.
    """
    if doc.get("schema") != SUMMARY_SCHEMA:
        raise SubmissionError(f"not a score summary (schema {quote(doc.get('schema'), 60)}, expected "
                              f"{SUMMARY_SCHEMA!r})", where=where, fix="point at a folder written by `spvtp-bench score`")
    errors = sorted(_summary_validator().iter_errors(doc), key=lambda e: [str(x) for x in e.path])
    if errors:
        e = errors[0]
        at = "/".join(map(str, e.path)) or "top level"
        msg = e.message if len(e.message) <= 200 else e.message[:200] + "..."
        raise SubmissionError(f"not a valid score summary: {msg} (at {at})", where=where, fix=_FIX_SUMMARY)
    try:  # the model name is printed in every table row and heading: one short line
        check_text("model", doc["model"], MODEL_LIMIT)
    except ConfigError as exc:
        raise SubmissionError(f"not a valid score summary: {exc.what} (at model)", where=where,
                              fix="re-run `spvtp-bench score` with a model name of at most "
                                  f"{MODEL_LIMIT} printable characters") from None
    check_metric_blocks(doc, where)
    return doc


def _summary(path: Path) -> dict[str, Any]:
    return check_summary(_read_json(path), str(path))


def _optional(path: Path, schema: str) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    doc = _read_json(path)
    if doc.get("schema") != schema:
        return None
    check_metric_blocks(doc, str(path))
    return doc


def check_compare(doc: dict[str, Any], where: str) -> dict[str, Any]:
    """A ``compare --out`` report whose every metric has a finite delta inside a finite interval.

    Raises:
        SubmissionError: a missing or impossible value, with its place in the file.
    """
    metrics = doc.get("metrics")
    if not isinstance(metrics, dict) or not metrics:
        raise SubmissionError("a compare report without metrics", where=where, fix="re-run `spvtp-bench compare --out`")
    for m, r in metrics.items():
        if not isinstance(r, dict):
            raise SubmissionError(f"metric {quote(m, 40)} is not an object", where=where,
                                  fix="re-run `spvtp-bench compare --out`")
        for k in ("delta", "ci_low", "ci_high"):
            x = r.get(k)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise SubmissionError(f"{m} {k} is {quote(x, 40)}, not a finite number (at metrics/{m}/{k})",
                                      where=where, fix="re-run `spvtp-bench compare --out`")
        if not r["ci_low"] <= r["ci_high"]:
            raise SubmissionError(f"{m}: ci_low is above ci_high (at metrics/{m})", where=where,
                                  fix="re-run `spvtp-bench compare --out`")
        if not isinstance(r.get("excludes_zero"), bool):
            raise SubmissionError(f"{m} excludes_zero is not true or false (at metrics/{m}/excludes_zero)",
                                  where=where, fix="re-run `spvtp-bench compare --out`")
    return doc


def load_score_folder(folder: Path, name: str, shown: str | None = None, origin: str = "results") -> Results:
    """A ``score`` output folder: ``all/summary.json``, the scenes' summaries, phase outputs, per-sample values."""
    summaries = {"all": _summary(folder / "all" / "summary.json")}
    scenes = []
    for sub in sorted((p for p in folder.iterdir() if p.is_dir() and p.name not in NOT_SCENES),
                      key=lambda p: natural_key(p.name)):
        f = sub / "summary.json"
        if f.is_file():
            s = _read_json(f)
            if s.get("schema") == SUMMARY_SCHEMA:
                summaries[sub.name] = check_summary(s, str(f))
                scenes.append(sub.name)
    per_sample = folder / "per_sample.parquet"
    horizon = folder / "all" / "horizon.csv"
    return Results(name=name, path=shown or str(folder), kind="score", summaries=summaries, scenes=tuple(scenes),
                   phases=_optional(folder / "phases" / "summary.json", PHASE_SCHEMA),
                   pick_place=_optional(folder / "pick_place" / "summary.json", PICK_PLACE_SCHEMA),
                   per_sample=per_sample if per_sample.is_file() else None, origin=origin,
                   horizon=horizon if horizon.is_file() else None)


def score_into(paths: list[Path], out: Path, gt_dir: str | Path | None) -> None:
    """Score prediction files into ``out`` with every output ``spvtp-bench score`` writes."""
    try:
        from ...analysis.report import score_with_phases
    except ImportError:  # a build without the phase analysis: the summaries only
        from ...scoring import score

        score(paths, gt_dir=gt_dir, out=out)
        return
    score_with_phases(paths, gt_dir=gt_dir, out=out)


def split_spec(spec: str) -> tuple[str | None, str]:
    """``NAME=PATH`` (split at the last ``=``) or a bare ``PATH``."""
    if "=" in spec:
        name, path = spec.rsplit("=", 1)
        if not name or not path:
            raise ConfigError(f"{spec!r} is not NAME=PATH", fix="write e.g. mine=eval_metrics/")
        return name, path
    return None, spec


#: the longest name a row set may have (it becomes a row label of every table it fills)
NAME_LIMIT = 100


def load_results(spec: str, gt_dir: str | Path | None = None) -> Results:
    """Results named by ``NAME=PATH`` (or ``PATH``, named after it).

    PATH is a ``score`` output folder (or its ``all/summary.json``), a single summary JSON, a folder of per-seed
    predictions files (scored here, against ``gt_dir`` or the registered bundle), or a ``compare --out`` report;
    every summary is checked against the summary schema and for impossible values (``check_summary``).

    Raises:
        ConfigError: a name with a control character or longer than ``NAME_LIMIT`` characters.
        SubmissionError: PATH missing, not one of the above, or holding an invalid summary or report.
    """
    name, raw = split_spec(spec)
    if name is not None:
        check_text("a results name (NAME of NAME=PATH)", name, NAME_LIMIT, where=quote(spec, 80))
    res = _load_results(name, raw, gt_dir)
    try:
        check_text("the results name taken from the path", res.name, NAME_LIMIT, where=quote(raw, 80))
    except ConfigError as exc:
        raise ConfigError(exc.what, where=exc.where, fix="give it a short one-line name: NAME=PATH") from None
    return res


def _load_results(name: str | None, raw: str, gt_dir: str | Path | None) -> Results:
    path = Path(raw).expanduser()
    label = name or (path.name if path.name not in ("", "all", "summary.json") else path.resolve().name)
    if not path.exists():
        raise SubmissionError("results not found", where=raw, fix="point at a `spvtp-bench score` output folder")
    if path.is_dir():
        if (path / "all" / "summary.json").is_file():
            return load_score_folder(path, label, raw)
        if any(path.glob("*.parquet")):
            return _scored(sorted(path.glob("*.parquet")), label, raw, gt_dir)
        raise SubmissionError("neither a score output folder (no all/summary.json) nor a folder of predictions",
                              where=raw, fix="run `spvtp-bench score PRED... --out DIR` and point at DIR")
    if path.suffix == ".parquet":
        return _scored([path], label, raw, gt_dir)
    doc = _read_json(path)
    if doc.get("difference") == "A - B" and "metrics" in doc:
        return Results(name=name or path.stem, path=raw, kind="compare", compare=check_compare(doc, raw))
    if doc.get("schema") == SUMMARY_SCHEMA:
        check_summary(doc, raw)
        folder = path.parent.parent
        if path.name == "summary.json" and path.parent.name == "all":
            return load_score_folder(folder, name or folder.resolve().name, str(folder))
        return Results(name=name or path.stem, path=raw, kind="score", summaries={"all": doc})
    raise SubmissionError("not a score summary nor a compare report", where=raw,
                          fix="point at a `spvtp-bench score` output folder or a `compare --out` JSON")


def _scored(files: list[Path], name: str, shown: str, gt_dir: str | Path | None) -> Results:
    tmp = tempfile.TemporaryDirectory(prefix="spvtp-tables-")
    _TEMP_DIRS.append(tmp)
    out = Path(tmp.name) / "eval"
    score_into(files, out, gt_dir)
    return replace(load_score_folder(out, name, shown), scored_from=shown)


# ----------------------------------------------------------------------------------------------------------
# the committed reference rows


def reference_dir(scale: str, reference_root: str | Path = REFERENCE_ROOT) -> Path:
    return Path(reference_root) / f"synthetic-{scale}"


@cache
def known_synthetic_protocols(reference_root: str = str(REFERENCE_ROOT)) -> frozenset[str]:
    """Protocol ids of the committed synthetic reference results (so a row on one is known to be synthetic)."""
    ids = set()
    for f in Path(reference_root).glob("synthetic-*/**/*.json"):
        try:
            pid = json.loads(f.read_text(encoding="utf-8")).get("protocol_id")
        except (json.JSONDecodeError, OSError, AttributeError):
            continue
        if isinstance(pid, str):
            ids.add(pid)
    return frozenset(ids)


def _shown(path: Path, reference_root: str | Path) -> str:
    """``path`` relative to the repository when it is inside it (so tables do not name this machine)."""
    base = Path(reference_root).parent
    return str(path.relative_to(base)) if path.is_relative_to(base) else str(path)


#: SPOT's committed reference folders, one per encoder preset (``spvtp-bench spot reference --preset``): the folder,
#: the label of its rows in every table, and the encoder it stands for (its row in the encoder table)
SPOT_ENCODER_FOLDERS = (("spot", "SPOT", "ViT-S/14, random init (frozen)"),
                        ("spot-cpu-pretrained", "SPOT pretrained frozen EfficientNet-Lite0",
                         "EfficientNet-Lite0, ImageNet (frozen)"),
                        ("spot-cpu-finetune", "SPOT pretrained fine-tuned EfficientNet-Lite0",
                         "EfficientNet-Lite0, ImageNet (fine-tuned)"))
#: the paper's encoder comparison; its reference rows are one per encoder, at one prompt variant
ENCODER_TABLE = "ablation-vision-encoder-type"
#: the SPOT configuration the encoders are compared under: the paper's, BBox + visual prompt
ENCODER_TABLE_VARIANT = "vision_bbox_and_bbox"


def _existing_reference_dir(scale: str, reference_root: str | Path) -> Path:
    folder = reference_dir(scale, reference_root)
    if not folder.is_dir():
        raise ConfigError(f"no reference results for scale {scale!r}", where=str(folder),
                          fix="use a scale with a reference_results/synthetic-<scale>/ folder (tiny, small, full)")
    return folder


def _runs_doc(spot: Path) -> dict[str, Any]:
    """A SPOT reference folder's ``runs.json`` (empty when absent)."""
    return _read_json(spot / "runs.json") if (spot / "runs.json").is_file() else {}


def _unfinished(runs: dict[str, Any]) -> bool:
    """``runs.json`` of a folder that holds an unfinished plan (``spot reference --collect-only --partial``)."""
    return runs.get("complete") is False


def _unfinished_note(label: str, spot: Path, reference_root: str | Path) -> str:
    return (f"{label} reference rows: not shown, {_shown(spot, reference_root)} holds an unfinished plan (its "
            "finished runs only, for `spvtp-bench spot reference` to reuse)")


def encoder_reference_results(scale: str, reference_root: str | Path = REFERENCE_ROOT
                              ) -> tuple[list[Results], list[str]]:
    """The encoder table's synthetic reference rows: one per committed encoder folder, SPOT under the paper's
    configuration (:data:`ENCODER_TABLE_VARIANT`) named by its encoder, and notes on what is missing.

    A folder whose runs changed the preset's configuration (``runs.json`` ``settings``, from ``--set``) stands for
    another model than its encoder's name: it is left out, with a note."""
    folder, origin = _existing_reference_dir(scale, reference_root), f"reference synthetic-{scale}"
    out, notes = [], []
    loop = closed_loop_rates(folder)
    for name, _, encoder in SPOT_ENCODER_FOLDERS:
        spot = folder / name
        sub = spot / ENCODER_TABLE_VARIANT
        runs = _runs_doc(spot)
        if _unfinished(runs):
            notes.append(f"{encoder}: not shown, {_shown(spot, reference_root)} holds an unfinished plan (its "
                         "finished runs only, for `spvtp-bench spot reference` to reuse)")
        elif runs.get("settings"):
            notes.append(f"{encoder}: not shown, the runs of {_shown(spot, reference_root)} changed the preset's "
                         f"configuration (--set {' '.join(map(str, runs['settings']))}), so they stand for another "
                         "model")
        elif (sub / "all" / "summary.json").is_file():
            row = load_score_folder(sub, encoder, _shown(sub, reference_root), origin)
            out.append(closed_loop_of(replace(row, settings=("encoder",)),
                                      _spot_loop_models(name, ENCODER_TABLE_VARIANT), loop))
        else:
            preset = "cpu" if name == "spot" else name.removeprefix("spot-")
            notes.append(f"{encoder}: no reference row yet ({_shown(sub, reference_root)} does not exist; "
                         f"`spvtp-bench spot reference --preset {preset}` writes it)")
    notes.append(f"the encoder rows ({origin}) are SPOT with the BBox + visual prompt (`{ENCODER_TABLE_VARIANT}`), "
                 "the paper's configuration, one row per encoder; each row's seeds are those its folder holds")
    return out, notes


#: the closed-loop reference folder of a scale (``spvtp-bench closed-loop reference``)
CLOSED_LOOP_FOLDER = "closed-loop"


@dataclass(frozen=True)
class LoopRate:
    """One model of a closed-loop reference folder: its success rate (the mean over the seeds it rolled out), those
    seeds, and the open-loop FDE of the very checkpoints rolled out, per seed (the folder's ``open-loop/``)."""

    success: float
    seeds: tuple[int, ...]
    fde: Mapping[int, float]


def closed_loop_rates(folder: Path) -> dict[str, LoopRate]:
    """Each finished model of a scale's closed-loop reference folder (``models.json``); empty without it. A model
    whose rollout or open-loop summary is missing or unreadable is left out (it shows as not rolled out)."""
    base = folder / CLOSED_LOOP_FOLDER
    if not (base / "models.json").is_file():
        return {}
    out = {}
    for m in _read_json(base / "models.json").get("models", []):
        try:
            seeds = tuple(int(s) for s in m.get("finished_seeds") or ())
            name = str(m["model"])
            rates = [float(json.loads((base / "models" / name / f"seed{s}" / "summary.json").read_text())
                           ["summary"]["all"]["rates"]["success"]) for s in seeds]
            fde = {s: float(json.loads((base / "open-loop" / name / f"seed{s}" / "all" / "summary.json").read_text())
                            ["metrics"]["fde_cm"]) for s in seeds}
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if seeds:
            out[name] = LoopRate(sum(rates) / len(rates), seeds, fde)
    return out


def open_loop_fde(summary: Mapping[str, Any], condition: str = "correct") -> dict[int, float]:
    """A score summary's FDE per seed under ``condition``: a summary of one seed, every condition it holds; of
    several, its own condition's (``per_seed``). Empty where the summary cannot say (no such condition, no
    per-seed values, a file without seeds)."""
    seeds = [x for x in summary.get("seeds") or () if isinstance(x, int)]
    own = str(summary.get("condition") or "correct")
    if len(seeds) == 1:
        doc = summary.get("per_condition", {}).get(condition) or (summary if condition == own else None)
        return {seeds[0]: float(doc["metrics"]["fde_cm"])} if doc else {}
    if condition != own:
        return {}
    return {int(p["seed"]): float(p["metrics"]["fde_cm"]) for p in summary.get("per_seed") or ()
            if isinstance(p.get("seed"), int)}


def same_checkpoints(rate: LoopRate, summary: Mapping[str, Any], condition: str = "correct") -> bool:
    """Whether the closed loop rolled out the checkpoints ``summary`` scored: at every seed it rolled out, the
    open-loop FDE it recomputed from them equals the summary's, to 1e-7 relative (the same checkpoint and
    prompts give the same predictions up to the last bits of a float reduction; another checkpoint differs by
    far more)."""
    fde = open_loop_fde(summary, condition)
    return all(s in fde and math.isclose(fde[s], rate.fde[s], rel_tol=1e-7, abs_tol=1e-9) for s in rate.seeds)


#: a closed-loop cell's words where it holds no number
NOT_ROLLED_OUT, OTHER_CHECKPOINTS = "not rolled out yet", "other checkpoints"
UNVERIFIED = "not verifiable (no per-seed scores)"


def closed_loop_text(rates: Mapping[str, LoopRate], model: str, summary: Mapping[str, Any],
                     condition: str = "correct") -> str:
    """``8.3 (s42)``: the closed-loop success (%) of ``model`` and the seeds rolled out; :data:`NOT_ROLLED_OUT`
    where the folder lacks it, :data:`OTHER_CHECKPOINTS` where its checkpoints are not those ``summary`` scored,
    :data:`UNVERIFIED` where ``summary`` holds no per-seed FDE to tell."""
    r = rates.get(model)
    if r is None:
        return NOT_ROLLED_OUT
    if not open_loop_fde(summary, condition):
        return UNVERIFIED
    if not same_checkpoints(r, summary, condition):
        return OTHER_CHECKPOINTS
    return f"{100 * r.success:.1f} (s{'/'.join(map(str, r.seeds))})"


def closed_loop_of(row: Results, models: Mapping[str, str], rates: Mapping[str, LoopRate]) -> Results:
    """``row`` with the closed-loop success of ``models`` (prompt condition -> the closed-loop model that is the
    same model under it), where the folder rolled out the very checkpoints the row scored."""
    got = tuple((cond, rates[name].success, rates[name].seeds) for cond, name in models.items()
                if name in rates and same_checkpoints(rates[name], row.summaries["all"], cond))
    return replace(row, closed_loop=got) if got else row


def _spot_loop_models(folder_name: str, variant: str, conditions: Sequence[str] = ("correct",)) -> dict[str, str]:
    """The closed-loop model names of one SPOT encoder folder's variant, by condition (the closed-loop plan's
    names: ``spot-<preset>-<variant>[-<condition>]``)."""
    preset = "cpu" if folder_name == "spot" else folder_name.removeprefix("spot-")
    base = f"spot-{preset}-{variant}"
    return {c: base if c == "correct" else f"{base}-{c}" for c in conditions}


@dataclass
class ReferenceRows:
    """The synthetic reference rows of one scale, as each table takes them: the encoder table one row per
    encoder (:func:`encoder_reference_results`), every other table all of :func:`reference_results`; each set
    is read once, when a table first needs it."""

    scale: str
    reference_root: str | Path = REFERENCE_ROOT
    _read: dict[bool, tuple[list[Results], list[str]]] = field(default_factory=dict, init=False, repr=False)

    def __call__(self, label: str) -> tuple[list[Results], list[str]]:
        """The rows and notes of table ``label``."""
        encoders = label == ENCODER_TABLE
        if encoders not in self._read:
            read = encoder_reference_results if encoders else reference_results
            self._read[encoders] = read(self.scale, self.reference_root)
        rows, notes = self._read[encoders]
        if set(load_paper_table(label).user_conditions) == {"correct"}:
            rows = [r for r in rows if not r.conditions_of_one_run]
        return rows, notes


#: the LeRobot reference folder of a scale and the label of its policies' rows
LEROBOT_FOLDER, LEROBOT_LABEL = "lerobot", "LeRobot"


def _lerobot_rows(folder: Path, origin: str, reference_root: str | Path) -> list[Results]:
    """The LeRobot reference policies' rows (``lerobot/<policy>/``, as `spvtp-bench lerobot reference` writes
    them), one per policy, named ``LeRobot <POLICY>``; none while the folder holds an unfinished plan."""
    lerobot = folder / LEROBOT_FOLDER
    if not lerobot.is_dir() or _unfinished(_runs_doc(lerobot)):
        return []
    return [load_score_folder(sub, f"{LEROBOT_LABEL} {sub.name.upper()}", _shown(sub, reference_root), origin)
            for sub in sorted(lerobot.iterdir(), key=lambda p: natural_key(p.name))
            if sub.is_dir() and (sub / "all" / "summary.json").is_file()]


def reference_results(scale: str, reference_root: str | Path = REFERENCE_ROOT) -> tuple[list[Results], list[str]]:
    """The synthetic reference rows of one scale (the simple baselines, and SPOT once its folder exists), and
    notes on what is not there."""
    folder, origin = _existing_reference_dir(scale, reference_root), f"reference synthetic-{scale}"
    out, notes = [], []
    loop = closed_loop_rates(folder)
    for base, label in BASELINE_LABELS.items():
        f = folder / f"{base}.json"
        iv = folder / "interventions" / f"{base}.json"
        src = iv if base == INTERVENTION_MODEL and iv.is_file() else f
        if src.is_file():
            row = Results(name=label, path=str(src.relative_to(Path(reference_root).parent)
                                               if src.is_relative_to(Path(reference_root).parent) else src),
                          kind="score", summaries={"all": _summary(src)}, origin=origin)
            out.append(closed_loop_of(row, {"correct": base}, loop))
    if not (folder / "spot").is_dir():
        notes.append(f"SPOT reference rows: not available yet (reference_results/synthetic-{scale}/spot/ does not "
                     "exist)")
    for name, label, _ in SPOT_ENCODER_FOLDERS:
        spot = folder / name
        if not spot.is_dir():
            continue
        if _unfinished(_runs_doc(spot)):
            notes.append(_unfinished_note(label, spot, reference_root))
            continue
        for sub in sorted(spot.iterdir(), key=lambda p: natural_key(p.name)):
            if sub.is_dir() and (sub / "all" / "summary.json").is_file():
                row = load_score_folder(sub, f"{label} ({sub.name})", _shown(sub, reference_root), origin)
                out.append(closed_loop_of(row, _spot_loop_models(name, sub.name), loop))
            elif sub.suffix == ".json":
                doc = _read_json(sub)
                if doc.get("schema") == SUMMARY_SCHEMA:
                    out.append(Results(name=f"{label} ({sub.stem})", path=_shown(sub, reference_root), kind="score",
                                       summaries={"all": check_summary(doc, str(sub))}, origin=origin))
        for f in sorted((spot / "interventions").glob("*.json"), key=lambda p: natural_key(p.name)):
            doc = _read_json(f)  # one checkpoint under every prompt condition: the intervention tables' rows
            if doc.get("schema") == SUMMARY_SCHEMA:  # with their phases where committed (interventions/<run>/)
                row = Results(name=f"{label} ({f.stem}, interventions)", path=_shown(f, reference_root),
                              kind="score", summaries={"all": check_summary(doc, str(f))}, origin=origin,
                              phases=_optional(f.with_suffix("") / "phases" / "summary.json", PHASE_SCHEMA),
                              conditions_of_one_run=True)
                variant = f.stem.rpartition("-s")[0]  # the run's name: <variant>-s<seed>
                if variant:  # its seed is checked by same_checkpoints: the rollouts' seeds must be the file's
                    row = closed_loop_of(row, _spot_loop_models(name, variant, row.conditions), loop)
                out.append(row)
    out += [closed_loop_of(r, {"correct": f"lerobot-{Path(r.path).name}"}, loop)
            for r in _lerobot_rows(folder, origin, reference_root)]
    notes.append(f"the simple baselines' reference rows ({origin}) hold the all scope of one seed: no per-scene, "
                 "phase, pick/place or bootstrap rows")
    return out, notes
