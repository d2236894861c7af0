"""Samples exactly as the paper defines them.

Timing (strided steps, stride 3 over valid frames; step j is raw frame ``valid_indices[3 j]``)::

    step:   0 ........ t-K ... t-1   t   t+1 ............ t+H ... M-1
    model:  first frame  history(K)  current frame  | future chunk (H) -> target
            (I_0)        a_{t-K}..a_{t-1}  (I_t)    | a_{t+1} .. a_{t+H}

For an episode of M strided steps, samples exist for ``t = K .. M-1-H`` (``M - H - K`` samples).
Future action h (1..H) is ``[dp, rot6d(dR), g_{t+h}]`` from ``T_t^{-1} T_{t+h}``; history entry k
(K..1, oldest first) is the same from ``T_t^{-1} T_{t-k}`` with ``g_{t-k}``. The last sample of an
episode has ``is_final_chunk = True``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import actions_from_relative, relative_pose
from ..types import FloatArray, IntArray
from .config import SampleConfig
from .episodes import Episode


def sample_id(episode_key: str, t: int) -> str:
    """``"<scene>/<task>/<episode>@<t>"``."""
    return f"{episode_key}@{t}"


def parse_sample_id(sid: str) -> tuple[str, int]:
    """Split a sample id into (episode key, t)."""
    key, _, t = sid.rpartition("@")
    return key, int(t)


def sample_steps(n_strided: int, cfg: SampleConfig) -> IntArray:
    """(S,) the current steps t = K .. M-1-H of an episode with M strided steps (empty if too short)."""
    return np.arange(cfg.history, n_strided - cfg.horizon, dtype=np.int64)


def episode_actions(ep: Episode, cfg: SampleConfig) -> tuple[IntArray, FloatArray, FloatArray]:
    """All samples' targets and histories of one episode, vectorized.

    Returns:
        t: (S,) current steps.
        future: (S, H, 10) future actions ``a_{t+1..t+H}`` (meters, rot6d, meters).
        history: (S, K, 10) history actions ``a_{t-K..t-1}`` relative to ``T_t``.
    """
    T = ep.strided_poses
    g = ep.strided_gripper_m
    t = sample_steps(len(T), cfg)
    h = np.arange(1, cfg.horizon + 1)
    k = np.arange(cfg.history, 0, -1)
    T_t = T[t][:, None]
    fut_idx = t[:, None] + h[None, :]
    future = actions_from_relative(relative_pose(T_t, T[fut_idx]), g[fut_idx])
    if cfg.history:
        hist_idx = t[:, None] - k[None, :]
        history = actions_from_relative(relative_pose(T_t, T[hist_idx]), g[hist_idx])
    else:
        history = np.zeros((len(t), 0, 10))
    return t, future, history


def episode_states(poses: FloatArray, gripper_width_m: FloatArray) -> FloatArray:
    """Each strided pose in the end-effector frame of step 0, as ``[p (3, m), rot6d (6), g (m)]``.

    Args:
        poses: (M, 4, 4) world-frame end-effector poses of the strided steps, meters.
        gripper_width_m: (M,) gripper widths, meters.

    Returns:
        (M, 10) float64 states; row 0 is the identity pose (up to rounding) with ``g_0``.
    """
    T = np.asarray(poses, dtype=np.float64)
    return actions_from_relative(relative_pose(T[:1], T), gripper_width_m)


@dataclass(frozen=True)
class SampleRef:
    """Where a sample lives: its episode (index into the episode list) and current step t."""

    episode: int
    t: int
    sample_id: str
    is_final_chunk: bool


def build_sample_refs(episodes: list[Episode], cfg: SampleConfig) -> list[SampleRef]:
    """Every sample of the given episodes, in episode order then t order."""
    refs: list[SampleRef] = []
    for i, ep in enumerate(episodes):
        ts = sample_steps(ep.n_strided, cfg)
        key = str(ep.key)
        last = int(ts[-1]) if len(ts) else -1
        refs.extend(SampleRef(i, int(t), sample_id(key, int(t)), int(t) == last) for t in ts)
    return refs
