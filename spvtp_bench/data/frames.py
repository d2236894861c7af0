"""Model-size frames for episodes: direct decoding, or a predecoded cache on disk.

A cache entry holds every strided frame of one episode at one size and resize mode, as an uncompressed
``.npy`` file that is memory-mapped on read. Its name is keyed by the video's content hash (sha256 of the
bytes), the size, the resize mode and the hash of the frame indices, so a changed video or a different
configuration can never be served stale frames. Entries are written atomically. Cached arrays are
byte-identical to direct decoding (both run the same ``decode_frames`` call).
"""

from __future__ import annotations

import collections
import json
import os
from pathlib import Path

import numpy as np

from ..io import atomic_path, atomic_write_text, sha256_bytes, sha256_file
from ..types import IntArray, UInt8Array
from .video import decode_frames

CACHE_ENV = "SPVTP_CACHE_DIR"


def default_cache_dir() -> Path:
    """``$SPVTP_CACHE_DIR`` or ``~/.cache/spvtp-bench``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "spvtp-bench"


class FrameCache:
    """Predecoded frames on disk, keyed by video content, frame indices, size and resize mode."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory) / "frames"
        self.directory.mkdir(parents=True, exist_ok=True)
        self._hash_index_path = self.directory / "content_hashes.json"
        try:
            self._hashes: dict[str, str] = json.loads(self._hash_index_path.read_text())
        except (OSError, ValueError):
            self._hashes = {}
        self._dirty = False

    def content_hash(self, video: Path) -> str:
        """sha256 of the video bytes, memoised by (absolute path, size, mtime)."""
        st = video.stat()
        memo = f"{video.resolve()}|{st.st_size}|{st.st_mtime_ns}"
        h = self._hashes.get(memo)
        if h is None:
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

    def build(self, video: Path, frame_indices: IntArray, size: int, mode: str) -> Path:
        """Decode and store one entry unless present; returns its path (does not load it back)."""
        path = self.entry_path(video, frame_indices, size, mode)
        if not path.exists():
            frames = decode_frames(video, frame_indices, size, mode)
            with atomic_path(path, suffix=".npy") as tmp:
                with open(tmp, "wb") as fh:
                    np.save(fh, frames, allow_pickle=False)
        return path

    def get(self, video: Path, frame_indices: IntArray, size: int, mode: str) -> UInt8Array:
        """Frames from the cache, decoding and storing them first on a miss. (F, S, S, 3) uint8."""
        path = self.build(video, frame_indices, size, mode)
        self.flush()
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
        if arr.shape[0] != len(frame_indices):  # a damaged entry: rebuild it
            path.unlink()
            return self.get(video, frame_indices, size, mode)
        return arr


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
