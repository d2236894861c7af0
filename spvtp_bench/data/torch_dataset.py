"""A thin PyTorch ``Dataset`` over ``EgoSPTDataset`` (needs the ``[torch]`` extra)."""

from __future__ import annotations

from typing import Any

from .dataset import EgoSPTDataset


def make_torch_dataset(dataset: EgoSPTDataset) -> Any:
    """Wrap ``dataset`` so a ``torch.utils.data.DataLoader`` can batch it.

    Each item is a dict of tensors: ``first_frame`` and ``current_frame`` (3, S, S) uint8,
    ``prompt_object``/``prompt_target`` (4,), ``action_history`` (K, 10), ``future_actions`` (H, 10),
    ``is_final_chunk`` (bool) and ``sample_id`` (str).
    """
    import torch
    from torch.utils.data import Dataset

    class _TorchEgoSPT(Dataset):  # type: ignore[misc]
        def __len__(self) -> int:
            return len(dataset)

        def __getitem__(self, i: int) -> dict[str, Any]:
            s = dataset[i]
            return {
                "sample_id": s.sample_id,
                "first_frame": torch.from_numpy(s.first_frame.copy()).permute(2, 0, 1),
                "current_frame": torch.from_numpy(s.current_frame.copy()).permute(2, 0, 1),
                "prompt_object": torch.from_numpy(s.prompt_object),
                "prompt_target": torch.from_numpy(s.prompt_target),
                "action_history": torch.from_numpy(s.history),
                "future_actions": torch.from_numpy(s.future),
                "is_final_chunk": s.is_final_chunk,
            }

    return _TorchEgoSPT()
