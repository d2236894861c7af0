"""Video access with PyAV: stream probing and single-pass sequential decoding with resize.

Frames are never fetched by seeking: ``decode_frames`` walks the stream once, in order, and keeps the
requested frame indices. ``DECODE_PASSES`` counts passes per video path so benchmarks and tests can prove
that a full data pass opens each video exactly once.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..types import IntArray, UInt8Array

#: Number of decode passes started per video path (for benchmarks and tests).
DECODE_PASSES: collections.Counter[str] = collections.Counter()


@dataclass(frozen=True)
class VideoInfo:
    """What the video stream says about itself."""

    width: int
    height: int
    fps: float
    n_frames: int  # 0 when the container does not record it


def _open(path: Path):  # type: ignore[no-untyped-def]
    import av

    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:  # type: ignore[attr-defined]
        raise DataError(
            f"video cannot be opened ({type(exc).__name__}: {exc})",
            where=str(path),
            fix="re-copy camera_1.mp4 from the raw recording or regenerate the episode",
        ) from None
    if not container.streams.video:
        container.close()
        raise DataError("file has no video stream", where=str(path), fix="replace camera_1.mp4")
    return container


def probe_video(path: str | Path) -> VideoInfo:
    """Read width, height, frame rate and frame count from the stream header (no decoding)."""
    container = _open(Path(path))
    try:
        s = container.streams.video[0]
        rate = s.average_rate or s.guessed_rate or 0
        return VideoInfo(int(s.codec_context.width), int(s.codec_context.height), float(rate), int(s.frames or 0))
    finally:
        container.close()


def _resize(frame, size: int, mode: str) -> UInt8Array:  # type: ignore[no-untyped-def]
    """Resize one decoded ``av.VideoFrame`` to (size, size, 3) uint8 RGB."""
    if mode == "squash":
        return frame.reformat(width=size, height=size, format="rgb24", interpolation="AREA").to_ndarray()
    import av

    rgb = frame.to_ndarray(format="rgb24")
    h, w = rgb.shape[:2]
    side = min(h, w)
    y0, x0 = (h - side) // 2, (w - side) // 2
    square = np.ascontiguousarray(rgb[y0 : y0 + side, x0 : x0 + side])
    sq = av.VideoFrame.from_ndarray(square, format="rgb24")
    return np.asarray(sq.reformat(width=size, height=size, format="rgb24", interpolation="AREA").to_ndarray(), np.uint8)


def decode_frames(path: str | Path, frame_indices: IntArray, size: int | None, mode: str = "squash") -> UInt8Array:
    """Decode the given raw frame indices in one sequential pass.

    Args:
        path: video file.
        frame_indices: (F,) raw frame indices, any order, repeats allowed.
        size: output side S (frames resized to S x S), or None for source resolution.
        mode: ``"squash"`` or ``"center_crop"`` (see ``SampleConfig``).

    Returns:
        (F, S, S, 3) uint8 RGB frames in the order of ``frame_indices`` ((F, H, W, 3) when size is None).
    """
    path = Path(path)
    wanted = np.asarray(frame_indices, dtype=np.int64)
    if wanted.size == 0:
        raise DataError("no frames requested", where=str(path))
    if wanted.min() < 0:
        raise DataError(f"negative frame index {int(wanted.min())}", where=str(path))
    unique = np.unique(wanted)
    DECODE_PASSES[str(path)] += 1
    container = _open(path)
    out: UInt8Array | None = None
    slot = 0  # next position in `unique` to fill
    pos = 0
    try:
        stream = container.streams.video[0]
        if stream.codec_context.width * stream.codec_context.height >= 640 * 360:
            stream.thread_type = "AUTO"  # frame threading pays off only for large frames
        import av

        try:
            for frame in container.decode(stream):
                if pos == unique[slot]:
                    img = frame.to_ndarray(format="rgb24") if size is None else _resize(frame, size, mode)
                    if out is None:
                        out = np.empty((len(unique),) + img.shape, dtype=np.uint8)
                    out[slot] = img
                    slot += 1
                    if slot == len(unique):
                        break
                pos += 1
        except av.error.FFmpegError as exc:  # type: ignore[attr-defined]
            raise DataError(
                f"video is corrupt at frame {pos} ({exc})", where=str(path), fix="re-copy camera_1.mp4"
            ) from None
    finally:
        container.close()
    if out is None or slot < len(unique):
        missing = len(unique) - slot
        raise DataError(
            f"video has only {pos} decodable frames but frame {int(unique[slot])} is needed"
            f" ({missing} frames missing)",
            where=str(path),
            fix="check valid_indices against the video, or re-copy camera_1.mp4",
        )
    if len(unique) == len(wanted) and np.array_equal(unique, wanted):
        return out
    return out[np.searchsorted(unique, wanted)]


def count_decodable_frames(path: str | Path) -> int:
    """Decode the whole video and count its frames (the deep check)."""
    import av

    path = Path(path)
    container = _open(path)
    n = 0
    try:
        for _ in container.decode(container.streams.video[0]):
            n += 1
    except av.error.FFmpegError as exc:  # type: ignore[attr-defined]
        raise DataError(f"video is corrupt after {n} frames ({exc})", where=str(path), fix="re-copy camera_1.mp4") from None
    finally:
        container.close()
    return n


def resize_rgb(rgb: UInt8Array, size: int, mode: str = "squash") -> UInt8Array:
    """Resize an (H, W, 3) uint8 RGB array to (size, size, 3) with the same filter as decoded frames."""
    import av

    return _resize(av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24"), size, mode)
