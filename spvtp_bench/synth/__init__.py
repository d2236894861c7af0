"""Synthetic EgoSPT: a procedural generator that writes the exact processed layout."""

from .generator import SCALES, generate, plan_episodes, read_truth, simulated_index
from .manifests import synthetic_manifest

__all__ = ["SCALES", "generate", "plan_episodes", "read_truth", "simulated_index", "synthetic_manifest"]
