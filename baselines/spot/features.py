"""The feature cache: frozen-backbone tokens computed once per unique frame, stored on disk (fp16, memory-mapped).

Keys. A frame's key is a hash of its pixels as the model receives them (the harness's model-size frame, with the
variant's boxes rendered on first frames). So everything that changes the pixels (video content, image size,
resize mode, the variant's rendering and the prompt condition) changes the key, and current frames, which are
the same pixels under every variant and condition, are shared by all of them. Everything else that changes the
tokens (backbone name and arguments, stage, input normalisation, the weights' sha256, the backbone's input size,
the token dtype, and the kernels: device, CPU capability, torch and timm versions, the fixed encode thread count)
is the cache's *identity*, written to ``cache.json``; a folder built for another identity is refused, and the
default folder is one per identity, so a cache never mixes tokens computed under two conditions.

Layout: ``DIR/cache.json`` and ``DIR/chunks/<name>.npy`` (n, N+1, C) tokens with ``<name>.sha256`` (the token
file's sha256) and ``<name>.keys.npy`` (n, 16) uint8 keys. A chunk counts once its keys file exists (written
after the tokens and their hash, each atomically) and its tokens still have the recorded hash (an edited or
damaged chunk is a miss, rebuilt when needed), so a build
that is interrupted resumes at the first missing chunk, and processes that build disjoint chunks
(``shard=(i, n)``) never write the same file.

Tolerance: cached tokens are stored in ``feature_dtype``; a frozen backbone rounds its online tokens to the same
dtype, so cached and online tokens agree up to float32 arithmetic (differences of a few 1e-6, checked in
``tests/spot``), and at most one fp16 rounding step (relative 2^-11) where that arithmetic straddles a step.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from spvtp_bench.errors import ConfigError
from spvtp_bench.io import atomic_path, atomic_write_json, canonical_json, sha256_bytes, sha256_file

KEY_BYTES = 16
FORMAT = 3


def frame_keys(frames: np.ndarray) -> np.ndarray:
    """(B, S, S, 3) uint8 frames -> (B, 16) uint8 keys: blake2b of shape and pixel bytes."""
    out = np.empty((len(frames), KEY_BYTES), np.uint8)
    for i, f in enumerate(frames):
        h = hashlib.blake2b(str(f.shape).encode(), digest_size=KEY_BYTES)
        h.update(np.ascontiguousarray(f).data)
        out[i] = np.frombuffer(h.digest(), np.uint8)
    return out


def cache_identity(cfg: Any, weights_sha256: str, backbone: Any) -> dict[str, Any]:
    """What, besides the pixels, decides a frame's tokens; ``backbone`` gives the token shape and normalisation.

    The bits of a token also depend on the kernels that computed it: the device (``cpu``, or the GPU's name), the
    CPU's vector unit, torch's and timm's versions, and the intra-op thread count, which is fixed
    (``backbone.ENCODE_THREADS``) so that ``--threads`` never splits a cache. A cache is never mixed from two
    such conditions: another machine or version gets a folder of its own."""
    from spvtp_bench.provenance import cpu_capability, package_versions

    from .backbone import ENCODE_THREADS

    device = next(backbone.parameters()).device
    versions = package_versions()
    kernels = {"device": "cpu" if device.type == "cpu" else _device_name(device), "cpu_capability": cpu_capability(),
               "torch": versions.get("torch"), "timm": versions.get("timm"),
               "threads": ENCODE_THREADS if device.type == "cpu" else None}
    return {"format": FORMAT, "backbone": cfg.backbone, "backbone_kwargs": cfg.backbone_kwargs,
            "backbone_image_size": cfg.backbone_image_size, "backbone_stage": cfg.backbone_stage,
            "normalization": backbone.normalization, "resize": "bilinear-antialias",
            "weights_sha256": weights_sha256, "feature_dtype": cfg.feature_dtype,
            "token_shape": list(backbone.token_shape), "kernels": kernels}


def _device_name(device: Any) -> str:
    import torch

    return f"{device.type}:{torch.cuda.get_device_name(device)}" if device.type == "cuda" else str(device.type)


def identity_hash(identity: dict[str, Any]) -> str:
    return sha256_bytes(canonical_json(identity))


def default_feature_dir(identity: dict[str, Any]) -> Path:
    """``$SPVTP_CACHE_DIR/spot-features/<identity hash>``: one folder per backbone identity, shared by runs."""
    from spvtp_bench.data.frames import default_cache_dir

    return default_cache_dir() / "spot-features" / identity_hash(identity)[:16]


class FeatureStore:
    """Tokens by frame key, from memory-mapped chunk files.

    Args:
        directory: the cache folder (created if absent).
        identity: ``cache_identity(...)`` of the backbone that fills it.
    """

    def __init__(self, directory: str | Path, identity: dict[str, Any]) -> None:
        self.directory = Path(directory)
        self.identity = identity
        self.chunks_dir = self.directory / "chunks"
        self.chunks_dir.mkdir(parents=True, exist_ok=True)
        meta = self.directory / "cache.json"
        if meta.exists():
            try:
                have = json.loads(meta.read_text())
            except ValueError:
                raise ConfigError("feature cache description is damaged", where=str(meta),
                                  fix="delete the feature cache folder; it is rebuilt") from None
            if have != identity:
                diff = sorted(k for k in set(have) | set(identity) if have.get(k) != identity.get(k))
                first = diff[0] if diff else "?"
                raise ConfigError(
                    f"feature cache was built for another backbone or size ({first}: {have.get(first)!r}, "
                    f"this run needs {identity.get(first)!r})", where=str(self.directory),
                    fix="pass another --feature-cache folder (or none, for the default per-backbone folder)")
        else:
            atomic_write_json(meta, identity)
        self._index: dict[bytes, tuple[int, int]] = {}
        self._arrays: list[np.ndarray] = []
        self._names: set[str] = set()
        self.refresh()

    def refresh(self) -> None:
        """Index every complete chunk on disk (also those other processes wrote)."""
        for keys_file in sorted(self.chunks_dir.glob("*.keys.npy")):
            name = keys_file.name[: -len(".keys.npy")]
            if name in self._names:
                continue
            tokens_file = self.chunks_dir / f"{name}.npy"
            try:
                want = (self.chunks_dir / f"{name}.sha256").read_text(encoding="ascii").strip()
                if sha256_file(tokens_file) != want:
                    continue  # edited or damaged since it was written: a miss, rebuilt when needed
                keys = np.load(keys_file, allow_pickle=False)
                arr = np.load(tokens_file, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError, UnicodeDecodeError):
                continue  # half-written by another process, or damaged: rebuilt when needed
            if arr.shape[0] != len(keys) or tuple(arr.shape[1:]) != tuple(self.identity["token_shape"]):
                continue
            self._add(name, keys, arr)

    def _add(self, name: str, keys: np.ndarray, arr: np.ndarray) -> None:
        j = len(self._arrays)
        self._arrays.append(arr)
        self._names.add(name)
        for row, k in enumerate(keys):
            self._index.setdefault(k.tobytes(), (j, row))

    def __len__(self) -> int:
        return len(self._index)

    def has_chunk(self, name: str) -> bool:
        return name in self._names

    def contains(self, keys: np.ndarray) -> np.ndarray:
        """(n,) bool: which keys are cached."""
        return np.array([k.tobytes() in self._index for k in keys], dtype=bool)

    def get(self, key: np.ndarray | bytes) -> np.ndarray:
        """(N+1, C) tokens of one frame (a view into the memory map)."""
        j, row = self._index[key if isinstance(key, bytes) else key.tobytes()]
        return self._arrays[j][row]

    def get_many(self, keys: Iterable[np.ndarray]) -> np.ndarray:
        return np.stack([self.get(k) for k in keys])

    def write_chunk(self, name: str, keys: np.ndarray, tokens: np.ndarray) -> None:
        """Store (n, N+1, C) tokens under (n, 16) keys as one chunk (tokens first, then keys: both atomic)."""
        from .backbone import numpy_dtype

        arr = np.ascontiguousarray(tokens, dtype=numpy_dtype(self.identity["feature_dtype"]))
        with atomic_path(self.chunks_dir / f"{name}.npy", suffix=".npy") as tmp:
            with open(tmp, "wb") as fh:
                np.save(fh, arr, allow_pickle=False)
        with atomic_path(self.chunks_dir / f"{name}.sha256", suffix=".sha256") as tmp:
            Path(tmp).write_text(sha256_file(self.chunks_dir / f"{name}.npy") + "\n", encoding="ascii")
        with atomic_path(self.chunks_dir / f"{name}.keys.npy", suffix=".npy") as tmp:
            with open(tmp, "wb") as fh:
                np.save(fh, np.ascontiguousarray(keys, np.uint8), allow_pickle=False)
        self._add(name, keys, np.load(self.chunks_dir / f"{name}.npy", mmap_mode="r", allow_pickle=False))

    def bytes_on_disk(self) -> int:
        return sum(p.stat().st_size for p in self.chunks_dir.glob("*.npy"))


def build_features(store: FeatureStore, source: Any, backbone: Any, plan_name: str, chunk_samples: int = 256,
                   shard: tuple[int, int] = (0, 1), batch_frames: int = 64, progress: bool = False) -> int:
    """Encode every frame of ``source`` (a ``data.HarnessSamples``) that the store lacks; returns frames encoded.

    Samples are cut into fixed chunks of ``chunk_samples``; chunk k is built by shard ``k % n`` and written as
    ``<plan_name>-<k>``; existing chunks are skipped (resume). Frames already cached under another chunk (the
    first frame of an episode, current frames of another variant's build) are not encoded again.
    """
    import torch
    from tqdm import tqdm

    n = len(source)
    i_shard, n_shard = shard
    chunks = [k for k in range((n + chunk_samples - 1) // chunk_samples) if k % n_shard == i_shard]
    store.refresh()
    todo = [k for k in chunks if not store.has_chunk(f"{plan_name}-{k:05d}")]
    encoded = 0
    device = next(backbone.parameters()).device
    for k in tqdm(todo, desc="feature cache", unit="chunk", disable=not progress):
        idx = list(range(k * chunk_samples, min(n, (k + 1) * chunk_samples)))
        batch = source.batch(idx)
        frames = np.concatenate([batch.first_frame, batch.current_frame])
        keys = frame_keys(frames)
        _, first = np.unique(keys, axis=0, return_index=True)
        first = np.sort(first)
        new = first[~store.contains(keys[first])]
        out = np.zeros((len(new), *store.identity["token_shape"]), np.float32)
        with torch.no_grad():
            for s in range(0, len(new), batch_frames):
                sel = new[s : s + batch_frames]
                out[s : s + len(sel)] = backbone(torch.from_numpy(frames[sel]).to(device)).cpu().numpy()
        store.write_chunk(f"{plan_name}-{k:05d}", keys[new], out)
        encoded += len(new)
    return encoded


class TokenMemo:
    """Backbone tokens of frames by key: from a ``FeatureStore``, an in-memory memo, or the backbone.

    Used at inference, where the same current frames come back under every prompt condition of a run.

    Args:
        backbone: the policy's ``Backbone``.
        store: an optional on-disk feature cache of the same identity (read only).
        max_bytes: memory budget of the memo (oldest entries dropped first).
    """

    def __init__(self, backbone: Any, store: FeatureStore | None = None, max_bytes: int = 1 << 30) -> None:
        import collections

        self.backbone = backbone
        self.store = store
        self.max_bytes = max_bytes
        self._memo: collections.OrderedDict[bytes, np.ndarray] = collections.OrderedDict()
        self._bytes = 0

    def tokens(self, frames: np.ndarray) -> Any:
        """(B, S, S, 3) uint8 -> (B, N+1, C) float32 torch tensor on the backbone's device."""
        import torch

        keys = frame_keys(frames)
        out: list[np.ndarray | None] = [None] * len(frames)
        todo: dict[bytes, list[int]] = {}
        for i, k in enumerate(keys):
            kb = k.tobytes()
            hit = self._memo.get(kb)
            if hit is None and self.store is not None and kb in self.store._index:
                hit = np.asarray(self.store.get(kb))
            if hit is not None:
                out[i] = hit
            else:
                todo.setdefault(kb, []).append(i)
        if todo:
            first = [ix[0] for ix in todo.values()]
            device = next(self.backbone.parameters()).device
            with torch.no_grad():
                enc = self.backbone(torch.from_numpy(np.ascontiguousarray(frames[first])).to(device)).cpu().numpy()
            for (kb, ix), tok in zip(todo.items(), enc):
                self._remember(kb, tok)
                for i in ix:
                    out[i] = tok
        return torch.from_numpy(np.stack([np.asarray(o, dtype=np.float32) for o in out]))

    def _remember(self, key: bytes, tok: np.ndarray) -> None:
        self._memo[key] = tok
        self._bytes += tok.nbytes
        while self._bytes > self.max_bytes and self._memo:
            _, old = self._memo.popitem(last=False)
            self._bytes -= old.nbytes
