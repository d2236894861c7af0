"""``baselines/lerobot_policy.py`` without lerobot: the feature check, the states ``setup`` keeps and the gripper
clip of ``predict``, on a predictor built around a stub chunk (the parts of ``LeRobotPolicy`` that are plain
numpy). What needs a real LeRobot policy is in ``test_lerobot_predictor.py`` (Python >= 3.12)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from spvtp_baselines.lerobot_policy import LeRobotPolicy, check_features

from spvtp_bench.data.config import SampleConfig
from spvtp_bench.errors import ConfigError
from spvtp_bench.interop import lerobot as lr
from spvtp_bench.submission import GRIPPER_MAX_M

CFG = SampleConfig(image_size=64)


def _ft(kind: str, shape: tuple[int, ...]) -> Any:
    return SimpleNamespace(type=kind, shape=shape)


def _config(**inputs: Any) -> Any:
    return SimpleNamespace(input_features=inputs, output_features={lr.ACTION: _ft("ACTION", (10,))}, n_obs_steps=1)


def test_square_images_of_any_side_are_accepted() -> None:
    got = check_features(_config(**{lr.CAMERA: _ft("VISUAL", (3, 48, 48)), lr.STATE: _ft("STATE", (10,))}), "here")
    assert got == {lr.CAMERA: (3, 48, 48), lr.STATE: (10,)}


@pytest.mark.parametrize("shape", [(3, 64, 48), (3, 48, 64)], ids=["wide", "tall"])
def test_a_policy_on_non_square_images_is_refused(shape: tuple[int, int, int]) -> None:
    """The export writes S x S frames only: a policy trained on H != W frames cannot have been trained on it."""
    with pytest.raises(ConfigError, match=r"VISUAL \(3, S, S\)"):
        check_features(_config(**{lr.CAMERA: _ft("VISUAL", shape)}), "here")
    with pytest.raises(ConfigError, match=r"VISUAL \(3, S, S\)"):
        check_features(_config(**{lr.FIRST_FRAME: _ft("VISUAL", shape), lr.STATE: _ft("STATE", (10,))}), "here")


def _bare(horizon: int | None = None) -> LeRobotPolicy:
    """A ``LeRobotPolicy`` without a policy folder (``__init__`` would load LeRobot): the attributes ``setup``,
    ``_state`` and ``predict`` read."""
    p = LeRobotPolicy.__new__(LeRobotPolicy)
    p.image_side, p.resize_images, p.folder, p.seed, p.horizon = None, False, "stub", 0, horizon
    return p


def test_the_state_is_the_batchs_and_a_batch_without_one_is_refused() -> None:
    """The policy's state and anchor are ``SampleBatch.state`` (in the closed loop the executed pose, not the
    recording's); a hand-built batch without one is refused in one line naming the sample."""
    p = _bare()
    state = np.arange(20.0).reshape(2, 10) / 10.0
    batch = _Batch(["s/t/e@4", "s/t/e@5"], state)
    np.testing.assert_array_equal(p._state(batch, 1), state[1])
    assert p._state(batch, 1).dtype == np.float64
    with pytest.raises(ConfigError, match=r"the batch of 's/t/e@5' carries no state"):
        p._state(_Batch(["s/t/e@4", "s/t/e@5"]), 1)


class _Batch:
    def __init__(self, ids: list[str], state: np.ndarray | None = None) -> None:
        self.sample_ids = ids
        self.state = state

    def __len__(self) -> int:
        return len(self.sample_ids)


def test_predicted_gripper_widths_are_clipped_into_the_contracts_range() -> None:
    """A chunk predicting widths far outside [0, 0.2] m gives widths in it once the float32 output is widened:
    the ceiling is the largest float32 not above ``GRIPPER_MAX_M`` (float32(0.2) itself is above it)."""
    H = 4
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, :3, 3] = np.arange(9.0).reshape(3, 3) * 0.01
    states = lr.episode_states(poses, np.full(3, 0.05))
    p = _bare(horizon=H)
    chunk = np.repeat(states[2:3], H + 2, axis=0)
    chunk[:, 9] = [5.0, -1.0, 0.2, 0.1, 0.0, 1.0]
    p.observation = lambda batch, i: None  # type: ignore[method-assign]
    p.chunk = lambda obs, seed: chunk  # type: ignore[method-assign]
    out = p.predict(_Batch(["s/t/e@1", "s/t/e@2"], states[1:3]))
    assert out.shape == (2, H, 10) and out.dtype == np.float32
    g = out[..., 9].astype(np.float64)
    assert g.max() <= GRIPPER_MAX_M and g.min() >= 0.0
    top = float(np.nextafter(np.float32(GRIPPER_MAX_M), np.float32(0)))
    np.testing.assert_array_equal(g[0], [top, 0.0, top, np.float32(0.1)])
    assert float(np.float32(GRIPPER_MAX_M)) > GRIPPER_MAX_M  # why the ceiling is one float32 below it
