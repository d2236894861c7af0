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
