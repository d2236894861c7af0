"""Validation of predictions files against the contract and a ground-truth bundle: one pass over the files, each
rule a small function, every finding an ``Issue`` with a stable code (``protocols/predictions.md`` lists them).

Scoring reads predictions through ``validate_predictions`` only, so what ``spvtp-bench validate`` accepts is
exactly what ``score`` scores.
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..io import MAX_JSON_DEPTH, JSONShapeError, canonical_json, loads_json
from ..values import QUOTE_LIMIT, quote, shown
from .bundle import GroundTruth
from .contract import (
    ACTION_DIM,
    CONTRACT_RULES,
    DEFAULT_CONDITION,
    KNOWN_CONDITIONS,
    META_MODEL,
    META_NOTES,
    META_PREDICTOR_OPTIONS,
    META_PROTOCOL,
    META_TEXT_LIMITS,
    META_VARIANT,
    check_meta_text,
    contract_masks,
)


def one_line(text: str) -> str:
    """``text`` with every run of whitespace that holds a line break (newline, U+2028 ...) collapsed to a space."""
    if len((text + ".").splitlines()) == 1:  # the "." counts a trailing line break too
        return text
    return " ".join(text.split())


@dataclass
class Issue:
    """One validation finding with a stable code."""

    code: str
    message: str
    fix: str
    file: str
    count: int = 0
    examples: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:  # one line each, whatever text an exception or a library embedded
        self.message, self.fix = one_line(self.message), one_line(self.fix)

    def line(self) -> str:
        ex = f"; first: {', '.join(self.examples)}" if self.examples else ""
        cnt = f" ({self.count})" if self.count else ""
        return f"{self.file}: [{self.code}] {self.message}{cnt}{ex} (fix: {self.fix})"

    def to_dict(self) -> dict[str, Any]:
        return {"code": self.code, "file": self.file, "message": self.message, "count": self.count,
                "examples": self.examples, "fix": self.fix}


@dataclass
class Predictions:
    """Validated predictions grouped by (condition, seed): GT row indices and (n, H, 10) float64 actions.

    ``variant`` and ``predictor_options`` come from the files' metadata (None where the files predate them).
    """

    model: str
    protocol_id: str
    groups: dict[tuple[str, int | None], tuple[np.ndarray, np.ndarray]]
    files: list[str]
    variant: str | None = None
    predictor_options: dict[str, Any] | None = None
    #: what validation merged rather than refused (``ValidationReport.notes``)
    notes: list[str] = field(default_factory=list)

    @property
    def conditions(self) -> list[str]:
        return sorted({c for c, _ in self.groups})

    def seeds(self, condition: str) -> list[int | None]:
        return sorted((s for c, s in self.groups if c == condition), key=lambda s: (s is None, s))

    @property
    def label(self) -> str:
        """``model`` or ``model (variant)``: how reports name these predictions."""
        return f"{self.model} ({self.variant})" if self.variant else self.model


@dataclass
class ValidationReport:
    """Everything wrong with a set of predictions files (empty ``issues`` when clean)."""

    issues: list[Issue]
    predictions: Predictions | None
    coverage: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: what validation merged rather than refused: identical rows of one (condition, seed) in two files
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.issues

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "n_issues": len(self.issues), "issues": [i.to_dict() for i in self.issues],
                "coverage": self.coverage, "notes": self.notes}


def _metadata_validator() -> Any:
    import jsonschema

    from ..data.layout import load_schema

    return jsonschema.Draft202012Validator(load_schema("predictions-metadata.schema.json"))


def _factorize(values: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Integer codes and sorted unique names of a string array."""
    names, codes = np.unique(values.astype(str), return_inverse=True)
    return codes, [str(n) for n in names]


def _examples(ids: np.ndarray | list[str], k: int = 5) -> list[str]:
    return [shown(x) for x in list(ids)[:k]]


def _text_issue(meta: dict[str, str], f: str) -> tuple[str, Issue] | None:
    """``bad_text``: the first spvtp text metadata value that is too long, holds a control character or (predictor
    options, notes) nests brackets deeper than ``io.MAX_JSON_DEPTH``, and its key."""
    for key in META_TEXT_LIMITS:
        if key not in meta:
            continue
        decoded = None
        if key in (META_PREDICTOR_OPTIONS, META_NOTES):  # both are read as JSON (notes: the run's settings)
            try:
                decoded = loads_json(meta[key])
            except JSONShapeError as exc:
                what = "a JSON object of the predictor's options" if key == META_PREDICTOR_OPTIONS else "one line"
                return key, Issue("bad_text", f"schema metadata: {key}: {exc}",
                                  f"write {key} as {what} with brackets nested at most {MAX_JSON_DEPTH} levels deep",
                                  f)
            except ValueError:
                decoded = None
            if key == META_NOTES:
                decoded = None  # notes are free text: only their nesting is checked here
        try:
            check_meta_text(key, meta[key], decoded)
        except ConfigError as exc:
            return key, Issue("bad_text", f"schema metadata: {exc.what}",
                              f"write {key} as one line of at most {META_TEXT_LIMITS[key]:,} printable characters",
                              f)
    return None


def _condition_issue(conds: list[Any], sids: np.ndarray, f: str) -> Issue | None:
    """Null, unknown or mis-cased condition names (``KNOWN_CONDITIONS``)."""
    arr = np.asarray(conds, dtype=object)
    null = np.asarray([c is None for c in conds], bool)
    if null.any():
        return Issue("unknown_condition", "null condition values", "give every row a condition, or drop the column "
                     "(every row is then 'correct')", f, int(null.sum()), _examples(sids[null]))
    known = set(KNOWN_CONDITIONS)
    names = sorted(set(arr.tolist()) - known)
    if not names:
        return None
    bad = np.isin(arr.astype(str), names)
    hints = []
    for n in names[:3]:
        close = ([k for k in KNOWN_CONDITIONS if k == n.lower().strip()]
                 or (difflib.get_close_matches(n, KNOWN_CONDITIONS, 1) if len(n) <= QUOTE_LIMIT else []))
        hints.append(quote(n, 80) + (f" (did you mean {close[0]!r}?)" if close else ""))
    if len(names) > 3:
        hints.append(f"and {len(names) - 3} more")
    return Issue("unknown_condition", f"unknown condition name(s) {', '.join(hints)}; names are case-sensitive",
                 f"use one of {', '.join(KNOWN_CONDITIONS)}", f, int(bad.sum()), _examples(sids[bad]))


def _metadata_clash(files_meta: list[tuple[str, dict[str, str]]]) -> list[Issue]:
    """Files that name different models, prompt variants or predictor options: reported before anything else."""
    issues: list[Issue] = []
    for key, code, what, fix in (
        (META_MODEL, "model_mismatch", "models", "score one model at a time (compare models with `spvtp-bench compare`)"),
        (META_VARIANT, "variant_mismatch", "prompt variants",
         "score each prompt variant on its own (one `spvtp-bench score` per variant)"),
        (META_PREDICTOR_OPTIONS, "model_mismatch", "predictor options",
         "score one configuration of the model at a time (or give each configuration its own model name)"),
    ):
        # a file without a model name is reported as missing_metadata already; a missing variant or
        # options entry is a value of its own ("not recorded": older files)
        values = {f: m.get(key) for f, m in files_meta if key in m or key != META_MODEL}
        distinct = sorted({"(not recorded)" if v is None else v for v in values.values()})
        if len(distinct) > 1:
            per_file = "; ".join(f"{shown(Path(f).name)}: {'(not recorded)' if v is None else shown(v, 80)}"
                                 for f, v in list(values.items())[:4])
            listed = ", ".join(shown(v, 80) for v in distinct[:4]) + (f" and {len(distinct) - 4} more" if len(distinct) > 4 else "")
            issues.append(Issue(code, f"files name different {what}: {listed} ({per_file})", fix, files_meta[0][0]))
    return issues


#: rows of one (condition, seed) read from one file: (sample ids, (n, H, 10) actions, (n,) position of the file)
_Part = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass
class _Rows:
    """The rows of one predictions file that passed the column and row rules."""

    sample_ids: np.ndarray
    actions: np.ndarray  # (n, H, 10) float64, the float32 values of the file
    conditions: np.ndarray
    seeds: np.ndarray | None  # (n,) int64, None when the file has no seed column


def validate_predictions(paths: Sequence[str | Path], gt: GroundTruth, allow_partial: bool = False) -> ValidationReport:
    """Check predictions files against the contract and the ground truth; the same code path as scoring.

    One pass over the files, in order: each file's metadata (``_metadata_issues``), columns (``_column_issue``),
    rows (``_file_rows``) and value rules (``CONTRACT_RULES``); then the files together (``_metadata_clash``,
    ``no_rows``) and each (condition, seed) group of rows against the bundle (``_group_issues``). A file whose
    columns or rows break a rule contributes nothing further; every finding is an ``Issue``.
    """
    import pyarrow.parquet as pq

    issues: list[Issue] = []
    collected: dict[tuple[str, int | None], list[_Part]] = {}
    files_meta: list[tuple[str, dict[str, str]]] = []
    n_rows = 0
    for pos, path in enumerate(paths):
        f = str(path)
        try:
            table = pq.read_table(path)
        except Exception as exc:
            issues.append(Issue("not_parquet", f"cannot be read as parquet ({type(exc).__name__}: "
                                f"{shown(' '.join(str(exc).split()))})",
                                "write the file with spvtp_bench.submission.write_predictions", f))
            continue
        meta, meta_issues = _metadata_issues(table, gt, f)
        issues += meta_issues
        files_meta.append((f, meta))
        column_issue = _column_issue(table, gt.horizon, f)
        if column_issue is not None:
            issues.append(column_issue)
            continue
        n_rows += table.num_rows
        rows = _file_rows(table, gt.horizon, f)
        if isinstance(rows, Issue):
            issues.append(rows)
            continue
        issues += _contract_issues(rows, f)
        _collect(rows, pos, collected)

    clash = _metadata_clash(files_meta)
    if clash:  # the grouping below would only report consequences of the clash (duplicate ids)
        return ValidationReport(clash + issues, None, {})
    if not issues and n_rows == 0:
        issues.append(Issue("no_rows", "the predictions hold no rows", "write one row per ground-truth sample",
                            str(paths[0]) if paths else "-"))
    groups: dict[tuple[str, int | None], tuple[np.ndarray, np.ndarray]] = {}
    coverage: dict[str, dict[str, Any]] = {}
    notes: list[str] = []
    index = gt.index_of()
    for key, parts in sorted(collected.items(), key=lambda kv: str(kv[0])):
        label = f"condition={key[0]}, seed={key[1]}"
        group_issues, group_notes, groups[key], coverage[label] = _group_issues(parts, gt, index, paths, label,
                                                                                allow_partial)
        issues += group_issues
        notes += group_notes
    preds = None
    if not issues:
        meta0 = files_meta[0][1] if files_meta else {}
        opts = meta0.get(META_PREDICTOR_OPTIONS)
        preds = Predictions(meta0.get(META_MODEL, "unknown"), gt.protocol_id, groups, [str(p) for p in paths],
                            variant=meta0.get(META_VARIANT), predictor_options=json.loads(opts) if opts else None,
                            notes=notes)
    return ValidationReport(issues, preds, coverage, notes)


def _metadata_fix(error: Any, meta: dict[str, str], gt: GroundTruth) -> str:
    """The fix for the schema's objection ``error``: for the key it is about (a missing required key, or the
    value at its path)."""
    key = str(list(error.path)[0]) if list(error.path) else None
    if key is None and error.validator == "required":
        key = next((str(k) for k in error.validator_value if k not in meta), None)
    see = "(see predictions-metadata.schema.json)"
    if key == META_PREDICTOR_OPTIONS:
        return (f"write {META_PREDICTOR_OPTIONS} as a JSON object of the predictor's options, e.g. "
                f'{{"weight":3.0}} ({{}} for none), or leave it out {see}')
    if key == META_VARIANT:
        return f"set {META_VARIANT} to the prompt variant the predictions were made under, or leave it out {see}"
    if key == META_PROTOCOL:
        return f"set {META_PROTOCOL} to the bundle's protocol_id ({gt.protocol_id[:16]}...)"
    if key == META_MODEL or key is None:
        return f"set {META_MODEL} to your model's name {see}"
    return f"fix the {shown(key)} metadata value {see}"


def _metadata_issues(table: Any, gt: GroundTruth, f: str) -> tuple[dict[str, str], list[Issue]]:
    """A file's schema metadata (predictor options as canonical JSON, so files compare equal) and what is wrong
    with it: ``bad_text``, ``protocol_mismatch``, ``missing_metadata``."""
    meta = {k.decode(errors="replace"): v.decode(errors="replace") for k, v in (table.schema.metadata or {}).items()}
    issues = []
    text_issue = _text_issue(meta, f)
    if text_issue is not None:
        issues.append(text_issue[1])
    pid = meta.get(META_PROTOCOL)
    if pid is None:
        issues.append(Issue("protocol_mismatch", f"schema metadata lacks {META_PROTOCOL}",
                            f"set {META_PROTOCOL} to the bundle's protocol_id ({gt.protocol_id[:16]}...)", f))
    elif pid != gt.protocol_id:
        issues.append(Issue("protocol_mismatch", f"protocol id {shown(pid[:16])}... is not the ground truth's {gt.protocol_id[:16]}...",
                            "predict on the samples of this protocol, or score against the matching --gt", f))
    # a value already refused as bad_text is not reported again by the schema (its maxLength)
    meta_errors = [e for e in _metadata_validator().iter_errors(meta) if META_PROTOCOL not in str(e.message)
                   and not (text_issue is not None and list(e.path)[:1] == [text_issue[0]])]
    if meta_errors:
        issues.append(Issue("missing_metadata", f"schema metadata: {shown(meta_errors[0].message, 2 * QUOTE_LIMIT)}",
                            _metadata_fix(meta_errors[0], meta, gt), f))
    if META_PREDICTOR_OPTIONS in meta:
        try:
            opts = loads_json(meta[META_PREDICTOR_OPTIONS])
        except ValueError:  # too deep: bad_text already; not JSON: said below
            opts = None
        if isinstance(opts, dict):
            meta[META_PREDICTOR_OPTIONS] = canonical_json(opts).decode()  # compared as canonical JSON
        elif not meta_errors and (text_issue is None or text_issue[0] != META_PREDICTOR_OPTIONS):
            # the schema's own message (or bad_text) is enough when it already objected
            issues.append(Issue("missing_metadata", f"{META_PREDICTOR_OPTIONS} is not a JSON object",
                                f"write {META_PREDICTOR_OPTIONS} as a JSON object of the predictor's options, "
                                "or leave it out", f))
    return meta, issues


def _column_issue(table: Any, H: int, f: str) -> Issue | None:
    """``missing_column`` or ``wrong_type``: the columns a predictions file must hold, with their types."""
    import pyarrow as pa

    width = H * ACTION_DIM
    names = set(table.column_names)
    missing = [c for c in ("sample_id", "actions") if c not in names]
    if missing:
        return Issue("missing_column", f"missing column(s) {', '.join(missing)}",
                     "columns are sample_id (string), actions (list of 160 float32), optional seed, condition", f)
    types = table.schema
    sid_t, act_t = types.field("sample_id").type, types.field("actions").type
    bad = []
    if not (pa.types.is_string(sid_t) or pa.types.is_large_string(sid_t)):
        bad.append(f"sample_id is {sid_t}, expected string")
    is_list = pa.types.is_list(act_t) or pa.types.is_large_list(act_t) or pa.types.is_fixed_size_list(act_t)
    if not is_list or not pa.types.is_floating(act_t.value_type):
        bad.append(f"actions is {act_t}, expected fixed_size_list<float32>[{width}]")
    if "seed" in names and not pa.types.is_integer(types.field("seed").type):
        bad.append(f"seed is {types.field('seed').type}, expected int64")
    if "condition" in names and not (pa.types.is_string(types.field("condition").type)
                                     or pa.types.is_large_string(types.field("condition").type)):
        bad.append(f"condition is {types.field('condition').type}, expected string")
    if bad:
        return Issue("wrong_type", "; ".join(bad), "see protocols/predictions.md for the column types", f)
    return None


def _file_rows(table: Any, H: int, f: str) -> _Rows | Issue:
    """The rows of a file whose columns passed ``_column_issue``, or the first row rule they break: nulls
    (``wrong_type``), ``wrong_length``, ``unknown_condition``."""
    import pyarrow as pa

    width = H * ACTION_DIM
    names = set(table.column_names)
    act_t = table.schema.field("actions").type
    sids = np.asarray(table.column("sample_id").to_pylist(), dtype=object)
    act_col = table.column("actions").combine_chunks()
    nulls = np.asarray([s is None for s in sids], bool) | np.asarray(act_col.is_null().to_numpy(zero_copy_only=False), bool)
    if nulls.any():
        return Issue("wrong_type", "null sample_id or actions", "drop or fill the null rows", f,
                     int(nulls.sum()), _examples(np.flatnonzero(nulls).astype(str)))
    if pa.types.is_fixed_size_list(act_t):
        lengths = np.full(len(sids), act_t.list_size)
    else:
        lengths = np.asarray(act_col.value_lengths().to_numpy(zero_copy_only=False))
    wrong = lengths != width
    if wrong.any():
        return Issue("wrong_length", f"actions must hold H x 10 = {width} values per row",
                     f"flatten each (16, 10) chunk row-major into {width} values", f, int(wrong.sum()),
                     _examples(sids[wrong]))
    values = act_col.flatten()
    if values.null_count:  # nulls inside rows: missing values, not NaN
        row_has_null = np.asarray(values.is_null().to_numpy(zero_copy_only=False), bool).reshape(-1, width).any(axis=1)
        return Issue("wrong_type", "null values inside actions rows (missing values, not NaN)",
                     "write all 160 values of every row", f, int(row_has_null.sum()), _examples(sids[row_has_null]))
    with np.errstate(over="ignore"):
        acts = values.to_numpy(zero_copy_only=False).astype(np.float32).astype(np.float64).reshape(-1, H, ACTION_DIM)
    if "seed" in names and table.column("seed").null_count:
        return Issue("wrong_type", "null seed values", "give every row a seed or drop the column", f)
    conds_list = table.column("condition").to_pylist() if "condition" in names else [DEFAULT_CONDITION] * len(sids)
    cond_issue = _condition_issue(conds_list, sids, f)
    if cond_issue is not None:
        return cond_issue
    seeds = table.column("seed").to_numpy(zero_copy_only=False).astype(np.int64) if "seed" in names else None
    return _Rows(sids, acts, np.asarray(conds_list, dtype=object), seeds)


def _contract_issues(rows: _Rows, f: str) -> list[Issue]:
    """One ``Issue`` per value rule of ``CONTRACT_RULES`` that some row breaks."""
    masks = contract_masks(rows.actions)
    issues = []
    for code, what, fix in CONTRACT_RULES:
        m = masks[code]
        if m.any():
            issues.append(Issue(code, what, fix, f, int(m.sum()), _examples(rows.sample_ids[m])))
    return issues


def _collect(rows: _Rows, pos: int, collected: dict[tuple[str, int | None], list[_Part]]) -> None:
    """Add a file's rows to ``collected`` by (condition, seed); ``pos`` is the file's position in the call."""
    has_seed = rows.seeds is not None
    seed_vals = rows.seeds if rows.seeds is not None else np.zeros(len(rows.sample_ids), np.int64)
    cond_codes, cond_names = _factorize(rows.conditions)
    for ci, cname in enumerate(cond_names):
        in_cond = cond_codes == ci
        for sv in np.unique(seed_vals[in_cond]):
            sel = in_cond & (seed_vals == sv)
            key = (str(cname), int(sv) if has_seed else None)
            collected.setdefault(key, []).append((rows.sample_ids[sel], rows.actions[sel],
                                                  np.full(int(sel.sum()), pos, np.int64)))


def _group_issues(parts: list[_Part], gt: GroundTruth, index: dict[str, int], paths: Sequence[str | Path], label: str,
                  allow_partial: bool) -> tuple[list[Issue], list[str], tuple[np.ndarray, np.ndarray], dict[str, Any]]:
    """One (condition, seed) group's rows of every file against the bundle: ``duplicate_ids`` (identical repeats
    across files are merged and noted), ``extra_ids``, ``missing_ids``.

    ``index``: ``gt.index_of()``. Returns the issues, the notes, the group (GT rows (n,), (n, H, 10) actions) and
    its coverage.
    """
    issues: list[Issue] = []
    notes: list[str] = []
    sids = np.concatenate([p[0] for p in parts])
    acts = np.concatenate([p[1] for p in parts])
    file_pos = np.concatenate([p[2] for p in parts])
    uniq, first, inverse, counts = np.unique(sids.astype(str), return_index=True, return_inverse=True,
                                             return_counts=True)
    if (counts > 1).any():
        dup_issues, dup_notes = _duplicates(uniq, first, inverse.reshape(-1), acts, file_pos,
                                            [str(p) for p in paths], label)
        issues += dup_issues
        notes += dup_notes
    first_file = str(paths[int(file_pos[0])])
    rows = np.array([index.get(s, -1) for s in uniq.tolist()], dtype=np.int64)
    extra = rows < 0
    if extra.any():
        issues.append(Issue("extra_ids", f"sample ids not in the ground truth ({label})",
                            "predict exactly the validation samples of the bundle (samples.parquet)", first_file,
                            int(extra.sum()), _examples(uniq[extra])))
    covered = np.zeros(len(gt.sample_ids), bool)
    covered[rows[~extra]] = True
    n_missing = int((~covered).sum())
    if n_missing and not allow_partial:
        issues.append(Issue("missing_ids", f"{n_missing} of {len(covered)} ground-truth samples have no prediction ({label})",
                            "predict every sample, or pass --allow-partial to score a subset", first_file,
                            n_missing, _examples(gt.sample_ids[~covered])))
    keep = ~extra
    n_total = len(covered)
    coverage = {"n_scored": int(keep.sum()), "n_total": n_total,
                "fraction": float(keep.sum() / n_total) if n_total else 0.0}
    return issues, notes, (rows[keep], acts[first][keep]), coverage


def _duplicates(uniq: np.ndarray, first: np.ndarray, inverse: np.ndarray, acts: np.ndarray, file_pos: np.ndarray,
                names: list[str], label: str) -> tuple[list[Issue], list[str]]:
    """Judge the repeated sample ids of one (condition, seed): refusals, and notes on what was merged.

    Rows of one model, seed and condition that repeat in another file with exactly the same values are one
    result (``interventions`` writes ``correct.parquet`` beside a ``seed0.parquet`` of the same run): they are
    counted once and noted. An id repeated inside one file, or with different values in two files, is
    ``duplicate_ids``, naming the files.

    Args:
        uniq, first, inverse: ``np.unique`` of the (n,) sample ids.
        acts: (n, H, 10) the rows' actions; file_pos: (n,) each row's position in ``names``.
    """
    n_files = max(len(names), 1)
    pair, pair_counts = np.unique(inverse.astype(np.int64) * n_files + file_pos, return_counts=True)
    within = np.unique(pair[pair_counts > 1] // n_files)
    if len(within):
        f = names[int(file_pos[np.flatnonzero(inverse == within[0])[0]])]
        return [Issue("duplicate_ids", f"sample ids repeated inside one file ({label})", "keep one row per sample id",
                      f, len(within), _examples(uniq[within]))], []
    repeat = np.ones(len(inverse), bool)
    repeat[first] = False  # every row but the first of its id
    differ = repeat & (acts != acts[first[inverse]]).reshape(len(inverse), -1).any(axis=1)
    if differ.any():
        bad_ids = np.unique(inverse[differ])
        row = int(np.flatnonzero(differ)[0])
        fa, fb = names[int(file_pos[first[inverse[row]]])], names[int(file_pos[row])]
        drop = f"drop {shown(Path(fb).name)} or {shown(Path(fa).name)} (keep the one you mean to score)"
        # the message ends with "within <label>", as the leaderboard's fix-writer reads it
        return [Issue("duplicate_ids", f"sample ids predicted twice with different values, in {shown(fa)} and "
                      f"{shown(fb)}, within {label}", f"each (condition, seed) is one result: {drop}", fb,
                      len(bad_ids), _examples(uniq[bad_ids]))], []
    pairs, n_rows = np.unique(np.stack([file_pos[first[inverse[repeat]]], file_pos[repeat]], axis=1), axis=0,
                              return_counts=True)
    notes = [f"{shown(names[int(b)])} repeats {int(n)} rows of {shown(names[int(a)])} with identical values "
             f"({label}): counted once" for (a, b), n in zip(pairs, n_rows)]
    return [], notes
