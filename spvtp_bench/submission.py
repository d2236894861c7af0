"""The ground-truth bundle, the predictions contract and its validation.

Scoring needs only a ground-truth bundle (``samples.parquet``, ``episodes.parquet``, ``protocol.json``) and a
predictions file: no video, no torch. See ``protocols/predictions.md``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .data.config import SampleConfig
from .errors import DataError, SubmissionError
from .geometry import rot6d_is_degenerate
from .io import atomic_path, atomic_write_json, canonical_json, sha256_bytes
from .metrics.core import DEFAULT_THRESHOLDS

GT_FORMAT = "spvtp-gt-bundle"
GT_VERSION = 1
ACTION_DIM = 10
DEFAULT_CONDITION = "correct"
GRIPPER_MAX_M = 0.2
META_PROTOCOL = "spvtp.protocol_id"
META_MODEL = "spvtp.model"
META_NOTES = "spvtp.notes"
META_TOOL = "spvtp.tool_version"
STORE_ENV = "SPVTP_HOME"


# ----------------------------------------------------------------------------------------------------------
# local store: protocol id -> ground-truth folder


def store_dir() -> Path:
    """``$SPVTP_HOME`` or ``~/.local/share/spvtp-bench``: where ``gt`` registers bundles."""
    env = os.environ.get(STORE_ENV)
    return Path(env) if env else Path.home() / ".local" / "share" / "spvtp-bench"


def register_gt(protocol_id: str, gt_dir: Path) -> None:
    """Remember that ``gt_dir`` holds the bundle of ``protocol_id``."""
    path = store_dir() / "gt_registry.json"
    try:
        reg = json.loads(path.read_text())
    except (OSError, ValueError):
        reg = {}
    reg[protocol_id] = str(Path(gt_dir).resolve())
    atomic_write_json(path, reg)


def lookup_gt(protocol_id: str) -> Path:
    """The registered bundle of ``protocol_id``; raises with a fix when there is none."""
    path = store_dir() / "gt_registry.json"
    try:
        reg = json.loads(path.read_text())
    except (OSError, ValueError):
        reg = {}
    if protocol_id not in reg:
        raise SubmissionError(
            f"no ground-truth bundle is registered for protocol {protocol_id[:16]}...",
            where=str(path),
            fix="pass --gt GT_DIR, or build it with `spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR`",
        )
    gt = Path(reg[protocol_id])
    if not (gt / "protocol.json").is_file():
        raise SubmissionError(f"registered bundle folder {gt} is gone", where=str(path),
                              fix="rebuild it with `spvtp-bench gt` or pass --gt GT_DIR")
    return gt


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


def _gt_hash(sample_ids: list[str], actions: np.ndarray, episodes: dict[str, dict[str, Any]]) -> str:
    parts = [canonical_json(sample_ids), np.ascontiguousarray(actions, dtype="<f4").tobytes()]
    for key in sorted(episodes):
        e = episodes[key]
        parts.append(key.encode())
        for name in ("frame_index", "positions", "rotations", "gripper_m"):
            parts.append(np.ascontiguousarray(e[name], dtype="<f8").tobytes())
    return sha256_bytes(b"".join(parts))


def make_protocol_id(manifest_sha256: str, gt_sha256: str, params: dict[str, Any]) -> str:
    """sha256 over the manifest hash, the ground-truth content hash and the protocol parameters."""
    return sha256_bytes(canonical_json({"manifest_sha256": manifest_sha256, "gt_sha256": gt_sha256, "params": params}))


def gt_content(ds: Any) -> dict[str, Any]:
    """Ground-truth arrays and ``protocol.json`` content of a validation ``EgoSPTDataset``.

    Used by ``build_gt`` and by the harness, which stamps predictions with the same protocol id without
    writing a bundle.
    """
    cfg = ds.config
    root = ds.root
    wanted = ds.manifest.keys("val") if ds.manifest else []
    have = {str(e.key) for e in ds.episodes}
    missing = [k for k in wanted if k not in have]
    if missing:
        reasons = [p.line() for p in ds.index.problems if p.key in missing]
        raise DataError(
            f"{len(missing)} validation episode(s) are unusable, first {missing[0]}"
            + (f": {reasons[0]}" if reasons else ""),
            where=str(root),
            fix="run `spvtp-bench check DATA_ROOT` and repair the data, or rebuild the manifest",
        )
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
    actions = np.concatenate(acts).astype(np.float32)
    gt_sha = _gt_hash(ids, actions, episodes)
    params = {"horizon": cfg.horizon, "history": cfg.history, "stride": cfg.stride, "image_size": cfg.image_size,
              "resize": cfg.resize, "thresholds": DEFAULT_THRESHOLDS.to_dict(), "split": ds.manifest.params if ds.manifest else {}}
    manifest_sha = ds.manifest.sha256 if ds.manifest else ""
    protocol = {
        "format": GT_FORMAT, "version": GT_VERSION, **params, "manifest_sha256": manifest_sha, "gt_sha256": gt_sha,
        "protocol_id": make_protocol_id(manifest_sha, gt_sha, params), "n_samples": len(ids),
        "n_episodes": len(episodes), "scenes": sorted(set(scenes)), "created_with": f"spvtp-bench {__version__}",
    }
    return {"protocol": protocol, "ids": ids, "episode_keys": ekeys, "scenes": scenes, "tasks": tasks, "t": ts,
            "endpoint_step": ends, "endpoint_frame": end_frames, "actions": actions, "episodes": episodes}


def build_gt(root: str | Path, manifest: Any, out: str | Path, cfg: SampleConfig | None = None,
             register: bool = True) -> dict[str, Any]:
    """Write the ground-truth bundle of the manifest's validation split; returns ``protocol.json``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .data.dataset import EgoSPTDataset

    cfg = cfg or SampleConfig()
    c = gt_content(EgoSPTDataset(root, manifest=manifest, split="val", config=cfg, frames=False))
    protocol, ids, ekeys, scenes, tasks = c["protocol"], c["ids"], c["episode_keys"], c["scenes"], c["tasks"]
    ts, ends, end_frames, actions, episodes = c["t"], c["endpoint_step"], c["endpoint_frame"], c["actions"], c["episodes"]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    H = cfg.horizon
    samples = pa.table({
        "sample_id": pa.array(ids, pa.string()), "episode_key": pa.array(ekeys, pa.string()),
        "scene": pa.array(scenes, pa.string()), "task": pa.array(tasks, pa.string()),
        "t": pa.array(ts, pa.int32()), "endpoint_step": pa.array(ends, pa.int32()),
        "endpoint_frame": pa.array(end_frames, pa.int64()),
        "actions": pa.FixedSizeListArray.from_arrays(pa.array(actions.reshape(-1)), H * ACTION_DIM),
    }, metadata={META_PROTOCOL: protocol["protocol_id"]})
    ek = sorted(episodes)

    def lst(name: str, width: int, dtype: Any) -> Any:
        return pa.array([np.asarray(episodes[k][name], dtype=np.float64).reshape(-1).tolist() for k in ek], pa.list_(dtype))

    eps = pa.table({
        "episode_key": pa.array(ek, pa.string()), "scene": pa.array([episodes[k]["scene"] for k in ek], pa.string()),
        "task": pa.array([episodes[k]["task"] for k in ek], pa.string()),
        "n_steps": pa.array([len(episodes[k]["frame_index"]) for k in ek], pa.int32()),
        "frame_index": pa.array([episodes[k]["frame_index"].tolist() for k in ek], pa.list_(pa.int64())),
        "positions_m": lst("positions", 3, pa.float64()), "rotations": lst("rotations", 9, pa.float64()),
        "gripper_m": lst("gripper_m", 1, pa.float64()),
    }, metadata={META_PROTOCOL: protocol["protocol_id"]})
    for table, name in ((samples, "samples.parquet"), (eps, "episodes.parquet")):
        with atomic_path(out / name, suffix=".parquet") as tmp:
            pq.write_table(table, tmp)
    atomic_write_json(out / "protocol.json", protocol)
    if register:
        register_gt(str(protocol["protocol_id"]), out)
    return protocol


def load_gt(gt_dir: str | Path, verify: bool = True) -> GroundTruth:
    """Load a bundle; ``verify`` recomputes the content hash and the protocol id."""
    import pyarrow.parquet as pq

    d = Path(gt_dir)
    for name in ("protocol.json", "samples.parquet", "episodes.parquet"):
        if not (d / name).is_file():
            raise SubmissionError(f"ground-truth bundle lacks {name}", where=str(d),
                                  fix="build it with `spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR`")
    try:
        protocol = json.loads((d / "protocol.json").read_text())
        s = pq.read_table(d / "samples.parquet")
        e = pq.read_table(d / "episodes.parquet")
    except Exception as exc:
        raise SubmissionError(f"ground-truth bundle cannot be read ({type(exc).__name__}: {exc})", where=str(d),
                              fix="rebuild it with `spvtp-bench gt`") from None
    if not isinstance(protocol, dict) or protocol.get("format") != GT_FORMAT:
        raise SubmissionError("protocol.json is not a spvtp ground-truth bundle", where=str(d / "protocol.json"),
                              fix="point --gt at the folder written by `spvtp-bench gt`")
    s = pq.read_table(d / "samples.parquet")
    e = pq.read_table(d / "episodes.parquet")
    H = int(protocol["horizon"])
    col = s.column("actions").combine_chunks()
    if getattr(col.type, "list_size", None) != H * ACTION_DIM:
        raise SubmissionError("ground-truth content does not match protocol.json (horizon differs)", where=str(d),
                              fix="rebuild the bundle with `spvtp-bench gt`")
    actions = col.flatten().to_numpy().reshape(-1, H, ACTION_DIM)
    episodes = {}
    for row in e.to_pylist():
        m = row["n_steps"]
        episodes[row["episode_key"]] = {
            "scene": row["scene"], "task": row["task"], "frame_index": np.asarray(row["frame_index"], np.int64),
            "positions": np.asarray(row["positions_m"]).reshape(m, 3), "rotations": np.asarray(row["rotations"]).reshape(m, 3, 3),
            "gripper_m": np.asarray(row["gripper_m"]),
        }
    sample_ids = np.asarray(s.column("sample_id").to_pylist(), dtype=object)
    gt = GroundTruth(
        directory=d, protocol=protocol, sample_ids=sample_ids,
        episode_keys=np.asarray(s.column("episode_key").to_pylist(), dtype=object),
        scenes=np.asarray(s.column("scene").to_pylist(), dtype=object),
        t=s.column("t").to_numpy(), endpoint_step=s.column("endpoint_step").to_numpy(), actions=actions,
        episodes=episodes,
    )
    if verify:
        sha = _gt_hash(sample_ids.tolist(), actions, episodes)
        params = {k: protocol[k] for k in ("horizon", "history", "stride", "image_size", "resize", "thresholds", "split")}
        if sha != protocol["gt_sha256"] or make_protocol_id(protocol["manifest_sha256"], sha, params) != protocol["protocol_id"]:
            raise SubmissionError("ground-truth content does not match protocol.json (edited or damaged bundle)",
                                  where=str(d), fix="rebuild the bundle with `spvtp-bench gt`")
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
) -> Path:
    """Write a valid predictions file atomically.

    Args:
        sample_ids: (N,) sample ids from the ground truth.
        actions: (N, H, 10) predicted chunks (meters, rot6d rows, meters); stored as float32.
        protocol_id: the bundle's ``protocol_id``.
        model: a model name for reports.
        seed: one seed for every row, (N,) seeds, or None (no seed column).
        condition: one condition for every row, (N,) conditions, or None (no column: ``"correct"``).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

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
    """Validated predictions grouped by (condition, seed): GT row indices and (n, H, 10) float64 actions."""

    model: str
    protocol_id: str
    groups: dict[tuple[str, int | None], tuple[np.ndarray, np.ndarray]]
    files: list[str]

    @property
    def conditions(self) -> list[str]:
        return sorted({c for c, _ in self.groups})

    def seeds(self, condition: str) -> list[int | None]:
        return sorted((s for c, s in self.groups if c == condition), key=lambda s: (s is None, s))


@dataclass
class ValidationReport:
    """Everything wrong with a set of predictions files (empty ``issues`` when clean)."""

    issues: list[Issue]
    predictions: Predictions | None
    coverage: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.issues

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "n_issues": len(self.issues), "issues": [i.to_dict() for i in self.issues],
                "coverage": self.coverage}


def _metadata_validator() -> Any:
    import jsonschema

    from .data.layout import load_schema

    return jsonschema.Draft202012Validator(load_schema("predictions-metadata.schema.json"))


def _factorize(values: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Integer codes and sorted unique names of a string array."""
    names, codes = np.unique(values.astype(str), return_inverse=True)
    return codes, [str(n) for n in names]


def _examples(ids: np.ndarray | list[str], k: int = 5) -> list[str]:
    return [str(x) for x in list(ids)[:k]]


def read_protocol_id(path: str | Path) -> str | None:
    """The ``spvtp.protocol_id`` of a predictions file (None when absent or unreadable)."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception:
        return None
    v = meta.get(META_PROTOCOL.encode())
    return v.decode() if v else None


def validate_predictions(paths: Sequence[str | Path], gt: GroundTruth, allow_partial: bool = False) -> ValidationReport:
    """Check predictions files against the contract and the ground truth; the same code path as scoring."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    issues: list[Issue] = []
    H = gt.horizon
    width = H * ACTION_DIM
    index = gt.index_of()
    collected: dict[tuple[str, int | None], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    models: list[str] = []
    for path in paths:
        f = str(path)
        try:
            table = pq.read_table(path)
        except Exception as exc:
            issues.append(Issue("not_parquet", f"cannot be read as parquet ({type(exc).__name__}: {exc})",
                                "write the file with spvtp_bench.submission.write_predictions", f))
            continue
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        pid = meta.get(META_PROTOCOL)
        if pid is None:
            issues.append(Issue("protocol_mismatch", f"schema metadata lacks {META_PROTOCOL}",
                                f"set {META_PROTOCOL} to the bundle's protocol_id ({gt.protocol_id[:16]}...)", f))
        elif pid != gt.protocol_id:
            issues.append(Issue("protocol_mismatch", f"protocol id {pid[:16]}... is not the ground truth's {gt.protocol_id[:16]}...",
                                "predict on the samples of this protocol, or score against the matching --gt", f))
        meta_errors = [e for e in _metadata_validator().iter_errors(meta) if META_PROTOCOL not in str(e.message)]
        if meta_errors:
            issues.append(Issue("missing_metadata", f"schema metadata: {meta_errors[0].message}",
                                f"set {META_MODEL} to your model's name (see predictions-metadata.schema.json)", f))
        if META_MODEL in meta:
            models.append(meta[META_MODEL])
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
        if "condition" in names and not pa.types.is_string(types.field("condition").type):
            bad.append(f"condition is {types.field('condition').type}, expected string")
        if bad:
            issues.append(Issue("wrong_type", "; ".join(bad), "see protocols/predictions.md for the column types", f))
            continue
        sids = np.asarray(table.column("sample_id").to_pylist(), dtype=object)
        act_col = table.column("actions").combine_chunks()
        nulls = np.asarray([s is None for s in sids]) | np.asarray(act_col.is_null().to_numpy(zero_copy_only=False))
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
        acts = act_col.flatten().to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, H, ACTION_DIM)
        seeds = table.column("seed").to_numpy(zero_copy_only=False) if "seed" in names else np.full(len(sids), None)
        conds = np.asarray(table.column("condition").to_pylist() if "condition" in names else [DEFAULT_CONDITION] * len(sids), dtype=object)
        if "seed" in names and table.column("seed").null_count:
            issues.append(Issue("wrong_type", "null seed values", "give every row a seed or drop the column", f))
            continue
        nonfinite = ~np.isfinite(acts).all(axis=(1, 2))
        if nonfinite.any():
            issues.append(Issue("non_finite", "actions contain NaN or Inf", "replace non-finite outputs before writing", f,
                                int(nonfinite.sum()), _examples(sids[nonfinite])))
        finite = ~nonfinite
        degenerate = np.zeros(len(sids), bool)
        degenerate[finite] = rot6d_is_degenerate(acts[finite][..., 3:9]).any(axis=1)
        if degenerate.any():
            issues.append(Issue("degenerate_rotation", "6D rotation with a near-zero or near-collinear half",
                                "predict two non-parallel, non-zero 3-vectors per step (first two rows of R)", f,
                                int(degenerate.sum()), _examples(sids[degenerate])))
        g = acts[..., 9]
        out_of_range = finite & ((g < 0) | (g > GRIPPER_MAX_M)).any(axis=1)
        if out_of_range.any():
            issues.append(Issue("gripper_out_of_range", f"gripper width outside [0, {GRIPPER_MAX_M}] m",
                                f"predict widths in meters and clip to [0, {GRIPPER_MAX_M}]", f,
                                int(out_of_range.sum()), _examples(sids[out_of_range])))
        has_seed = "seed" in names
        seed_vals = np.asarray(seeds, dtype=np.int64) if has_seed else np.zeros(len(sids), np.int64)
        cond_codes, cond_names = _factorize(conds)
        for ci, cname in enumerate(cond_names):
            in_cond = cond_codes == ci
            for sv in np.unique(seed_vals[in_cond]):
                sel = in_cond & (seed_vals == sv)
                key = (str(cname), int(sv) if has_seed else None)
                collected.setdefault(key, []).append((sids[sel], acts[sel], np.full(int(sel.sum()), f, dtype=object)))

    groups: dict[tuple[str, int | None], tuple[np.ndarray, np.ndarray]] = {}
    coverage: dict[str, dict[str, Any]] = {}
    for key, parts in sorted(collected.items(), key=lambda kv: str(kv[0])):
        sids = np.concatenate([p[0] for p in parts])
        acts = np.concatenate([p[1] for p in parts])
        files = np.concatenate([p[2] for p in parts])
        label = f"condition={key[0]}, seed={key[1]}"
        uniq, first, counts = np.unique(sids.astype(str), return_index=True, return_counts=True)
        if (counts > 1).any():
            issues.append(Issue("duplicate_ids", f"sample ids repeated within {label}", "keep one row per sample id",
                                str(files[0]), int((counts > 1).sum()), _examples(uniq[counts > 1])))
        rows = np.array([index.get(s, -1) for s in uniq.tolist()], dtype=np.int64)
        extra = rows < 0
        if extra.any():
            issues.append(Issue("extra_ids", f"sample ids not in the ground truth ({label})",
                                "predict exactly the validation samples of the bundle (samples.parquet)", str(files[0]),
                                int(extra.sum()), _examples(uniq[extra])))
        covered = np.zeros(len(gt.sample_ids), bool)
        covered[rows[~extra]] = True
        n_missing = int((~covered).sum())
        if n_missing and not allow_partial:
            issues.append(Issue("missing_ids", f"{n_missing} of {len(covered)} ground-truth samples have no prediction ({label})",
                                "predict every sample, or pass --allow-partial to score a subset", str(files[0]),
                                n_missing, _examples(gt.sample_ids[~covered])))
        keep = ~extra
        groups[key] = (rows[keep], acts[first][keep])
        coverage[label] = {"n_scored": int(keep.sum()), "n_total": len(covered), "fraction": float(keep.sum() / len(covered))}
    if models and len(set(models)) > 1:
        issues.append(Issue("missing_metadata", f"files name different models: {sorted(set(models))}",
                        "score one model at a time", str(paths[0])))
    preds = Predictions(models[0] if models else "unknown", gt.protocol_id, groups, [str(p) for p in paths]) if not issues else None
    return ValidationReport(issues, preds, coverage)
