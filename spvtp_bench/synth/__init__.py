"""Synthetic EgoSPT: a procedural generator that writes the exact processed layout."""

from .generator import SCALES, generate, plan_episodes, read_truth

__all__ = ["SCALES", "generate", "plan_episodes", "read_truth"]
