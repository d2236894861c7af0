"""The dataset text against the statistics (``claims --paper`` only: results have no dataset numbers): Section 3
("EgoSPT"), the Experiments' setup and Appendix A ("Preprocessing and scale", "Scene and task coverage")."""

from __future__ import annotations

from ..model import Claim, Compute, Kind, Ref, Stated, Values

SECTION = "EgoSPT (Section 3)"
APPENDIX = "Dataset Documentation (Appendix A)"
#: the table name of the dataset refs (``Ref(DATASET_SOURCE, "statistics", NAME)``: ``DATASET[NAME]``)
DATASET_SOURCE = "dataset"
#: the paper's dataset numbers: name -> (value as printed, half a unit of its last printed digit: 0 for a count or a
#: design number, which are exact)
DATASET: dict[str, tuple[float, float]] = {
    "combinations": (45, 0.0), "episodes_per_combination_s1": (20, 0.0), "episodes_per_combination_s2": (20, 0.0),
    "subscenes_s3": (22, 0.0), "episodes_per_combination_s3": (1, 0.0),
    "episodes": (2841, 0.0), "episodes_s1": (931, 0.0), "episodes_s2": (919, 0.0), "episodes_s3": (991, 0.0),
    "samples": (112_856, 0.0), "samples_s1": (43_972, 0.0), "samples_s2": (35_902, 0.0), "samples_s3": (32_982, 0.0),
    "train_episodes": (2584, 0.0), "val_episodes": (257, 0.0), "train_samples": (102_832, 0.0),
    "val_samples": (10_024, 0.0), "mean_episode_steps": (59.7, 0.05), "mean_samples_per_episode": (39.7, 0.05),
    "horizon": (16, 0.0), "history": (4, 0.0), "video_seconds": (5, 0.0), "video_fps": (30, 0.0),
    "stride": (3, 0.0),
}
_DESIGN = ("combinations", "episodes_per_combination_s1", "episodes_per_combination_s2", "subscenes_s3",
           "episodes_per_combination_s3")


def statistics_refs(*names: str) -> dict[str, Ref]:
    """The refs of the dataset numbers ``names``, by name."""
    return {n: Ref(DATASET_SOURCE, "statistics", n) for n in names}


def _as_printed(*names: str) -> tuple[Stated, ...]:
    """The dataset numbers ``names`` as the paper prints them."""
    return tuple(Stated(DATASET[n][0], 1 if DATASET[n][1] else 0) for n in names)


def _per_scene(v: Values) -> list[float]:
    """Each scene's episodes by the design: combinations x episodes per combination (x subscenes)."""
    return [v["combinations"] * v["episodes_per_combination_s1"], v["combinations"] * v["episodes_per_combination_s2"],
            v["subscenes_s3"] * v["combinations"] * v["episodes_per_combination_s3"]]


def _dataset(cid: str, section: str, text: str, form: str, refs: dict[str, Ref], stated: tuple[Stated, ...],
             compute: Compute) -> Claim:
    """A claim of the dataset text: on no table, checked on the paper only."""
    return Claim(cid, None, section, text, form, refs, stated, compute=compute, paper_only=True, kind=Kind.DATASET)


CLAIMS = (
    _dataset(
        "ds-design-episodes", SECTION,
        "Scene 1 contains structured layouts with 45 object--target combinations and 20 episodes per combination [...] "
        "Scene 2 uses [...] the same 45 combinations and 20 episodes per combination [...] Scene 3 contains 22 "
        "randomly cluttered subscenes, each covering the 45 combinations with one episode per combination; against "
        "the 2,841 episodes (931 / 919 / 991 in Scenes 1 / 2 / 3) of the abstract and the statistics",
        "45 x 20 + 45 x 20 + 22 x 45 x 1 episodes, and per scene, are the statistics' counts",
        statistics_refs(*_DESIGN), _as_printed("episodes", "episodes_s1", "episodes_s2", "episodes_s3"),
        lambda v: [sum(_per_scene(v)), *_per_scene(v)]),
    _dataset(
        "ds-scene-episodes-total", APPENDIX,
        "The full dataset contains 931 episodes [...] from Scene 1, 919 episodes [...] from Scene 2, and 991 "
        "episodes [...] from Scene 3; EgoSPT contains 2,841 egocentric pick-and-place episodes",
        "the scenes' episodes add up to the total", statistics_refs("episodes_s1", "episodes_s2", "episodes_s3"),
        _as_printed("episodes"), lambda v: [v["episodes_s1"] + v["episodes_s2"] + v["episodes_s3"]]),
    _dataset(
        "ds-split-episodes-total", APPENDIX,
        "102,832 training samples from 2,584 episodes and 10,024 validation samples from 257 episodes; 2,841 episodes",
        "the splits' episodes add up to the total", statistics_refs("train_episodes", "val_episodes"),
        _as_printed("episodes"), lambda v: [v["train_episodes"] + v["val_episodes"]]),
    _dataset(
        "ds-scene-samples-total", APPENDIX,
        "931 episodes / 43,972 samples from Scene 1, 919 episodes / 35,902 samples from Scene 2, and 991 episodes / "
        "32,982 samples from Scene 3; 112,856 sliding-window trajectory samples in total",
        "the scenes' samples add up to the total", statistics_refs("samples_s1", "samples_s2", "samples_s3"),
        _as_printed("samples"), lambda v: [v["samples_s1"] + v["samples_s2"] + v["samples_s3"]]),
    _dataset(
        "ds-split-samples-total", APPENDIX,
        "112,856 sliding-window trajectory samples in total, including 102,832 training samples [...] and 10,024 "
        "validation samples", "the splits' samples add up to the total",
        statistics_refs("train_samples", "val_samples"), _as_printed("samples"),
        lambda v: [v["train_samples"] + v["val_samples"]]),
    _dataset(
        "ds-samples-per-episode", APPENDIX, "each episode yields 39.7 trajectory samples on average",
        "samples / episodes", statistics_refs("samples", "episodes"), _as_printed("mean_samples_per_episode"),
        lambda v: [v["samples"] / v["episodes"]]),
    _dataset(
        "ds-samples-from-length", APPENDIX,
        "The mean episode length after preprocessing is 59.7 trajectory steps, and each episode yields 39.7 "
        "trajectory samples on average", "an episode of M steps gives M - H - K samples (H = 16, K = 4)",
        statistics_refs("mean_episode_steps", "horizon", "history"), _as_printed("mean_samples_per_episode"),
        lambda v: [v["mean_episode_steps"] - v["horizon"] - v["history"]]),
    _dataset(
        "ds-steps-about-50", SECTION,
        "Each video is approximately five seconds long at 30 fps and is downsampled to 10 fps, yielding about 50 "
        "trajectory steps per episode; against a mean episode length of 59.7 steps in the statistics",
        "5 s x 30 fps / stride 3, and the statistics' mean episode length, are about 50 steps",
        statistics_refs("video_seconds", "video_fps", "stride", "mean_episode_steps"), (Stated(50, -1), Stated(50, -1)),
        lambda v: [v["video_seconds"] * v["video_fps"] / v["stride"], v["mean_episode_steps"]]),
    _dataset(
        "ds-samples-about-110k", SECTION,
        "Sliding-window training with horizon H=16 produces roughly 110K trajectory prediction samples",
        "the statistics' 112,856 samples are about 110K", statistics_refs("samples"), (Stated(110, -1, "K"),),
        lambda v: [v["samples"] / 1000.0]),
)
