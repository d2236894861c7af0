"""Rollouts on the tiny synthetic root: calibration predictors, failure kinds, determinism, resume, refusals."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.closed_loop.expert import DemonstrationFuture, ScriptedExpert
from spvtp_bench.closed_loop.rollout import RolloutSpec, open_setting, rollout_episode
from spvtp_bench.closed_loop.run import PARTS, ROLLOUTS, SUMMARY, read_rollouts, run_closed_loop
from spvtp_bench.data.config import SampleConfig
from spvtp_bench.data.samples import episode_states
from spvtp_bench.errors import OutputError, PredictorError
from spvtp_bench.geometry import pose_from_action
from spvtp_bench.harness.api import PredictorContext, SampleBatch, ensure_setup
from spvtp_bench.protocol import load_manifest

CFG = SampleConfig(image_size=64)


@pytest.fixture(scope="module")
def spec(tiny_root: Path, tiny_manifest_path: Path) -> RolloutSpec:
    return RolloutSpec(str(tiny_root), load_manifest(tiny_manifest_path), config=CFG).check()


@pytest.fixture(scope="module")
def setting(spec: RolloutSpec) -> Any:
    return open_setting(spec)


def set_up(predictor: Any, setting: Any, seed: int = 0) -> Any:
    s = setting.spec
    ensure_setup(predictor, PredictorContext(s.data_root, s.manifest, CFG, setting.protocol_id, seed=seed,
                                             variant=s.variant))
    return predictor


def release_lost(setting: Any) -> set[str]:
    return {k for k, t in setting.twin.truth.items() if t["defect"] == "release_lost"}


def rollouts(predictor: Any, setting: Any, seed: int = 0) -> list[dict[str, Any]]:
    set_up(predictor, setting, seed)
    return [rollout_episode(predictor, setting, i, seed) for i in range(len(setting.ds.episodes))]


def test_the_demonstrations_future_succeeds_but_where_the_recording_never_opens(setting: Any) -> None:
    rows = rollouts(DemonstrationFuture(), setting)
    lost = release_lost(setting)
    for r in rows:
        assert r["success"] is (r["episode"] not in lost), r
        assert r["grasped_task_fork"] and r["grasped_fork"] == r["episode"].split("_")[1]
    assert sum(r["success"] for r in rows) >= len(rows) - 1


def test_zero_motion_succeeds_nowhere_and_grasps_nothing(setting: Any) -> None:
    from spvtp_bench.harness.registry import load_predictor

    rows = rollouts(load_predictor("zero-motion", {}), setting)
    assert all(not r["success"] and r["failure"] == "no_grasp" for r in rows)
    assert all(r["steps"] == r["time_limit_steps"] for r in rows)  # it runs to the time limit


@pytest.mark.parametrize("offset_m", [0.0, 0.05], ids=["from-the-hand-over", "perturbed-start"])
def test_the_scripted_expert_succeeds_everywhere(setting: Any, offset_m: float) -> None:
    s = replace(setting, spec=replace(setting.spec, start_offset_m=offset_m))
    rows = rollouts(ScriptedExpert(), s)
    assert all(r["success"] for r in rows), [r for r in rows if not r["success"]]
    assert all(0.0 < r["time_to_grasp_s"] < r["time_to_place_s"] for r in rows)
    assert all(r["final_distance_m"] < 0.04 for r in rows)


class Shifted(DemonstrationFuture):
    """The demonstration's future moved sideways by 8 cm at every step: never reaches a fork."""

    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = super().predict(batch)
        out[..., 0] += 0.08
        return out


def test_a_predictor_that_drifts_fails_with_no_grasp(setting: Any) -> None:
    rows = rollouts(Shifted(), setting)
    assert all(r["failure"] == "no_grasp" and r["grasped_fork"] == "" for r in rows)


class LetsGo(DemonstrationFuture):
    """The demonstration, but the gripper opens 4 steps after the grasp: the fork drops on the table."""

    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = super().predict(batch)
        from spvtp_bench.data.samples import parse_sample_id

        key, t = parse_sample_id(batch.sample_ids[0])
        g = self.demos[key][1]
        closed_at = int(np.argmax(g < 0.5 * (g.max() + g.min())))
        h = np.arange(t + 1, t + 1 + out.shape[1])
        out[0, h > closed_at + 4, 9] = 0.07
        return out


def test_a_predictor_that_lets_go_early_fails_as_a_drop(setting: Any) -> None:
    rows = rollouts(LetsGo(), setting)
    dropped = [r for r in rows if r["failure"] == "dropped"]
    assert len(dropped) >= len(rows) - 1, rows  # the gripper_flat recording may not close by half its range
    for r in dropped:
        kinds = [e["kind"] for e in json.loads(r["events"])]
        assert kinds[:2] == ["grasp", "release"] and r["placed_receptacle"] == ""


class Recorder(Shifted):
    """Keeps every batch's state and every reset."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple[str, np.ndarray]] = []
        self.resets: list[int] = []

    def reset(self, seed: int) -> None:
        self.resets.append(seed)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        assert batch.state is not None and batch.state.dtype == np.float64
        self.seen.append((batch.sample_ids[0], batch.state[0].copy()))
        assert batch.history.shape == (1, CFG.history, 10) and batch.current_frame.shape == (1, 64, 64, 3)
        return super().predict(batch)


def test_the_batch_state_is_the_executed_pose_and_reset_comes_before_each_episode(setting: Any) -> None:
    p = set_up(Recorder(), setting)
    row = rollout_episode(p, setting, 0, 7)
    assert p.resets == [7]
    ep = setting.ds.episodes[0]
    P = np.array(row["executed_xyz_m"]).reshape(-1, 3)
    for sid, state in p.seen:
        t = int(sid.rpartition("@")[2])
        world_t = ep.strided_poses[0] @ pose_from_action(state)
        np.testing.assert_allclose(world_t[:3, 3], P[t], atol=1e-12)  # the executed position, not the recording's
        assert state[9] == pytest.approx(row["executed_width_m"][t])
    t_last = int(p.seen[-1][0].rpartition("@")[2])
    assert np.linalg.norm(P[t_last] - ep.strided_poses[min(t_last, ep.n_strided - 1)][:3, 3]) > 0.05


def test_open_loop_batches_carry_the_recorded_state(tiny_root: Path, tiny_manifest_path: Path) -> None:
    from spvtp_bench.data.dataset import EgoSPTDataset
    from spvtp_bench.harness.runner import BatchBuilder

    ds = EgoSPTDataset(tiny_root, manifest=load_manifest(tiny_manifest_path), split="val", config=CFG)
    b = BatchBuilder(ds, "f" * 64, "bbox", "correct", 0).batch(list(range(len(ds.samples)))[::7])
    assert b.state is not None and b.state.dtype == np.float64 and b.state.shape == (len(b), 10)
    for sid, state in zip(b.sample_ids, b.state):
        ref = next(r for r in ds.samples if r.sample_id == sid)
        ep = ds.episodes[ref.episode]
        np.testing.assert_array_equal(state, episode_states(ep.strided_poses, ep.strided_gripper_m)[ref.t])


class NaNAt(DemonstrationFuture):
    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = super().predict(batch)
        if batch.sample_ids[0].endswith("@12"):
            out[0, 3, 1] = np.nan
        return out


def test_a_non_finite_chunk_is_refused_naming_the_episode_and_step(setting: Any) -> None:
    p = set_up(NaNAt(), setting)
    key = str(setting.ds.episodes[0].key)
    with pytest.raises(Exception, match=rf"{key}@12"):
        rollout_episode(p, setting, 0, 0)


# ---- the run's files --------------------------------------------------------------------------------------------


def test_same_inputs_same_bytes_resumed_or_not(spec: RolloutSpec, tmp_path: Path) -> None:
    s = replace(spec, seeds=(0, 3), limit=3)
    a = run_closed_loop(DemonstrationFuture(), s, tmp_path / "a", "demo")
    rows = read_rollouts(a)
    assert [(r["seed"], r["episode"]) for r in rows] == [(sd, str(e.key)) for sd in (0, 3)
                                                          for e in open_setting(s).ds.episodes[:3]]

    class Breaks(DemonstrationFuture):
        calls = 0

        def predict(self, batch: SampleBatch) -> np.ndarray:
            if batch.sample_ids[0].startswith(rows[2]["episode"]):
                raise RuntimeError("killed")
            return super().predict(batch)

    with pytest.raises(PredictorError, match="killed"):
        run_closed_loop(Breaks(), s, tmp_path / "b", "demo")
    assert len(list((tmp_path / "b" / PARTS).glob("s*.json"))) == 2 and not (tmp_path / "b" / ROLLOUTS).exists()
    run_closed_loop(DemonstrationFuture(), s, tmp_path / "b", "demo")
    for name in (ROLLOUTS, SUMMARY):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert not (tmp_path / "b" / PARTS).exists()
    mtime = (tmp_path / "b" / ROLLOUTS).stat().st_mtime_ns
    run_closed_loop(DemonstrationFuture(), s, tmp_path / "b", "demo")  # finished: writes nothing
    assert (tmp_path / "b" / ROLLOUTS).stat().st_mtime_ns == mtime


def test_an_episodes_rollout_does_not_depend_on_the_order(setting: Any) -> None:
    p = set_up(ScriptedExpert(), setting)
    forward = [rollout_episode(p, setting, i, 0) for i in range(3)]
    backward = [rollout_episode(p, setting, i, 0) for i in reversed(range(3))][::-1]
    assert forward == backward


def test_another_runs_folder_is_refused_without_overwrite(spec: RolloutSpec, tmp_path: Path) -> None:
    s = replace(spec, limit=1)
    run_closed_loop(DemonstrationFuture(), s, tmp_path / "r", "demo")
    with pytest.raises(OutputError, match="another closed-loop run"):
        run_closed_loop(DemonstrationFuture(), replace(s, replan_every=16), tmp_path / "r", "demo")
    run_closed_loop(DemonstrationFuture(), replace(s, replan_every=16), tmp_path / "r", "demo", overwrite=True)
    assert json.loads((tmp_path / "r" / SUMMARY).read_text())["replan_every"] == 16
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not empty"):
        run_closed_loop(DemonstrationFuture(), s, tmp_path / "busy", "demo")
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"


def test_the_summary_counts_by_hand(spec: RolloutSpec, tmp_path: Path) -> None:
    from spvtp_bench.closed_loop.rollout import summarize

    def row(ep: str, scene: str, seed: int, ok: bool, failure: str = "", grasp: bool = True) -> dict[str, Any]:
        return {"episode": ep, "scene": scene, "seed": seed, "success": ok, "failure": failure,
                "grasped_task_fork": grasp}

    rows = [row("a", "scene1", 0, True), row("b", "scene2", 0, False, "dropped"),
            row("a", "scene1", 1, False, "no_grasp", False), row("b", "scene2", 1, False, "wrong_target")]
    s = summarize(rows)
    assert s["all"]["per_seed"]["0"]["success"] == 0.5 and s["all"]["per_seed"]["1"]["success"] == 0.0
    assert s["all"]["rates"]["success"] == 0.25
    assert s["all"]["rates_std"]["success"] == pytest.approx(np.std([0.5, 0.0], ddof=1))
    assert s["all"]["rates"]["grasp"] == 0.75 and s["all"]["rates"]["no_grasp"] == 0.25
    assert s["scenes"]["scene2"]["rates"]["dropped"] == 0.5 and s["scenes"]["scene1"]["n_episodes"] == 1


# ---- the command -------------------------------------------------------------------------------------------------


def _cli(*args: str) -> Any:
    return CliRunner().invoke(main, ["closed-loop", *args])


def test_the_command_runs_a_registered_predictor_with_video(tiny_root: Path, tiny_manifest_path: Path,
                                                            tmp_path: Path) -> None:
    import av

    out = tmp_path / "cl"
    r = _cli("--predictor", "zero-motion", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
             "--image-size", "64", "--limit", "2", "--seed", "0", "--seed", "1", "--video", "--quiet", "--out", str(out))
    assert r.exit_code == 0, r.output
    assert "zero-motion: success 0.0%, grasp 0.0% over 2 episodes x 2 seed(s)" in r.output
    videos = sorted((out / "videos").glob("*.mp4"))
    assert len(videos) == 4
    rows = read_rollouts(out)
    with av.open(str(videos[0])) as c:
        n = sum(1 for _ in c.decode(video=0))
    assert n == rows[0]["steps"] - 1  # every step's frame but the last pose's (nothing is predicted there)


def _copy_without_truth(tiny_root: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "real-looking"
    shutil.copytree(tiny_root, dst)
    (dst / "synth_truth.json").unlink()
    return dst


def test_a_root_that_is_not_synthetic_is_refused_in_one_line(tiny_root: Path, tiny_manifest_path: Path,
                                                             tmp_path: Path) -> None:
    root = _copy_without_truth(tiny_root, tmp_path)
    r = _cli("--predictor", "zero-motion", "--data-root", str(root), "--manifest", str(tiny_manifest_path),
             "--out", str(tmp_path / "o"))
    assert r.exit_code != 0 and "Traceback" not in r.output
    (line,) = [ln for ln in r.output.splitlines() if ln.startswith("error:")]
    assert "is not a synthetic EgoSPT root (no synth_truth.json)" in line and "spvtp-bench synth" in line
    assert not (tmp_path / "o").exists()


def test_edited_poses_are_refused(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    from spvtp_bench.closed_loop.twin import SyntheticTwin
    from spvtp_bench.data.dataset import EgoSPTDataset
    from spvtp_bench.errors import DataError

    ds = EgoSPTDataset(tiny_root, manifest=load_manifest(tiny_manifest_path), split="val", config=CFG, frames=False)
    ep = ds.episodes[0]
    moved = replace(ep, poses=ep.poses + np.pad(np.full((1, 3, 1), 1e-6), ((0, 0), (0, 1), (3, 0))))
    with pytest.raises(DataError, match=f"the recorded poses of {ep.key} are not those synth generates"):
        SyntheticTwin(tiny_root).world(moved)


@pytest.mark.parametrize("args, message", [
    (["--replan-every", "0"], "--replan-every 0 is outside 1 .. 16"),
    (["--replan-every", "17"], "--replan-every 17 is outside 1 .. 16"),
    (["--time-limit", "0"], "--time-limit 0.0 is not a positive number"),
    (["--time-limit", "nan"], "--time-limit nan is not a positive number"),
    (["--max-steps", "4"], "--max-steps 4 leaves no step after the 4-step warm-up"),
    (["--perturb-start", "-0.1"], "--perturb-start -0.1 m is outside 0 .. 0.5"),
    (["--seed", "1", "--seed", "1"], "--seed repeats a seed"),
    (["--seed", "-1"], "seed -1 is outside"),
    (["--limit", "0"], "--limit 0 is below 1"),
], ids=["replan-0", "replan-17", "time-0", "time-nan", "steps", "perturb", "seed-twice", "seed-negative", "limit"])
def test_bad_options_are_refused_in_one_line(args: list[str], message: str, tiny_root: Path,
                                             tiny_manifest_path: Path, tmp_path: Path) -> None:
    r = _cli("--predictor", "zero-motion", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
             "--out", str(tmp_path / "o"), *args)
    assert r.exit_code != 0 and "Traceback" not in r.output
    assert message in r.output, r.output
    assert not (tmp_path / "o").exists()


def test_missing_options_are_a_usage_error(tmp_path: Path) -> None:
    r = _cli("--predictor", "zero-motion")
    assert r.exit_code == 2 and "missing option --data-root, --manifest, --out" in r.output


def test_calibrate_writes_every_check(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    r = _cli("calibrate", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--image-size", "64",
             "--quiet", "--out", str(tmp_path / "cal"))
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    checks = {c["check"]: c for c in doc["checks"]}
    assert list(checks) == ["replay", "replay-physical", "demonstration-future", "zero-motion", "expert",
                            "expert-perturbed"]
    assert checks["replay-physical"]["success"] == 1.0 and checks["zero-motion"]["success"] == 0.0
    assert checks["expert"]["success"] == 1.0 and checks["expert-perturbed"]["success"] == 1.0
    assert all(f["defect"] == "release_lost" for f in checks["replay"]["failures"])
    assert (tmp_path / "cal" / "expert" / ROLLOUTS).is_file()


class Drifts(DemonstrationFuture):
    """Keeps a counter across samples that reset(seed) does not clear: its chunks drift with every call."""

    calls = 0

    def predict(self, batch: SampleBatch) -> np.ndarray:
        self.calls += 1
        out = super().predict(batch)
        out[..., 0] += 0.002 * self.calls
        return out


def test_conformance_in_the_loop_catches_state_kept_across_samples(tiny_root: Path, tiny_manifest_path: Path,
                                                                    tmp_path: Path) -> None:
    path = tmp_path / "drifts.py"
    path.write_text("from spvtp_bench.closed_loop.expert import DemonstrationFuture\n"
                    "class Drifts(DemonstrationFuture):\n    calls = 0\n"
                    "    def predict(self, batch):\n        self.calls += 1\n        out = super().predict(batch)\n"
                    "        out[..., 0] += 0.002 * self.calls\n        return out\n")
    args = ["conformance", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--samples", "4",
            "--closed-loop"]
    r = CliRunner().invoke(main, [*args, "--predictor", f"{path}:Drifts"])
    # the open-loop probes already see the drift (determinism); the loop probe runs only after they pass
    assert r.exit_code == 1 and "[FAIL]" in r.output
    ok = CliRunner().invoke(main, [*args, "--predictor", "spvtp_bench.closed_loop.expert:DemonstrationFuture"])
    assert ok.exit_code == 0, ok.output
    assert "[ok] closed loop: rollouts independent of earlier episodes" in ok.output


def test_the_loop_probe_fails_a_predictor_that_keeps_state(setting: Any) -> None:
    from spvtp_bench.closed_loop.rollout import lifecycle_check

    ok, detail = lifecycle_check(set_up(Drifts(), setting), setting)
    assert not ok and "rolled out again after another episode gives another rollout" in detail
    ok, detail = lifecycle_check(set_up(DemonstrationFuture(), setting), setting)
    assert ok and "rolled out twice" in detail


def test_plot_rollouts_draws_the_runs_and_refuses_what_is_not_one(spec: RolloutSpec, tiny_root: Path,
                                                                   tmp_path: Path) -> None:
    s = replace(spec, limit=2)
    run_closed_loop(DemonstrationFuture(), s, tmp_path / "demo", "demonstration-future")
    run_closed_loop(ScriptedExpert(), s, tmp_path / "expert", "expert")
    r = CliRunner().invoke(main, ["plot", "rollouts", str(tmp_path / "demo"), str(tmp_path / "expert"),
                                  "--data-root", str(tiny_root), "--out", str(tmp_path / "fig")])
    assert r.exit_code == 0, r.output
    png = (tmp_path / "fig" / "rollouts.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and (tmp_path / "fig" / "rollouts.pdf").is_file()
    again = CliRunner().invoke(main, ["plot", "rollouts", str(tmp_path / "demo"), str(tmp_path / "expert"),
                                      "--data-root", str(tiny_root), "--out", str(tmp_path / "fig2")])
    assert again.exit_code == 0 and (tmp_path / "fig2" / "rollouts.png").read_bytes() == png  # same bytes
    bad = CliRunner().invoke(main, ["plot", "rollouts", str(tmp_path), "--out", str(tmp_path / "f3")])
    assert bad.exit_code != 0 and "holds no closed-loop summary.json" in bad.output
    twice = CliRunner().invoke(main, ["plot", "rollouts", str(tmp_path / "demo"), str(tmp_path / "demo"),
                                      "--out", str(tmp_path / "f4")])
    assert twice.exit_code != 0 and "the same run is given twice" in twice.output
    other = CliRunner().invoke(main, ["plot", "rollouts", str(tmp_path / "demo"), "--episode", "scene9/x/y",
                                      "--out", str(tmp_path / "f5")])
    assert other.exit_code != 0 and "episode scene9/x/y is in none of the runs" in other.output
