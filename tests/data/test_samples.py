"""Sample construction against hand-computed relative poses and counts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.data import SampleConfig, build_sample_refs, scan_data_root
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.data.samples import parse_sample_id, sample_steps
from tests.helpers import handmade_root


def rz_rows(deg: float) -> list[float]:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return [c, -s, 0.0, s, c, 0.0]


@pytest.fixture()
def handmade(tmp_path: Path) -> Path:
    return handmade_root(tmp_path / "root")


def test_sample_count_is_M_minus_H_minus_K(handmade: Path) -> None:
    cfg = SampleConfig()
    ds = EgoSPTDataset(handmade, config=cfg, frames=False)
    ep = ds.episodes[0]
    assert ep.n_strided == 22  # rows 0, 3, ..., 63
    assert len(ds) == 22 - 16 - 4
    assert [s.t for s in ds.samples] == [4, 5]
    assert [s.is_final_chunk for s in ds.samples] == [False, True]
    assert ds.samples[0].sample_id == "sceneA/put_fork1_to_plate1/ep0@4"
    assert parse_sample_id(ds.samples[1].sample_id) == ("sceneA/put_fork1_to_plate1/ep0", 5)


@pytest.mark.parametrize("m, expected", [(20, 0), (21, 1), (60, 40)], ids=["too-short", "minimum", "paper-like"])
def test_sample_steps(m: int, expected: int) -> None:
    assert len(sample_steps(m, SampleConfig())) == expected


def test_future_and_history_by_hand(handmade: Path) -> None:
    ds = EgoSPTDataset(handmade, frames=False)
    s = ds[0]  # t = 4: strided step 4 is row 12, x = 0.12 m, heading 24 degrees
    assert s.future.shape == (16, 10) and s.history.shape == (4, 10)
    for h in range(1, 17):
        d = 0.03 * h  # world displacement along x, seen from a frame turned by 24 degrees
        expected = [d * np.cos(np.radians(24)), -d * np.sin(np.radians(24)), 0.0, *rz_rows(6 * h), 0.001 * 3 * (4 + h)]
        np.testing.assert_allclose(s.future[h - 1], expected, atol=1e-6)
    for row, k in enumerate(range(4, 0, -1)):  # oldest first
        d = -0.03 * k
        expected = [d * np.cos(np.radians(24)), -d * np.sin(np.radians(24)), 0.0, *rz_rows(-6 * k), 0.001 * 3 * (4 - k)]
        np.testing.assert_allclose(s.history[row], expected, atol=1e-6)


def test_prompts_normalised_by_source_size(handmade: Path) -> None:
    s = EgoSPTDataset(handmade, frames=False)[0]
    np.testing.assert_allclose(s.prompt_object, [4 / 32, 4 / 32, 12 / 32, 12 / 32])
    np.testing.assert_allclose(s.prompt_target, [16 / 32, 8 / 32, 30 / 32, 20 / 32])


def test_frames_are_first_valid_and_current(handmade: Path) -> None:
    ds = EgoSPTDataset(handmade, config=SampleConfig(image_size=16))
    s = ds[1]  # t = 5: row 15, raw frame 2 + 15 = 17 -> gray 51; first frame raw 2 -> gray 6
    assert s.first_frame.shape == (16, 16, 3) and s.first_frame.dtype == np.uint8
    assert abs(float(s.first_frame.mean()) - 6) < 3
    assert abs(float(s.current_frame.mean()) - 51) < 3


def test_configurable_horizon_history_stride(handmade: Path) -> None:
    cfg = SampleConfig(horizon=8, history=2, stride=2)
    ds = EgoSPTDataset(handmade, config=cfg, frames=False)
    assert ds.episodes[0].n_strided == 33
    assert len(ds) == 33 - 8 - 2
    s = ds[0]
    assert s.future.shape == (8, 10) and s.history.shape == (2, 10)
    np.testing.assert_allclose(np.linalg.norm(s.future[-1, :3]), 0.02 * 8, atol=1e-6)


def test_refs_match_counts_on_synthetic(tiny_root: Path) -> None:
    cfg = SampleConfig()
    idx = scan_data_root(tiny_root, cfg)
    refs = build_sample_refs(idx.episodes, cfg)
    assert len(refs) == sum(e.n_strided - cfg.horizon - cfg.history for e in idx.episodes)
    assert len({r.sample_id for r in refs}) == len(refs)


def test_data_layer_never_imports_torch(handmade: Path) -> None:
    import subprocess
    import sys

    code = (
        "import sys; from spvtp_bench.data.dataset import EgoSPTDataset; "
        f"ds = EgoSPTDataset({str(handmade)!r}, frames=False); ds[0]; "
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_frames_false_gives_no_stand_in_pixels(handmade: Path) -> None:
    s = EgoSPTDataset(handmade, frames=False)[0]
    assert s.first_frame is None and s.current_frame is None  # never all-zero frames a model could train on
    assert s.prompt_mask.tolist() == [True, True]


def test_paths_expand_the_home_folder(handmade: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The README's example passes ``cache_dir="~/.cache/spvtp"``: it must not create a folder named ``~``."""
    home, cwd = tmp_path / "home", tmp_path / "cwd"
    home.mkdir()
    cwd.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(cwd)
    (home / "data").symlink_to(handmade)
    ds = EgoSPTDataset("~/data", cache_dir="~/.cache/spvtp", config=SampleConfig(image_size=16))
    ds.prepare_frames()
    assert ds.root == home / "data"
    assert any((home / ".cache" / "spvtp").rglob("*.npy")) and not (cwd / "~").exists()
