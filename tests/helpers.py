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


def protocol_change_note() -> str:
    """What a synthetic protocol id that differs from the committed golden files means.

    The generator's float math is CPU-independent since generator version 4 (``synth/fmath.py``), so a different id
    means the generator, the split manifests or the protocol parameters changed.
    """
    return ("the synthetic data or protocol changed: if on purpose, bump GENERATOR_VERSION and regenerate "
            "protocols/synthetic-* and reference_results/synthetic-* (`spvtp-bench reference`, `spvtp-bench spot "
            "reference`); if not, a change made the generator's bytes depend on the machine (see synth/fmath.py)")
