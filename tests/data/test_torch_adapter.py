"""The optional PyTorch adapter (runs only where the [torch] extra is installed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.data.dataset import EgoSPTDataset


def test_torch_dataset_items(tiny_root: Path) -> None:
    torch = pytest.importorskip("torch")
    from spvtp_bench.data.torch_dataset import make_torch_dataset

    ds = EgoSPTDataset(tiny_root)
    tds = make_torch_dataset(ds)
    assert len(tds) == len(ds)
    item = tds[3]
    assert item["first_frame"].shape == (3, 224, 224) and item["first_frame"].dtype == torch.uint8
    np.testing.assert_array_equal(item["future_actions"].numpy(), ds[3].future)
    batch = next(iter(torch.utils.data.DataLoader(tds, batch_size=4)))
    assert batch["action_history"].shape == (4, 4, 10)
