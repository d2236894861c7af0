"""Frame decoding: one sequential pass per video, cache identical to direct decoding."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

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


def _one_entry(tiny_root: Path, cache_dir: Path) -> tuple[FrameCache, object, Path, np.ndarray]:
    ds = EgoSPTDataset(tiny_root, frames=False)
    ep = ds.episodes[0]
    cache = FrameCache(cache_dir)
    frames = np.array(cache.get(ep.video_path, ep.strided_frames, 32, "squash"))
    return cache, ep, cache.entry_path(ep.video_path, ep.strided_frames, 32, "squash"), frames


def _flip_byte(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x5A
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", ["flip", "truncate", "no-checksum", "empty"])
def test_damaged_cache_entry_is_detected_and_rebuilt(tiny_root: Path, tmp_path: Path, damage: str,
                                                     caplog: pytest.LogCaptureFixture) -> None:
    _, ep, path, frames = _one_entry(tiny_root, tmp_path / "cache")
    if damage == "flip":
        _flip_byte(path, path.stat().st_size - 1000)  # a pixel: still a loadable array, wrong content
    elif damage == "truncate":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif damage == "no-checksum":
        path.with_name(path.name + ".crc32").unlink()
        _flip_byte(path, path.stat().st_size - 10)
    else:
        path.write_bytes(b"")
    fresh = FrameCache(tmp_path / "cache")  # a new process: nothing verified yet
    with caplog.at_level("WARNING", logger="spvtp_bench.data"):
        got = fresh.get(ep.video_path, ep.strided_frames, 32, "squash")  # type: ignore[attr-defined]
    np.testing.assert_array_equal(got, frames)
    if damage == "no-checksum":  # an entry without its checksum (an older cache, a crash between the writes)
        assert path.with_name(path.name + ".crc32").exists()  # is simply rebuilt
    else:
        assert "rebuilding" in caplog.text and str(path) in caplog.text
    caplog.clear()
    again = FrameCache(tmp_path / "cache")
    with caplog.at_level("WARNING", logger="spvtp_bench.data"):
        np.testing.assert_array_equal(again.get(ep.video_path, ep.strided_frames, 32, "squash"), frames)  # type: ignore[attr-defined]
    assert "rebuilding" not in caplog.text  # the rebuilt entry is intact


def test_cache_info_and_clear(tiny_root: Path, tmp_path: Path) -> None:
    from click.testing import CliRunner

    from spvtp_bench.cli import main

    _, _, path, _ = _one_entry(tiny_root, tmp_path / "cache")
    (tmp_path / "cache" / "frames" / "keep-me.txt").write_text("not ours")
    r = CliRunner().invoke(main, ["cache", "info", "--cache-dir", str(tmp_path / "cache"), "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert info["entries"] == 1 and info["frames_directory"] == str(tmp_path / "cache" / "frames")
    assert info["bytes"] >= path.stat().st_size
    r = CliRunner().invoke(main, ["cache", "info", "--cache-dir", str(tmp_path / "cache")])
    assert "entries  1" in r.output and str(tmp_path / "cache" / "frames") in r.output
    r = CliRunner().invoke(main, ["cache", "clear", "--cache-dir", str(tmp_path / "cache")])
    assert r.exit_code == 0 and "removed 1 entries" in r.output, r.output
    assert not path.exists() and (tmp_path / "cache" / "frames" / "keep-me.txt").exists()
    r = CliRunner().invoke(main, ["cache", "info", "--cache-dir", str(tmp_path / "cache"), "--json"])
    assert json.loads(r.output)["entries"] == 0


def test_cache_dir_expands_tilde(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    cache = FrameCache("~/c")
    assert cache.directory == tmp_path / "c" / "frames" and not (tmp_path / "~").exists()


@pytest.mark.parametrize("landscape", [True, False], ids=["wide", "tall"])
def test_center_crop_takes_the_centre_square(landscape: bool) -> None:
    """Three bands (red | green | blue) along the long side: the centre square is the green band only."""
    from spvtp_bench.data.video import resize_rgb

    img = np.zeros((64, 192, 3), np.uint8)
    img[:, :64, 0] = 255
    img[:, 64:128, 1] = 255
    img[:, 128:, 2] = 255
    if not landscape:
        img = np.ascontiguousarray(img.transpose(1, 0, 2))
    crop = resize_rgb(img, 32, "center_crop").astype(int)
    assert crop.shape == (32, 32, 3)
    inner = crop[2:-2, 2:-2]  # away from the resampling filter's reach across the crop edge
    assert (inner[..., 1] > 200).all() and (inner[..., 0] < 40).all() and (inner[..., 2] < 40).all()
    squash = resize_rgb(img, 32, "squash").astype(int)
    red_side = squash[:, :8] if landscape else squash[:8, :]
    assert (red_side[..., 0] > 200).mean() > 0.5  # the squash keeps all three bands


def _count_calls(monkeypatch: pytest.MonkeyPatch, module: object, name: str) -> list[int]:
    calls: list[int] = []
    real = getattr(module, name)

    def counting(*a: object, **k: object) -> object:
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(module, name, counting)
    return calls


def test_a_checked_entry_is_served_again_without_reopening(tiny_root: Path, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The speed fix: after the first checked read, `get` costs two stats, not a hash, resolve, checksum and load."""
    import spvtp_bench.data.frames as frames_mod

    ds = EgoSPTDataset(tiny_root, frames=False)
    ep = ds.episodes[0]
    FrameCache(tmp_path / "c").build(ep.video_path, ep.strided_frames, 32, "squash")
    cache = FrameCache(tmp_path / "c")  # another process: the entry is not verified yet
    checksums = _count_calls(monkeypatch, frames_mod, "_file_checksum")
    loads = _count_calls(monkeypatch, frames_mod.np, "load")
    first = cache.get(ep.video_path, ep.strided_frames, 32, "squash")
    assert len(checksums) == 1  # checked once in this process
    n_loads = len(loads)
    monkeypatch.setattr(cache, "entry_path", lambda *a: pytest.fail("hashed and resolved again"))
    for _ in range(3):
        again = cache.get(ep.video_path, ep.strided_frames, 32, "squash")
    assert again is first and len(checksums) == 1 and len(loads) == n_loads


def test_a_fresh_entry_is_not_read_back_twice(tiny_root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Writing an entry computes its checksum from the file once; serving it then needs no second pass."""
    import spvtp_bench.data.frames as frames_mod

    ds = EgoSPTDataset(tiny_root, frames=False)
    ep = ds.episodes[0]
    cache = FrameCache(tmp_path / "c")
    checksums = _count_calls(monkeypatch, frames_mod, "_file_checksum")
    got = cache.get(ep.video_path, ep.strided_frames, 32, "squash")
    assert len(checksums) == 1
    np.testing.assert_array_equal(got, decode_frames(ep.video_path, ep.strided_frames, 32))


def test_a_changed_video_or_entry_is_never_served_from_memory(tiny_copy: Path, tmp_path: Path,
                                                              caplog: pytest.LogCaptureFixture) -> None:
    ds = EgoSPTDataset(tiny_copy, frames=False)
    ep, other = ds.episodes[0], ds.episodes[1]
    idx = ep.strided_frames[: min(len(ep.strided_frames), len(other.strided_frames))]
    cache = FrameCache(tmp_path / "c")
    before = np.array(cache.get(ep.video_path, idx, 32, "squash"))
    ep.video_path.write_bytes(other.video_path.read_bytes())  # same path, new content
    after = cache.get(ep.video_path, idx, 32, "squash")
    np.testing.assert_array_equal(after, decode_frames(ep.video_path, idx, 32))
    assert not np.array_equal(after, before)
    entry = cache.entry_path(ep.video_path, idx, 32, "squash")
    _flip_byte(entry, entry.stat().st_size - 1000)  # damaged after this cache checked and mapped it
    import os

    os.utime(entry, ns=(entry.stat().st_atime_ns, entry.stat().st_mtime_ns + 1_000_000))
    with caplog.at_level("WARNING", logger="spvtp_bench.data"):
        np.testing.assert_array_equal(cache.get(ep.video_path, idx, 32, "squash"), decode_frames(ep.video_path, idx, 32))
    assert "rebuilding" in caplog.text


def test_mapped_entries_are_bounded(tiny_root: Path, tmp_path: Path) -> None:
    """Each mapped entry holds a file descriptor: at most `open_entries_limit()` stay open."""
    from spvtp_bench.data.frames import open_entries_limit

    assert 16 <= open_entries_limit() <= 1024
    ds = EgoSPTDataset(tiny_root, frames=False)
    cache = FrameCache(tmp_path / "c")
    cache._open_max = 2
    for ep in ds.episodes[:4]:
        cache.get(ep.video_path, ep.strided_frames, 16, "squash")
    assert len(cache._open) == 2
