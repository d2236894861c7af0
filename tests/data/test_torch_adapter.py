"""The optional PyTorch adapter: items named and laid out like ``SampleBatch`` (runs where torch is installed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.data.dataset import EgoSPTDataset


def test_torch_dataset_items(tiny_root: Path) -> None:
    torch = pytest.importorskip("torch")
    from spvtp_bench.data.torch_dataset import make_torch_dataset
    from spvtp_bench.harness.api import SampleBatch

    ds = EgoSPTDataset(tiny_root)
    tds = make_torch_dataset(ds)
    assert len(tds) == len(ds)
    item = tds[3]
    assert item["first_frame"].shape == (224, 224, 3) and item["first_frame"].dtype == torch.uint8  # as SampleBatch
    np.testing.assert_array_equal(item["future"].numpy(), ds[3].future)
    np.testing.assert_array_equal(item["first_frame"].numpy(), ds[3].first_frame)
    batch = next(iter(torch.utils.data.DataLoader(tds, batch_size=4)))
    assert batch["history"].shape == (4, 4, 10) and batch["first_frame"].shape == (4, 224, 224, 3)
    assert batch["sample_ids"] == [ds.samples[i].sample_id for i in range(4)]
    batch_fields = set(SampleBatch.__dataclass_fields__) - {"variant", "condition", "first_frame_source"}
    assert batch_fields <= set(batch)  # every per-sample field of SampleBatch, by the same name
    no_frames = make_torch_dataset(EgoSPTDataset(tiny_root, frames=False))[0]
    assert "first_frame" not in no_frames and no_frames["prompt_mask"].tolist() == [True, True]


def test_a_samples_state_is_the_recorded_pose_of_step_t_in_the_frame_of_step_0(tiny_root) -> None:  # type: ignore[no-untyped-def]
    from spvtp_bench.data.samples import episode_states

    ds = EgoSPTDataset(tiny_root, frames=False)
    for i in (0, 7, len(ds) - 1):
        s = ds[i]
        ep = ds.episodes[ds.samples[i].episode]
        np.testing.assert_allclose(s.state, episode_states(ep.strided_poses, ep.strided_gripper_m)[s.t], atol=1e-12)
