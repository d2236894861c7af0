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

Speed: after its first (checked) read, a ``FrameCache`` keeps the memory-mapped entry and serves it again
for one ``stat`` of the video (its size, mtime and inode must not have changed), instead of hashing the
path, resolving it, checking the entry's files and parsing the ``.npy`` header on every call (that per-call
work, not the checksum itself, is what made cached samples slower). At most ``open_entries_limit()``
entries stay mapped (each holds a file descriptor); older ones are dropped and re-opened when asked for.
"""

from __future__ import annotations

import collections
import json
import logging
import os
import threading
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..io import atomic_path, atomic_write_text, ensure_dir, refuse_cache_location, sha256_bytes, sha256_file
from ..types import IntArray, UInt8Array
from .video import decode_frames

CACHE_ENV = "SPVTP_CACHE_DIR"
CHECKSUM_SUFFIX = ".crc32"
HASH_INDEX = "content_hashes.json"

log = logging.getLogger("spvtp_bench.data")

_Stamp = tuple[int, int, int]  # size, mtime_ns, inode of a video
_MemoKey = tuple[str, bytes, int, str]  # absolute video path, frame indices, size, mode
_Mapped = tuple[_Stamp, Path, UInt8Array]  # video stamp, entry path, mapped frames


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
    """Delete every frame cache entry (and the content-hash memo); other files are left alone. Never inside a data
    root or a ground-truth bundle (``OutputError``)."""
    refuse_cache_location(directory, "frame cache", option=f"--cache-dir or ${CACHE_ENV}")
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
        """Raises ``OutputError`` when ``directory`` lies in a ground-truth bundle or a data root (as an ``--out``
        would), before anything is created."""
        refuse_cache_location(directory, "frame cache", option=f"--cache-dir or ${CACHE_ENV}")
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
        # (absolute video path, size, mtime_ns, inode) -> content hash, this process only (no resolve())
        self._quick_hashes: dict[tuple[str, int, int, int], str] = {}
        # (video, frame indices, size, mode) -> (video stamp, entry path, mapped frames) of checked entries
        self._open: collections.OrderedDict[_MemoKey, _Mapped] = collections.OrderedDict()
        self._open_max = open_entries_limit()
        self._open_lock = threading.Lock()  # prepare_frames builds from several threads

    def content_hash(self, video: Path) -> str:
        """sha256 of the video bytes, memoised by (absolute path, size, mtime)."""
        st = os.stat(video)
        quick = (os.path.abspath(video), st.st_size, st.st_mtime_ns, st.st_ino)
        h = self._quick_hashes.get(quick)
        if h is not None:
            return h
        memo = f"{Path(video).resolve()}|{st.st_size}|{st.st_mtime_ns}"
        h = self._hashes.get(memo)
        if not isinstance(h, str) or len(h) != 64:
            h = sha256_file(video)
            self._hashes[memo] = h
            self._dirty = True
        self._quick_hashes[quick] = h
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
            checksum = _file_checksum(tmp)  # read back from the file, not taken from the array
        atomic_write_text(_checksum_path(path), checksum + "\n")  # after the entry: no checksum, no trust
        # The checksum was just computed from the file's bytes: reading them once more to check it would only
        # double the cost of a fresh entry (what the frame-cache build of every run paid).
        st = path.stat()
        if f"{st.st_size}" == checksum.split()[1]:
            self._verified[path] = (st.st_size, st.st_mtime_ns)

    def _mapped(self, video: Path, idx: IntArray, size: int, mode: str) -> tuple[_MemoKey, _Stamp, _Mapped | None]:
        """``(memo key, video stamp, (stamp, path, frames) or None)``: the mapped entry, when still current.

        Current means: the video's size, mtime and inode, and the entry file's size and mtime, are those it
        was checked with (two ``stat`` calls).
        """
        memo = (os.path.abspath(video), idx.tobytes(), int(size), str(mode))
        st = os.stat(video)
        stamp = (st.st_size, st.st_mtime_ns, st.st_ino)
        hit = self._open.get(memo)
        if hit is not None and hit[0] == stamp:
            try:
                est = os.stat(hit[1])
            except OSError:
                est = None
            if est is not None and self._verified.get(hit[1]) == (est.st_size, est.st_mtime_ns):
                with self._open_lock:
                    if memo in self._open:
                        self._open.move_to_end(memo)
                return memo, stamp, hit
        if hit is not None:
            with self._open_lock:
                self._open.pop(memo, None)
        return memo, stamp, None

    def build(self, video: Path, frame_indices: IntArray, size: int, mode: str) -> Path:
        """Decode and store one entry unless present; returns its path (does not load it back)."""
        idx = np.ascontiguousarray(frame_indices, dtype=np.int64)
        hit = self._mapped(video, idx, size, mode)[2]
        if hit is not None:
            return Path(hit[1])
        path = self.entry_path(video, idx, size, mode)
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

        A damaged entry is rebuilt from the video (and a warning logged), never served. An entry this cache
        already checked and mapped is served again while the video's size, mtime and inode are unchanged.
        """
        idx = np.ascontiguousarray(frame_indices, dtype=np.int64)
        memo, stamp, hit = self._mapped(video, idx, size, mode)
        if hit is not None:
            return hit[2]
        path = self.build(video, idx, size, mode)
        self.flush()
        why = self._damage(path, len(idx))
        if why is not None:
            log.warning("frame cache entry %s: %s; rebuilding it from %s", path, why, video)
            self._write(path, decode_frames(video, idx, size, mode))
            self._verified.pop(path, None)  # read the rebuilt entry back: is the disk itself at fault?
            why = self._damage(path, len(idx))
            if why is not None:  # the rebuilt entry fails too: the disk itself misbehaves
                from ..errors import DataError

                raise DataError(f"frame cache entry cannot be stored intact: {why}", where=str(path),
                                fix="check the disk, or pass another --cache-dir")
        arr: UInt8Array = np.load(path, mmap_mode="r", allow_pickle=False)
        with self._open_lock:
            self._open[memo] = (stamp, path, arr)
            while len(self._open) > self._open_max:
                self._open.popitem(last=False)
        return arr


def open_entries_limit() -> int:
    """How many entries a ``FrameCache`` keeps mapped: a quarter of the open-file limit, 16 to 1024."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (ImportError, OSError, ValueError):  # no resource module (Windows)
        return 256
    if soft == resource.RLIM_INFINITY or soft <= 0:
        return 1024
    return max(16, min(1024, soft // 4))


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
