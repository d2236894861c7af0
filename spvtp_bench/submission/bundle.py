"""The ground-truth bundle: build it from a dataset, write it, load and verify it, register it by protocol id.

A bundle is a folder of ``samples.parquet`` (every validation sample's id, episode, t and future chunk),
``episodes.parquet`` (every validation episode's per-step poses and gripper widths) and ``protocol.json`` (the
parameters, the hashes and the protocol id). Scoring needs only a bundle and a predictions file: no video, no
torch.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..data.config import SampleConfig
from ..errors import DataError, OutputError, SubmissionError
from ..io import (
    atomic_path,
    atomic_write_json,
    canonical_json,
    check_output_path,
    ensure_dir,
    output_error,
    path_forms,
    sha256_bytes,
)
from ..metrics.core import DEFAULT_THRESHOLDS
from ..values import quote, shown
from .contract import ACTION_DIM, META_PROTOCOL

if TYPE_CHECKING:
    from ..data.dataset import EgoSPTDataset
    from ..data.episodes import Episode
    from ..data.manifest import SplitManifest

GT_FORMAT = "spvtp-gt-bundle"

GT_VERSION = 2

STORE_ENV = "SPVTP_HOME"

REGISTRY_FILE = "gt_registry.json"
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
            f"no ground-truth bundle is registered for protocol {shown(protocol_id[:16])}...",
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


def source_sha256(episodes: Sequence[Episode]) -> str:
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


def _missing_validation_episodes(ds: EgoSPTDataset) -> None:
    wanted = ds.manifest.keys("val") if ds.manifest else []
    have = {str(e.key) for e in ds.episodes}
    missing = [k for k in wanted if k not in have]
    if missing:
        first = next((p for p in ds.index.problems if p.key == missing[0]), None)
        # the problem's own fix joins the fix, so the line holds one "(fix: ...)" only
        raise DataError(
            f"{len(missing)} validation episode(s) are unusable, first {missing[0]}"
            + (f": [{first.code}] {first.what}" if first else ""),
            where=str(ds.root),
            fix=(f"{first.fix}; " if first else "") + "run `spvtp-bench check DATA_ROOT` and repair the data, or "
                "rebuild the manifest",
        )


def protocol_params(ds: EgoSPTDataset) -> dict[str, Any]:
    """The protocol parameters of a validation ``EgoSPTDataset`` (the ``PARAM_FIELDS`` of protocol.json)."""
    cfg = ds.config
    return {"horizon": cfg.horizon, "history": cfg.history, "stride": cfg.stride, "image_size": cfg.image_size,
            "resize": cfg.resize, "thresholds": DEFAULT_THRESHOLDS.to_dict(),
            "split": ds.manifest.params if ds.manifest else {}}


def dataset_protocol_id(ds: EgoSPTDataset) -> str:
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


def gt_content(ds: EgoSPTDataset) -> dict[str, Any]:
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


#: the files of a bundle folder (a folder holding only these, and temporary files, is a bundle being written)
BUNDLE_FILES = ("samples.parquet", "episodes.parquet", "protocol.json")


def _bundle_protocol_id(folder: Path) -> str | None:
    """The protocol id recorded in ``folder/protocol.json``, or None when it cannot be read."""
    try:
        pid = json.loads((folder / "protocol.json").read_text(encoding="utf-8")).get("protocol_id")
    except (OSError, ValueError, AttributeError):
        return None
    return pid if isinstance(pid, str) else None


def check_gt_output(out: str | Path, protocol_id: str | None = None, overwrite: bool = True) -> Path:
    """Check that a ground-truth bundle may be written into the folder ``out``.

    Never into an EgoSPT data root (or a folder in one), into a folder inside another bundle, or into an existing
    non-empty folder that is not a bundle (a predictions folder, say). Given ``protocol_id`` (the bundle about to
    be written), an existing bundle of another protocol, or one whose ``protocol.json`` cannot be read, is
    replaced only with ``overwrite``; one of the same protocol (a rebuild) always is.

    Raises:
        OutputError: one of the above, or ``out`` cannot be written.
    """
    path = Path(out).expanduser()
    for absolute in path_forms(path):  # as written and through every link
        for d in [absolute, *absolute.parents]:
            if (d / "annotations_merged.json").is_file():
                raise OutputError(f"refusing to write the ground-truth bundle into an EgoSPT data root ({d})",
                                  where=str(path), fix="choose a --out folder outside the data root")
            if d != absolute and (d / "protocol.json").is_file() and (d / "samples.parquet").is_file():
                raise OutputError(f"refusing to write a ground-truth bundle inside another bundle ({d})",
                                  where=str(path), fix="choose a --out folder outside it")
    check_output_path(path, folder=True)
    try:
        entries = sorted(path.iterdir()) if path.is_dir() else []
    except OSError as exc:
        raise output_error(exc, path) from None
    if not entries:
        return path
    if not (path / "protocol.json").is_file() and not all(e.name in BUNDLE_FILES or e.name.startswith(".")
                                                           for e in entries):
        more = f" and {len(entries) - 1} more" if len(entries) > 1 else ""
        raise OutputError(f"refusing to write a ground-truth bundle into a non-empty folder that is not a bundle "
                          f"(it holds {shown(entries[0].name)}{more})",
                          where=str(path), fix="choose a new or empty --out folder")
    if protocol_id is not None and not overwrite:
        found = _bundle_protocol_id(path)
        if found != protocol_id:
            what = (f"the bundle of another protocol ({shown(found[:16])}...; this one is {protocol_id[:16]}...)"
                    if found is not None else "a bundle whose protocol.json cannot be read")
            raise OutputError(f"refusing to replace {what}", where=str(path),
                              fix="choose another --out, or pass --overwrite to replace it")
    return path


def build_gt(root: str | Path, manifest: SplitManifest | str | Path, out: str | Path, cfg: SampleConfig | None = None,
             register: bool = True, overwrite: bool = True) -> dict[str, Any]:
    """Write the ground-truth bundle of the manifest's validation split; returns ``protocol.json``.

    ``register`` points the local registry's entry for this protocol at ``out`` (``register_gt``). ``out`` is
    checked with ``check_gt_output`` (``overwrite=False``, what ``spvtp-bench gt`` passes without --overwrite,
    refuses to replace the bundle of another protocol).
    """
    from ..data.dataset import EgoSPTDataset

    check_gt_output(out)  # a folder it may not write fails before the work
    return write_gt(EgoSPTDataset(root, manifest=manifest, split="val", config=cfg or SampleConfig(), frames=False),
                    out, register, overwrite=overwrite)


def write_gt(ds: EgoSPTDataset, out: str | Path, register: bool = True, overwrite: bool = True) -> dict[str, Any]:
    """Write the bundle of a validation-split dataset (read from a data root, or simulated without video by
    ``synth.simulated_index``); returns ``protocol.json``. ``out`` and ``overwrite`` as for ``build_gt``."""
    import pyarrow.parquet as pq

    check_gt_output(out)
    c = gt_content(ds)
    protocol = c["protocol"]
    check_gt_output(out, str(protocol["protocol_id"]), overwrite)  # now that the protocol id is known
    out = ensure_dir(out)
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
        raise _bundle_error(f"bundle format version {quote(protocol.get('version'), 80)}; this spvtp-bench reads version "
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
