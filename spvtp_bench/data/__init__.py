"""The EgoSPT data layer: layout, annotations, episodes, samples, frames, checks and statistics."""

from .config import SampleConfig
from .episodes import Episode, EpisodeIndex, load_episode, scan_data_root
from .layout import EpisodeKey, normalise_episode_key
from .samples import SampleRef, build_sample_refs, episode_actions

__all__ = [
    "Episode",
    "EpisodeIndex",
    "EpisodeKey",
    "SampleConfig",
    "SampleRef",
    "build_sample_refs",
    "episode_actions",
    "load_episode",
    "normalise_episode_key",
    "scan_data_root",
]
