"""The predictions contract: what a predictions file holds (columns, metadata, value rules) and the writer that
follows it (``write_predictions``). See ``protocols/predictions.md``.

The value rules are one table, ``CONTRACT_RULES`` (validation code, what is wrong, how to fix it), judged by
``contract_masks``; ``validate`` refuses a file by them and the runner refuses a batch by them
(``check_actions_batch``), so a predictor hears of a bad chunk at the batch that made it.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import ConfigError, SubmissionError
from ..geometry import rot6d_is_degenerate
from ..io import MAX_JSON_DEPTH, atomic_path, canonical_json, json_depth
from ..values import QUOTE_LIMIT, check_text, control_characters

ACTION_DIM = 10

DEFAULT_CONDITION = "correct"

GRIPPER_MAX_M = 0.2

META_PROTOCOL = "spvtp.protocol_id"

META_MODEL = "spvtp.model"

META_NOTES = "spvtp.notes"
#: the prompt variants that draw boxes on the first frame (``harness.prompts.VARIANTS`` with a rendered role):
#: their files' notes carry the rendering version
DRAWN_VARIANTS = frozenset({"vision_bbox", "vision_bbox_and_bbox", "object_only", "target_only"})

META_TOOL = "spvtp.tool_version"

META_VARIANT = "spvtp.variant"

META_PREDICTOR_OPTIONS = "spvtp.predictor_options"

#: the longest value each text metadata key may hold (characters); no value may hold a control character
#: (``values.control_characters``: NUL, newline, U+2028, bidi overrides ...). Refused as ``bad_text``.
META_TEXT_LIMITS = {META_PROTOCOL: 200, META_MODEL: 200, META_VARIANT: 200, META_TOOL: 200, META_NOTES: 10_000,
                    META_PREDICTOR_OPTIONS: 10_000}

#: Prompt conditions a predictions file may name: the correct prompt and the interventions of
#: ``spvtp_bench.harness.prompts`` (kept equal to ``harness.prompts.CONDITIONS`` by a test; the contract sits
#: below the harness, so the list lives here).
KNOWN_CONDITIONS = (
    "correct", "shuffle-object", "shuffle-target", "swap",
    "jitter-0.02", "jitter-0.05", "jitter-0.10", "jitter-0.20", "scale-0.8", "scale-0.9", "scale-1.1", "scale-1.2",
    "missing-object", "missing-target",
)


def write_predictions(
    path: str | Path,
    sample_ids: list[str] | np.ndarray,
    actions: np.ndarray,
    protocol_id: str,
    model: str,
    seed: int | np.ndarray | None = None,
    condition: str | list[str] | np.ndarray | None = None,
    notes: str | None = None,
    variant: str | None = None,
    predictor_options: dict[str, Any] | None = None,
) -> Path:
    """Write a valid predictions file atomically.

    Args:
        sample_ids: (N,) sample ids from the ground truth.
        actions: (N, H, 10) predicted chunks (meters, rot6d rows, meters); stored as float32.
        protocol_id: the bundle's ``protocol_id``.
        model: a model name for reports.
        seed: one seed for every row, (N,) seeds, or None (no seed column).
        condition: one condition for every row, (N,) conditions, or None (no column: ``"correct"``).
        variant: the prompt variant the predictions were made with (``spvtp.variant``).
        predictor_options: the predictor's constructor options (``spvtp.predictor_options``, canonical JSON).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:  # refuse here what validate would refuse as bad_text
        for key, value in ((META_MODEL, model), (META_NOTES, notes), (META_VARIANT, variant)):
            if value is not None:
                check_meta_text(key, value if key != META_VARIANT else str(value))
        if predictor_options is not None:
            check_meta_text(META_PREDICTOR_OPTIONS, canonical_json(predictor_options).decode(), predictor_options)
        if condition is not None:
            for c in {condition} if isinstance(condition, str) else {str(c) for c in condition}:
                check_text("condition", c)
    except ConfigError as exc:
        raise SubmissionError(f"[bad_text] {exc.what}", where=str(path), fix=exc.fix) from None
    acts = np.asarray(actions, dtype=np.float32)
    if acts.ndim != 3 or acts.shape[2] != ACTION_DIM or acts.shape[0] != len(sample_ids):
        raise SubmissionError(f"actions must be (N, H, 10) with N = {len(sample_ids)} ids, got {acts.shape}",
                              fix="stack predictions as an (N, 16, 10) array in the order of sample_ids")
    n, H = acts.shape[:2]
    cols: dict[str, Any] = {
        "sample_id": pa.array([str(s) for s in sample_ids], pa.string()),
        "actions": pa.FixedSizeListArray.from_arrays(pa.array(acts.reshape(-1)), H * ACTION_DIM),
    }
    if seed is not None:
        cols["seed"] = pa.array(np.broadcast_to(np.asarray(seed, dtype=np.int64), (n,)), pa.int64())
    if condition is not None:
        cond = [condition] * n if isinstance(condition, str) else [str(c) for c in condition]
        cols["condition"] = pa.array(cond, pa.string())
    meta = {META_PROTOCOL: protocol_id, META_MODEL: model, META_TOOL: __version__}
    if notes:
        meta[META_NOTES] = notes
    if variant is not None:
        meta[META_VARIANT] = str(variant)
    if predictor_options is not None:
        meta[META_PREDICTOR_OPTIONS] = canonical_json(predictor_options).decode()
    table = pa.table(cols, metadata=meta)
    with atomic_path(path, suffix=".parquet") as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def _strings_of(obj: Any) -> Iterator[str]:
    """Every string (keys included) inside a JSON value."""
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield str(k)
            yield from _strings_of(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings_of(v)


def check_meta_text(key: str, text: str, decoded: Any = None) -> None:
    """Refuse a metadata value that is too long for its key, holds a control character or (predictor options,
    notes: read as JSON) nests brackets deeper than ``io.MAX_JSON_DEPTH``.

    ``decoded``: the JSON value ``text`` encodes (predictor options), whose strings are checked too.

    Raises:
        ConfigError: what is wrong with the value (``values.check_text``).
    """
    limit = META_TEXT_LIMITS.get(key, QUOTE_LIMIT)
    check_text(key, text, max_len=limit)
    if key in (META_PREDICTOR_OPTIONS, META_NOTES) and json_depth(text, stop_above=MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
        raise ConfigError(f"{key} nests brackets more than {MAX_JSON_DEPTH} levels deep",
                          fix=f"write {key} with lists and objects nested at most {MAX_JSON_DEPTH} levels deep")
    for part in _strings_of(decoded):
        if control_characters(part):
            check_text(f"a string of {key}", part, max_len=limit)


def read_protocol_id(path: str | Path) -> str | None:
    """The ``spvtp.protocol_id`` of a predictions file (None when absent or unreadable)."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception:
        return None
    v = meta.get(META_PROTOCOL.encode())
    return v.decode() if v else None


#: the value rules of the contract: (validation code, what is wrong, how to fix it), as ``contract_masks`` keys them
CONTRACT_RULES = (
    ("non_finite", "actions contain NaN or Inf (as float32)",
     "return finite values within float32 range, and replace non-finite outputs before writing"),
    ("degenerate_rotation", "6D rotation with a near-zero or near-collinear half",
     "predict two non-parallel, non-zero 3-vectors per step (first two rows of R)"),
    ("gripper_out_of_range", f"gripper width outside [0, {GRIPPER_MAX_M}] m",
     f"predict widths in meters and clip to [0, {GRIPPER_MAX_M}]"),
)


def contract_masks(actions: np.ndarray) -> dict[str, np.ndarray]:
    """Which chunks break the value rules of the contract, per validation code.

    Values are judged as a predictions file stores them, in float32: 1e300 is Inf, and a width written as
    0.2 (float32 0.2000000030) is on the bound, not above it.

    Args:
        actions: (N, H, 10) chunks, any float dtype.

    Returns:
        ``non_finite``, ``degenerate_rotation`` and ``gripper_out_of_range``: (N,) bool masks (the last two are
        False where a chunk is not finite).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        acts32 = np.asarray(actions).astype(np.float32)
    finite = np.asarray(np.isfinite(acts32).all(axis=(1, 2)), bool)
    degenerate = np.zeros(len(acts32), bool)
    degenerate[finite] = rot6d_is_degenerate(acts32[finite][..., 3:9]).any(axis=1)
    g = acts32[..., 9]
    gripper = np.asarray(finite & ((g < 0) | (g > np.float32(GRIPPER_MAX_M))).any(axis=1), bool)
    return {"non_finite": np.asarray(~finite, bool), "degenerate_rotation": degenerate, "gripper_out_of_range": gripper}


def check_actions_batch(actions: np.ndarray, sample_ids: Sequence[str]) -> None:
    """Refuse predicted chunks that ``validate`` would refuse, naming the code and the first bad sample.

    The values are checked as a predictions file stores them (float32), so 1e300 counts as Inf.

    Args:
        actions: (B, H, 10) predicted chunks (meters, rot6d rows, meters), any float dtype.
        sample_ids: (B,) their sample ids.

    Raises:
        SubmissionError: ``non_finite``, ``degenerate_rotation`` or ``gripper_out_of_range``.
    """
    acts = np.asarray(actions)
    masks = contract_masks(acts)  # the very masks and messages validate uses
    for code, what, fix in CONTRACT_RULES:
        bad = masks[code]
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise SubmissionError(f"[{code}] {what} ({int(bad.sum())} of {len(acts)} samples of the batch)",
                                  where=str(sample_ids[first]), fix=fix)
