"""``spvtp-bench lerobot reference``: LeRobot's round trip plan, its runner and its command line.

The plan, the option round trip, the refusals and the runner's resume rules run everywhere (nothing here imports
lerobot); the end-to-end run of the real plan at the tiny scale (``lerobot-train`` included) skips without lerobot
(Python >= 3.12 and the ``[lerobot]`` extra), as the other interop tests do.
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.errors import ConfigError
from spvtp_bench.paths import PROTOCOLS_ROOT, REFERENCE_ROOT
from spvtp_bench.reference import lerobot as lr
from spvtp_bench.reference import plan as sr

REPO = PROTOCOLS_ROOT.parent
SEEDS = (42, 0, 1)


def _one_line(r: Any) -> str:
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    return lines[0]


def _arg(step: sr.Step, prefix: str) -> str:
    """The value of a ``--key=value`` argument of a lerobot-train step."""
    found = [a.split("=", 1)[1] for a in step.args if a.startswith(prefix + "=")]
    assert len(found) == 1, (prefix, step.args)
    return found[0]


# ----------------------------------------------------------------------------------------------------------
# the plan


def test_plan_commands_and_order() -> None:
    steps = lr.plan()
    assert [s.stage for s in steps] == ["synth", "gt", "export", *["lerobot-train"] * 3, *["predict"] * 6, "score",
                                        "compare", "compare"]
    assert len({s.name for s in steps}) == len(steps)  # one log file each
    synth, gt, export = steps[:3]
    assert synth.args == ("synth", "{W}/egospt-small", "--scale", "small", "--seed", "0")
    assert "--no-register" in gt.args and gt.args[gt.args.index("--out") + 1] == "{W}/gt"
    manifest = "protocols/synthetic-small/split_manifest.json"
    assert gt.args[gt.args.index("--manifest") + 1] == manifest
    ex = "{W}/lerobot/egospt-small-train-64"
    assert export.args[:2] == ("export", "lerobot") and export.done_when == f"{ex}/meta/spvtp_export.json"
    for key, value in (("--split", "train"), ("--variant", lr.VARIANT), ("--image-size", "64"), ("--out", ex),
                       ("--manifest", manifest)):
        assert export.args[export.args.index(key) + 1] == value
    trains = steps[3:6]
    for seed, step in zip(SEEDS, trains):
        assert step.module == lr.LEROBOT_TRAIN == "lerobot.scripts.lerobot_train" and not step.parallel
        assert step.name == f"train-act-s{seed}" and step.shown().startswith("lerobot-train ")
        assert all(a.startswith("--") and "=" in a for a in step.args)  # draccus' --key=value, nothing else
        for k, v in lr.ACT_SETTINGS:
            assert _arg(step, f"--{k}") == v
        run = f"{{W}}/lerobot/runs/act-s{seed}"
        assert _arg(step, "--dataset.root") == ex and _arg(step, "--dataset.repo_id") == "spvtp/egospt-small"
        assert _arg(step, "--seed") == str(seed) and _arg(step, "--output_dir") == run
        assert _arg(step, "--steps") == _arg(step, "--save_freq") == "300"  # one checkpoint: the last step's
        assert _arg(step, "--batch_size") == "16" and _arg(step, "--num_workers") == "1"
        assert _arg(step, "--log_freq") == "30" and _arg(step, "--trackio.enable") == "false"
        assert step.done_when == f"{run}/checkpoints/000300/pretrained_model/model.safetensors"
    preds = steps[6:12]
    for k, seed in enumerate(SEEDS):  # per seed: the policy, then the best simple baseline on the same seed
        act, base = preds[2 * k], preds[2 * k + 1]
        assert act.name == f"predict-act-s{seed}" and base.name == f"predict-prompt-retrieval-s{seed}"
        assert act.args[act.args.index("--predictor") + 1] == "lerobot"
        # one template for every seed (the run seed picks the policy), so the seeds score as one model
        assert act.args[act.args.index("--predictor-arg") + 1] == (
            "policy={W}/lerobot/runs/act-s{seed}/checkpoints/000300/pretrained_model")
        assert base.args[base.args.index("--predictor") + 1] == "prompt-retrieval"
        for step, model in ((act, "act"), (base, "prompt-retrieval")):
            out = f"{{W}}/lerobot/preds/{model}/seed{seed}.parquet"
            assert step.done_when == out and step.args[step.args.index("--out") + 1] == out
            assert step.args[step.args.index("--seed") + 1] == str(seed)
            assert step.args[step.args.index("--variant") + 1] == lr.VARIANT
            assert step.args[step.args.index("--data-root") + 1] == "{W}/egospt-small"
    score = steps[12]
    assert [a for a in score.args if a.endswith(".parquet")] == [f"{{W}}/lerobot/preds/act/seed{s}.parquet"
                                                                 for s in SEEDS]
    assert score.args[score.args.index("--out") + 1] == "{W}/lerobot/eval/act" and score.done_when is None
    for step, (name, a, b) in zip(steps[13:], lr.compares(lr.Options())):
        assert step.args[1:3] == (a, b) and step.name == f"compare-{name}"
        assert step.args[step.args.index("--out") + 1] == f"{{W}}/lerobot/compare/{name}.json"
        assert step.args[step.args.index("--resamples") + 1] == "10000" and "--allow-few-episodes" not in step.args
    for step in steps:
        if step.stage in ("score", "compare"):
            assert step.args[step.args.index("--gt") + 1] == "{W}/gt"  # the user's registry is left alone


@pytest.mark.parametrize("image_size", [64, 32])
def test_every_prediction_is_made_for_the_ground_truths_protocol(image_size: int) -> None:
    """The image side is a protocol parameter (part of the protocol id): the policy's predictions, the baseline's,
    SPOT's committed ones and the ground truth must share it, or score and compare refuse them. The export and the
    policy may use a smaller side; the policy's frames are then resized by the predictor."""
    steps = lr.plan(lr.Options(image_size=image_size))

    def side(step: sr.Step) -> str | None:
        return step.args[step.args.index("--image-size") + 1] if "--image-size" in step.args else None

    gt = next(s for s in steps if s.stage == "gt")
    for step in (s for s in steps if s.stage == "predict"):
        assert side(step) == side(gt), f"{step.name} runs at --image-size {side(step)}, the ground truth at {side(gt)}"
        if step.name.startswith("predict-act-") and side(step) != str(image_size):
            assert "resize_images=true" in step.args


def test_shown_commands_parse_back_to_the_arguments(tmp_path: Path) -> None:
    work = tmp_path / "w k"  # a space: the quoting must hold
    for step in lr.plan():
        line = step.shown().replace("$W", str(work))
        program = "lerobot-train" if step.stage == "lerobot-train" else "spvtp-bench"
        assert shlex.split(line) == [program, *step.argv(work)], line


def test_plan_follows_the_options() -> None:
    o = lr.Options(scale="tiny", seeds=(7,), steps=30, batch_size=4, num_workers=0, image_size=32, resamples=1000,
                   allow_few_episodes=True, width=128, height=72)
    steps = lr.plan(o)
    assert [s.stage for s in steps].count("lerobot-train") == 1
    assert steps[0].args[-4:] == ("--width", "128", "--height", "72")
    train = next(s for s in steps if s.stage == "lerobot-train")
    assert _arg(train, "--steps") == _arg(train, "--save_freq") == "30" and _arg(train, "--log_freq") == "3"
    assert _arg(train, "--batch_size") == "4" and _arg(train, "--num_workers") == "0"
    assert _arg(train, "--dataset.root") == "{W}/lerobot/egospt-tiny-train-32"
    assert train.done_when == "{W}/lerobot/runs/act-s7/checkpoints/000030/pretrained_model/model.safetensors"
    act = next(s for s in steps if s.name == "predict-act-s7")
    assert "policy={W}/lerobot/runs/act-s{seed}/checkpoints/000030/pretrained_model" in act.args
    for c in (s for s in steps if s.stage == "compare"):
        assert c.args[c.args.index("--resamples") + 1] == "1000" and "--allow-few-episodes" in c.args
    assert _arg(next(s for s in lr.plan(lr.Options(steps=5)) if s.stage == "lerobot-train"), "--log_freq") == "1"


@pytest.mark.parametrize(("steps", "name"), [(30, "000030"), (1000, "001000"), (100_000, "100000"),
                                             (999_999, "999999"), (1_234_567, "1234567")])
def test_final_checkpoint_is_lerobots_naming(steps: int, name: str) -> None:
    assert lr.final_checkpoint("/r", steps) == Path("/r/checkpoints") / name / "pretrained_model"


def test_final_checkpoint_agrees_with_lerobot() -> None:
    pytest.importorskip("lerobot", minversion="0.7")
    from lerobot.common.train_utils import get_step_checkpoint_dir
    from lerobot.utils.constants import PRETRAINED_MODEL_DIR

    for steps in (4, 30, 1000, 100_000, 1_234_567):
        assert lr.final_checkpoint("/r", steps) == get_step_checkpoint_dir(Path("/r"), steps, steps) / \
            PRETRAINED_MODEL_DIR


def test_compares_the_baseline_and_spots_committed_predictions(tmp_path: Path) -> None:
    spot = "reference_results/synthetic-small/spot/predictions/vision_bbox_and_bbox"
    assert lr.compares(lr.Options()) == [
        ("act-vs-prompt-retrieval", "{W}/lerobot/preds/act", "{W}/lerobot/preds/prompt-retrieval"),
        ("act-vs-spot-vision_bbox_and_bbox", "{W}/lerobot/preds/act", spot)]
    assert (REPO / spot).resolve() == lr.spot_predictions(lr.Options()).resolve()
    assert lr.compares(lr.Options(scale="tiny"))[1][2] == spot.replace("small", "tiny")
    # another reference root: SPOT's predictions are read from it, by absolute path
    ref = tmp_path / "ref"
    got = lr.compares(lr.Options(scale="tiny"), ref)
    assert got[1][2] == str((ref / "synthetic-tiny" / "spot" / "predictions" / lr.VARIANT).resolve())
    assert got[0] == lr.compares(lr.Options())[0]
    step = lr.plan(lr.Options(scale="tiny"), ref)[-1]
    assert step.args[2] == got[1][2] and step.args[step.args.index("--out") + 1].endswith(
        "act-vs-spot-vision_bbox_and_bbox.json")


# ----------------------------------------------------------------------------------------------------------
# options: the command line they stand for, and the refusals


def _settings(**changes: str) -> tuple[tuple[str, str], ...]:
    """ACT_SETTINGS with ``changes`` applied as ``--set`` applies them (replaced in place, new keys last)."""
    merged = dict(lr.ACT_SETTINGS)
    merged.update({k.replace("__", "."): v for k, v in changes.items()})
    return tuple(merged.items())


def test_reference_command_of_the_defaults() -> None:
    assert lr.reference_command(lr.Options()) == "spvtp-bench lerobot reference --scale small --work $W"


@pytest.mark.parametrize("o", [
    lr.Options(),
    lr.Options(scale="tiny", seeds=(0,), steps=4, batch_size=4, num_workers=0, image_size=32, resamples=1000,
               allow_few_episodes=True),
    lr.Options(scale="full", seeds=(1, 2), steps=1_234_567, threads=2, num_workers=3, width=320, height=180,
               settings=_settings(policy__dim_model="128", policy__latent_dim="16")),
    lr.Options(settings=_settings(policy__optimizer_lr="3e-4", policy__n_heads="4")),
], ids=["defaults", "tiny", "many", "settings"])
def test_reference_command_runs_the_same_plan(o: lr.Options, tmp_path: Path) -> None:
    """The line commands.md names, run with --dry-run, prints exactly commands.md (the options survive it)."""
    line = lr.reference_command(o)
    argv = shlex.split(line.replace("$W", str(tmp_path / "w")))
    assert argv[:3] == ["spvtp-bench", "lerobot", "reference"]
    r = CliRunner().invoke(main, [*argv[1:], "--dry-run"])
    assert r.exit_code == 0, r.output
    assert r.output == lr.commands_text(o) + "\n"
    assert f"`{line}`" in r.output
    text = lr.commands_text(o)
    for step in lr.plan(o):
        assert step.shown() in text


def test_a_set_replaces_a_default_in_place_and_adds_new_keys() -> None:
    r = CliRunner().invoke(main, ["lerobot", "reference", "--set", "policy.dim_model=128", "--set",
                                  "policy.latent_dim = 16", "--dry-run"])
    assert r.exit_code == 0, r.output
    o = lr.Options(settings=_settings(policy__dim_model="128", policy__latent_dim="16"))
    assert r.output == lr.commands_text(o) + "\n"
    train = next(s for s in lr.plan(o) if s.stage == "lerobot-train")
    assert _arg(train, "--policy.dim_model") == "128" and _arg(train, "--policy.latent_dim") == "16"
    assert "--set policy.dim_model=128 --set policy.latent_dim=16" in lr.reference_command(o)


def test_dry_run_prints_the_commands() -> None:
    r = CliRunner().invoke(main, ["lerobot", "reference", "--dry-run"])
    assert r.exit_code == 0 and r.output == lr.commands_text() + "\n", r.output
    assert r.output.count("\nlerobot-train ") == 3 and "export SPVTP_CACHE_DIR=$W/cache" in r.output
    assert str(REFERENCE_ROOT) not in r.output and str(REPO) not in r.output  # no machine path in commands.md


@pytest.mark.parametrize(("changes", "message"), [
    ({"seeds": ()}, "are empty or repeat"),
    ({"seeds": (1, 1)}, r"the seeds \(1, 1\) are empty or repeat"),
    ({"steps": 0}, "steps must be >= 1"),
    ({"batch_size": 0}, "batch-size must be >= 1"),
    ({"threads": 0}, "threads must be >= 1"),
    ({"image_size": 0}, "image-size must be >= 1"),
    ({"resamples": 0}, "--resamples 0 is outside 1,000..1,000,000"),
    ({"resamples": 999}, "--resamples 999 is outside 1,000..1,000,000"),
    ({"num_workers": -1}, "num-workers must be >= 0"),
])
def test_check_options_refuses(changes: dict[str, Any], message: str) -> None:
    o = lr.Options(**changes)
    with pytest.raises(ConfigError, match=message):
        lr.check_options(o)
    with pytest.raises(ConfigError, match=message):
        lr.plan(o)


@pytest.mark.parametrize(("args", "message"), [
    (["--seeds", "a,b", "--dry-run"], "--seeds 'a,b' is not a comma-separated list of integers"),
    (["--seeds", "1.5", "--dry-run"], "is not a comma-separated list of integers"),
    (["--seeds", ",", "--dry-run"], "are empty or repeat"),
    (["--seeds", "0,0", "--dry-run"], "are empty or repeat"),
    (["--set", "policy.dim_model", "--dry-run"], "--set 'policy.dim_model' is not key=value"),
    (["--set", "=128", "--dry-run"], "--set '=128' is not key=value"),
    (["--steps", "0", "--dry-run"], "steps must be >= 1"),
    (["--num-workers", "-1", "--dry-run"], "num-workers must be >= 0"),
    ([], "--work is required to run or collect"),
    (["--collect-only"], "--work is required to run or collect"),
], ids=["seeds-letters", "seeds-float", "seeds-empty", "seeds-repeat", "set-no-equals", "set-no-key", "steps",
        "workers", "no-work", "collect-no-work"])
def test_cli_refuses_bad_options_in_one_line(args: list[str], message: str) -> None:
    line = _one_line(CliRunner().invoke(main, ["lerobot", "reference", *args]))
    assert message in line


def test_cli_collect_only_needs_an_existing_work_folder(tmp_path: Path) -> None:
    line = _one_line(CliRunner().invoke(main, ["lerobot", "reference", "--work", str(tmp_path / "none"),
                                               "--collect-only", "--reference-root", str(tmp_path / "ref")]))
    assert "the work folder does not exist" in line and not (tmp_path / "ref").exists()


def test_without_lerobot_running_names_the_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in ("lerobot", "lerobot.datasets", "lerobot.datasets.lerobot_dataset"):
        monkeypatch.setitem(sys.modules, name, None)  # `import` then raises ImportError, as when it is absent
    line = _one_line(CliRunner().invoke(main, ["lerobot", "reference", "--work", str(tmp_path / "w"),
                                               "--reference-root", str(tmp_path / "ref")]))
    assert "[lerobot] extra on Python >= 3.12" in line
    assert not (tmp_path / "w").exists() and not (tmp_path / "ref").exists()  # refused before anything ran


def test_collect_refuses_an_unfinished_training(tmp_path: Path) -> None:
    work = tmp_path / "work"
    (work / "lerobot" / "runs" / "act-s0" / "checkpoints" / "000002").mkdir(parents=True)
    with pytest.raises(ConfigError, match="lerobot-train of seed 0 has not finished 4 steps"):
        lr.collect(lr.Options(scale="tiny", seeds=(0,), steps=4), work, tmp_path / "ref")
    assert not (tmp_path / "ref").exists()


def test_collect_names_its_own_command_for_a_missing_file(tmp_path: Path) -> None:
    ck = tmp_path / "work" / "lerobot" / "runs" / "act-s0" / "checkpoints" / "000004" / "pretrained_model"
    ck.mkdir(parents=True)
    (ck / "model.safetensors").write_bytes(b"")  # finished, but its config.json lost
    with pytest.raises(ConfigError) as err:
        lr.collect(lr.Options(scale="tiny", seeds=(0,), steps=4), tmp_path / "work", tmp_path / "ref")
    assert "no policy config" in str(err.value) and "`spvtp-bench lerobot reference`" in err.value.fix
    assert not (tmp_path / "ref").exists()


def test_no_block_before_the_folder_exists(tmp_path: Path) -> None:
    (tmp_path / "synthetic-small").mkdir()
    assert list(lr.lerobot_blocks(tmp_path)) == ["lerobot-recipe"]  # the recipe comes from the code


def test_the_recipe_is_the_reference_plan_for_act() -> None:
    """The README's ACT lines train and predict exactly as the reference plan does (its ACT_SETTINGS, batch,
    steps, workers, seed, variant and predictor options), with the README's placeholders for the paths."""
    o = lr.Options()
    export, train, predict, gt, score = lr.recipe_commands(o, "act", seed=42, python_bin="")
    step = next(s for s in lr.plan(o) if s.name == "train-act-s42")
    plan_args = {a for a in step.args if not a.startswith(("--dataset.", "--output_dir=", "--log_freq="))}
    assert plan_args == {a for a in train[1:] if not a.startswith(("--dataset.", "--output_dir="))}
    pstep = next(s for s in lr.plan(o) if s.name == "predict-act-s42")
    assert pstep.option("--variant") == predict[predict.index("--variant") + 1] == lr.VARIANT
    assert predict.count("--predictor-arg") == 2 and "resize_images=true" in predict
    assert export[export.index("--image-size") + 1] == str(o.image_size) and export[-1] == lr.RECIPE_EXPORT
    assert score[-3:] == ["preds/act/seed42.parquet", "--gt", "gt"]


def test_the_diffusion_recipe_fits_the_predictor() -> None:
    """Diffusion Policy's flags give one observation step, a 16-step chunk and horizon, no download, a crop
    within the export's image, and predict with few denoising steps one sample at a time."""
    o = lr.Options()
    _, train, predict, _, _ = lr.recipe_commands(o, "diffusion", python_bin="")
    flags = dict(a[2:].split("=", 1) for a in train[1:] if a.startswith("--policy."))
    assert flags["policy.type"] == "diffusion" and flags["policy.n_obs_steps"] == "1"
    assert flags["policy.horizon"] == flags["policy.n_action_steps"] == "16"
    assert flags["policy.pretrained_backbone_weights"] == "null"
    side = json.loads(flags["policy.crop_shape"])
    assert max(side) <= o.image_size
    assert f"inference_steps={lr.DIFFUSION_INFERENCE_STEPS}" in predict
    assert predict[predict.index("--batch-size") + 1] == "1"


def test_the_readme_prints_the_recipe_block() -> None:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert "<!-- generated:lerobot-recipe -->\n" + lr.recipe_block() + "\n<!-- /generated -->" in text


# ----------------------------------------------------------------------------------------------------------
# the runner: lerobot-train resumed, a checkpoint-less folder removed, wall times kept


@pytest.fixture()
def captured(monkeypatch: pytest.MonkeyPatch) -> list[sr.Step]:
    """The steps the runner would run, instead of running them."""
    steps: list[sr.Step] = []
    monkeypatch.setattr(sr.Runner, "run_one", lambda self, step: steps.append(step))
    return steps


def _train_step(o: lr.Options | None = None) -> sr.Step:
    return next(s for s in lr.plan(o or lr.Options(scale="tiny", seeds=(0,), steps=4)) if s.stage == "lerobot-train")


def _walls(work: Path) -> dict[str, float]:
    return json.loads((work / "lerobot" / "walls.json").read_text())


def test_a_fresh_training_runs_as_planned(tmp_path: Path, captured: list[sr.Step]) -> None:
    step = _train_step()
    lr.LeRobotRunner(tmp_path).run_one(step)
    assert captured == [step]
    assert set(_walls(tmp_path)) == {"train-act-s0"} and _walls(tmp_path)["train-act-s0"] >= 0


@pytest.mark.parametrize("content", ["files", "checkpoints-without-last"])
def test_a_folder_without_a_last_checkpoint_is_deleted_first(content: str, tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """lerobot-train refuses an existing --output_dir unless it resumes: a run killed before its first checkpoint
    leaves one, which is removed before the training starts again."""
    out = tmp_path / "lerobot" / "runs" / "act-s0"
    if content == "files":
        (out / "logs").mkdir(parents=True)
        (out / "logs" / "x.txt").write_text("partial")
    else:
        (out / "checkpoints" / "000002" / "pretrained_model").mkdir(parents=True)
    seen: list[tuple[sr.Step, bool]] = []
    monkeypatch.setattr(sr.Runner, "run_one", lambda self, s: seen.append((s, out.exists())))
    step = _train_step()
    lr.LeRobotRunner(tmp_path).run_one(step)
    assert seen == [(step, False)]
    assert (tmp_path / "lerobot" / "runs").is_dir()  # only the run's own folder went


def test_an_interrupted_training_resumes_from_its_last_checkpoint(tmp_path: Path, captured: list[sr.Step]) -> None:
    out = tmp_path / "lerobot" / "runs" / "act-s0"
    ck = out / "checkpoints" / "000002" / "pretrained_model"
    ck.mkdir(parents=True)
    (ck / "train_config.json").write_text("{}")
    (out / "checkpoints" / "last").symlink_to("000002")  # as lerobot-train links it
    step = _train_step()
    runner = lr.LeRobotRunner(tmp_path)
    runner.run_one(step)
    (resumed,) = captured
    last = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    assert resumed.args == (f"--config_path={last}", "--resume=true")
    assert (resumed.stage, resumed.name, resumed.done_when, resumed.module) == (
        step.stage, step.name, step.done_when, lr.LEROBOT_TRAIN)
    assert ck.is_dir()  # nothing removed
    runner.run_one(step)  # the wall time adds up over the resumed parts
    assert len(captured) == 2 and set(_walls(tmp_path)) == {"train-act-s0"}


def test_wall_times_add_up_and_survive_a_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "lerobot").mkdir()
    (tmp_path / "lerobot" / "walls.json").write_text(json.dumps({"train-act-s0": 10.0, "train-act-s1": 3.0}))

    def failing(self: Any, step: sr.Step) -> None:
        raise ConfigError("lerobot-train broke")

    monkeypatch.setattr(sr.Runner, "run_one", failing)
    with pytest.raises(ConfigError, match="lerobot-train broke"):
        lr.LeRobotRunner(tmp_path).run_one(_train_step())
    walls = _walls(tmp_path)
    assert walls["train-act-s1"] == 3.0 and walls["train-act-s0"] >= 10.0


def test_other_steps_pass_through_untimed(tmp_path: Path, captured: list[sr.Step]) -> None:
    steps = [s for s in lr.plan(lr.Options(scale="tiny", seeds=(0,), steps=4)) if s.stage != "lerobot-train"]
    runner = lr.LeRobotRunner(tmp_path)
    for s in steps:
        runner.run_one(s)
    assert captured == steps and not (tmp_path / "lerobot" / "walls.json").exists()


def test_a_finished_training_is_done_already(tmp_path: Path) -> None:
    step = _train_step()
    runner = lr.LeRobotRunner(tmp_path)
    assert runner.done(step) is None
    weights = tmp_path / "lerobot" / "runs" / "act-s0" / "checkpoints" / "000004" / "pretrained_model" / \
        "model.safetensors"
    weights.parent.mkdir(parents=True)
    weights.write_bytes(b"x")
    assert runner.done(step) == str(weights)


def test_the_environment_of_the_commands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", "16")
    runner = lr.LeRobotRunner(tmp_path)
    runner.threads = 3
    env = runner.env()
    assert env["OMP_NUM_THREADS"] == env["MKL_NUM_THREADS"] == "3"
    assert env["HF_HUB_OFFLINE"] == "1" and env["SPVTP_CACHE_DIR"] == str(tmp_path / "cache")


def test_run_plan_gives_the_runner_the_thread_count(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    envs: list[str] = []
    monkeypatch.setattr(sr.Runner, "run_one", lambda self, step: envs.append(self.env()["OMP_NUM_THREADS"]))
    monkeypatch.setattr(sr.Runner, "done", lambda self, step: None)
    lr.run_plan(lr.Options(scale="tiny", seeds=(0,), steps=4, threads=2), tmp_path, echo=lambda _: None)
    assert len(envs) == len(lr.plan(lr.Options(scale="tiny", seeds=(0,), steps=4))) and set(envs) == {"2"}
    assert (tmp_path / "lerobot" / "timing.json").is_file()


# ----------------------------------------------------------------------------------------------------------
# end to end: the real plan on the tiny scale


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_round_trip_runs_end_to_end_on_tiny(tiny_root: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """export -> lerobot-train (4 steps) -> predict -> score -> compare, every command its own process, then the
    committed folder; a rerun trains nothing again and collecting again gives the same bytes."""
    pytest.importorskip("lerobot", minversion="0.7")
    import pyarrow.parquet as pq

    monkeypatch.setenv("SPVTP_CACHE_DIR", str(tmp_path / "cache"))
    work = tmp_path / "work"
    work.mkdir()
    (work / "egospt-tiny").symlink_to(tiny_root)  # the session's synthetic data: the synth stage is skipped
    ref = tmp_path / "ref"
    # the tiny scale has no committed SPOT run: stand-in "SPOT" predictions, made before the plan runs
    spot = ref / "synthetic-tiny" / lr.SPOT_PREDICTIONS
    manifest = PROTOCOLS_ROOT / "synthetic-tiny" / "split_manifest.json"
    r = CliRunner().invoke(main, ["predict", "--predictor", "zero-motion", "--data-root", str(work / "egospt-tiny"),
                                  "--manifest", str(manifest), "--variant", lr.VARIANT, "--seed", "0", "--quiet",
                                  "--out", str(spot / "seed0.parquet")])
    assert r.exit_code == 0, r.output
    args = ["lerobot", "reference", "--scale", "tiny", "--work", str(work), "--seeds", "0", "--steps", "4",
            "--batch-size", "4", "--num-workers", "0", "--image-size", "32", "--resamples", "1000",
            "--allow-few-episodes", "--reference-root", str(ref)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert "synth: done already" in r.output and "$ lerobot-train " in r.output
    dest = ref / "synthetic-tiny" / "lerobot"
    assert f"wrote {dest}" in r.output
    from spvtp_bench.interop.lerobot import lerobot_version

    runs = json.loads((dest / "runs.json").read_text())
    assert runs["lerobot"] == lerobot_version() and runs["variant"] == lr.VARIANT and runs["image_size"] == 32
    (run,) = runs["runs"]
    assert run["policy"] == "act" and run["seed"] == 0 and run["steps"] == 4 and run["batch_size"] == 4
    assert [x["step"] for x in run["logged_losses"]] == [1, 2, 3, 4] and run["final_logged_loss"] is not None
    assert run["wall_s"] > 0 and run["policy_settings"] == dict(lr.ACT_SETTINGS)
    config = json.loads((work / "lerobot" / "runs" / "act-s0" / "checkpoints" / "000004" / "pretrained_model" /
                         "config.json").read_text())
    assert config["input_features"]["observation.environment_state"] == {"type": "ENV", "shape": [10]}
    assert (config["chunk_size"], config["n_action_steps"], config["dim_model"]) == (16, 16, 256)
    summary = json.loads((dest / "act" / "all" / "summary.json").read_text())
    assert summary["seeds"] == [0] and summary["variant"] == lr.VARIANT and summary["model"] == "lerobot-act"
    for name, _, _ in lr.compares(lr.Options(scale="tiny"), ref):
        c = json.loads((dest / "compare" / f"{name}.json").read_text())
        assert c["difference"] == "A - B" and c["seeds"] == [0] and c["few_episodes"]
    pred = dest / sr.PREDICTIONS_DIR / "act" / "seed0.parquet"
    meta = pq.read_schema(pred).metadata
    assert meta[b"spvtp.model"] == b"lerobot-act"
    assert str(tmp_path).encode() not in b"".join([*meta.keys(), *meta.values()])
    assert b"$W/lerobot/runs/act-s{seed}/checkpoints/000004/pretrained_model" in meta[b"spvtp.predictor_options"]
    assert pq.read_table(pred).column("actions") == pq.read_table(
        work / "lerobot" / "preds" / "act" / "seed0.parquet").column("actions")
    o = lr.Options(scale="tiny", seeds=(0,), steps=4, batch_size=4, num_workers=0, image_size=32, resamples=1000,
                   allow_few_episodes=True)
    assert (dest / "commands.md").read_text() == lr.commands_text(o, ref)
    for rel, data in _tree(dest).items():  # no scratch path anywhere
        assert str(work).encode() not in data, rel
    text = lr.lerobot_blocks(ref, scales=("tiny",))["lerobot-tiny"]
    assert "LeRobot ACT (`vision_bbox_and_bbox`), 4 steps" in text and "ACT minus SPOT (BBox + visual): FDE" in text
    assert "closed-loop" not in text  # no closed-loop reference of this scale: no column

    # a rerun: nothing trained, exported or predicted again; the committed files the same (timing aside)
    before = _tree(dest)
    weights = work / "lerobot" / "runs" / "act-s0" / "checkpoints" / "000004" / "pretrained_model" / \
        "model.safetensors"
    stamps = {p: p.stat().st_mtime_ns for p in (weights, work / "lerobot" / "preds" / "act" / "seed0.parquet",
                                                work / "lerobot" / "walls.json")}
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    for name in ("synth", "gt", "export", "train-act-s0", "predict-act-s0", "predict-prompt-retrieval-s0"):
        assert f"{name}: done already" in r.output
    assert "$ lerobot-train" not in r.output and "$ spvtp-bench predict" not in r.output
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    after = _tree(dest)
    assert {k: v for k, v in after.items() if k != "timing.json"} == {k: v for k, v in before.items()
                                                                      if k != "timing.json"}
    # collecting again from the same outputs gives the same bytes, timing included
    r = CliRunner().invoke(main, [*args, "--collect-only"])
    assert r.exit_code == 0, r.output
    assert _tree(dest) == after
    run = json.loads((dest / "runs.json").read_text())["runs"][0]
    assert run["conditions"]["threads"] == {"data_workers": 0, "predict": 1, "train": 1}
    assert run["predictions_sha256"] and "lerobot" in run["conditions"]["packages"]

    # --verify retrains the committed run from its record in an empty folder and measures the difference
    vw = tmp_path / "verify"
    vw.mkdir()
    (vw / "egospt-tiny").symlink_to(tiny_root)
    r = CliRunner().invoke(main, ["lerobot", "reference", "--scale", "tiny", "--work", str(vw), "--verify", "0",
                                  "--num-workers", "0", "--resamples", "1000", "--allow-few-episodes",
                                  "--reference-root", str(ref)])
    report = json.loads((vw / "lerobot" / "verify" / "act-s0.json").read_text())
    assert report["run"] == "lerobot act:0" and report["training"]["loss"]["steps_compared"] == 4
    # one committed seed: no spread to judge by, so only a bit-identical retrain passes
    assert (r.exit_code == 0) == report["bit_identical"], r.output
    assert report["verdict"] in ("bit-identical", "no seed spread")
    assert f"verify lerobot act:0: {report['verdict']}" in r.output
    assert not (vw / "lerobot" / "compare").exists()  # one run remade, nothing else
