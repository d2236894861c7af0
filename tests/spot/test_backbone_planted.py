"""SPOT's backbone: the input normalisation is the weights' own (mean and std read apart, on a ViT whose
pretraining mean and std differ), and the last feature stage is the last one accepted."""

from __future__ import annotations

import numpy as np
import pytest

for _m in ("torch", "timm", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from spvtp_baselines.spot.backbone import Backbone, normalization  # noqa: E402

from spvtp_bench.errors import ConfigError  # noqa: E402
from tests.spot.factory import tiny_config  # noqa: E402

#: the ImageNet statistics timm gives DINOv2 ViTs (the tiny preset's backbone): mean and std differ per channel
IMAGENET_MEAN, IMAGENET_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


@pytest.fixture(scope="module")
def vit() -> Backbone:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        return Backbone(tiny_config()).eval()


def test_normalization_reads_mean_and_std_from_their_own_keys(vit: Backbone) -> None:
    pcfg = vit.model.pretrained_cfg
    assert tuple(pcfg["mean"]) == IMAGENET_MEAN and tuple(pcfg["std"]) == IMAGENET_STD  # the premise: they differ
    assert normalization(vit.model) == (IMAGENET_MEAN, IMAGENET_STD)
    assert vit.normalization == {"mean": list(IMAGENET_MEAN), "std": list(IMAGENET_STD)}


def test_a_model_without_statistics_gets_imagenets() -> None:
    assert normalization(torch.nn.Linear(1, 1)) == (IMAGENET_MEAN, IMAGENET_STD)


def test_preprocess_standardises_with_the_pretraining_statistics(vit: Backbone) -> None:
    """At the backbone's own input size (no resize): (x / 255 - mean) / std per channel."""
    s = vit.cfg.backbone_image_size
    frames = np.random.default_rng(0).integers(0, 256, (2, s, s, 3), dtype=np.uint8)
    got = vit.preprocess(torch.from_numpy(frames)).numpy()
    x = frames.astype(np.float64).transpose(0, 3, 1, 2) / 255.0
    want = (x - np.array(IMAGENET_MEAN)[None, :, None, None]) / np.array(IMAGENET_STD)[None, :, None, None]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)


def test_the_last_feature_stage_is_accepted_and_the_next_refused(vit: Backbone) -> None:
    n = len(vit.model.feature_info)
    assert n == 2  # the tiny ViT: stages 0 and 1
    last = Backbone(tiny_config(backbone_stage=n - 1))
    assert last.token_shape[1] == vit.token_shape[1]
    with pytest.raises(ConfigError, match=f"backbone_stage {n} does not exist.*stages 0 to {n - 1}"):
        Backbone(tiny_config(backbone_stage=n))
