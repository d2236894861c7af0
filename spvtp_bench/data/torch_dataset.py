"""A thin PyTorch ``Dataset`` over samples (needs the ``[torch]`` extra).

Its items use the names, dtypes and layout of ``spvtp_bench.harness.api.SampleBatch``, so a ``DataLoader``
batch reads like the batch a predictor gets at test time: ``batch["first_frame"]`` is (B, S, S, 3) uint8,
exactly as ``SampleBatch.first_frame``.
"""

from __future__ import annotations

from typing import Any


def make_torch_dataset(dataset: Any) -> Any:
    """Wrap ``dataset`` (an ``EgoSPTDataset``, or ``context.train_dataset(variant=...)``) for a ``DataLoader``.

    Each item is a dict:

    - ``sample_ids``: str (a ``DataLoader`` batch gives the list, like ``SampleBatch.sample_ids``);
    - ``first_frame``, ``current_frame``: (S, S, 3) uint8 tensors (absent when the dataset has no frames);
      from ``context.train_dataset()`` the first frame carries the variant's rendered boxes;
    - ``history``: (K, 10) float32; ``prompt_object``, ``prompt_target``: (4,), (2,) or (0,) float32;
      ``prompt_mask``: (2,) bool (from ``context.train_dataset()``: the correct prompt, so the same mask on
      every item, the variant's coordinate roles);
    - ``future``: (H, 10) float32, the target chunk; ``is_final_chunk``: bool;
    - ``state``: (10,) float64, the pose of step t in the frame of step 0 with the width (``SampleBatch.state``).

    ``SampleBatch.first_frame_source`` (a list of per-sample source-resolution frames) has no item here.

    Args:
        dataset: anything with ``len`` and ``__getitem__`` returning ``spvtp_bench.data.dataset.Sample``.

    Returns:
        a ``torch.utils.data.Dataset``.
    """
    import numpy as np
    import torch
    from torch.utils.data import Dataset

    class _TorchSamples(Dataset):  # type: ignore[misc]
        def __len__(self) -> int:
            return len(dataset)

        def __getitem__(self, i: int) -> dict[str, Any]:
            s = dataset[i]
            item: dict[str, Any] = {"sample_ids": s.sample_id}
            if s.first_frame is not None:
                item["first_frame"] = torch.from_numpy(np.array(s.first_frame, copy=True))
                item["current_frame"] = torch.from_numpy(np.array(s.current_frame, copy=True))
            item.update({
                "history": torch.from_numpy(np.array(s.history, copy=True)),
                "prompt_object": torch.from_numpy(np.array(s.prompt_object, copy=True)),
                "prompt_target": torch.from_numpy(np.array(s.prompt_target, copy=True)),
                "prompt_mask": torch.from_numpy(np.array(s.prompt_mask, copy=True)),
                "future": torch.from_numpy(np.array(s.future, copy=True)),
                "is_final_chunk": bool(s.is_final_chunk),
            })
            if s.state is not None:
                item["state"] = torch.from_numpy(np.array(s.state, copy=True))
            return item

    return _TorchSamples()
