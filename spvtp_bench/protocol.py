"""The scene-task split manifest (paper Appendix C, "Split construction").

Episodes are grouped by scene and task. For each scene, its sorted task names are shuffled by a
generator seeded from ``(seed, scene)`` (``numpy.random.SeedSequence([seed, stable_int(scene)])``), and the
first ``n_val = clamp(floor(val_ratio * n_tasks), 1, n_tasks - 1)`` tasks go to validation with all of their
episodes, so every scene sits in both splits and no task straddles them. This is the paper's rule: 45 tasks per
scene at ratio 0.1 give 4 validation tasks per scene (12 tasks, its 257 validation episodes); a scene too small
for ``floor`` to reach one task still keeps one. (Before spvtp-bench 0.2 the count was rounded half up, which gave
5 tasks per scene and 317 episodes at full size; rule id ``scene-task, v1``. The current rule id is
``scene-task, v2``.) The product is floored with a 1e-9 tolerance so that e.g. ``0.29 * 100`` gives 29, not 28.

The manifest file itself (format, hash, ``load_manifest``, ``write_manifest``) is ``data.manifest``; its names are
exported here too, so ``spvtp_bench.protocol`` is the one place a user imports the split from. The synthetic
datasets' manifests are ``synth.manifests.synthetic_manifest``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .data.layout import EpisodeKey
from .data.manifest import (
    MANIFEST_FORMAT,
    MANIFEST_VERSION,
    UNHASHED_FIELDS,
    SplitManifest,
    _hash_content,
    check_manifest_output,
    load_manifest,
    verify_manifest,
    write_manifest,
)
from .errors import ConfigError
from .io import stable_int
from .values import quote

__all__ = [
    "MANIFEST_FORMAT", "MANIFEST_VERSION", "SPLIT_RULE", "UNHASHED_FIELDS", "SplitManifest", "build_manifest",
    "check_manifest_output", "load_manifest", "manifest_for_root", "n_val_tasks", "split_tasks", "verify_manifest",
    "write_manifest",
]

#: recorded in every manifest; v1 rounded the validation task count half up
SPLIT_RULE = "scene-task, v2"


def n_val_tasks(n_tasks: int, val_ratio: float) -> int:
    """Validation tasks for a scene with ``n_tasks`` tasks."""
    return min(max(math.floor(val_ratio * n_tasks + 1e-9), 1), n_tasks - 1)


def split_tasks(keys: list[EpisodeKey], seed: int, val_ratio: float) -> dict[str, list[str]]:
    """Validation task names per scene. Raises ``ConfigError`` when a scene cannot sit in both splits."""
    if not 0.0 < val_ratio < 1.0:
        raise ConfigError(f"val ratio must be in (0, 1), got {val_ratio}", fix="pass e.g. --val-ratio 0.1")
    tasks: dict[str, set[str]] = defaultdict(set)
    for k in keys:
        tasks[k.scene].add(k.task)
    out: dict[str, list[str]] = {}
    for scene in sorted(tasks):
        names = sorted(tasks[scene])
        if len(names) < 2:
            raise ConfigError(
                f"scene {quote(scene, 80)} has {len(names)} task(s); a scene-task split needs at least 2 per scene",
                fix="add tasks to this scene or leave it out of the data root",
            )
        rng = np.random.default_rng(np.random.SeedSequence([seed, stable_int("scene", scene) % (2**63)]))
        order = [names[i] for i in rng.permutation(len(names))]
        out[scene] = sorted(order[: n_val_tasks(len(names), val_ratio)])
    return out


def build_manifest(keys: list[EpisodeKey], seed: int = 42, val_ratio: float = 0.1) -> SplitManifest:
    """Split episode keys by scene and task; see the module docstring for the rule."""
    if not keys:
        raise ConfigError("no usable episodes to split", fix="run `spvtp-bench check DATA_ROOT` first")
    val_tasks = split_tasks(keys, seed, val_ratio)
    splits: dict[str, list[EpisodeKey]] = {"train": [], "val": []}
    for k in sorted(set(keys)):
        splits["val" if k.task in val_tasks[k.scene] else "train"].append(k)

    def section(ks: list[EpisodeKey]) -> dict[str, Any]:
        tasks: dict[str, list[str]] = defaultdict(list)
        for k in ks:
            if k.task not in tasks[k.scene]:
                tasks[k.scene].append(k.task)
        return {
            "episodes": [str(k) for k in ks],
            "scenes": sorted(tasks),
            "tasks": {s: sorted(t) for s, t in sorted(tasks.items())},
            "paths": {str(k): k.rel_dir for k in ks},
        }

    content: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "params": {"seed": int(seed), "val_ratio": float(val_ratio), "rule": SPLIT_RULE},
        "n_episodes": {"train": len(splits["train"]), "val": len(splits["val"])},
        "train": section(splits["train"]),
        "val": section(splits["val"]),
    }
    content["sha256"] = _hash_content(content)
    content["created_with"] = f"spvtp-bench {__version__}"
    return verify_manifest(content, "<built>")


def manifest_for_root(root: str | Path, seed: int, val_ratio: float) -> SplitManifest:
    """Scan a data root and split its usable episodes."""
    from .data.episodes import scan_data_root

    index = scan_data_root(root)
    return build_manifest([e.key for e in index.episodes], seed=seed, val_ratio=val_ratio)
