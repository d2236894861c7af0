"""The synthetic scene behind a data root's episode: its generator settings read once, each episode's world built
from the generator's own layout and checked against the recorded poses."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..data.episodes import Episode
from ..errors import ConfigError, DataError
from ..synth.generator import (
    GENERATOR_VERSION,
    TRUTH_FILE,
    EpisodePlan,
    Scale,
    plan_episodes,
    resolve_scale,
    simulate_episode,
)
from .world import World

#: the recorded poses of an episode must equal the generator's to this tolerance (m) for its twin to stand
POSE_TOLERANCE_M = 1e-9


@dataclass
class SyntheticTwin:
    """The generator settings of a synthetic data root (``synth_truth.json``) and the worlds of its episodes.

    Raises:
        ConfigError: the root holds no ``synth_truth.json`` (the twin needs the scene, which only ``synth``
            writes), or one of another generator version.
    """

    root: str | Path

    def __post_init__(self) -> None:
        self.root = Path(self.root).expanduser()
        f = self.root / TRUTH_FILE
        if not f.is_file():
            raise ConfigError(f"{self.root} is not a synthetic EgoSPT root (no {TRUTH_FILE}): the closed loop needs "
                              "the scene behind each video, which only `spvtp-bench synth` writes",
                              where=str(self.root), fix="pass a data root made by spvtp-bench synth")
        try:
            doc = json.loads(f.read_text())
            self.scale_name, self.seed = str(doc["scale"]), int(doc["seed"])
            self.version = int(doc["generator_version"])
            self.truth: dict[str, Any] = dict(doc["episodes"])
            self.scale: Scale = resolve_scale(self.scale_name, int(doc["width"]), int(doc["height"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"{f} is not a synth truth file ({type(exc).__name__}: {exc})", where=str(f),
                              fix="regenerate the data root with spvtp-bench synth") from None
        if self.version != GENERATOR_VERSION:
            raise ConfigError(f"{self.root} was made by generator version {self.version}; this twin rebuilds "
                              f"version {GENERATOR_VERSION}", where=str(f),
                              fix=f"regenerate it: spvtp-bench synth --scale {self.scale_name} --seed {self.seed}")

    @cached_property
    def plans(self) -> dict[str, EpisodePlan]:
        return {p.key: p for p in plan_episodes(self.scale_name, self.seed)}

    def simulate(self, key: str) -> dict[str, Any]:
        """``simulate_episode`` of episode ``key`` (layout, trajectory, arrays and truth)."""
        if key not in self.plans:
            raise DataError(f"episode {key} is not one of synthetic {self.scale_name} seed {self.seed}",
                            where=str(self.root), fix="use the manifest of the data root's own scale and seed")
        return simulate_episode(self.plans[key], self.seed, self.scale)

    def world(self, episode: Episode) -> tuple[World, dict[str, Any]]:
        """The world of ``episode`` at its start and the simulation it is built from.

        Raises:
            DataError: the recorded poses are not the generator's (the root was edited or made otherwise).
        """
        key = str(episode.key)
        sim = self.simulate(key)
        rec = np.asarray(episode.poses, dtype=np.float64)
        gen = np.asarray(sim["pose_interp"], dtype=np.float64)
        if rec.shape != gen.shape or not np.allclose(rec, gen, rtol=0.0, atol=POSE_TOLERANCE_M):
            raise DataError(f"the recorded poses of {key} are not those synth generates for it, so its scene is "
                            "unknown", where=str(episode.directory),
                            fix="use an unedited data root made by spvtp-bench synth")
        truth = sim["truth"]
        return World(sim["layout"], truth["object_id"], truth["target_id"]), sim
