"""The Predictor protocol, its lifecycle, and the batch a predictor sees. No torch here: numpy in, numpy out.

What a predictor sees for a sample at strided step t (10 Hz; raw video frames at 30 Hz, stride 3)::

    step:    0 ............ t-K ... t-1    t    | t+1 ........... t+H
    sees:    first_frame    history (K)    current_frame
    never:                                      | future frames, ground truth
    returns:                                    | predict(batch)[b] = a_{t+1} .. a_{t+H}

Each action is ``[dx, dy, dz, r1..r6, g]``: translation (meters) and rotation (rot6d = first two rows of R)
of ``T_t^{-1} T_{t+h}``, relative to the current end-effector frame, and the gripper width (meters).

Lifecycle (the harness keeps to it, and ``conformance`` checks the promises that rest on it)::

    construct(**options)     once per process (``--predictor-arg``; recorded as ``spvtp.predictor_options``)
    setup(context)           once per instance and context, before its first reset
    reset(seed)              before every pass over samples whose outputs must be reproducible
    predict(batch) ...       any number of times

- ``setup(context)`` fits whatever the model needs (statistics, a training run) on ``context.train_dataset()``.
  The context holds the data root, the split, the sample settings, the protocol id, the run's ``seed`` and
  its prompt ``variant``. One instance serves a whole command: every condition of ``interventions`` and every
  check of ``conformance`` share one ``setup``; each process of a sharded run calls it once. A later run of the
  same instance in the same process (Python API) calls it again only when the context differs (another seed,
  variant, split or protocol). A run with nothing left to predict (every part finished) calls neither hook.
- ``reset(seed)`` re-seeds: once at the start of every ``predict`` run (each condition of ``interventions``,
  each shard, each resume), and before each probe of ``conformance`` (1 + 1 + 1 + 1 + one per sample of the
  leakage probe). It must be cheap and must leave outputs independent of anything predicted before it.
- ``predict(batch)``: one chunk per sample, each depending only on that sample (batch size and order must
  not change it). Outputs must pass ``validate``'s contract checks (finite as float32, non-degenerate rot6d,
  gripper in [0, 0.2] m); the runner refuses the first batch that does not, naming the sample.

An exception raised by a hook (or by the constructor, the import of the predictor's file or its ``name``), and a
``SystemExit`` (``exit()``, ``sys.exit(0)``) raised there, is reported as one line (``PredictorError``, with the
sample id for ``predict``) and a non-zero exit; ``spvtp-bench --debug`` shows its full traceback.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from ..errors import ConfigError, PredictorError, SpvtpError

T = TypeVar("T")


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
        state: (B, 10) float64 ``[p (3, m), rot6d (6), g (m)]``: the end-effector pose of step t in its frame at
            step 0, and the gripper width at step t (``data.samples.episode_states``); past and present only.
            Float64, so a policy that anchors its output on it loses nothing. In the closed loop it is the
            executed pose and width. None only in batches built by hand.
        first_frame_source: a list of B (H_i, W_i, 3) uint8 arrays, each sample's first frame at its own
            video's resolution (same rendering as ``first_frame``), only when the predictor sets
            ``wants_source_first_frame = True``; else None. One array per sample, never padded, so a sample's
            array (and its shape, which normalised prompts scale by) does not depend on the batch it is in.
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
    first_frame_source: list[np.ndarray] | None = field(default=None, repr=False)
    state: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.sample_ids)

    @property
    def current_gripper_hint_m(self) -> np.ndarray:
        """(B,) the most recent gripper width in the history (step t-1), meters."""
        return self.history[:, -1, 9] if self.history.shape[1] else np.zeros(len(self))


@dataclass(frozen=True)
class PredictorContext:
    """What a predictor may use before predicting: the data root, the split, the sample settings and the run.

    Attributes:
        data_root: the EgoSPT data root.
        manifest: the ``SplitManifest`` of the run.
        config: the ``SampleConfig`` (H, K, stride, image size, resize).
        protocol_id: the protocol being predicted.
        seed: the run's seed (the one ``reset`` receives), for models that train in ``setup``.
        variant: the run's prompt variant; ``train_dataset()`` renders its first frames the same way.
        cache_dir: the frame cache the run uses (training frames are cached there too); None decodes directly.

    ``train_dataset()`` gives the training split; validation targets are never offered.
    """

    data_root: str
    manifest: Any
    config: Any
    protocol_id: str
    seed: int = 0
    variant: str = "vision_bbox_and_bbox"
    cache_dir: str | None = None

    def train_dataset(self, frames: bool = True, variant: str | None = None) -> Any:
        """The training samples as the harness would show them at test time, under ``variant``.

        Each item is a ``Sample`` whose ``first_frame`` is rendered exactly as the runner renders validation
        first frames (the same function: boxes drawn at source resolution for the visual variants, then
        resized), and whose ``prompt_object``/``prompt_target``/``prompt_mask`` take the variant's coordinate
        form ((4,) box, (2,) point or (0,)). The prompts are the correct ones (interventions are a test-time
        probe), so ``prompt_mask`` is the variant's constant mask on every item (both roles for the box and point
        variants): a model fitted on it sees a constant mask column. ``TrainingSamples`` lists every field of an
        item. ``frames=False`` skips decoding for trajectory-only use: ``first_frame`` and ``current_frame``
        are then None, never stand-in pixels.

        Args:
            frames: decode frames (default) or not.
            variant: the prompt variant (default: the run's, ``self.variant``).

        Returns:
            a ``TrainingSamples`` (len/getitem/iter, plus ``episodes``, ``samples`` and ``actions(episode)``
            of the underlying ``EgoSPTDataset``).
        """
        from ..data.dataset import EgoSPTDataset
        from .training import TrainingSamples

        ds = EgoSPTDataset(self.data_root, manifest=self.manifest, split="train", config=self.config,
                           cache_dir=self.cache_dir if frames else None, frames=frames)
        return TrainingSamples(ds, variant or self.variant)

    def setup_key(self) -> tuple[Any, ...]:
        """What makes two contexts the same for ``setup``: data, split, sample settings, protocol, seed, variant."""
        manifest = getattr(self.manifest, "sha256", None) or id(self.manifest)
        return (str(Path(self.data_root).expanduser().resolve()), manifest, self.config, self.protocol_id, self.seed,
                self.variant)


@runtime_checkable
class Predictor(Protocol):
    """Implement ``predict``; ``setup``, ``reset``, ``name`` and ``wants_source_first_frame`` are optional.

    - ``predict(batch: SampleBatch) -> (B, H, 10)`` float array, one chunk per sample, each depending only on
      that sample (batch size and order must not change it).
    - ``setup(context: PredictorContext)``: once per instance and context, before the first ``reset`` (fit on
      ``context.train_dataset()``); see the module docstring for the lifecycle.
    - ``reset(seed: int)``: re-seed, before every pass over samples (each run, each conformance probe).
    - ``name``: the model name written into the predictions' metadata.
    - ``wants_source_first_frame = True`` asks for ``batch.first_frame_source``.
    """

    def predict(self, batch: SampleBatch) -> np.ndarray: ...


_SETUP_MARK = "_spvtp_setup_key"


def _call(what: str, fn: Callable[..., T], *args: Any, where: str | None = None) -> T:
    """Call a predictor hook; an exception becomes one ``PredictorError`` line (traceback kept as its cause).

    ``SystemExit`` too: a predictor that calls ``exit(0)`` must not end the command with success and no output.
    ``KeyboardInterrupt`` passes through (the runner keeps finished parts for the rerun).
    """
    try:
        return fn(*args)
    except SpvtpError:
        raise  # a predictor's own user-facing error (bad checkpoint, option) already says what, where and the fix
    except (Exception, SystemExit) as exc:
        detail = f"{type(exc).__name__}: {exception_line(exc)}"
        raise PredictorError(f"the predictor's {what} raised {detail}", where=where,
                             fix="fix the predictor (spvtp-bench --debug shows the full traceback; "
                                 "finished parts are kept for the rerun)") from exc


def exception_line(exc: BaseException, limit: int = 200) -> str:
    """An exception's message on one line, cut to ``limit`` characters (a ``SyntaxError`` names its line)."""
    text = f"{exc.msg} (line {exc.lineno})" if isinstance(exc, SyntaxError) else str(exc)
    text = " ".join(text.split())
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit:,} more characters)"


def predictor_attr(predictor: Any, name: str, default: Any = None, where: str | None = None) -> Any:
    """``getattr(predictor, name, default)``, with a property that raises (or exits) reported as one line.

    Raises:
        PredictorError: reading the attribute raised something other than ``AttributeError`` (``where``, e.g.
            the predictor's file, leads the line).
    """
    def read() -> Any:
        return getattr(predictor, name, default)

    return _call(name, read, where=where)


def ensure_setup(predictor: Any, context: PredictorContext) -> bool:
    """Call ``predictor.setup(context)`` unless this instance was already set up with an equal context.

    Returns:
        True when ``setup`` ran.
    """
    if not callable(predictor_attr(predictor, "setup")):
        return False
    key = context.setup_key()
    if getattr(predictor, _SETUP_MARK, None) == key:
        return False
    _call("setup(context)", predictor.setup, context)
    try:
        setattr(predictor, _SETUP_MARK, key)
    except (AttributeError, TypeError):  # an object that refuses attributes is set up on every run
        pass
    return True


def reset_predictor(predictor: Any, seed: int) -> None:
    """Call ``predictor.reset(seed)`` when it has one."""
    if callable(predictor_attr(predictor, "reset")):
        _call(f"reset({seed})", predictor.reset, seed)


def predict_batch(predictor: Any, batch: SampleBatch) -> Any:
    """``predictor.predict(batch)``, with an exception reported against the batch's first sample id."""
    where = f"{batch.sample_ids[0]} (batch of {len(batch)})" if len(batch) else None
    return _call("predict(batch)", predictor.predict, batch, where=where)


def check_output(out: Any, batch: SampleBatch, horizon: int) -> np.ndarray:
    """Validate one ``predict`` result as ``validate`` would and return it as float64.

    Raises:
        ConfigError: wrong shape or dtype.
        SubmissionError: the contract checks of ``validate`` (``check_actions_batch``), with the sample id.
    """
    from ..submission import check_actions_batch

    arr = np.asarray(out)
    want = (len(batch), horizon, 10)
    if arr.shape != want:
        raise ConfigError(f"predict returned shape {arr.shape}, expected {want}",
                          where=batch.sample_ids[0] if len(batch) else None,
                          fix="return one (H, 10) chunk per sample of the batch")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ConfigError(f"predict returned dtype {arr.dtype}, expected a float array", fix="return float32 or float64")
    check_actions_batch(arr, batch.sample_ids)
    return arr.astype(np.float64)
