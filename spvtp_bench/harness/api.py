"""The Predictor protocol and the batch a predictor sees. No torch here: numpy in, numpy out.

What a predictor sees for a sample at strided step t (10 Hz; raw video frames at 30 Hz, stride 3)::

    step:    0 ............ t-K ... t-1    t    | t+1 ........... t+H
    sees:    first_frame    history (K)    current_frame
    never:                                      | future frames, ground truth
    returns:                                    | predict(batch)[b] = a_{t+1} .. a_{t+H}

Each action is ``[dx, dy, dz, r1..r6, g]``: translation (meters) and rotation (rot6d = first two rows of R)
of ``T_t^{-1} T_{t+h}``, relative to the current end-effector frame, and the gripper width (meters).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import ConfigError


@dataclass(frozen=True)
class SampleBatch:
    """One batch of B samples, built by the harness identically for every predictor.

    Attributes:
        sample_ids: (B,) ``"<scene>/<task>/<episode>@<t>"``.
        variant: the prompt variant (``bbox``, ``point``, ``none``, ``vision_bbox``,
            ``vision_bbox_and_bbox``, ``object_only``, ``target_only``).
        first_frame: (B, S, S, 3) uint8 RGB first frame at model size; with the prompt boxes rendered on it
            for the visual variants (``vision_bbox``, ``vision_bbox_and_bbox``, ``object_only``, ``target_only``).
        current_frame: (B, S, S, 3) uint8 RGB frame at step t.
        history: (B, K, 10) float32 actions of steps t-K .. t-1 relative to the pose at t (oldest first).
        prompt_object: (B, 4) float32 normalised ``[x1, y1, x2, y2]`` (box variants), (B, 2) ``[x, y]`` box
            centre (``point``), or (B, 0) when the variant has no coordinate prompt. Absent roles are zeros.
        prompt_target: like ``prompt_object``, for the target.
        prompt_mask: (B, 2) bool, whether the object / target coordinate prompt is present.
        condition: the prompt condition (``correct`` or an intervention such as ``swap``).
        first_frame_source: (B, H, W, 3) uint8 first frames at the video's own resolution (same rendering as
            ``first_frame``), only when the predictor sets ``wants_source_first_frame = True``; else None.
            Frames of different resolutions are padded to the largest (bottom/right, zeros).
    """

    sample_ids: list[str]
    variant: str
    first_frame: np.ndarray
    current_frame: np.ndarray
    history: np.ndarray
    prompt_object: np.ndarray
    prompt_target: np.ndarray
    prompt_mask: np.ndarray
    condition: str = "correct"
    first_frame_source: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.sample_ids)

    @property
    def current_gripper_hint_m(self) -> np.ndarray:
        """(B,) the most recent gripper width in the history (step t-1), meters."""
        return self.history[:, -1, 9] if self.history.shape[1] else np.zeros(len(self))


@dataclass(frozen=True)
class PredictorContext:
    """What a predictor may use before predicting: the data root, the split and the sample settings.

    ``train_dataset()`` gives the training split (trajectories and prompts, no frames by default), for
    baselines that fit statistics or retrieve training chunks. Validation targets are never offered.
    """

    data_root: str
    manifest: Any
    config: Any
    protocol_id: str

    def train_dataset(self, frames: bool = False) -> Any:
        from ..data.dataset import EgoSPTDataset

        return EgoSPTDataset(self.data_root, manifest=self.manifest, split="train", config=self.config, frames=frames)


@runtime_checkable
class Predictor(Protocol):
    """Implement ``predict``; ``reset``, ``setup`` and ``name`` are optional.

    - ``predict(batch: SampleBatch) -> (B, H, 10)`` float array, one chunk per sample, each depending only on
      that sample (batch size and order must not change it).
    - ``reset(seed: int)`` is called once per run, before the first batch.
    - ``setup(context: PredictorContext)`` is called once before ``reset`` (fit statistics on training data).
    - ``name``: the model name written into the predictions' metadata.
    - ``wants_source_first_frame = True`` asks for ``batch.first_frame_source``.
    """

    def predict(self, batch: SampleBatch) -> np.ndarray: ...


def check_output(out: Any, batch: SampleBatch, horizon: int) -> np.ndarray:
    """Validate one ``predict`` result and return it as float64; raise ``ConfigError`` with the fix."""
    arr = np.asarray(out)
    want = (len(batch), horizon, 10)
    if arr.shape != want:
        raise ConfigError(f"predict returned shape {arr.shape}, expected {want}",
                          where=batch.sample_ids[0] if len(batch) else None,
                          fix="return one (H, 10) chunk per sample of the batch")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ConfigError(f"predict returned dtype {arr.dtype}, expected a float array", fix="return float32 or float64")
    if not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=(1, 2)))[0])
        raise ConfigError("predict returned NaN or Inf", where=batch.sample_ids[bad], fix="return finite values")
    return arr.astype(np.float64)
