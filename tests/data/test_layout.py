"""Episode keys, annotation key normalisation and zarr formats."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.data.episodes import scan_data_root
from spvtp_bench.data.layout import EpisodeKey, normalise_episode_key
from spvtp_bench.errors import DataError


@pytest.mark.parametrize(
    "raw",
    [
        "scene1/put_fork1_to_plate1/episode_000",
        "scene1/put_fork1_to_plate1/recording_output_processed/episode_000",
        "scene1/put_fork1_to_plate1/recording_output_processed/episode_000/camera_1.mp4",
        "./scene1/put_fork1_to_plate1/recording_output_processed/episode_000/camera_1.mp4",
        "umi_day/output_data/scene1/put_fork1_to_plate1/recording_output_processed/episode_000/camera_1.mp4",
        "scene1\\put_fork1_to_plate1\\recording_output_processed\\episode_000\\camera_1.mp4",
        "/data/egospt/scene1/put_fork1_to_plate1/recording_output_processed/episode_000/",
    ],
    ids=["key", "folder", "video", "dot", "leading-folders", "backslashes", "absolute"],
)
def test_normalise_episode_key(raw: str) -> None:
    assert normalise_episode_key(raw) == EpisodeKey("scene1", "put_fork1_to_plate1", "episode_000")


@pytest.mark.parametrize("raw", ["episode_000", "a/b", "x/recording_output_processed/ep"])
def test_bad_keys(raw: str) -> None:
    with pytest.raises(DataError):
        normalise_episode_key(raw)


def test_zarr_format_3_arrays_are_read(tiny_copy: Path) -> None:
    import zarr

    ep = scan_data_root(tiny_copy).episodes[0]
    for name in ("valid_indices", "pose_interp", "gripper_widths"):
        arr = np.asarray(zarr.open_array(str(ep.directory / name), mode="r")[...])
        shutil.rmtree(ep.directory / name)
        z = zarr.create_array(store=str(ep.directory / name), shape=arr.shape, dtype=arr.dtype, zarr_format=3)
        z[...] = arr
    again = scan_data_root(tiny_copy).by_key()[str(ep.key)]
    np.testing.assert_array_equal(again.poses, ep.poses)
    np.testing.assert_array_equal(again.valid_indices, ep.valid_indices)
