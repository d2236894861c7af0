"""Test helpers: hand-built episodes with known poses and frames."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from spvtp_bench.data.layout import EpisodeKey
from spvtp_bench.data.writer import annotation_entry, write_episode
from spvtp_bench.geometry import rotation_about_axis


def gray_frames(n: int, size: int = 32) -> np.ndarray:
    """Frame i is uniform gray 3*i, so decoded frames reveal their index."""
    return np.repeat((3 * np.arange(n, dtype=np.uint8))[:, None, None, None], size * size * 3).reshape(n, size, size, 3)


def handmade_root(root: Path, n_rows: int = 66, start: int = 2, keys: list[str] | None = None) -> Path:
    """A data root whose episodes move 1 cm along world x and turn 2 degrees about z per valid frame.

    Valid frame j (array row j) is raw frame ``start + j``; gripper width is ``0.001 * j`` meters.
    """
    keys = keys or ["sceneA/put_fork1_to_plate1/ep0"]
    ann = {}
    for k in keys:
        key = EpisodeKey.parse(k)
        j = np.arange(n_rows)
        poses = np.tile(np.eye(4), (n_rows, 1, 1))
        poses[:, :3, :3] = rotation_about_axis(np.tile([0.0, 0.0, 1.0], (n_rows, 1)), np.radians(2.0 * j))
        poses[:, 0, 3] = 0.01 * j
        write_episode(root, key, gray_frames(start + n_rows + 3), start + j, poses, 0.001 * j)
        ann[str(key)] = annotation_entry(key, [4, 4, 12, 12], [16, 8, 30, 20], 32, 32)
    (root / "annotations_merged.json").write_text(json.dumps(ann))
    return root


def float_paths_note() -> str:
    """Why a synthetic protocol id can differ from the committed golden files on this machine.

    The generator's float64 ``sin``/``cos``/``exp``/``arctan2``/... run numpy's AVX-512 (X86_V4) code paths on CPUs that
    have them and other paths elsewhere; the last bits of the simulated poses differ, and the protocol id hashes
    those bytes exactly. The committed golden files were most likely made on an X86_V4 machine.
    """
    try:
        from numpy.lib.introspect import opt_func_info

        target = opt_func_info("^sin$", "float64")["sin"]["dd"]["current"]
    except Exception:  # older numpy: no introspection
        target = "unknown"
    return (f"numpy's float64 sin runs on the {target} code path here; the golden files were most likely made where "
            "it runs on X86_V4 (AVX-512), whose last bits differ: regenerate on such a machine, or make the generator's "
            "float math CPU-independent (see the closing notes)")
