"""Offline backbone weights and the feature cache: loading, one-line errors, cache = online, resume, sharing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

for _m in ("torch", "timm", "accelerate", "diffusers", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from spvtp_baselines.spot.backbone import Backbone, state_sha256  # noqa: E402
from spvtp_baselines.spot.data import HarnessSamples  # noqa: E402
from spvtp_baselines.spot.features import (  # noqa: E402
    FeatureStore,
    TokenMemo,
    build_features,
    cache_identity,
    frame_keys,
)

from spvtp_bench.data.config import SampleConfig  # noqa: E402
from spvtp_bench.errors import ConfigError  # noqa: E402
from tests.spot.factory import TINY_VIT, tiny_config  # noqa: E402


def test_weights_load_from_a_local_file_with_resampled_position_embeddings(vit_weights: Path) -> None:
    from safetensors.torch import load_file

    saved = load_file(str(vit_weights))
    bb = Backbone(tiny_config(), vit_weights)
    own = bb.model.state_dict()
    torch.testing.assert_close(own["patch_embed.proj.weight"], saved["patch_embed.proj.weight"])
    torch.testing.assert_close(own["blocks.1.mlp.fc2.weight"], saved["blocks.1.mlp.fc2.weight"])
    assert saved["pos_embed"].shape[1] == 1 + 16 and own["pos_embed"].shape[1] == 1 + 4  # 56 px -> 28 px
    assert state_sha256(bb.model) != state_sha256(Backbone(tiny_config()).model)  # not the random init


def test_weights_errors_name_the_expected_model(vit_weights: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="'vit_small_patch14_dinov2' not found"):
        Backbone(tiny_config(), tmp_path / "nope.safetensors")
    other = tiny_config(backbone_kwargs={"depth": 3, "embed_dim": 48, "num_heads": 2})
    with pytest.raises(ConfigError, match="do not fit timm model 'vit_small_patch14_dinov2'.*missing"):
        Backbone(other, vit_weights)
    truncated = tmp_path / "cut.safetensors"
    truncated.write_bytes(vit_weights.read_bytes()[:1000])
    with pytest.raises(ConfigError, match="cannot read the weights"):
        Backbone(tiny_config(), truncated)
    with pytest.raises(ConfigError, match="timm does not know the backbone 'vit_smal_patch14_dinov2'.*did you mean"):
        Backbone(tiny_config(backbone="vit_smal_patch14_dinov2"))


def test_nothing_downloads(monkeypatch: pytest.MonkeyPatch) -> None:
    """Creating the backbone never reaches for a hub, even for timm's pretrained names."""
    import huggingface_hub

    def refuse(*a: object, **k: object) -> None:
        raise AssertionError("download attempted")

    monkeypatch.setattr(huggingface_hub, "hf_hub_download", refuse)
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", refuse)
    Backbone(tiny_config())


@pytest.fixture(scope="module")
def train_samples(tiny_root: Path, tiny_manifest_path: Path) -> HarnessSamples:
    s = HarnessSamples(str(tiny_root), tiny_manifest_path, "train", "vision_bbox_and_bbox", SampleConfig(), None)
    return s


def _store(directory: Path, bb: Backbone) -> FeatureStore:
    return FeatureStore(directory, cache_identity(bb.cfg, state_sha256(bb.model), bb))


def test_cache_equals_online_and_is_built_once(train_samples: HarnessSamples, vit_weights: Path, tmp_path: Path) -> None:
    bb = Backbone(tiny_config(), vit_weights)
    store = _store(tmp_path / "f", bb)
    n_half = build_features(store, train_samples, bb, "p", chunk_samples=64, shard=(0, 2))
    n_rest = build_features(store, train_samples, bb, "p", chunk_samples=64, shard=(1, 2))
    batch = train_samples.batch(list(range(len(train_samples))))
    frames = np.concatenate([batch.first_frame, batch.current_frame])
    unique = len(np.unique(frame_keys(frames), axis=0))
    assert n_half > 0 and n_rest > 0 and n_half + n_rest == unique == len(store) == bb.frames_encoded
    assert build_features(store, train_samples, bb, "p", chunk_samples=64) == 0  # resumed: nothing left
    assert bb.frames_encoded == unique  # one backbone call per unique frame, in total
    idx = [0, 7, len(train_samples) - 1]
    b = train_samples.batch(idx)
    cached = store.get_many(frame_keys(b.current_frame)).astype(np.float32)
    with torch.no_grad():
        online = bb(torch.from_numpy(b.current_frame)).numpy()
    # fp16 on both sides; the float32 arithmetic of a batch of 3 vs a chunk of 64 may flip one fp16 step
    np.testing.assert_allclose(cached, online, rtol=2**-10, atol=1e-6)
    assert store.bytes_on_disk() > unique * np.prod(bb.token_shape) * 2  # fp16 tokens, on disk


def test_current_frames_are_shared_across_variants(tiny_root: Path, tiny_manifest_path: Path, vit_weights: Path,
                                                   tmp_path: Path) -> None:
    bb = Backbone(tiny_config(), vit_weights)
    store = _store(tmp_path / "f", bb)
    a = HarnessSamples(str(tiny_root), tiny_manifest_path, "train", "vision_bbox_and_bbox", SampleConfig(), None)
    build_features(store, a, bb, "a")
    b = HarnessSamples(str(tiny_root), tiny_manifest_path, "train", "bbox", SampleConfig(), None)
    assert build_features(store, b, bb, "b") == len(b.ds.episodes)  # only the plain first frames are new


def test_a_cache_of_another_backbone_is_refused(vit_weights: Path, tmp_path: Path) -> None:
    _store(tmp_path / "f", Backbone(tiny_config(), vit_weights))
    with pytest.raises(ConfigError, match="another backbone or size.*backbone_image_size"):
        _store(tmp_path / "f", Backbone(tiny_config(backbone_image_size=42), vit_weights))
    with pytest.raises(ConfigError, match="weights_sha256"):
        _store(tmp_path / "f", Backbone(tiny_config()))


def test_a_half_written_chunk_is_rebuilt(train_samples: HarnessSamples, vit_weights: Path, tmp_path: Path) -> None:
    bb = Backbone(tiny_config(), vit_weights)
    store = _store(tmp_path / "f", bb)
    build_features(store, train_samples, bb, "p", chunk_samples=128)
    victim = sorted((tmp_path / "f" / "chunks").glob("p-00000.npy"))[0]
    victim.write_bytes(victim.read_bytes()[:200])  # a crash mid-write would leave no keys file; a damaged one
    again = _store(tmp_path / "f", bb)
    assert not again.has_chunk("p-00000")
    assert build_features(again, train_samples, bb, "p", chunk_samples=128) > 0


def test_token_memo_encodes_each_frame_once(vit_weights: Path) -> None:
    bb = Backbone(tiny_config(), vit_weights)
    memo = TokenMemo(bb)
    frames = np.random.default_rng(0).integers(0, 256, (4, 32, 32, 3), dtype=np.uint8)
    first = memo.tokens(frames)
    again = memo.tokens(np.concatenate([frames[2:], frames[:2]]))
    assert bb.frames_encoded == 4
    torch.testing.assert_close(again, torch.cat([first[2:], first[:2]]))
    assert TINY_VIT["backbone"] == bb.cfg.backbone


def test_an_edited_chunk_is_a_miss_and_rebuilt_bit_for_bit(train_samples: HarnessSamples, vit_weights: Path,
                                                          tmp_path: Path) -> None:
    """A chunk whose tokens were zeroed keeps a valid .npy header and shape: only its sha256 tells, and it does."""
    bb = Backbone(tiny_config(), vit_weights)
    store = _store(tmp_path / "f", bb)
    build_features(store, train_samples, bb, "p", chunk_samples=128)
    victim = tmp_path / "f" / "chunks" / "p-00000.npy"
    before = victim.read_bytes()
    arr = np.load(victim)
    np.save(victim, np.zeros_like(arr), allow_pickle=False)
    again = _store(tmp_path / "f", bb)
    assert not again.has_chunk("p-00000") and again.has_chunk("p-00001")
    assert build_features(again, train_samples, bb, "p", chunk_samples=128) > 0
    assert victim.read_bytes() == before


def test_the_cache_does_not_depend_on_the_thread_count(train_samples: HarnessSamples, vit_weights: Path,
                                                       tmp_path: Path) -> None:
    """Frozen tokens are encoded at a fixed intra-op thread count: the identity and the bits are the same whatever
    torch's thread count is set to around them, and the identity names the kernels that made them."""
    from spvtp_baselines.spot.backbone import ENCODE_THREADS

    bb = Backbone(tiny_config(), vit_weights)
    frames = train_samples.batch(list(range(8))).current_frame
    before = torch.get_num_threads()
    got = {}
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            got[n] = (cache_identity(bb.cfg, state_sha256(bb.model), bb), bb(torch.from_numpy(frames)).numpy())
            assert torch.get_num_threads() == n  # restored after the encode
    finally:
        torch.set_num_threads(before)
    assert got[1][0] == got[2][0] and got[1][0]["kernels"]["threads"] == ENCODE_THREADS
    assert set(got[1][0]["kernels"]) == {"device", "cpu_capability", "torch", "timm", "threads"}
    assert got[1][1].tobytes() == got[2][1].tobytes()
