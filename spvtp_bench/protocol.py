"""The scene-task split manifest (paper Appendix C, "Split construction").

Episodes are grouped by scene and task. For each scene, its sorted task names are shuffled by a
generator seeded from ``(seed, scene)`` (``numpy.random.SeedSequence([seed, stable_int(scene)])``), and the
first ``n_val = clamp(floor(val_ratio * n_tasks), 1, n_tasks - 1)`` tasks go to validation with all of their
episodes, so every scene sits in both splits and no task straddles them. This is the paper's rule: 45 tasks per
scene at ratio 0.1 give 4 validation tasks per scene (12 tasks, its 257 validation episodes); a scene too small
for ``floor`` to reach one task still keeps one. (Before spvtp-bench 0.2 the count was rounded half up, which gave
5 tasks per scene and 317 episodes at full size; rule id ``scene-task, v1``. The current rule id is
``scene-task, v2``.) The product is floored with a 1e-9 tolerance so that e.g. ``0.29 * 100`` gives 29, not 28.

The manifest is JSON. Its ``sha256`` is taken over the canonical JSON (sorted keys, no whitespace) of every
field except ``sha256`` and ``created_with``; loading verifies it and refuses any episode in both splits.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .data.layout import EpisodeKey
from .errors import ConfigError, ManifestError
from .io import atomic_write_json, canonical_json, sha256_bytes, stable_int

MANIFEST_FORMAT = "spvtp-split-manifest"
MANIFEST_VERSION = 1
UNHASHED_FIELDS = ("sha256", "created_with")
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
                f"scene {scene!r} has {len(names)} task(s); a scene-task split needs at least 2 per scene",
                fix="add tasks to this scene or leave it out of the data root",
            )
        rng = np.random.default_rng(np.random.SeedSequence([seed, stable_int("scene", scene) % (2**63)]))
        order = [names[i] for i in rng.permutation(len(names))]
        out[scene] = sorted(order[: n_val_tasks(len(names), val_ratio)])
    return out


@dataclass(frozen=True)
class SplitManifest:
    """A frozen, hashed train/validation split."""

    content: dict[str, Any]

    @property
    def sha256(self) -> str:
        return str(self.content["sha256"])

    @property
    def params(self) -> dict[str, Any]:
        return dict(self.content["params"])

    def keys(self, split: str) -> list[str]:
        """Episode keys of ``"train"``, ``"val"`` or ``"all"``."""
        if split == "all":
            return sorted(self.content["train"]["episodes"] + self.content["val"]["episodes"])
        return list(self.content[split]["episodes"])

    def split_of(self) -> dict[str, str]:
        """Episode key -> ``"train"`` / ``"val"``."""
        return {k: s for s in ("train", "val") for k in self.content[s]["episodes"]}


def _hash_content(content: dict[str, Any]) -> str:
    return sha256_bytes(canonical_json({k: v for k, v in content.items() if k not in UNHASHED_FIELDS}))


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


def verify_manifest(content: dict[str, Any], where: str) -> SplitManifest:
    """Check format, hash and disjointness; return the manifest."""
    if not isinstance(content, dict) or content.get("format") != MANIFEST_FORMAT:
        raise ManifestError("not a split manifest (format field missing or wrong)", where=where,
                            fix="create one with `spvtp-bench split DATA_ROOT --out split_manifest.json`")
    for field in ("sha256", "params", "train", "val"):
        if field not in content:
            raise ManifestError(f"manifest lacks the {field!r} field", where=where, fix="regenerate the manifest")
    actual = _hash_content(content)
    if actual != content["sha256"]:
        raise ManifestError(
            f"manifest hash mismatch: recorded {str(content['sha256'])[:12]}..., content hashes to {actual[:12]}...",
            where=where,
            fix="the manifest was edited; regenerate it with `spvtp-bench split` instead of editing it",
        )
    both = sorted(set(content["train"]["episodes"]) & set(content["val"]["episodes"]))
    if both:
        raise ManifestError(f"{len(both)} episode(s) in both splits, first {both[0]}", where=where,
                            fix="regenerate the manifest with `spvtp-bench split`")
    return SplitManifest(content)


def load_manifest(path: str | Path) -> SplitManifest:
    """Read and verify ``split_manifest.json``."""
    p = Path(path)
    if not p.is_file():
        raise ManifestError("manifest file not found", where=str(p),
                            fix="create one with `spvtp-bench split DATA_ROOT --out split_manifest.json`")
    try:
        content = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ManifestError(f"not valid JSON ({exc})", where=str(p), fix="regenerate the manifest") from None
    return verify_manifest(content, str(p))


def write_manifest(manifest: SplitManifest, path: str | Path) -> None:
    """Write the manifest atomically."""
    atomic_write_json(path, manifest.content)


def manifest_for_root(root: str | Path, seed: int, val_ratio: float) -> SplitManifest:
    """Scan a data root and split its usable episodes."""
    from .data.episodes import scan_data_root

    index = scan_data_root(root)
    return build_manifest([e.key for e in index.episodes], seed=seed, val_ratio=val_ratio)


def synthetic_manifest(scale: str, data_seed: int = 0, seed: int = 42, val_ratio: float = 0.1) -> SplitManifest:
    """The split of a synthetic dataset, computed from its episode plan (no rendering needed)."""
    from .synth import plan_episodes

    keys = [EpisodeKey(p.scene, p.task, p.episode) for p in plan_episodes(scale, data_seed)]
    return build_manifest(keys, seed=seed, val_ratio=val_ratio)
