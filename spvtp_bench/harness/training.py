"""Training samples of one prompt variant, shown exactly as the runner shows validation samples."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from typing import Any

from .first_frame import FirstFrames
from .prompts import Prompts, check_variant, coordinate_prompts


class TrainingSamples:
    """The training split under one prompt variant: what ``PredictorContext.train_dataset()`` returns.

    Item ``i`` is a ``spvtp_bench.data.dataset.Sample`` with these fields:

    - ``sample_id``: ``"<scene>/<task>/<episode>@<t>"``; ``scene``, ``task``, ``episode``: the key's parts;
      ``t``: the current strided step;
    - ``first_frame``: (S, S, 3) uint8, rendered by ``FirstFrames`` like the runner's ``batch.first_frame``
      (boxes drawn for the visual variants; None when the dataset has no frames);
    - ``current_frame``: (S, S, 3) uint8 frame at step t (None without frames);
    - ``prompt_object``/``prompt_target``: (4,) box, (2,) centre or (0,) float32, as ``batch.prompt_object``;
    - ``prompt_mask``: (2,) bool, as ``batch.prompt_mask``;
    - ``history``: (K, 10) float32 actions of steps t-K .. t-1 relative to the pose at t;
    - ``future``: (H, 10) float32, the target chunk ``a_{t+1} .. a_{t+H}``;
    - ``is_final_chunk``: bool, the last sample of its episode;
    - ``state``: (10,) float64, the pose of step t in the frame of step 0 with the width, as ``batch.state``.

    The correct prompts are used (interventions are a test-time probe), so ``prompt_mask`` is the same for
    every item: the variant's coordinate roles (``[True, True]`` for ``bbox``, ``point`` and
    ``vision_bbox_and_bbox``; ``[True, False]`` for ``object_only``; ``[False, True]`` for ``target_only``;
    ``[False, False]`` for ``none`` and ``vision_bbox``). A model fitted on these items sees a constant mask
    column; only the ``missing-*`` interventions show it another one. There is no ``first_frame_source``
    (``EpisodeReader(ds.episodes[e], ds.config).first_frame_source_resolution()`` gives one). ``episodes``, ``samples``, ``config``,
    ``manifest``, ``actions(episode)`` and any other attribute are those of the underlying dataset (so
    ``episode_frames(e)[0]`` is the plain first frame; items carry the rendered one). Picklable, for
    ``DataLoader`` workers.

    Args:
        dataset: an ``EgoSPTDataset`` (usually the training split).
        variant: the prompt variant.
    """

    def __init__(self, dataset: Any, variant: str) -> None:
        self.dataset = dataset
        self.variant = check_variant(variant)
        self._first = FirstFrames(dataset, self.variant) if dataset.has_frames else None

    @property
    def episodes(self) -> list[Any]:
        return self.dataset.episodes  # type: ignore[no-any-return]

    @property
    def samples(self) -> list[Any]:
        return self.dataset.samples  # type: ignore[no-any-return]

    @property
    def config(self) -> Any:
        return self.dataset.config

    @property
    def manifest(self) -> Any:
        return self.dataset.manifest

    def actions(self, episode: int) -> Any:
        """(t (S,), future (S, H, 10), history (S, K, 10)) of one episode, float32 (see ``EgoSPTDataset``)."""
        return self.dataset.actions(episode)

    def prepare_frames(self, progress: bool = False, workers: int | None = None) -> None:
        """Fill the frame cache for every training episode (see ``EgoSPTDataset.prepare_frames``)."""
        self.dataset.prepare_frames(progress=progress, workers=workers)

    def __getattr__(self, name: str) -> Any:
        if name == "dataset":  # not set yet (unpickling in a DataLoader worker): no recursion
            raise AttributeError(name)
        return getattr(self.dataset, name)  # root, split, episode_frames, ... of the underlying dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int) -> Any:
        s = self.dataset[i]
        ref = self.dataset.samples[i]
        p = Prompts(*self.dataset.episodes[ref.episode].annotation.normalised())
        po, pt, mask = coordinate_prompts(self.variant, [p])
        first = self._first.get(ref.episode, p)[0] if self._first is not None else None
        return replace(s, first_frame=first, prompt_object=po[0], prompt_target=pt[0], prompt_mask=mask[0])

    def __iter__(self) -> Iterator[Any]:
        for i in range(len(self)):
            yield self[i]
