"""Multi-seed aggregation and the hierarchical paired bootstrap."""

from .bootstrap import BootstrapResult, draw_resamples, episode_totals, paired_bootstrap
from .seeds import mean_std_over_seeds

__all__ = ["BootstrapResult", "draw_resamples", "episode_totals", "mean_std_over_seeds", "paired_bootstrap"]
