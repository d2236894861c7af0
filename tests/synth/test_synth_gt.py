"""`spvtp-bench gt --synthetic`: the ground-truth bundle from the generator's arrays, without rendering video."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.video import DECODE_PASSES

BUNDLE_FILES = ("protocol.json", "samples.parquet", "episodes.parquet")


def test_bundle_is_byte_identical_to_the_rendered_datas(tiny_gt: Path, tiny_manifest_path: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import spvtp_bench.synth.generator as gen

    monkeypatch.setattr(gen, "render_episode", lambda *a, **k: pytest.fail("rendered a frame"))
    DECODE_PASSES.clear()
    out = tmp_path / "gt"
    r = CliRunner().invoke(main, ["gt", "--synthetic", "tiny", "--manifest", str(tiny_manifest_path), "--out", str(out),
                                  "--no-register"])
    assert r.exit_code == 0, r.output
    for name in BUNDLE_FILES:
        assert (out / name).read_bytes() == (tiny_gt / name).read_bytes(), name
    assert json.loads((out / "protocol.json").read_text())["protocol_id"] in r.output
    assert not DECODE_PASSES


def test_another_resolution_or_data_seed_is_another_protocol(tiny_gt: Path, tiny_manifest_path: Path,
                                                             tmp_path: Path) -> None:
    """The boxes (in pixels) enter the protocol id: --width must be synth's."""
    pid = json.loads((tiny_gt / "protocol.json").read_text())["protocol_id"]
    r = CliRunner().invoke(main, ["gt", "--synthetic", "tiny", "--width", "256", "--height", "144", "--manifest",
                                  str(tiny_manifest_path), "--out", str(tmp_path / "w"), "--no-register"])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "w" / "protocol.json").read_text())["protocol_id"] != pid
    r = CliRunner().invoke(main, ["gt", "--synthetic", "tiny", "--data-seed", "1", "--manifest", str(tiny_manifest_path),
                                  "--out", str(tmp_path / "s"), "--no-register"])
    assert r.exit_code == 2 and "not in synthetic tiny seed 1" in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("args, message", [
    ([], "either DATA_ROOT or --synthetic"),
    (["DATA", "--synthetic", "tiny"], "either DATA_ROOT or --synthetic"),
    (["DATA", "--width", "256"], "describe a synthetic dataset"),
    (["--synthetic", "tiny", "--width", "100"], "multiple of 128"),
], ids=["neither", "both", "width-without-synthetic", "bad-width"])
def test_option_errors(args: list[str], message: str, tiny_manifest_path: Path, tmp_path: Path) -> None:
    r = CliRunner().invoke(main, ["gt", *args, "--manifest", str(tiny_manifest_path), "--out", str(tmp_path / "g"),
                                  "--no-register"])
    assert r.exit_code == 2 and message in r.output and "Traceback" not in r.output, r.output


def test_blank_frames_change_only_the_videos(tiny_root: Path, tiny_gt: Path, tiny_manifest_path: Path,
                                             tmp_path: Path) -> None:
    """`synth --frames blank`: gray videos, every other file byte-identical, so the same ground truth and protocol;
    the demo does not take such a root for rendered data."""
    import numpy as np

    from spvtp_bench.data.video import decode_frames, probe_video
    from spvtp_bench.demo import _reusable

    blank = tmp_path / "blank"
    r = CliRunner().invoke(main, ["synth", str(blank), "--scale", "tiny", "--frames", "blank"])
    assert r.exit_code == 0, r.output
    rendered = sorted(p.relative_to(tiny_root) for p in tiny_root.rglob("*") if p.is_file())
    assert sorted(p.relative_to(blank) for p in blank.rglob("*") if p.is_file()) == rendered
    videos = [rel for rel in rendered if rel.suffix == ".mp4"]
    assert videos
    for rel in rendered:
        if rel.suffix == ".mp4":
            continue
        got, want = (blank / rel).read_bytes(), (tiny_root / rel).read_bytes()
        if rel.name == "synth_truth.json":
            meta, ref = json.loads(got), json.loads(want)
            assert meta.pop("frames") == "blank" and ref.pop("frames") == "rendered" and meta == ref
        else:
            assert got == want, rel
    for rel in videos[:2]:
        a, b = probe_video(blank / rel), probe_video(tiny_root / rel)
        assert (a.width, a.height, a.n_frames, a.fps) == (b.width, b.height, b.n_frames, b.fps)
        frames = decode_frames(blank / rel, np.arange(a.n_frames), None)
        assert np.abs(frames.astype(int) - 128).max() <= 2  # uniform gray, up to the codec
    out = tmp_path / "gt"
    r = CliRunner().invoke(main, ["gt", str(blank), "--manifest", str(tiny_manifest_path), "--out", str(out),
                                  "--no-register"])
    assert r.exit_code == 0, r.output
    for name in BUNDLE_FILES:
        assert (out / name).read_bytes() == (tiny_gt / name).read_bytes(), name
    assert _reusable(blank, "tiny", 0, frames="blank") and not _reusable(blank, "tiny", 0)
    assert _reusable(tiny_root, "tiny", 0) and not _reusable(tiny_root, "tiny", 0, frames="blank")
    r = CliRunner().invoke(main, ["synth", str(tmp_path / "x"), "--frames", "grey"])
    assert r.exit_code == 2 and "grey" in r.output and "Traceback" not in r.output
