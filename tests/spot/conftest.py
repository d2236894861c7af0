"""Fixtures for the SPOT tests: a tiny random ViT saved to a local file and one tiny trained run.

Every test module here starts with ``pytest.importorskip`` of the ``[spot]`` extra, so the folder is skipped,
with the reason, where torch, timm, accelerate, diffusers or safetensors are missing.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def vit_weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random tiny ViT's weights saved at 56 px (loading at 28 px resamples the position embeddings)."""
    from safetensors.torch import save_file
    from spvtp_baselines.spot.backbone import create_timm_model
    from spvtp_baselines.spot.configuration import SpotConfig

    from tests.spot.factory import TINY_VIT

    model = create_timm_model(SpotConfig(**TINY_VIT, backbone_image_size=56, backbone_init_seed=7))
    path = tmp_path_factory.mktemp("weights") / "tiny_vit.safetensors"
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(path))
    return path


@pytest.fixture(scope="session")
def feature_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One feature cache shared by the tests' tiny runs (same backbone, so each frame is encoded once)."""
    return tmp_path_factory.mktemp("features") / "tiny-vit"


@pytest.fixture(scope="session")
def tiny_run(tiny_root: Path, tiny_manifest_path: Path, vit_weights: Path, feature_dir: Path,
             tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run (vision_bbox_and_bbox, 2 epochs) on the tiny synthetic protocol."""
    from tests.spot.factory import tiny_train, train_run

    out = tmp_path_factory.mktemp("runs") / "vbb"
    train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, tc=tiny_train(epochs=2))
    return out


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread() -> Iterator[None]:
    """One intra-op thread: tiny models gain nothing from more, and spinning threads crawl on a busy 2-core box."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
