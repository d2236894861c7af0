"""Write episodes in the EgoSPT processed layout (used by the synthetic generator and by converters)."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ..types import Float64Array, IntArray, UInt8Array
from .layout import EpisodeKey


def write_zarr_array(path: str | Path, arr: np.ndarray) -> None:
    """Write one array as a single-chunk zarr (format 2, readable by zarr-python 2 and 3)."""
    import zarr

    if hasattr(zarr, "create_array"):  # zarr-python 3
        z = zarr.create_array(store=str(path), shape=arr.shape, dtype=arr.dtype, chunks=arr.shape, zarr_format=2)
    else:  # pragma: no cover - zarr-python 2
        z = zarr.open_array(str(path), mode="w", shape=arr.shape, dtype=arr.dtype, chunks=arr.shape)
    z[...] = arr


def encode_video(path: str | Path, frames: UInt8Array, fps: int = 30, crf: int = 18) -> None:
    """Encode (F, H, W, 3) uint8 RGB frames as H.264 mp4 (one encoder thread).

    The bytes are reproducible for the same input and PyAV build when the width is a multiple of 128: with
    other widths x264 reads past the end of the chroma lines into uninitialised memory, so the bitstream (not
    the decoded frames) can differ from run to run. ``spvtp-bench synth`` only writes such widths.
    """
    import av

    h, w = frames.shape[1:3]
    with av.open(str(path), "w", format="mp4", options={"fflags": "+bitexact"}) as c:
        # One encoder thread, on the codec context and inside x264 (lookahead included).
        params = "threads=1:lookahead-threads=1:sliced-threads=0"
        s = c.add_stream("libx264", rate=fps, options={"crf": str(crf), "preset": "veryfast", "x264-params": params})
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        s.time_base = Fraction(1, fps)
        s.codec_context.thread_count = 1
        for i, f in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")
            frame.pts = i  # explicit timestamps (stream time base 1/fps)
            for p in s.encode(frame):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def write_episode(
    root: str | Path,
    key: EpisodeKey,
    frames: UInt8Array,
    valid_indices: IntArray,
    poses: Float64Array,
    gripper_widths_m: Float64Array,
    fps: int = 30,
) -> Path:
    """Write ``camera_1.mp4`` and the three zarr arrays of one episode; returns the episode folder.

    Args:
        frames: (F, H, W, 3) uint8 RGB video frames.
        valid_indices: (N,) int64 frame index of each pose.
        poses: (N, 4, 4) world-frame EE poses (meters, world Y up).
        gripper_widths_m: (N,) gripper widths in meters.
    """
    d = key.directory(root)
    d.mkdir(parents=True, exist_ok=True)
    encode_video(d / "camera_1.mp4", frames, fps)
    write_zarr_array(d / "valid_indices", np.asarray(valid_indices, dtype=np.int64))
    write_zarr_array(d / "pose_interp", np.asarray(poses, dtype=np.float64))
    write_zarr_array(d / "gripper_widths", np.asarray(gripper_widths_m, dtype=np.float64))
    return d


def annotation_entry(key: EpisodeKey, object_box_px: list[float], target_box_px: list[float],
                     width: int, height: int) -> dict[str, Any]:
    """One ``annotations_merged.json`` entry (to be stored under ``key.rel_video`` or ``str(key)``)."""
    return {"object": list(object_box_px), "target": list(target_box_px),
            "boxes": [list(object_box_px), list(target_box_px)],
            "image_size": {"width": int(width), "height": int(height)}, "video": key.rel_video}
