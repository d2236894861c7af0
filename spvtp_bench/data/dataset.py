"""The Python API over samples: ``EgoSPTDataset`` (len/getitem) and ``EpisodeReader``.

No torch here; ``spvtp_bench.data.torch_dataset`` wraps this class for PyTorch users.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..types import BoolArray, Float32Array, UInt8Array
from ..values import quote
from .config import SampleConfig
from .episodes import Episode, EpisodeIndex, scan_data_root
from .frames import FrameCache, FrameSource
from .manifest import SplitManifest, load_manifest
from .samples import SampleRef, build_sample_refs, episode_actions, episode_states

log = logging.getLogger("spvtp_bench.data")

SPLITS = ("train", "val", "all")


@dataclass(frozen=True)
class Sample:
    """One SP-VTP sample.

    Attributes:
        sample_id: ``"<scene>/<task>/<episode>@<t>"``.
        scene, task, episode: names from the episode key.
        t: current strided step.
        first_frame: (S, S, 3) uint8 RGB, valid frame 0; None for a dataset opened with ``frames=False``.
        current_frame: (S, S, 3) uint8 RGB at strided step t; None likewise.
        prompt_object: (4,) float32 object box ``[x1, y1, x2, y2]`` normalised by the source image size
            (a variant's training samples, ``PredictorContext.train_dataset``, give its coordinate form).
        prompt_target: (4,) float32 target box, likewise.
        history: (K, 10) float32 actions ``a_{t-K..t-1}`` relative to ``T_t``.
        future: (H, 10) float32 target actions ``a_{t+1..t+H}``.
        is_final_chunk: True for the last sample of the episode.
        prompt_mask: (2,) bool, whether the object / target coordinate prompt is present (both here).
        state: (10,) float64 pose of step t in the end-effector frame of step 0 with the width at t
            (``SampleBatch.state``, ``samples.episode_states``).
    """

    sample_id: str
    scene: str
    task: str
    episode: str
    t: int
    first_frame: UInt8Array | None
    current_frame: UInt8Array | None
    prompt_object: Float32Array
    prompt_target: Float32Array
    history: Float32Array
    future: Float32Array
    is_final_chunk: bool
    prompt_mask: BoolArray = field(default_factory=lambda: np.ones(2, dtype=bool))
    state: np.ndarray | None = None


class EgoSPTDataset:
    """Samples of an EgoSPT data root, optionally restricted to one split of a manifest.

    Args:
        root: data root (``annotations_merged.json`` and the scene folders); ``~`` is expanded.
        manifest: a ``SplitManifest`` or a path to ``split_manifest.json`` (optional).
        split: ``"train"``, ``"val"`` or ``"all"`` (with a manifest); ignored without one.
        config: sample construction parameters.
        cache_dir: folder for the predecoded frame cache (``~`` is expanded); None decodes directly.
        frames: False to skip frames (trajectory-only use: targets, histories, prompts); samples then
            carry None frames, never stand-in pixels.
    """

    def __init__(
        self,
        root: str | Path,
        manifest: object | None = None,
        split: str = "val",
        config: SampleConfig | None = None,
        cache_dir: str | Path | None = None,
        frames: bool = True,
    ) -> None:
        self.config = config or SampleConfig()
        self.root = Path(root).expanduser()
        keys: list[str] | None = None
        self.manifest: SplitManifest | None = None
        if manifest is not None:
            if isinstance(manifest, (str, Path)):
                manifest = Path(manifest).expanduser()
            self.manifest = manifest if isinstance(manifest, SplitManifest) else load_manifest(manifest)  # type: ignore[arg-type]
            if split not in SPLITS:
                raise DataError(f"unknown split {quote(split, 80)}", fix=f"use one of {', '.join(SPLITS)}")
            keys = self.manifest.keys(split)
        self.split = split if manifest is not None else "all"
        self._attach(scan_data_root(self.root, self.config, keys=keys), frames, cache_dir)

    @classmethod
    def from_index(cls, index: EpisodeIndex, manifest: object | None = None, split: str = "val") -> EgoSPTDataset:
        """A trajectory-only dataset (``frames=False``) over episodes that did not come from a folder scan.

        ``spvtp-bench gt --synthetic`` builds its ground truth this way from the generator's arrays; the
        index must hold exactly the ``split`` episodes of ``manifest`` that passed the loader's checks.
        """
        self = cls.__new__(cls)
        self.config = index.config
        self.root = index.root
        self.manifest = manifest if isinstance(manifest, SplitManifest) else None
        self.split = split if self.manifest is not None else "all"
        self._attach(index, False, None)
        return self

    def _attach(self, index: EpisodeIndex, frames: bool, cache_dir: str | Path | None) -> None:
        self.index: EpisodeIndex = index
        self.episodes: list[Episode] = self.index.episodes
        self.samples: list[SampleRef] = build_sample_refs(self.episodes, self.config)
        self._actions: dict[int, tuple[np.ndarray, Float32Array, Float32Array]] = {}
        self._with_frames = frames
        cache = FrameCache(Path(cache_dir).expanduser()) if cache_dir is not None else None
        self.frame_source = FrameSource(self.config.image_size, self.config.resize, cache)

    def __len__(self) -> int:
        return len(self.samples)

    @property
    def has_frames(self) -> bool:
        """Whether samples carry frames (``frames=True``)."""
        return self._with_frames

    def actions(self, episode: int) -> tuple[np.ndarray, Float32Array, Float32Array]:
        """(t (S,), future (S, H, 10), history (S, K, 10)) of one episode, float32, memoised."""
        hit = self._actions.get(episode)
        if hit is None:
            t, fut, hist = episode_actions(self.episodes[episode], self.config)
            hit = (t, fut.astype(np.float32), hist.astype(np.float32))
            self._actions[episode] = hit
        return hit

    def episode_frames(self, episode: int) -> UInt8Array:
        """(M, S, S, 3) uint8 strided frames of one episode (step 0 is the first frame)."""
        ep = self.episodes[episode]
        return self.frame_source.frames(ep.video_path, ep.strided_frames)

    def prepare_frames(self, progress: bool = False, workers: int | None = None,
                       episodes: Iterable[int] | None = None) -> None:
        """Decode every episode (or only ``episodes``, indices) once into the frame cache (no-op without a cache).

        Episodes are decoded by ``workers`` threads (default: the CPU count, at most 4); PyAV decoding and
        file writes release the GIL, so decode and disk I/O of different videos overlap.
        """
        cache = self.frame_source.cache
        if cache is None:
            return
        import os
        from concurrent.futures import ThreadPoolExecutor

        from tqdm import tqdm

        n = workers or min(4, os.cpu_count() or 1)
        chosen = self.episodes if episodes is None else [self.episodes[i] for i in sorted(set(episodes))]
        jobs = [(ep.video_path, ep.strided_frames) for ep in chosen]
        for v, _ in jobs:  # hash serially: the memo is shared
            cache.content_hash(v)
        cfg = self.config
        with ThreadPoolExecutor(max_workers=n) as pool, tqdm(total=len(jobs), desc="frame cache", unit="ep",
                                                               disable=not progress) as bar:
            for _ in pool.map(lambda job: cache.build(job[0], job[1], cfg.image_size, cfg.resize), jobs):
                bar.update(1)
        cache.flush()

    def __getitem__(self, i: int) -> Sample:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} out of range for {len(self)} samples")
        ref = self.samples[i]
        ep = self.episodes[ref.episode]
        t0, fut, hist = self.actions(ref.episode)
        j = ref.t - int(t0[0])
        obj, tgt = ep.annotation.normalised()
        first: UInt8Array | None = None
        current: UInt8Array | None = None
        if self._with_frames:
            frames = self.episode_frames(ref.episode)
            first, current = np.asarray(frames[0]), np.asarray(frames[ref.t])
        return Sample(
            sample_id=ref.sample_id,
            scene=ep.key.scene,
            task=ep.key.task,
            episode=ep.key.episode,
            t=ref.t,
            first_frame=first,
            current_frame=current,
            prompt_object=np.asarray(obj, dtype=np.float32),
            prompt_target=np.asarray(tgt, dtype=np.float32),
            history=hist[j],
            future=fut[j],
            is_final_chunk=ref.is_final_chunk,
            state=episode_states(ep.strided_poses[[0, ref.t]], ep.strided_gripper_m[[0, ref.t]])[1],
        )

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield self[i]


class EpisodeReader:
    """Episode-level access: strided trajectory arrays, sample targets and frames of one episode."""

    def __init__(self, episode: Episode, config: SampleConfig | None = None, frame_source: FrameSource | None = None):
        self.episode = episode
        self.config = config or SampleConfig(stride=episode.stride)
        self.frame_source = frame_source or FrameSource(self.config.image_size, self.config.resize)

    def frames(self) -> UInt8Array:
        """(M, S, S, 3) uint8 strided frames, decoded in one pass."""
        return self.frame_source.frames(self.episode.video_path, self.episode.strided_frames)

    def first_frame_source_resolution(self) -> UInt8Array:
        """(H, W, 3) uint8 first frame at the video's own resolution."""
        from .video import decode_frames

        return decode_frames(self.episode.video_path, np.array([self.episode.first_frame_index]), None)[0]

    def actions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t (S,), future (S, H, 10), history (S, K, 10)) in float64."""
        return episode_actions(self.episode, self.config)
