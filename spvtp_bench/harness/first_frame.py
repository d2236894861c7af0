"""First frames as a predictor sees them: the plain first frame, or the prompt boxes rendered on it.

One code path for test time (the runner's batches) and training time (``PredictorContext.train_dataset``),
so a model trains on exactly the pixels it is tested on. Which path a frame takes is fixed by the variant:

- variants that render nothing (``bbox``, ``point``, ``none``): valid frame 0 at model size, like every other
  frame (the frame cache's decode-and-resize; the same array as ``EgoSPTDataset``'s ``first_frame``);
- visual variants: the boxes, at the float32 values the batch's coordinates carry, are drawn on the
  source-resolution first frame (line width relative to the source size, see ``prompts``), then that frame is resized from RGB with ``resize_rgb``. Its untouched pixels
  can differ from the plain path's by resampling noise (resize after rather than during the YUV to RGB
  conversion); the frames of one variant at training and at test time never differ.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from .prompts import Box, Prompts, check_variant, render_boxes, rendered_roles


def _as_float32(box: Box) -> Box:
    """The box at float32 precision, the values ``SampleBatch.prompt_object`` carries."""
    x1, y1, x2, y2 = (float(v) for v in np.asarray(box, dtype=np.float32))
    return (x1, y1, x2, y2)


class FirstFrames:
    """The first frames of one dataset's episodes under one prompt variant, with small LRU caches.

    Args:
        ds: an ``EgoSPTDataset`` (with frames).
        variant: the prompt variant.
        keep_source: also return the source-resolution frame (for ``wants_source_first_frame``).
    """

    def __init__(self, ds: Any, variant: str, keep_source: bool = False) -> None:
        self.ds = ds
        self.variant = check_variant(variant)
        self.keep_source = keep_source
        self._source: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._rendered: collections.OrderedDict[tuple[Any, ...], tuple[np.ndarray, np.ndarray]] = collections.OrderedDict()

    def source(self, ep_i: int) -> np.ndarray:
        """(H, W, 3) uint8 first frame of episode ``ep_i`` at the video's own resolution, nothing drawn."""
        from ..data.dataset import EpisodeReader

        hit = self._source.get(ep_i)
        if hit is None:
            hit = EpisodeReader(self.ds.episodes[ep_i], self.ds.config).first_frame_source_resolution()
            self._source[ep_i] = hit
            while len(self._source) > 8:
                self._source.popitem(last=False)
        return hit

    def get(self, ep_i: int, prompts: Prompts) -> tuple[np.ndarray, np.ndarray | None]:
        """((S, S, 3) model-size first frame, (H, W, 3) source frame or None) of episode ``ep_i``."""
        from ..data.video import resize_rgb

        roles = rendered_roles(self.variant, prompts)
        if roles is None:
            model = np.asarray(self.ds.episode_frames(ep_i)[0])
            return model, (self.source(ep_i) if self.keep_source else None)
        # Draw the coordinates exactly as the batch carries them (float32), so pixels and numbers agree.
        drawn = tuple(None if r is None else _as_float32(r) for r in roles)
        key = (ep_i, drawn)
        hit = self._rendered.get(key)
        if hit is None:
            src = render_boxes(self.source(ep_i), *drawn)
            hit = (resize_rgb(src, self.ds.config.image_size, self.ds.config.resize), src)
            self._rendered[key] = hit
            while len(self._rendered) > 256:
                self._rendered.popitem(last=False)
        return hit[0], (hit[1] if self.keep_source else None)
