"""The ground-truth bundle, the predictions contract and its validation.

Scoring needs only a ground-truth bundle (``samples.parquet``, ``episodes.parquet``, ``protocol.json``) and a
predictions file: no video, no torch. See ``protocols/predictions.md``.
"""

from __future__ import annotations

import contextlib
import difflib
import hashlib
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .data.config import SampleConfig
from .errors import ConfigError, DataError, SubmissionError
from .geometry import rot6d_is_degenerate
from .io import (
    atomic_path,
    atomic_write_json,
    canonical_json,
    check_output_path,
    ensure_dir,
    output_error,
    sha256_bytes,
)
from .metrics.core import DEFAULT_THRESHOLDS
from .values import QUOTE_LIMIT, check_text, control_characters, quote

GT_FORMAT = "spvtp-gt-bundle"
GT_VERSION = 2
ACTION_DIM = 10
DEFAULT_CONDITION = "correct"
GRIPPER_MAX_M = 0.2
META_PROTOCOL = "spvtp.protocol_id"
META_MODEL = "spvtp.model"
META_NOTES = "spvtp.notes"
META_TOOL = "spvtp.tool_version"
META_VARIANT = "spvtp.variant"
META_PREDICTOR_OPTIONS = "spvtp.predictor_options"
#: the longest value each text metadata key may hold (characters); no value may hold a control character
#: (``values.control_characters``: NUL, newline, U+2028, bidi overrides ...). Refused as ``bad_text``.
META_TEXT_LIMITS = {META_PROTOCOL: 200, META_MODEL: 200, META_VARIANT: 200, META_TOOL: 200, META_NOTES: 10_000,
                    META_PREDICTOR_OPTIONS: 10_000}
STORE_ENV = "SPVTP_HOME"
REGISTRY_FILE = "gt_registry.json"

#: Prompt conditions a predictions file may name: the correct prompt and the interventions of
#: ``spvtp_bench.harness.prompts`` (kept equal to ``harness.prompts.CONDITIONS`` by a test; the contract sits
#: below the harness, so the list lives here).
KNOWN_CONDITIONS = (
    "correct", "shuffle-object", "shuffle-target", "swap",
    "jitter-0.02", "jitter-0.05", "jitter-0.10", "jitter-0.20", "scale-0.8", "scale-0.9", "scale-1.1", "scale-1.2",
    "missing-object", "missing-target",
)
#: protocol.json fields that every bundle holds (all of them are hashed; see ``bundle_sha256``)
PROTOCOL_FIELDS = ("format", "version", "horizon", "history", "stride", "image_size", "resize", "thresholds", "split",
                   "manifest_sha256", "source_sha256", "gt_sha256", "protocol_id", "n_samples", "n_episodes", "scenes")
#: protocol.json fields left out of the content hash: the hash itself, the id derived from other fields, provenance
UNHASHED_PROTOCOL_FIELDS = ("gt_sha256", "protocol_id", "created_with")
#: the parameters that enter the protocol id
PARAM_FIELDS = ("horizon", "history", "stride", "image_size", "resize", "thresholds", "split")
SAMPLE_COLUMNS = ("sample_id", "episode_key", "scene", "task", "t", "endpoint_step", "endpoint_frame", "actions")
EPISODE_COLUMNS = ("episode_key", "scene", "task", "n_steps", "frame_index", "positions_m", "rotations", "gripper_m")


# ----------------------------------------------------------------------------------------------------------
# local store: protocol id -> ground-truth folder


def store_dir() -> Path:
    """``$SPVTP_HOME`` or ``~/.local/share/spvtp-bench``: where ``gt`` registers bundles."""
    env = os.environ.get(STORE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".local" / "share" / "spvtp-bench"


def registry_path() -> Path:
    """The registry file: a JSON object mapping protocol ids to bundle folders."""
    return store_dir() / REGISTRY_FILE


def _read_registry(path: Path) -> dict[str, str]:
    """The registry's entries ({} when there is no file); a damaged file is refused, never replaced."""
    if not path.exists():
        return {}
    fix = (f"repair the JSON by hand (an object mapping protocol ids to bundle folders), or delete {path} and "
           "register each bundle again with `spvtp-bench gt`; --gt GT_DIR works meanwhile")
    try:
        reg = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SubmissionError(f"the ground-truth registry is damaged ({type(exc).__name__}: {exc})", where=str(path),
                              fix=fix) from None
    if not isinstance(reg, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in reg.items()):
        raise SubmissionError("the ground-truth registry is damaged (not an object of protocol id -> folder)",
                              where=str(path), fix=fix)
    return reg


@contextlib.contextmanager
def _registry_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive lock beside the registry, so concurrent ``gt`` runs never lose each other's entries."""
    ensure_dir(path.parent)
    try:
        fh = open(path.with_name(path.name + ".lock"), "a")
    except OSError as exc:
        raise output_error(exc, path) from None
    with fh:
        try:
            import fcntl
        except ImportError:  # no advisory locks on this OS: the atomic rename still keeps the file whole
            yield
            return
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def registered_gt(protocol_id: str) -> Path | None:
    """The folder registered for ``protocol_id``, or None (raises on a damaged registry)."""
    folder = _read_registry(registry_path()).get(protocol_id)
    return Path(folder) if folder is not None else None


def register_gt(protocol_id: str, gt_dir: str | Path, replace: bool = True) -> Path | None:
    """Remember that ``gt_dir`` holds the bundle of ``protocol_id``; every other entry is kept.

    With ``replace=False`` an entry that points at another folder which still holds a bundle is left as it
    is. Returns that other folder: the one the protocol stays registered to (``replace=False``) or the one it
    pointed at before (``replace=True``); None when there was no other live registration.
    """
    path = registry_path()
    folder = str(Path(gt_dir).expanduser().resolve())
    with _registry_lock(path):
        reg = _read_registry(path)
        previous = reg.get(protocol_id)
        if previous == folder:
            return None
        live = previous is not None and (Path(previous) / "protocol.json").is_file()
        if live and not replace:
            return Path(str(previous))
        reg[protocol_id] = folder
        atomic_write_json(path, reg)
    return Path(str(previous)) if live else None


def lookup_gt(protocol_id: str) -> Path:
    """The registered bundle of ``protocol_id``; raises with a fix when there is none."""
    path = registry_path()
    gt = _read_registry(path).get(protocol_id)
    if gt is None:
        raise SubmissionError(
            f"no ground-truth bundle is registered for protocol {_short(protocol_id[:16])}...",
            where=str(path),
            fix="pass --gt GT_DIR, or build it with `spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR`",
        )
    if not (Path(gt) / "protocol.json").is_file():
        raise SubmissionError(f"registered bundle folder {gt} is gone", where=str(path),
                              fix="rebuild it with `spvtp-bench gt` or pass --gt GT_DIR")
    return Path(gt)


# ----------------------------------------------------------------------------------------------------------
# ground-truth bundle


@dataclass(frozen=True)
class GroundTruth:
    """A loaded ground-truth bundle.

    Attributes:
        protocol: the content of ``protocol.json``.
        sample_ids: (N,) sample ids in bundle order.
        episode_keys, scenes: (N,) per-sample episode key and scene.
        t, endpoint_step: (N,) current and endpoint strided steps.
        actions: (N, H, 10) float32 target chunks.
        episodes: per validation episode, dict with ``frame_index`` (M,), ``positions`` (M, 3),
            ``rotations`` (M, 3, 3), ``gripper_m`` (M,), ``scene``, ``task``.
    """

    directory: Path
    protocol: dict[str, Any]
    sample_ids: np.ndarray
    episode_keys: np.ndarray
    scenes: np.ndarray
    t: np.ndarray
    endpoint_step: np.ndarray
    actions: np.ndarray
    episodes: dict[str, dict[str, Any]] = field(repr=False)

    @property
    def protocol_id(self) -> str:
        return str(self.protocol["protocol_id"])

    @property
    def horizon(self) -> int:
        return int(self.protocol["horizon"])

    def index_of(self) -> dict[str, int]:
        return {s: i for i, s in enumerate(self.sample_ids.tolist())}


class _Digest:
    """sha256 over named, length-prefixed parts, so no two different contents share a byte stream."""

    def __init__(self) -> None:
        self._h = hashlib.sha256()

    def add(self, name: str, data: bytes) -> None:
        self._h.update(name.encode() + b"\0" + len(data).to_bytes(8, "little") + data)

    def hexdigest(self) -> str:
        return self._h.hexdigest()


def _column_bytes(col: Any) -> bytes:
    """Canonical bytes of a parquet column: strings as canonical JSON, integers as <i8, floats as <f8 or
    <f4 (targets), lists as their lengths then their flattened values."""
    import pyarrow as pa

    col = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    t = col.type
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        return canonical_json(col.to_pylist())
    if pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t):
        lengths = np.asarray(col.value_lengths().to_numpy(zero_copy_only=False), dtype="<i8").tobytes()
        return lengths + _column_bytes(col.flatten())
    values = col.to_numpy(zero_copy_only=False)
    if pa.types.is_integer(t):
        return np.ascontiguousarray(values, dtype="<i8").tobytes()
    dtype = "<f4" if pa.types.is_float32(t) else "<f8"
    return np.ascontiguousarray(values, dtype=dtype).tobytes()


def bundle_sha256(protocol: dict[str, Any], samples: Any, episodes: Any) -> str:
    """Content hash of a bundle: every protocol.json field but ``UNHASHED_PROTOCOL_FIELDS`` and every column
    of ``samples.parquet`` and ``episodes.parquet`` that the scorer, the bootstrap or an analysis reads.

    Args:
        protocol: the protocol.json content.
        samples, episodes: the two tables (``pyarrow.Table``), with ``SAMPLE_COLUMNS`` / ``EPISODE_COLUMNS``.
    """
    d = _Digest()
    d.add("protocol", canonical_json({k: v for k, v in protocol.items() if k not in UNHASHED_PROTOCOL_FIELDS}))
    for name in SAMPLE_COLUMNS:
        d.add(f"samples.{name}", _column_bytes(samples.column(name)))
    for name in EPISODE_COLUMNS:
        d.add(f"episodes.{name}", _column_bytes(episodes.column(name)))
    return d.hexdigest()


def source_sha256(episodes: Sequence[Any]) -> str:
    """sha256 over the validation episodes' source data, exactly as stored: per episode (sorted by key) the
    key, the bytes of ``valid_indices`` (<i8), ``pose_interp`` and ``gripper_widths`` (<f8), and the
    first-frame prompt boxes. No computed value enters, so every machine gets the same hash."""
    d = _Digest()
    for ep in sorted(episodes, key=lambda e: str(e.key)):
        a = ep.annotation
        d.add("key", str(ep.key).encode())
        d.add("valid_indices", np.ascontiguousarray(ep.valid_indices, dtype="<i8").tobytes())
        d.add("pose_interp", np.ascontiguousarray(ep.poses, dtype="<f8").tobytes())
        d.add("gripper_widths", np.ascontiguousarray(ep.gripper_widths_m, dtype="<f8").tobytes())
        d.add("prompts", canonical_json({"object_box_px": [float(v) for v in a.object_box_px],
                                         "target_box_px": [float(v) for v in a.target_box_px],
                                         "image_size": [int(a.image_width), int(a.image_height)]}))
    return d.hexdigest()


def make_protocol_id(manifest_sha256: str, source_sha: str, params: dict[str, Any]) -> str:
    """sha256 over the manifest hash, the source-data hash and the protocol parameters.

    Only exact inputs enter (bytes as stored, integers, the parameters), never a computed target, so the
    id does not depend on the CPU, the BLAS or the numpy version that builds the bundle.
    """
    return sha256_bytes(canonical_json({"manifest_sha256": manifest_sha256, "source_sha256": source_sha,
                                        "params": params}))


def _missing_validation_episodes(ds: Any) -> None:
    wanted = ds.manifest.keys("val") if ds.manifest else []
    have = {str(e.key) for e in ds.episodes}
    missing = [k for k in wanted if k not in have]
    if missing:
        reasons = [p.line() for p in ds.index.problems if p.key in missing]
        raise DataError(
            f"{len(missing)} validation episode(s) are unusable, first {missing[0]}"
            + (f": {reasons[0]}" if reasons else ""),
            where=str(ds.root),
            fix="run `spvtp-bench check DATA_ROOT` and repair the data, or rebuild the manifest",
        )


def protocol_params(ds: Any) -> dict[str, Any]:
    """The protocol parameters of a validation ``EgoSPTDataset`` (the ``PARAM_FIELDS`` of protocol.json)."""
    cfg = ds.config
    return {"horizon": cfg.horizon, "history": cfg.history, "stride": cfg.stride, "image_size": cfg.image_size,
            "resize": cfg.resize, "thresholds": DEFAULT_THRESHOLDS.to_dict(),
            "split": ds.manifest.params if ds.manifest else {}}


def dataset_protocol_id(ds: Any) -> str:
    """The protocol id of a validation ``EgoSPTDataset``, without computing any target."""
    _missing_validation_episodes(ds)
    return make_protocol_id(ds.manifest.sha256 if ds.manifest else "", source_sha256(ds.episodes), protocol_params(ds))


def _tables(c: dict[str, Any], protocol_id: str, H: int) -> tuple[Any, Any]:
    import pyarrow as pa

    episodes = c["episodes"]
    samples = pa.table({
        "sample_id": pa.array(c["ids"], pa.string()), "episode_key": pa.array(c["episode_keys"], pa.string()),
        "scene": pa.array(c["scenes"], pa.string()), "task": pa.array(c["tasks"], pa.string()),
        "t": pa.array(c["t"], pa.int32()), "endpoint_step": pa.array(c["endpoint_step"], pa.int32()),
        "endpoint_frame": pa.array(c["endpoint_frame"], pa.int64()),
        "actions": pa.FixedSizeListArray.from_arrays(pa.array(c["actions"].reshape(-1)), H * ACTION_DIM),
    }, metadata={META_PROTOCOL: protocol_id})
    ek = sorted(episodes)

    def lst(name: str) -> Any:
        return pa.array([np.asarray(episodes[k][name], dtype=np.float64).reshape(-1) for k in ek], pa.list_(pa.float64()))

    eps = pa.table({
        "episode_key": pa.array(ek, pa.string()), "scene": pa.array([episodes[k]["scene"] for k in ek], pa.string()),
        "task": pa.array([episodes[k]["task"] for k in ek], pa.string()),
        "n_steps": pa.array([len(episodes[k]["frame_index"]) for k in ek], pa.int32()),
        "frame_index": pa.array([episodes[k]["frame_index"] for k in ek], pa.list_(pa.int64())),
        "positions_m": lst("positions"), "rotations": lst("rotations"), "gripper_m": lst("gripper_m"),
    }, metadata={META_PROTOCOL: protocol_id})
    return samples, eps


def gt_content(ds: Any) -> dict[str, Any]:
    """Ground-truth arrays, tables and ``protocol.json`` content of a validation ``EgoSPTDataset``.

    Used by ``build_gt``; the harness needs only the protocol id (``dataset_protocol_id``).
    """
    cfg = ds.config
    _missing_validation_episodes(ds)
    ids, ekeys, scenes, tasks, ts, ends, end_frames, acts = [], [], [], [], [], [], [], []
    episodes: dict[str, dict[str, Any]] = {}
    for i, ep in enumerate(ds.episodes):
        t, fut, _ = ds.actions(i)
        key = str(ep.key)
        ids += [f"{key}@{int(x)}" for x in t]
        ekeys += [key] * len(t)
        scenes += [ep.key.scene] * len(t)
        tasks += [ep.key.task] * len(t)
        ts += t.tolist()
        ends += (t + cfg.horizon).tolist()
        end_frames += ep.strided_frames[t + cfg.horizon].tolist()
        acts.append(fut)
        P = ep.strided_poses
        episodes[key] = {"scene": ep.key.scene, "task": ep.key.task, "frame_index": ep.strided_frames.astype(np.int64),
                         "positions": P[:, :3, 3], "rotations": P[:, :3, :3], "gripper_m": ep.strided_gripper_m}
    actions = (np.concatenate(acts) if acts else np.zeros((0, cfg.horizon, ACTION_DIM))).astype(np.float32)
    params = protocol_params(ds)
    manifest_sha = ds.manifest.sha256 if ds.manifest else ""
    source_sha = source_sha256(ds.episodes)
    protocol_id = make_protocol_id(manifest_sha, source_sha, params)
    c = {"ids": ids, "episode_keys": ekeys, "scenes": scenes, "tasks": tasks, "t": ts, "endpoint_step": ends,
         "endpoint_frame": end_frames, "actions": actions, "episodes": episodes}
    samples, eps = _tables(c, protocol_id, cfg.horizon)
    protocol = {
        "format": GT_FORMAT, "version": GT_VERSION, **params, "manifest_sha256": manifest_sha,
        "source_sha256": source_sha, "protocol_id": protocol_id, "n_samples": len(ids),
        "n_episodes": len(episodes), "scenes": sorted(set(scenes)), "created_with": f"spvtp-bench {__version__}",
    }
    protocol["gt_sha256"] = bundle_sha256(protocol, samples, eps)
    return {"protocol": protocol, **c, "samples_table": samples, "episodes_table": eps}


def build_gt(root: str | Path, manifest: Any, out: str | Path, cfg: SampleConfig | None = None,
             register: bool = True) -> dict[str, Any]:
    """Write the ground-truth bundle of the manifest's validation split; returns ``protocol.json``.

    ``register`` points the local registry's entry for this protocol at ``out`` (``register_gt``).
    """
    from .data.dataset import EgoSPTDataset

    check_output_path(out, folder=True)  # an unwritable folder fails before the work
    return write_gt(EgoSPTDataset(root, manifest=manifest, split="val", config=cfg or SampleConfig(), frames=False),
                    out, register)


def write_gt(ds: Any, out: str | Path, register: bool = True) -> dict[str, Any]:
    """Write the bundle of a validation-split dataset (read from a data root, or simulated without video by
    ``synth.simulated_index``); returns ``protocol.json``."""
    import pyarrow.parquet as pq

    check_output_path(out, folder=True)
    c = gt_content(ds)
    out = ensure_dir(out)
    protocol = c["protocol"]
    for table, name in ((c["samples_table"], "samples.parquet"), (c["episodes_table"], "episodes.parquet")):
        with atomic_path(out / name, suffix=".parquet") as tmp:
            pq.write_table(table, tmp)
    atomic_write_json(out / "protocol.json", protocol)
    if register:
        register_gt(str(protocol["protocol_id"]), out)
    return protocol


def _bundle_error(what: str, d: Path) -> SubmissionError:
    return SubmissionError(what, where=str(d), fix="rebuild the bundle with `spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR`")


def load_gt(gt_dir: str | Path, verify: bool = True) -> GroundTruth:
    """Load a bundle; ``verify`` recomputes the content hash and the protocol id from what was read."""
    import pyarrow.parquet as pq

    d = Path(gt_dir).expanduser()
    for name in ("protocol.json", "samples.parquet", "episodes.parquet"):
        if not (d / name).is_file():
            raise SubmissionError(f"ground-truth bundle lacks {name}", where=str(d),
                                  fix="build it with `spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR`")
    try:
        protocol = json.loads((d / "protocol.json").read_text(encoding="utf-8"))
        s = pq.read_table(d / "samples.parquet")
        e = pq.read_table(d / "episodes.parquet")
    except Exception as exc:
        raise SubmissionError(f"ground-truth bundle cannot be read ({type(exc).__name__}: {exc})", where=str(d),
                              fix="rebuild it with `spvtp-bench gt`") from None
    if not isinstance(protocol, dict) or protocol.get("format") != GT_FORMAT:
        raise SubmissionError("protocol.json is not a spvtp ground-truth bundle", where=str(d / "protocol.json"),
                              fix="point --gt at the folder written by `spvtp-bench gt`")
    if protocol.get("version") != GT_VERSION:
        raise _bundle_error(f"bundle format version {protocol.get('version')!r}; this spvtp-bench reads version "
                            f"{GT_VERSION}", d)
    lacking = [k for k in PROTOCOL_FIELDS if k not in protocol]
    if lacking:
        raise _bundle_error(f"protocol.json lacks {', '.join(map(repr, lacking))}", d / "protocol.json")
    for table, cols, name in ((s, SAMPLE_COLUMNS, "samples.parquet"), (e, EPISODE_COLUMNS, "episodes.parquet")):
        absent = [c for c in cols if c not in table.column_names]
        if absent:
            raise _bundle_error(f"{name} lacks the column(s) {', '.join(absent)}", d / name)
    if verify:
        sha = bundle_sha256(protocol, s, e)
        params = {k: protocol[k] for k in PARAM_FIELDS}
        pid = make_protocol_id(protocol["manifest_sha256"], protocol["source_sha256"], params)
        if sha != protocol["gt_sha256"] or pid != protocol["protocol_id"]:
            raise _bundle_error("ground-truth content does not match protocol.json (edited or damaged bundle)", d)
    try:
        H = int(protocol["horizon"])
        col = s.column("actions").combine_chunks()
        if getattr(col.type, "list_size", None) != H * ACTION_DIM:
            raise ValueError("horizon differs")
        actions = col.flatten().to_numpy(zero_copy_only=False).reshape(-1, H, ACTION_DIM)
        episodes = {}
        for row in e.to_pylist():
            m = row["n_steps"]
            episodes[row["episode_key"]] = {
                "scene": row["scene"], "task": row["task"], "frame_index": np.asarray(row["frame_index"], np.int64),
                "positions": np.asarray(row["positions_m"], np.float64).reshape(m, 3),
                "rotations": np.asarray(row["rotations"], np.float64).reshape(m, 3, 3),
                "gripper_m": np.asarray(row["gripper_m"], np.float64),
            }
        gt = GroundTruth(
            directory=d, protocol=protocol, sample_ids=np.asarray(s.column("sample_id").to_pylist(), dtype=object),
            episode_keys=np.asarray(s.column("episode_key").to_pylist(), dtype=object),
            scenes=np.asarray(s.column("scene").to_pylist(), dtype=object),
            t=s.column("t").to_numpy(), endpoint_step=s.column("endpoint_step").to_numpy(), actions=actions,
            episodes=episodes,
        )
    except (ValueError, TypeError, KeyError) as exc:
        raise _bundle_error(f"ground-truth content does not match protocol.json ({exc})", d) from None
    if len(gt.sample_ids) != protocol["n_samples"] or len(episodes) != protocol["n_episodes"]:
        raise _bundle_error("ground-truth content does not match protocol.json (row counts differ)", d)
    return gt


# ----------------------------------------------------------------------------------------------------------
# predictions contract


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
                _check_meta_text(key, value if key != META_VARIANT else str(value))
        if predictor_options is not None:
            _check_meta_text(META_PREDICTOR_OPTIONS, canonical_json(predictor_options).decode(), predictor_options)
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


@dataclass
class Issue:
    """One validation finding with a stable code."""

    code: str
    message: str
    fix: str
    file: str
    count: int = 0
    examples: list[str] = field(default_factory=list)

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

    from .data.layout import load_schema

    return jsonschema.Draft202012Validator(load_schema("predictions-metadata.schema.json"))


def _factorize(values: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Integer codes and sorted unique names of a string array."""
    names, codes = np.unique(values.astype(str), return_inverse=True)
    return codes, [str(n) for n in names]


def _examples(ids: np.ndarray | list[str], k: int = 5) -> list[str]:
    return [_short(x) for x in list(ids)[:k]]


def _short(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``value`` as message text: as it is when short and printable, else ``values.quote`` (repr, cut to
    ``limit`` characters), so no message repeats a long or multi-line value."""
    text = str(value)
    if len(text) <= limit and not control_characters(text):
        return text
    return quote(text, limit)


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


def _check_meta_text(key: str, text: str, decoded: Any = None) -> None:
    """Refuse a metadata value that is too long for its key or holds a control character.

    ``decoded``: the JSON value ``text`` encodes (predictor options), whose strings are checked too.

    Raises:
        ConfigError: what is wrong with the value (``values.check_text``).
    """
    limit = META_TEXT_LIMITS.get(key, QUOTE_LIMIT)
    check_text(key, text, max_len=limit)
    for part in _strings_of(decoded):
        if control_characters(part):
            check_text(f"a string of {key}", part, max_len=limit)


def _text_issue(meta: dict[str, str], f: str) -> tuple[str, Issue] | None:
    """``bad_text``: the first spvtp text metadata value that is too long or holds a control character, and its
    key."""
    for key in META_TEXT_LIMITS:
        if key not in meta:
            continue
        decoded = None
        if key == META_PREDICTOR_OPTIONS:
            with contextlib.suppress(ValueError):
                decoded = json.loads(meta[key])
        try:
            _check_meta_text(key, meta[key], decoded)
        except ConfigError as exc:
            return key, Issue("bad_text", f"schema metadata: {exc.what}",
                              f"write {key} as one line of at most {META_TEXT_LIMITS[key]:,} printable characters",
                              f)
    return None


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
            per_file = "; ".join(f"{_short(Path(f).name)}: {'(not recorded)' if v is None else _short(v, 80)}"
                                 for f, v in list(values.items())[:4])
            shown = ", ".join(_short(v, 80) for v in distinct[:4]) + (f" and {len(distinct) - 4} more" if len(distinct) > 4 else "")
            issues.append(Issue(code, f"files name different {what}: {shown} ({per_file})", fix, files_meta[0][0]))
    return issues


def validate_predictions(paths: Sequence[str | Path], gt: GroundTruth, allow_partial: bool = False) -> ValidationReport:
    """Check predictions files against the contract and the ground truth; the same code path as scoring."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    issues: list[Issue] = []
    H = gt.horizon
    width = H * ACTION_DIM
    index = gt.index_of()
    collected: dict[tuple[str, int | None], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    files_meta: list[tuple[str, dict[str, str]]] = []
    n_rows = 0
    for pos, path in enumerate(paths):
        f = str(path)
        try:
            table = pq.read_table(path)
        except Exception as exc:
            issues.append(Issue("not_parquet", f"cannot be read as parquet ({type(exc).__name__}: {_short(exc)})",
                                "write the file with spvtp_bench.submission.write_predictions", f))
            continue
        meta = {k.decode(errors="replace"): v.decode(errors="replace") for k, v in (table.schema.metadata or {}).items()}
        text_issue = _text_issue(meta, f)
        if text_issue is not None:
            issues.append(text_issue[1])
        pid = meta.get(META_PROTOCOL)
        if pid is None:
            issues.append(Issue("protocol_mismatch", f"schema metadata lacks {META_PROTOCOL}",
                                f"set {META_PROTOCOL} to the bundle's protocol_id ({gt.protocol_id[:16]}...)", f))
        elif pid != gt.protocol_id:
            issues.append(Issue("protocol_mismatch", f"protocol id {_short(pid[:16])}... is not the ground truth's {gt.protocol_id[:16]}...",
                                "predict on the samples of this protocol, or score against the matching --gt", f))
        # a value already refused as bad_text is not reported again by the schema (its maxLength)
        meta_errors = [e for e in _metadata_validator().iter_errors(meta) if META_PROTOCOL not in str(e.message)
                       and not (text_issue is not None and list(e.path)[:1] == [text_issue[0]])]
        if meta_errors:
            issues.append(Issue("missing_metadata", f"schema metadata: {_short(meta_errors[0].message, 2 * QUOTE_LIMIT)}",
                                f"set {META_MODEL} to your model's name (see predictions-metadata.schema.json)", f))
        if META_PREDICTOR_OPTIONS in meta:
            try:
                opts = json.loads(meta[META_PREDICTOR_OPTIONS])
            except ValueError:
                opts = None
            if isinstance(opts, dict):
                meta[META_PREDICTOR_OPTIONS] = canonical_json(opts).decode()  # compared as canonical JSON
            elif not meta_errors:  # the schema's own message is enough when it already objected
                issues.append(Issue("missing_metadata", f"{META_PREDICTOR_OPTIONS} is not a JSON object",
                                    f"write {META_PREDICTOR_OPTIONS} as a JSON object of the predictor's options, "
                                    "or leave it out", f))
        files_meta.append((f, meta))
        names = set(table.column_names)
        missing = [c for c in ("sample_id", "actions") if c not in names]
        if missing:
            issues.append(Issue("missing_column", f"missing column(s) {', '.join(missing)}",
                                "columns are sample_id (string), actions (list of 160 float32), optional seed, condition", f))
            continue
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
            issues.append(Issue("wrong_type", "; ".join(bad), "see protocols/predictions.md for the column types", f))
            continue
        n_rows += table.num_rows
        sids = np.asarray(table.column("sample_id").to_pylist(), dtype=object)
        act_col = table.column("actions").combine_chunks()
        nulls = np.asarray([s is None for s in sids], bool) | np.asarray(act_col.is_null().to_numpy(zero_copy_only=False), bool)
        if nulls.any():
            issues.append(Issue("wrong_type", "null sample_id or actions", "drop or fill the null rows", f,
                                int(nulls.sum()), _examples(np.flatnonzero(nulls).astype(str))))
            continue
        if pa.types.is_fixed_size_list(act_t):
            lengths = np.full(len(sids), act_t.list_size)
        else:
            lengths = np.asarray(act_col.value_lengths().to_numpy(zero_copy_only=False))
        wrong = lengths != width
        if wrong.any():
            issues.append(Issue("wrong_length", f"actions must hold H x 10 = {width} values per row",
                                f"flatten each (16, 10) chunk row-major into {width} values", f, int(wrong.sum()),
                                _examples(sids[wrong])))
            continue
        values = act_col.flatten()
        if values.null_count:  # nulls inside rows: missing values, not NaN
            row_has_null = np.asarray(values.is_null().to_numpy(zero_copy_only=False), bool).reshape(-1, width).any(axis=1)
            issues.append(Issue("wrong_type", "null values inside actions rows (missing values, not NaN)",
                                "write all 160 values of every row", f, int(row_has_null.sum()),
                                _examples(sids[row_has_null])))
            continue
        with np.errstate(over="ignore"):
            acts = values.to_numpy(zero_copy_only=False).astype(np.float32).astype(np.float64).reshape(-1, H, ACTION_DIM)
        if "seed" in names and table.column("seed").null_count:
            issues.append(Issue("wrong_type", "null seed values", "give every row a seed or drop the column", f))
            continue
        conds_list = table.column("condition").to_pylist() if "condition" in names else [DEFAULT_CONDITION] * len(sids)
        cond_issue = _condition_issue(conds_list, sids, f)
        if cond_issue is not None:
            issues.append(cond_issue)
            continue
        conds = np.asarray(conds_list, dtype=object)
        masks = contract_masks(acts)
        for code, what, fix in CONTRACT_RULES:
            m = masks[code]
            if m.any():
                issues.append(Issue(code, what, fix, f, int(m.sum()), _examples(sids[m])))
        has_seed = "seed" in names
        seed_vals = table.column("seed").to_numpy(zero_copy_only=False).astype(np.int64) if has_seed else np.zeros(len(sids), np.int64)
        cond_codes, cond_names = _factorize(conds)
        for ci, cname in enumerate(cond_names):
            in_cond = cond_codes == ci
            for sv in np.unique(seed_vals[in_cond]):
                sel = in_cond & (seed_vals == sv)
                key = (str(cname), int(sv) if has_seed else None)
                collected.setdefault(key, []).append((sids[sel], acts[sel], np.full(int(sel.sum()), pos, np.int64)))

    clash = _metadata_clash(files_meta)
    if clash:  # the grouping below would only report consequences of the clash (duplicate ids)
        return ValidationReport(clash + issues, None, {})
    if not issues and n_rows == 0:
        issues.append(Issue("no_rows", "the predictions hold no rows", "write one row per ground-truth sample",
                            str(paths[0]) if paths else "-"))
    groups: dict[tuple[str, int | None], tuple[np.ndarray, np.ndarray]] = {}
    coverage: dict[str, dict[str, Any]] = {}
    notes: list[str] = []
    for key, parts in sorted(collected.items(), key=lambda kv: str(kv[0])):
        sids = np.concatenate([p[0] for p in parts])
        acts = np.concatenate([p[1] for p in parts])
        file_pos = np.concatenate([p[2] for p in parts])
        label = f"condition={key[0]}, seed={key[1]}"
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
        groups[key] = (rows[keep], acts[first][keep])
        n_total = len(covered)
        coverage[label] = {"n_scored": int(keep.sum()), "n_total": n_total,
                           "fraction": float(keep.sum() / n_total) if n_total else 0.0}
    preds = None
    if not issues:
        meta0 = files_meta[0][1] if files_meta else {}
        opts = meta0.get(META_PREDICTOR_OPTIONS)
        preds = Predictions(meta0.get(META_MODEL, "unknown"), gt.protocol_id, groups, [str(p) for p in paths],
                            variant=meta0.get(META_VARIANT), predictor_options=json.loads(opts) if opts else None,
                            notes=notes)
    return ValidationReport(issues, preds, coverage, notes)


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
        drop = f"drop {_short(Path(fb).name)} or {_short(Path(fa).name)} (keep the one you mean to score)"
        # the message ends with "within <label>", as the leaderboard's fix-writer reads it
        return [Issue("duplicate_ids", f"sample ids predicted twice with different values, in {_short(fa)} and "
                      f"{_short(fb)}, within {label}", f"each (condition, seed) is one result: {drop}", fb,
                      len(bad_ids), _examples(uniq[bad_ids]))], []
    pairs, n_rows = np.unique(np.stack([file_pos[first[inverse[repeat]]], file_pos[repeat]], axis=1), axis=0,
                              return_counts=True)
    notes = [f"{_short(names[int(b)])} repeats {int(n)} rows of {_short(names[int(a)])} with identical values "
             f"({label}): counted once" for (a, b), n in zip(pairs, n_rows)]
    return [], notes


# ----------------------------------------------------------------------------------------------------------
# the contract checks of one batch: the runner and conformance refuse what validate refuses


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
