"""The split manifests of the synthetic datasets, computed from the generator's episode plan (no rendering)."""

from __future__ import annotations

from ..data.layout import EpisodeKey
from ..data.manifest import SplitManifest
from ..protocol import build_manifest
from .generator import plan_episodes


def synthetic_manifest(scale: str, data_seed: int = 0, seed: int = 42, val_ratio: float = 0.1) -> SplitManifest:
    """The split of a synthetic dataset, computed from its episode plan (no rendering needed)."""
    keys = [EpisodeKey(p.scene, p.task, p.episode) for p in plan_episodes(scale, data_seed)]
    return build_manifest(keys, seed=seed, val_ratio=val_ratio)
