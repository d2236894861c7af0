"""Multi-seed aggregation, the pairing of two sets of per-sample values, and the hierarchical paired bootstrap."""

from .bootstrap import BootstrapResult, draw_resamples, episode_totals, paired_bootstrap
from .pairing import PairedValues, SeedSet, UnpairedSeeds, UnpairedSeedsError, pair
from .seeds import mean_std_over_seeds

__all__ = ["BootstrapResult", "PairedValues", "SeedSet", "UnpairedSeeds", "UnpairedSeedsError", "draw_resamples",
           "episode_totals", "mean_std_over_seeds", "pair", "paired_bootstrap"]
