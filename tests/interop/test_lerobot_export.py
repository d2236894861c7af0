"""``spvtp-bench export lerobot``: the export read back through LeRobot's own reader, and its refusals.

The tests that need lerobot (Python >= 3.12, the ``[lerobot]`` extra) skip without it; the rest (the missing
extra, the options, the output checks, the frame arithmetic) run everywhere. ``.ci/lerobot`` runs this file in a
3.12 environment with the extra.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.config import SampleConfig
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.errors import ConfigError, DataError, OutputError
from spvtp_bench.geometry import actions_from_relative, matrix_from_rot6d, relative_pose, rotation_about_axis
from spvtp_bench.harness.first_frame import FirstFrames
from spvtp_bench.harness.prompts import Prompts
from spvtp_bench.interop import lerobot as lr_export
from spvtp_bench.protocol import load_manifest

SIZE = 64  # small frames keep the export and the decoding quick; the default is the protocol's 224
CFG = SampleConfig(image_size=SIZE)


def _export_args(root: Path, manifest: Path, out: Path, *extra: str) -> list[str]:
    return ["export", "lerobot", str(root), "--manifest", str(manifest), "--out", str(out),
            "--image-size", str(SIZE), "--no-progress", *extra]


# ---- without lerobot ------------------------------------------------------------------------------------------


def _hide_lerobot(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("lerobot", "lerobot.datasets", "lerobot.datasets.lerobot_dataset"):
        monkeypatch.setitem(sys.modules, name, None)  # `import` then raises ImportError, as when it is absent


def test_missing_extra_is_one_line_and_writes_nothing(monkeypatch: pytest.MonkeyPatch, tiny_root: Path,
                                                      tiny_manifest_path: Path, tmp_path: Path) -> None:
    _hide_lerobot(monkeypatch)
    out = tmp_path / "lerobot"
    r = CliRunner().invoke(main, _export_args(tiny_root, tiny_manifest_path, out))
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "[lerobot] extra on Python >= 3.12" in lines[0] and "pip install 'spvtp-bench[lerobot]'" in lines[0]
    assert "Traceback" not in r.output
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_lerobot_older_than_0_7_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = types.ModuleType("lerobot.datasets.lerobot_dataset")
    fake.LeRobotDataset = object  # type: ignore[attr-defined]
    for name, mod in (("lerobot", types.ModuleType("lerobot")), ("lerobot.datasets", types.ModuleType("lerobot.datasets")),
                      ("lerobot.datasets.lerobot_dataset", fake)):
        monkeypatch.setitem(sys.modules, name, mod)
    monkeypatch.setattr(lr_export, "lerobot_version", lambda: "0.4.4")
    with pytest.raises(lr_export.MissingExtraError, match=r"lerobot 0\.4\.4 is installed.*>= 0\.7"):
        lr_export.require_lerobot()


@pytest.mark.parametrize(("option", "value", "message"), [
    ("--split", "test", "Invalid value for '--split'"),
    ("--variant", "vision_box", "Invalid value for '--variant'"),
], ids=["split", "variant"])
def test_bad_choice_is_a_usage_error(option: str, value: str, message: str, tiny_root: Path,
                                     tiny_manifest_path: Path, tmp_path: Path) -> None:
    r = CliRunner().invoke(main, _export_args(tiny_root, tiny_manifest_path, tmp_path / "o", option, value))
    assert r.exit_code == 2 and message in r.output
    assert "Traceback" not in r.output and not (tmp_path / "o").exists()


def test_plan_refuses_protected_and_foreign_outputs(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="EgoSPT data root"):
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, tiny_root / "lerobot", config=CFG)
    with pytest.raises(OutputError, match="EgoSPT data root"):
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, tiny_root, config=CFG)
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("mine")
    with pytest.raises(OutputError, match="non-empty folder that is not a LeRobot export"):
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, foreign, config=CFG)
    assert (foreign / "keep.txt").read_text() == "mine"
    with pytest.raises(ConfigError, match="repo id"):
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, tmp_path / "o", repo_id="no slash", config=CFG)
    with pytest.raises(ConfigError, match="unknown split"):
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, tmp_path / "o", split="test", config=CFG)


def test_plan_puts_training_first_and_names_the_splits(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    m = load_manifest(tiny_manifest_path)
    plan = lr_export.plan_lerobot_export(tiny_root, m, tmp_path / "o", config=CFG)
    keys = [str(plan.dataset.episodes[i].key) for i in plan.order]
    assert keys == sorted(m.keys("train")) + sorted(m.keys("val"))
    n_train, n = len(m.keys("train")), len(keys)
    assert plan.splits == {"train": f"0:{n_train}", "val": f"{n_train}:{n}"}
    assert plan.fps == 10 and not plan.up_to_date  # synthetic video is 30 fps, stride 3
    val = lr_export.plan_lerobot_export(tiny_root, m, tmp_path / "o", split="val", config=CFG)
    assert val.splits == {"val": f"0:{len(m.keys('val'))}"}  # no "train" range a loader could pick up by default


def test_plan_refuses_a_split_with_unusable_episodes(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    """Longer chunks make short episodes unusable: the export would then not be the manifest's split."""
    with pytest.raises(DataError, match=r"episode\(s\) of the all split are unusable.*too_short"):
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, tmp_path / "o",
                                      config=SampleConfig(image_size=SIZE, horizon=30))


def _fake_episode(fps: float) -> Any:
    return SimpleNamespace(video=SimpleNamespace(fps=fps))


def test_fps_is_the_source_rate_over_the_stride() -> None:
    assert lr_export.export_fps([_fake_episode(30.0)], 3) == 10
    assert lr_export.export_fps([_fake_episode(29.97), _fake_episode(29.97)], 3) == 10
    with pytest.raises(ConfigError, match="not a whole number"):
        lr_export.export_fps([_fake_episode(30.0)], 4)
    with pytest.raises(DataError, match="2 frame rates"):
        lr_export.export_fps([_fake_episode(30.0), _fake_episode(25.0)], 3)


def _reference_states(poses: np.ndarray, grip: np.ndarray) -> np.ndarray:
    """The slow, obvious version: ``R_0^T R_j`` and ``R_0^T (p_j - p_0)``, one step at a time."""
    R0, p0 = poses[0, :3, :3], poses[0, :3, 3]
    rows = []
    for T, g in zip(poses, grip):
        R = R0.T @ T[:3, :3]
        p = R0.T @ (T[:3, 3] - p0)
        rows.append([*p, *R[0], *R[1], g])
    return np.array(rows)


def test_episode_states_match_the_reference_on_random_poses() -> None:
    rng = np.random.default_rng(7)
    M = 25
    T = np.tile(np.eye(4), (M, 1, 1))
    T[:, :3, :3] = rotation_about_axis(rng.normal(size=(M, 3)), rng.uniform(-np.pi, np.pi, M))
    T[:, :3, 3] = rng.normal(scale=0.5, size=(M, 3))
    g = rng.uniform(0, 0.1, M)
    got = lr_export.episode_states(T, g)
    np.testing.assert_allclose(got, _reference_states(T, g), atol=1e-12)
    np.testing.assert_allclose(got[0, :9], [0, 0, 0, 1, 0, 0, 0, 1, 0], atol=1e-12)  # the identity


@pytest.mark.parametrize(("variant", "mask"), [
    ("bbox", [True, True]), ("vision_bbox_and_bbox", [True, True]), ("object_only", [True, False]),
    ("target_only", [False, True]), ("vision_bbox", [False, False]), ("none", [False, False]), ("point", [True, True]),
], ids=lambda v: str(v))
def test_prompt_arrays_follow_the_variant(variant: str, mask: list[bool], tiny_root: Path) -> None:
    ann = EgoSPTDataset(tiny_root, config=CFG, frames=False).episodes[0].annotation
    obj, tgt = (np.asarray(b, np.float32) for b in ann.normalised())
    po, pt, got_mask = lr_export.prompt_arrays(variant, ann)
    assert got_mask.tolist() == [float(m) for m in mask] and po.dtype == pt.dtype == got_mask.dtype == np.float32
    for box, want, present in ((po, obj, mask[0]), (pt, tgt, mask[1])):
        if not present:
            np.testing.assert_array_equal(box, np.zeros(4, np.float32))
        elif variant == "point":
            c = (want[:2] + want[2:]) / 2
            np.testing.assert_array_equal(box, np.concatenate([c, c]))
        else:
            np.testing.assert_array_equal(box, want)
    env = lr_export.prompt_env(po, pt, got_mask)  # LeRobot's ENV input: the three in one vector
    assert env.dtype == np.float32 and env.shape == (10,)
    np.testing.assert_array_equal(env, np.array([*po, *pt, *got_mask], np.float32))


def test_prompt_env_concatenates_along_the_last_axis() -> None:
    rng = np.random.default_rng(5)
    po, pt = rng.uniform(size=(3, 4)), rng.uniform(size=(3, 4))  # float64 in, float32 out
    mask = np.array([[True, False], [False, True], [True, True]])
    env = lr_export.prompt_env(po, pt, mask)
    assert env.dtype == np.float32 and env.shape == (3, 10)
    for i in range(3):
        np.testing.assert_array_equal(env[i], np.array([*po[i], *pt[i], *mask[i]], np.float32))


def test_environment_state_is_an_env_input_of_the_policy() -> None:
    """ACT and Diffusion Policy read ``observation.environment_state`` (LeRobot's ENV type) beside the state;
    the separate prompt keys stay STATE (which those policies ignore)."""
    feats = lr_export.lerobot_features(SIZE)
    env = feats[lr_export.PROMPT_ENV]
    assert lr_export.PROMPT_ENV == "observation.environment_state"
    assert env["dtype"] == "float32" and tuple(env["shape"]) == (10,) and len(env["names"]) == 10
    specs = lr_export.policy_input_specs(SIZE)
    assert specs[lr_export.PROMPT_ENV] == ("ENV", (10,))
    assert lr_export.PROMPT_ENV in lr_export.OBSERVATION_FEATURES
    for key in (lr_export.STATE, lr_export.PROMPT_OBJECT, lr_export.PROMPT_TARGET, lr_export.PROMPT_MASK):
        assert specs[key][0] == "STATE"
    assert [k for k, (kind, _) in specs.items() if kind == "ENV"] == [lr_export.PROMPT_ENV]


# ---- through LeRobot ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def exported(tiny_root: Path, tiny_manifest_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny protocol exported at 64 x 64 with the default variant (boxes drawn and given as coordinates)."""
    pytest.importorskip("lerobot", minversion="0.7")
    out = tmp_path_factory.mktemp("lerobot") / "egospt"
    r = CliRunner().invoke(main, _export_args(tiny_root, tiny_manifest_path, out))
    assert r.exit_code == 0, r.output
    assert f"wrote {out}: 18 episodes" in r.output and "at 10 fps (train episodes 0:12, val episodes 12:18)" in r.output
    return out


def _open(root: Path, **kw: Any) -> Any:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(lr_export.DEFAULT_REPO_ID, root=root, **kw)


def _episodes(ds: Any) -> list[tuple[int, int, int]]:
    """(episode index, first row, end row) of every LeRobot episode."""
    eps = ds.meta.episodes
    return [(int(eps[i]["episode_index"]), int(eps[i]["dataset_from_index"]), int(eps[i]["dataset_to_index"]))
            for i in range(ds.meta.total_episodes)]


@pytest.fixture(scope="module")
def source(tiny_root: Path, tiny_manifest_path: Path) -> EgoSPTDataset:
    return EgoSPTDataset(tiny_root, tiny_manifest_path, "all", CFG)


def test_boundaries_tasks_and_splits_are_the_manifests(exported: Path, source: EgoSPTDataset,
                                                        tiny_manifest_path: Path) -> None:
    m = load_manifest(tiny_manifest_path)
    ds = _open(exported)
    want_keys = sorted(m.keys("train")) + sorted(m.keys("val"))
    by_key = {str(e.key): e for e in source.episodes}
    assert ds.meta.fps == 10 and ds.meta.total_episodes == len(want_keys)
    assert ds.meta.info.splits == {"train": "0:12", "val": "12:18"}
    hf = ds.hf_dataset
    ep_col, split_col, raw_col = hf["egospt.episode"], hf["egospt.split"], hf["egospt.raw_frame"]
    frame_col, epi_col = hf["frame_index"], hf["episode_index"]
    split_of = m.split_of()
    tasks: dict[str, set[str]] = {}
    for (e, a, b), key in zip(_episodes(ds), want_keys):
        ep = by_key[key]
        assert b - a == ep.n_strided - 1  # one frame per strided step but the last (it has no next pose)
        assert {ep_col[i] for i in range(a, b)} == {key}
        assert {split_col[i] for i in range(a, b)} == {split_of[key]}
        assert [int(epi_col[i]) for i in range(a, b)] == [e] * (b - a)
        assert [int(frame_col[i]) for i in range(a, b)] == list(range(b - a))
        assert [int(raw_col[i]) for i in range(a, b)] == ep.strided_frames[:-1].tolist()
        assert ds.meta.episodes[e]["tasks"] == [ep.key.task]
        tasks.setdefault(ep.key.scene, set()).add(ep.key.task)
    for s in ("train", "val"):  # each split's episodes and tasks, by LeRobot's own episode ranges
        lo, hi = (int(v) for v in ds.meta.info.splits[s].split(":"))
        assert [ep_col[_episodes(ds)[e][1]] for e in range(lo, hi)] == sorted(m.keys(s))
    union = {sc: set(m.content["train"]["tasks"].get(sc, [])) | set(m.content["val"]["tasks"].get(sc, []))
             for sc in tasks}
    assert tasks == union
    assert lr_export.read_export_info(exported)["splits"] == ds.meta.info.splits


def test_state_action_and_prompts_per_frame(exported: Path, source: EgoSPTDataset) -> None:
    ds = _open(exported)
    hf = ds.hf_dataset.with_format("numpy")
    by_key = {str(e.key): i for i, e in enumerate(source.episodes)}
    for _, a, b in _episodes(ds):
        rows = hf[a:b]
        i = by_key[str(rows["egospt.episode"][0])]
        ep = source.episodes[i]
        # independently from the EgoSPT arrays: rows 0, stride, 2 stride, ... of pose_interp and gripper_widths
        rows_idx = np.arange(0, len(ep.valid_indices), CFG.stride)
        ref = _reference_states(ep.poses[rows_idx], ep.gripper_widths_m[rows_idx])
        state, action = np.stack(rows["observation.state"]), np.stack(rows["action"])
        assert state.dtype == action.dtype == np.float32
        np.testing.assert_allclose(state, ref[:-1], atol=1e-6, rtol=0)
        np.testing.assert_allclose(action, ref[1:], atol=1e-6, rtol=0)
        np.testing.assert_array_equal(state[1:], action[:-1])  # the action is the next frame's state, bit for bit
        np.testing.assert_array_equal(state[:, 9], ep.gripper_widths_m[rows_idx][:-1].astype(np.float32))
        sample = source[next(k for k, r in enumerate(source.samples) if r.episode == i)]  # the harness's sample
        for col, want in (("observation.prompt.object", sample.prompt_object),
                          ("observation.prompt.target", sample.prompt_target)):
            np.testing.assert_array_equal(np.stack(rows[col]), np.tile(want, (b - a, 1)))
        assert np.stack(rows["observation.prompt.mask"]).all()
        # LeRobot's ENV input: [object box, target box, mask] of the harness's sample, on every frame
        env = np.stack(rows["observation.environment_state"])
        assert env.dtype == np.float32 and env.shape == (b - a, 10)
        want_env = np.concatenate([np.asarray(sample.prompt_object, np.float32),
                                   np.asarray(sample.prompt_target, np.float32), np.ones(2, np.float32)])
        np.testing.assert_array_equal(env, np.tile(want_env, (b - a, 1)))
        np.testing.assert_array_equal(env, np.concatenate([np.stack(rows[c]) for c in (
            "observation.prompt.object", "observation.prompt.target", "observation.prompt.mask")], axis=1))


def test_lerobot_reads_the_environment_state_as_env(exported: Path) -> None:
    """What lerobot-train derives from the export's metadata (``dataset_to_policy_features``) is what
    ``policy_input_specs`` says: the prompt vector as ENV (10,), the other vectors STATE; an item carries it."""
    from lerobot.utils.feature_utils import dataset_to_policy_features

    ds = _open(exported)
    ft = ds.meta.features["observation.environment_state"]
    assert ft["dtype"] == "float32" and tuple(ft["shape"]) == (10,)
    feats = dataset_to_policy_features(ds.meta.features)
    got = {k: (v.type.value, tuple(v.shape)) for k, v in feats.items() if k.startswith("observation.")}
    assert got == lr_export.policy_input_specs(SIZE)
    assert got["observation.environment_state"] == ("ENV", (10,))
    item = ds[0]
    row = ds.hf_dataset.with_format("numpy")[0]
    np.testing.assert_array_equal(item["observation.environment_state"].numpy(),
                                  np.concatenate([row["observation.prompt.object"], row["observation.prompt.target"],
                                                  row["observation.prompt.mask"]]))


def _pose(x: np.ndarray) -> np.ndarray:
    """(..., 4, 4) from (..., 10) ``[p, rot6d]`` rows (Gram-Schmidt, as the metrics decode)."""
    T = np.tile(np.eye(4), x.shape[:-1] + (1, 1))
    T[..., :3, :3] = matrix_from_rot6d(x[..., 3:9])
    T[..., :3, 3] = x[..., :3]
    return T


def test_a_16_action_chunk_is_the_protocols_target(exported: Path, source: EgoSPTDataset) -> None:
    """LeRobot's own chunking (``delta_timestamps``, as a policy's config asks for it) gives, from frame t, the
    next 16 poses; relative to frame t's state they are sample t's target ``a_{t+1..t+16}``, never padded."""
    H = CFG.horizon
    ds = _open(exported, delta_timestamps={"action": [k / 10 for k in range(H)]})
    by_key = {str(e.key): i for i, e in enumerate(source.episodes)}
    for _, a, _end in _episodes(ds)[::5]:  # a few episodes: each frame decodes its video
        first = ds.hf_dataset[a]
        i = by_key[first["egospt.episode"]]
        t0, future, _ = source.actions(i)
        for t in (int(t0[0]), int(t0[-1])):  # the first and the final chunk
            item = ds[a + t]
            assert not item["action_is_pad"].any()
            chunk = item["action"].numpy().astype(np.float64)
            state = item["observation.state"].numpy().astype(np.float64)
            rel = actions_from_relative(relative_pose(_pose(state), _pose(chunk)), chunk[:, 9])
            np.testing.assert_allclose(rel, future[t - int(t0[0])], atol=2e-5)


def test_frames_are_the_harness_frames(exported: Path, source: EgoSPTDataset) -> None:
    """Camera frames within the codec's tolerance (LeRobot's default AV1, CRF 30) and in step: each episode's
    decoded frames are closer to their own steps than to the neighbouring ones. The first frame is a lossless
    image: exactly the harness's rendering, with the prompt boxes drawn."""
    ds = _open(exported)
    by_key = {str(e.key): i for i, e in enumerate(source.episodes)}
    first_frames = FirstFrames(source, lr_export.DEFAULT_VARIANT)
    errors = []
    for _, a, b in _episodes(ds):
        i = by_key[ds.hf_dataset[a]["egospt.episode"]]
        want = source.episode_frames(i).astype(np.float64)
        items = [ds[k] for k in range(a, b)]
        got = np.stack([np.rint(it["observation.images.camera"].permute(1, 2, 0).numpy() * 255) for it in items])
        assert got.shape == (b - a, SIZE, SIZE, 3)
        err = np.abs(got - want[: b - a]).mean(axis=(1, 2, 3))
        shifted = np.abs(got[1:] - want[: b - a - 1]).mean(), np.abs(got[:-1] - want[1 : b - a]).mean()
        assert err.mean() < min(shifted)
        errors.append(err)
        ep = source.episodes[i]
        rendered = first_frames.get(i, Prompts(*ep.annotation.normalised()))[0]  # type: ignore[arg-type]
        for it in (items[0], items[-1]):
            first = np.rint(it["observation.images.first_frame"].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
            np.testing.assert_array_equal(first, rendered)
        assert not np.array_equal(rendered, source.episode_frames(i)[0])  # the boxes are drawn on it
    per_frame = np.concatenate(errors)
    assert per_frame.max() < 12 and per_frame.mean() < 6  # mean absolute error, of 255


def test_a_rerun_writes_nothing_and_other_inputs_need_overwrite(exported: Path, tiny_root: Path,
                                                                 tiny_manifest_path: Path) -> None:
    info = exported / lr_export.EXPORT_INFO
    stamp = info.stat().st_mtime_ns
    r = CliRunner().invoke(main, _export_args(tiny_root, tiny_manifest_path, exported))
    assert r.exit_code == 0 and f"unchanged {exported}" in r.output
    assert info.stat().st_mtime_ns == stamp
    other = exported.parent / "other"
    r = CliRunner().invoke(main, _export_args(tiny_root, tiny_manifest_path, other, "--split", "val",
                                              "--variant", "bbox"))
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, _export_args(tiny_root, tiny_manifest_path, other, "--split", "val"))
    assert r.exit_code == 2 and "export of other inputs" in r.output and "--overwrite" in r.output
    assert lr_export.read_export_info(other)["variant"] == "bbox"
    r = CliRunner().invoke(main, _export_args(tiny_root, tiny_manifest_path, other, "--split", "val", "--overwrite"))
    assert r.exit_code == 0, r.output
    assert lr_export.read_export_info(other)["variant"] == lr_export.DEFAULT_VARIANT
    assert sorted(p.name for p in exported.parent.iterdir()) == ["egospt", "other"]  # no partial folder left


def test_a_failure_leaves_no_half_written_dataset(monkeypatch: pytest.MonkeyPatch, tiny_root: Path,
                                                  tiny_manifest_path: Path, tmp_path: Path) -> None:
    pytest.importorskip("lerobot", minversion="0.7")
    calls = []
    real = lr_export.write_episode

    def failing(*args: Any) -> Any:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt  # as an interrupt mid-export would
        return real(*args)

    monkeypatch.setattr(lr_export, "write_episode", failing)
    out = tmp_path / "egospt"
    with pytest.raises(KeyboardInterrupt):
        lr_export.export_lerobot(tiny_root, tiny_manifest_path, out, split="val", config=CFG)
    assert list(tmp_path.iterdir()) == []


# ---- what the user sees while exporting ---------------------------------------------------------------------------


def test_the_filter_drops_ffmpegs_notice_from_child_processes_and_passes_the_rest(capfd: pytest.CaptureFixture[str]
                                                                                   ) -> None:
    """LeRobot encodes each camera in a process of its own, where PyAV's log level does not reach: the notice is
    dropped at the descriptor; every other line (an error, a progress bar's \\r line) passes unchanged."""
    import subprocess
    import sys

    child = ("import os; os.write(2, b'[mp4 @ 0x55d0c3a1] Starting second pass: moving the moov atom to the "
             "beginning of the file\\n'); os.write(2, b'[libx264 @ 0x1] a real error\\n'); os.write(2, b'bar 1/2\\r');"
             "os.write(2, b'bar 2/2\\r')")
    with lr_export._without_ffmpeg_notices():
        subprocess.run([sys.executable, "-c", child], check=True)
        sys.stderr.write("our own line\n")
    err = capfd.readouterr().err
    assert "Starting second pass" not in err
    assert err == "[libx264 @ 0x1] a real error\nbar 1/2\rbar 2/2\rour own line\n"


def test_an_export_prints_no_ffmpeg_notice_per_video(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path
                                                     ) -> None:
    """The command as a user runs it (a process of its own, so LeRobot's encoding processes share its stderr)."""
    pytest.importorskip("lerobot", minversion="0.7")
    import subprocess
    import sys

    out = tmp_path / "egospt"
    r = subprocess.run([sys.executable, "-m", "spvtp_bench", *_export_args(tiny_root, tiny_manifest_path, out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}: 18 episodes" in r.stdout
    assert "Starting second pass" not in r.stderr and "[mp4 @" not in r.stderr, r.stderr
