"""Frame decoding: one sequential pass per video, cache identical to direct decoding."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spvtp_bench.data import SampleConfig
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.data.frames import FrameCache
from spvtp_bench.data.video import DECODE_PASSES, decode_frames, probe_video


def test_cache_returns_arrays_identical_to_direct_decoding(tiny_root: Path, tmp_path: Path) -> None:
    cfg = SampleConfig(image_size=64)
    direct = EgoSPTDataset(tiny_root, config=cfg)
    cached = EgoSPTDataset(tiny_root, config=cfg, cache_dir=tmp_path / "cache")
    cached.prepare_frames()
    again = EgoSPTDataset(tiny_root, config=cfg, cache_dir=tmp_path / "cache")  # served from disk
    for i in range(len(direct.episodes)):
        a = direct.episode_frames(i)
        b = again.episode_frames(i)
        assert a.dtype == b.dtype == np.uint8
        np.testing.assert_array_equal(a, b)
    for i in (0, len(direct) // 2, len(direct) - 1):
        np.testing.assert_array_equal(direct[i].current_frame, again[i].current_frame)
        np.testing.assert_array_equal(direct[i].first_frame, again[i].first_frame)


def test_cache_key_depends_on_size_mode_and_content(tiny_copy: Path, tmp_path: Path) -> None:
    cache = FrameCache(tmp_path / "c")
    ds = EgoSPTDataset(tiny_copy, frames=False)
    ep = ds.episodes[0]
    p1 = cache.entry_path(ep.video_path, ep.strided_frames, 64, "squash")
    assert p1 != cache.entry_path(ep.video_path, ep.strided_frames, 32, "squash")
    assert p1 != cache.entry_path(ep.video_path, ep.strided_frames, 64, "center_crop")
    other = ds.episodes[1]
    ep.video_path.write_bytes(other.video_path.read_bytes())  # same path, new content
    assert cache.entry_path(ep.video_path, ep.strided_frames, 64, "squash") != p1


def test_full_pass_decodes_each_video_once(tiny_root: Path) -> None:
    DECODE_PASSES.clear()
    ds = EgoSPTDataset(tiny_root, config=SampleConfig(image_size=32))
    for _ in ds:
        pass
    assert len(DECODE_PASSES) == len(ds.episodes)
    assert set(DECODE_PASSES.values()) == {1}


def test_decode_order_and_repeats(tiny_root: Path) -> None:
    ds = EgoSPTDataset(tiny_root, frames=False)
    video = ds.episodes[0].video_path
    idx = np.array([10, 3, 10, 0])
    frames = decode_frames(video, idx, 32)
    ref = decode_frames(video, np.array([0, 3, 10]), 32)
    np.testing.assert_array_equal(frames[0], ref[2])
    np.testing.assert_array_equal(frames[1], ref[1])
    np.testing.assert_array_equal(frames[2], ref[2])
    np.testing.assert_array_equal(frames[3], ref[0])


def test_center_crop_and_source_resolution(tiny_root: Path) -> None:
    ds = EgoSPTDataset(tiny_root, frames=False)
    video = ds.episodes[0].video_path
    info = probe_video(video)
    full = decode_frames(video, np.array([0]), None)[0]
    assert full.shape == (info.height, info.width, 3)
    crop = decode_frames(video, np.array([0]), 32, "center_crop")[0]
    squash = decode_frames(video, np.array([0]), 32, "squash")[0]
    assert crop.shape == squash.shape == (32, 32, 3)
    assert not np.array_equal(crop, squash)
