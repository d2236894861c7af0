"""Every quality check, each from a defect seeded into a copy of the synthetic dataset."""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.check import check_data_root
from spvtp_bench.data.episodes import scan_data_root
from spvtp_bench.data.writer import write_zarr_array

EP = "scene1/{task}/episode_000"


def first_key(root: Path) -> str:
    return sorted(json.loads((root / "annotations_merged.json").read_text()))[0]


def ep_dir(root: Path) -> Path:
    return root / Path(first_key(root)).parent


def key_of(root: Path) -> str:
    parts = Path(first_key(root)).parts
    return f"{parts[0]}/{parts[1]}/{parts[3]}"


def edit_annotation(root: Path, fn: Callable[[dict], None]) -> None:
    p = root / "annotations_merged.json"
    data = json.loads(p.read_text())
    fn(data)
    p.write_text(json.dumps(data))


def missing_video(root: Path) -> None:
    (ep_dir(root) / "camera_1.mp4").unlink()


def corrupt_video(root: Path) -> None:
    (ep_dir(root) / "camera_1.mp4").write_bytes(b"\x00not a video" * 100)


def truncated_video(root: Path) -> None:
    p = ep_dir(root) / "camera_1.mp4"
    p.write_bytes(p.read_bytes()[:300])


def missing_array(root: Path) -> None:
    shutil.rmtree(ep_dir(root) / "pose_interp")


def length_mismatch(root: Path) -> None:
    d = ep_dir(root)
    shutil.rmtree(d / "gripper_widths")
    write_zarr_array(d / "gripper_widths", np.full(10, 0.05))


def too_short(root: Path) -> None:
    import zarr

    d = ep_dir(root)
    arrays = {n: np.asarray(zarr.open_array(str(d / n), mode="r")[...])[:50] for n in ("valid_indices", "pose_interp", "gripper_widths")}
    for n, a in arrays.items():
        shutil.rmtree(d / n)
        write_zarr_array(d / n, a)


def rewrite_array(root: Path, name: str, fn: Callable[[np.ndarray], np.ndarray]) -> None:
    import zarr

    d = ep_dir(root)
    a = np.asarray(zarr.open_array(str(d / name), mode="r")[...])
    shutil.rmtree(d / name)
    write_zarr_array(d / name, fn(a.copy()))


def non_finite_pose(root: Path) -> None:
    def f(a: np.ndarray) -> np.ndarray:
        a[5, 0, 3] = np.nan
        return a

    rewrite_array(root, "pose_interp", f)


def pose_not_rigid(root: Path) -> None:
    def f(a: np.ndarray) -> np.ndarray:
        a[7, :3, :3] *= 1.5
        return a

    rewrite_array(root, "pose_interp", f)


def gripper_negative(root: Path) -> None:
    def f(a: np.ndarray) -> np.ndarray:
        a[3] = -0.01
        return a

    rewrite_array(root, "gripper_widths", f)


def valid_indices_unordered(root: Path) -> None:
    def f(a: np.ndarray) -> np.ndarray:
        a[4], a[5] = a[5], a[4]
        return a

    rewrite_array(root, "valid_indices", f)


def valid_indices_beyond_video(root: Path) -> None:
    rewrite_array(root, "valid_indices", lambda a: a + 1000)


def box_outside(root: Path) -> None:
    def f(data: dict) -> None:
        e = data[first_key(root)]
        e["object"] = e["boxes"][0] = [10.0, 10.0, 5000.0, 40.0]

    edit_annotation(root, f)


def box_inverted(root: Path) -> None:
    def f(data: dict) -> None:
        e = data[first_key(root)]
        e["target"] = e["boxes"][1] = [40.0, 30.0, 20.0, 10.0]

    edit_annotation(root, f)


def image_size_mismatch(root: Path) -> None:
    edit_annotation(root, lambda d: d[first_key(root)].__setitem__("image_size", {"width": 1920, "height": 1080}))


def annotation_without_episode(root: Path) -> None:
    def f(data: dict) -> None:
        data["scene1/put_fork9_to_plate9/episode_000"] = dict(data[first_key(root)], video="scene1/put_fork9_to_plate9/recording_output_processed/episode_000/camera_1.mp4")

    edit_annotation(root, f)


def episode_without_annotation(root: Path) -> None:
    edit_annotation(root, lambda d: d.pop(first_key(root)))


def name_mismatch(root: Path) -> None:
    edit_annotation(root, lambda d: d[first_key(root)].__setitem__("video", "scene2/other_task/recording_output_processed/episode_009/camera_1.mp4"))


def schema_violation(root: Path) -> None:
    edit_annotation(root, lambda d: d[first_key(root)].__setitem__("boxes", [[1, 2, 3, 4]]))


def boxes_disagree(root: Path) -> None:
    edit_annotation(root, lambda d: d[first_key(root)].__setitem__("boxes", [[1, 2, 3, 4], [5, 6, 7, 8]]))


DEFECTS = [
    (missing_video, "video_missing"),
    (corrupt_video, "video_unreadable"),
    (truncated_video, "video_unreadable"),
    (missing_array, "array_missing"),
    (length_mismatch, "length_mismatch"),
    (too_short, "too_short"),
    (non_finite_pose, "non_finite"),
    (pose_not_rigid, "pose_not_rigid"),
    (gripper_negative, "gripper_negative"),
    (valid_indices_unordered, "valid_indices_order"),
    (valid_indices_beyond_video, "valid_indices_range"),
    (box_outside, "box_invalid"),
    (box_inverted, "box_invalid"),
    (image_size_mismatch, "image_size_mismatch"),
    (annotation_without_episode, "episode_missing"),
    (episode_without_annotation, "prompt_missing"),
    (name_mismatch, "name_mismatch"),
    (schema_violation, "annotation_invalid"),
    (boxes_disagree, "annotation_invalid"),
]


def test_clean_dataset_passes(tiny_root: Path) -> None:
    report = check_data_root(tiny_root, deep=True)
    assert report.ok, [p.line() for p in report.problems]
    assert report.n_usable == report.n_found == 18


@pytest.mark.parametrize("defect, code", DEFECTS, ids=[d.__name__ for d, _ in DEFECTS])
def test_each_defect_is_reported(tiny_copy: Path, defect: Callable[[Path], None], code: str) -> None:
    defect(tiny_copy)
    report = check_data_root(tiny_copy)
    codes = {p.code for p in report.problems}
    assert code in codes, [p.line() for p in report.problems]
    for p in report.problems:
        assert p.key and p.what and p.fix
    result = CliRunner().invoke(main, ["check", str(tiny_copy)])
    assert result.exit_code == 1
    assert f"[{code}]" in result.output
    assert "Traceback" not in result.output


def test_loader_skips_with_reason_and_count(tiny_copy: Path, caplog: pytest.LogCaptureFixture) -> None:
    missing_array(tiny_copy)
    with caplog.at_level(logging.WARNING, logger="spvtp_bench.data"):
        index = scan_data_root(tiny_copy)
    assert len(index.episodes) == 17
    assert key_of(tiny_copy) in index.skipped_keys
    assert any("array_missing" in r.message for r in caplog.records)
    assert any("skipped 1 of 18 episodes" in r.message for r in caplog.records)


def test_json_report(tiny_copy: Path) -> None:
    box_outside(tiny_copy)
    result = CliRunner().invoke(main, ["check", str(tiny_copy), "--json"])
    assert result.exit_code == 1
    report = json.loads(result.output)
    assert report["ok"] is False and report["n_problems"] == 1
    assert report["problems"][0]["episode"] == key_of(tiny_copy)
    assert report["problems"][0]["code"] == "box_invalid"


def test_root_and_annotation_file_errors(tmp_path: Path, tiny_copy: Path) -> None:
    runner = CliRunner()
    r = runner.invoke(main, ["check", str(tmp_path / "nope")])
    assert r.exit_code == 2 and "data root does not exist" in r.output and "Traceback" not in r.output
    (tiny_copy / "annotations_merged.json").write_text("{not json")
    r = runner.invoke(main, ["check", str(tiny_copy)])
    assert r.exit_code == 2 and "annotations_merged.json" in r.output and "not valid JSON" in r.output
    (tiny_copy / "annotations_merged.json").unlink()
    r = runner.invoke(main, ["check", str(tiny_copy)])
    assert r.exit_code == 2 and "annotations file not found" in r.output


def test_deep_check_finds_missing_frames(tiny_copy: Path) -> None:
    import zarr

    d = ep_dir(tiny_copy)
    vi = np.asarray(zarr.open_array(str(d / "valid_indices"), mode="r")[...])
    # Re-encode a shorter video: the header frame count then disagrees with valid_indices.
    from spvtp_bench.data.video import decode_frames
    from spvtp_bench.data.writer import encode_video

    frames = decode_frames(d / "camera_1.mp4", np.arange(20), None)
    encode_video(d / "camera_1.mp4", frames)
    report = check_data_root(tiny_copy, deep=True)
    assert "valid_indices_range" in {p.code for p in report.problems}
    assert int(vi.max()) >= 20
