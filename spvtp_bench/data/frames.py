"""Model-size frames for episodes: direct decoding, or a predecoded cache on disk.

A cache entry holds every strided frame of one episode at one size and resize mode, as an uncompressed
``.npy`` file that is memory-mapped on read. Its name is keyed by the video's content hash (sha256 of the
bytes), the size, the resize mode and the hash of the frame indices, so a changed video or a different
configuration can never be served stale frames. Entries are written atomically. Cached arrays are
byte-identical to direct decoding (both run the same ``decode_frames`` call).

Each entry has a checksum beside it (``<entry>.crc32``: the CRC-32 and the byte length of the whole file).
The first time a ``FrameCache`` serves an entry it checks it; a damaged, truncated or unchecked entry is
logged and rebuilt from the video, never served. Nothing evicts entries: ``spvtp-bench cache info`` shows
the location and size, ``spvtp-bench cache clear`` empties it.
"""

from __future__ import annotations

import collections
import json
import logging
import os
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..io import atomic_path, atomic_write_text, ensure_dir, sha256_bytes, sha256_file
from ..types import IntArray, UInt8Array
from .video import decode_frames

CACHE_ENV = "SPVTP_CACHE_DIR"
CHECKSUM_SUFFIX = ".crc32"
HASH_INDEX = "content_hashes.json"

log = logging.getLogger("spvtp_bench.data")


def default_cache_dir() -> Path:
    """``$SPVTP_CACHE_DIR`` or ``~/.cache/spvtp-bench``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "spvtp-bench"


def _file_checksum(path: Path) -> str:
    """``"<crc32 hex> <length>"`` of a file's bytes (memory-mapped, no copy)."""
    n = path.stat().st_size
    crc = zlib.crc32(np.memmap(path, dtype=np.uint8, mode="r").data) if n else 0
    return f"{crc:08x} {n}"


def _checksum_path(entry: Path) -> Path:
    return entry.with_name(entry.name + CHECKSUM_SUFFIX)


def _is_cache_file(p: Path) -> bool:
    n = p.name
    return p.is_file() and (n.endswith(".npy") or n.endswith(".npy" + CHECKSUM_SUFFIX) or n == HASH_INDEX
                            or (n.startswith(".") and n.endswith(".tmp")))


def cache_info(directory: str | Path | None = None) -> dict[str, Any]:
    """Where the frame cache is, how many entries it holds and how many bytes it takes."""
    root = Path(directory).expanduser() if directory is not None else default_cache_dir()
    frames = root / "frames"
    files = [p for p in frames.iterdir() if _is_cache_file(p)] if frames.is_dir() else []
    entries = [p for p in files if p.name.endswith(".npy")]
    return {"directory": str(root), "frames_directory": str(frames), "exists": frames.is_dir(),
            "entries": len(entries), "bytes": int(sum(p.stat().st_size for p in files))}


def clear_cache(directory: str | Path | None = None) -> dict[str, Any]:
    """Delete every frame cache entry (and the content-hash memo); other files are left alone."""
    info = cache_info(directory)
    frames = Path(info["frames_directory"])
    removed = 0
    if frames.is_dir():
        for p in frames.iterdir():
            if _is_cache_file(p):
                p.unlink()
                removed += 1
        if not any(frames.iterdir()):
            frames.rmdir()
    return {**info, "removed_files": removed}


class FrameCache:
    """Predecoded frames on disk, keyed by video content, frame indices, size and resize mode."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = ensure_dir(Path(directory).expanduser() / "frames")
        self._hash_index_path = self.directory / HASH_INDEX
        try:
            self._hashes: dict[str, str] = json.loads(self._hash_index_path.read_text())
        except (OSError, ValueError):
            self._hashes = {}
        if not isinstance(self._hashes, dict):
            self._hashes = {}
        self._dirty = False
        self._verified: dict[Path, tuple[int, int]] = {}  # entry -> (size, mtime_ns) when it was checked

    def content_hash(self, video: Path) -> str:
        """sha256 of the video bytes, memoised by (absolute path, size, mtime)."""
        st = video.stat()
        memo = f"{video.resolve()}|{st.st_size}|{st.st_mtime_ns}"
        h = self._hashes.get(memo)
        if not isinstance(h, str) or len(h) != 64:
            h = sha256_file(video)
            self._hashes[memo] = h
            self._dirty = True
        return h

    def flush(self) -> None:
        """Persist the content-hash memo."""
        if self._dirty:
            atomic_write_text(self._hash_index_path, json.dumps(self._hashes, sort_keys=True))
            self._dirty = False

    def entry_path(self, video: Path, frame_indices: IntArray, size: int, mode: str) -> Path:
        idx_hash = sha256_bytes(np.ascontiguousarray(frame_indices, dtype=np.int64).tobytes())[:16]
        return self.directory / f"{self.content_hash(video)[:32]}-{size}-{mode}-{idx_hash}.npy"

    def _write(self, path: Path, frames: UInt8Array) -> None:
        with atomic_path(path, suffix=".npy") as tmp:
            with open(tmp, "wb") as fh:
                np.save(fh, frames, allow_pickle=False)
            checksum = _file_checksum(tmp)
        atomic_write_text(_checksum_path(path), checksum + "\n")  # after the entry: no checksum, no trust

    def build(self, video: Path, frame_indices: IntArray, size: int, mode: str) -> Path:
        """Decode and store one entry unless present; returns its path (does not load it back)."""
        path = self.entry_path(video, frame_indices, size, mode)
        if not (path.exists() and _checksum_path(path).exists()):
            self._write(path, decode_frames(video, frame_indices, size, mode))
        return path

    def _damage(self, path: Path, n_frames: int) -> str | None:
        """Why the entry at ``path`` cannot be served (None when it is intact); checked once per file version."""
        st = path.stat()
        stamp = (st.st_size, st.st_mtime_ns)
        if self._verified.get(path) == stamp:
            return None
        try:
            recorded = _checksum_path(path).read_text().strip()
        except OSError:
            return "it has no checksum"
        if _file_checksum(path) != recorded:
            return "its checksum does not match (damaged or truncated)"
        try:
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as exc:
            return f"it cannot be read ({exc})"
        if arr.dtype != np.uint8 or arr.ndim != 4 or arr.shape[0] != n_frames:
            return f"it holds {arr.shape} {arr.dtype} frames, expected {n_frames}"
        self._verified[path] = stamp
        return None

    def get(self, video: Path, frame_indices: IntArray, size: int, mode: str) -> UInt8Array:
        """Frames from the cache, decoding and storing them first on a miss. (F, S, S, 3) uint8.

        A damaged entry is rebuilt from the video (and a warning logged), never served.
        """
        path = self.build(video, frame_indices, size, mode)
        self.flush()
        why = self._damage(path, len(frame_indices))
        if why is not None:
            log.warning("frame cache entry %s: %s; rebuilding it from %s", path, why, video)
            self._write(path, decode_frames(video, frame_indices, size, mode))
            why = self._damage(path, len(frame_indices))
            if why is not None:  # the rebuilt entry fails too: the disk itself misbehaves
                from ..errors import DataError

                raise DataError(f"frame cache entry cannot be stored intact: {why}", where=str(path),
                                fix="check the disk, or pass another --cache-dir")
        return np.load(path, mmap_mode="r", allow_pickle=False)


class FrameSource:
    """Strided frames per episode, from a ``FrameCache`` or by direct decoding with a small LRU.

    Args:
        size: side S of the returned frames.
        mode: resize mode.
        cache: a FrameCache, or None to decode directly.
        lru_episodes: decoded episodes kept in memory when there is no cache.
    """

    def __init__(self, size: int, mode: str, cache: FrameCache | None = None, lru_episodes: int = 4) -> None:
        self.size = size
        self.mode = mode
        self.cache = cache
        self._lru: collections.OrderedDict[tuple[str, bytes], UInt8Array] = collections.OrderedDict()
        self._lru_max = lru_episodes

    def frames(self, video: Path, frame_indices: IntArray) -> UInt8Array:
        """(F, S, S, 3) uint8 frames at the raw ``frame_indices`` of ``video``."""
        memo = (str(video), np.asarray(frame_indices, dtype=np.int64).tobytes())
        hit = self._lru.get(memo)
        if hit is not None:
            self._lru.move_to_end(memo)
            return hit
        if self.cache is not None:
            arr = self.cache.get(video, frame_indices, self.size, self.mode)
        else:
            arr = decode_frames(video, frame_indices, self.size, self.mode)
        self._lru[memo] = arr
        while len(self._lru) > self._lru_max:
            self._lru.popitem(last=False)
        return arr
