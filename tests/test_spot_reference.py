"""SPOT's committed reference runs: the plan is the committed commands, and the committed results show the finding.

The end-to-end run of the plan (tiny scale, a test-sized SPOT) is ``tests/spot/test_spot_reference_run.py``.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.cli.spot import with_backbone_caching
from spvtp_bench.errors import ConfigError
from spvtp_bench.reference import TABLE_LABELS
from spvtp_bench.reference import plan as rp
from spvtp_bench.reference import spot as sr
from spvtp_bench.reference import spot_readme as srm

REFERENCE = Path(__file__).resolve().parents[1] / "reference_results"
SPOT = REFERENCE / "synthetic-small" / "spot"
PROTOCOLS = REFERENCE.parent / "protocols" / "synthetic-small"


def _load(rel: str) -> Any:
    return json.loads((SPOT / rel).read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------------------------------------
# the plan


def _trained(steps: list[sr.Step]) -> list[tuple[str, int]]:
    return [(a[a.index("--variant") + 1], int(a[a.index("--seed") + 1])) for a in (s.args for s in steps
                                                                                 if s.stage == "train")]


def test_plan_holds_the_section_4_runs() -> None:
    assert sr.Options().runs == sr.RUNS == sr.default_runs("cpu")
    steps = sr.plan()
    # seed-major: every variant's first seed, then the second seeds, then the third
    assert _trained(steps) == [("vision_bbox_and_bbox", 42), ("none", 42), ("bbox", 42), ("vision_bbox", 42),
                               ("target_only", 42), ("vision_bbox_and_bbox", 0), ("none", 0),
                               ("vision_bbox_and_bbox", 1), ("none", 1)]
    assert [s.name for s in steps if s.stage == "train"][:2] == ["train-vision_bbox_and_bbox-s42", "train-none-s42"]
    for s in steps:
        if s.stage == "train":
            assert s.args[s.args.index("--preset") + 1] == "cpu" and "--resume" in s.args and s.parallel
    predicted = [s for s in steps if s.stage == "predict" and "spot" in s.args]
    assert len(predicted) == 9 and all(s.done_when and s.done_when.endswith(".parquet") for s in predicted)
    stages = [s.stage for s in steps]

    def first(stage: str) -> int:
        return stages.index(stage)

    def last(stage: str) -> int:
        return len(stages) - 1 - stages[::-1].index(stage)

    # every training before any prediction, every prediction before scoring and bootstrapping
    assert last("features") < first("train") and last("train") < first("predict")
    assert last("predict") < first("score") and last("predict") < first("compare")
    assert first("interventions") < last("score") < first("claims") == len(steps) - 1
    assert len({s.name for s in steps}) == len(steps)  # one log file each
    gt = next(s for s in steps if s.stage == "gt")
    assert "--no-register" in gt.args  # the user's ground-truth registry is left alone
    for s in steps:
        if s.stage in ("score", "compare"):
            assert s.args[s.args.index("--gt") + 1] == "{W}/gt"
    score = next(s for s in steps if s.name == "score-vision_bbox_and_bbox")
    assert [a for a in score.args if a.endswith(".parquet")] == [
        "{W}/preds/vision_bbox_and_bbox/seed42.parquet", "{W}/preds/vision_bbox_and_bbox/seed0.parquet",
        "{W}/preds/vision_bbox_and_bbox/seed1.parquet"]
    compares = [s.args[1:3] for s in steps if s.stage == "compare"]
    assert compares == [("{W}/preds/vision_bbox_and_bbox", "{W}/preds/none"),
                        ("{W}/preds/vision_bbox_and_bbox", "{W}/preds/prompt-retrieval")]
    iv = next(s for s in steps if s.stage == "interventions")
    assert iv.args[iv.args.index("--seed") + 1] == "42" and "checkpoint={W}/runs/vision_bbox_and_bbox-s{seed}" in iv.args
    # the cpu preset has no tag: its scratch paths are those of the committed commands
    assert sr.Options().tag == "" and sr.reference_folder("cpu") == "spot"
    assert iv.out(Path("/w")) == Path("/w/interventions/vision_bbox_and_bbox-s42")
    assert steps[-1].args[-1] == "{W}/claims.md" and steps[-1].name == "claims"
    assert next(s for s in steps if s.stage == "train").out(Path("/w")) == Path("/w/runs/vision_bbox_and_bbox-s42")
    assert all(s.module == "spvtp_bench" and s.shown().startswith("spvtp-bench ") for s in steps)
    assert sr.compares(sr.Options()) == [("vision_bbox_and_bbox", "none"), ("vision_bbox_and_bbox", "prompt-retrieval")]


def test_each_preset_has_its_runs_and_its_folder() -> None:
    assert sr.PRESET_RUNS == {"cpu": sr.RUNS, "cpu-pretrained": sr.PRETRAINED_RUNS, "cpu-finetune": sr.FINETUNE_RUNS}
    assert sr.default_runs("cpu-pretrained") == sr.PRETRAINED_RUNS and sr.default_runs("cpu-finetune") == sr.FINETUNE_RUNS
    assert sr.default_runs("tiny") == sr.RUNS  # a preset without its own runs plans the section-4 ones
    assert [sr.reference_folder(p) for p in sr.PRESET_RUNS] == ["spot", "spot-cpu-pretrained", "spot-cpu-finetune"]
    assert [sr.Options(preset=p).tag for p in sr.PRESET_RUNS] == ["", "cpu-pretrained/", "cpu-finetune/"]
    assert dict(sr.PRETRAINED_RUNS)["vision_bbox"] == dict(sr.PRETRAINED_RUNS)["bbox"] == (42, 0, 1)
    assert set(sr.ENCODER_LABELS) == set(sr.PRESET_RUNS)


def _options(preset: str) -> sr.Options:
    return sr.Options(preset=preset, runs=sr.default_runs(preset))


@pytest.mark.parametrize("preset, trained, compares", [
    ("cpu-pretrained",
     [("vision_bbox_and_bbox", 42), ("none", 42), ("bbox", 42), ("vision_bbox", 42), ("point", 42),
      ("object_only", 42), ("target_only", 42),
      ("vision_bbox_and_bbox", 0), ("none", 0), ("bbox", 0), ("vision_bbox", 0),
      ("vision_bbox_and_bbox", 1), ("none", 1), ("bbox", 1), ("vision_bbox", 1)],
     list(sr.COMPARES)),
    ("cpu-finetune", [("vision_bbox_and_bbox", 42), ("none", 42)],
     [("vision_bbox_and_bbox", "none"), ("vision_bbox_and_bbox", "prompt-retrieval")]),
])
def test_preset_plans_write_under_their_tag(preset: str, trained: list[tuple[str, int]],
                                            compares: list[tuple[str, str]]) -> None:
    o = _options(preset)
    steps = sr.plan(o)
    assert _trained(steps) == trained  # seed-major
    assert sr.compares(o) == compares
    t = f"{preset}/"
    cpu = {s.name: s for s in sr.plan()}
    # the data and the ground truth are the random-init plan's, shared; everything trained or scored is tagged
    for name in ("synth", "gt"):
        assert next(s for s in steps if s.name == name) == cpu[name]
    for s in steps:
        assert "/" not in s.name and (s.stage in ("synth", "gt") or s.name.count(preset) == 1), s.name
        if s.stage in ("features", "train"):
            assert s.args[s.args.index("--preset") + 1] == preset
    assert len({s.name for s in steps}) == len(steps)
    v, seed = trained[-1]
    train = next(s for s in steps if s.name == f"train-{preset}-{v}-s{seed}")
    assert train.args[train.args.index("--out") + 1] == f"{{W}}/runs/{t}{v}-s{seed}" and "--resume" in train.args
    pred = next(s for s in steps if s.name == f"predict-{preset}-{v}-s{seed}")
    assert pred.done_when == f"{{W}}/preds/{t}{v}/seed{seed}.parquet"
    assert f"checkpoint={{W}}/runs/{t}{v}-s{{seed}}" in pred.args
    base = [s for s in steps if s.name.startswith(f"predict-{preset}-prompt-retrieval-s")]
    assert [s.done_when for s in base] == [f"{{W}}/preds/{t}prompt-retrieval/seed{x}.parquet"
                                          for x in dict(o.runs)["vision_bbox_and_bbox"]]
    score = next(s for s in steps if s.name == f"score-{preset}-none")
    assert score.args[-1] == f"{{W}}/eval/{t}none" and all(a.startswith(f"{{W}}/preds/{t}none/")
                                                           for a in score.args if a.endswith(".parquet"))
    assert [s.args[1:3] + (s.args[-1],) for s in steps if s.stage == "compare"] == [
        (f"{{W}}/preds/{t}{a}", f"{{W}}/preds/{t}{b}", f"{{W}}/compare/{t}{a}-vs-{b}.json") for a, b in compares]
    iv = next(s for s in steps if s.stage == "interventions")
    assert iv.out(Path("/w")) == Path(f"/w/interventions/{t}vision_bbox_and_bbox-s42")
    assert iv.name == f"interventions-{preset}-vision_bbox_and_bbox-s42"
    assert iv.done_when is not None and iv.done_when.startswith(f"{{W}}/interventions/{t}vision_bbox_and_bbox-s42/")
    claims = steps[-1]
    assert claims.stage == "claims" and claims.name == f"{preset}-claims" and claims.args[-1] == f"{{W}}/{t}claims.md"
    assert [claims.args[i + 1] for i, a in enumerate(claims.args) if a == "--results"] == [
        *(f"{{W}}/eval/{t}{v}" for v, _ in o.runs), f"{{W}}/interventions/{t}vision_bbox_and_bbox-s42-eval"]
    # the same order of stages as the random-init plan
    stages = [s.stage for s in steps]
    assert stages.index("predict") > len(stages) - 1 - stages[::-1].index("train")


@pytest.mark.parametrize("preset", ["cpu-pretrained", "cpu-finetune"])
def test_preset_commands_name_the_preset_and_parse_back(preset: str, tmp_path: Path) -> None:
    o = _options(preset)
    text = sr.commands_text(o)
    assert text.splitlines()[0] == (f"# SPOT reference runs on synthetic-small: {sr.ENCODER_LABELS[preset]} "
                                    f"(`{preset}`)")
    # the preset's default runs need no --run
    assert f"`spvtp-bench spot reference --scale small --work $W --jobs 2 --preset {preset}`" in text
    assert "--run" not in sr.reference_command(o)
    assert sr.reference_command(sr.Options(preset=preset, runs=(("vision_bbox_and_bbox", (42, 0)), ("none", (42, 0))))) \
        == (f"spvtp-bench spot reference --scale small --work $W --jobs 2 --run vision_bbox_and_bbox:42,0 "
            f"--run none:42,0 --preset {preset}")
    work = tmp_path / "w k"
    for step in sr.plan(o):
        assert shlex.split(step.shown().replace("$W", str(work))) == ["spvtp-bench", *step.argv(work)]
    r = CliRunner().invoke(main, ["spot", "reference", "--preset", preset, "--dry-run"])
    # the CLI reads from the preset's configuration whether the backbone is frozen (cached) or trained
    cached = preset != "cpu-finetune"
    assert r.exit_code == 0 and r.output == sr.commands_text(replace(o, cached_features=cached)) + "\n", r.output
    assert ("spvtp-bench spot features" in r.output) == cached


def test_a_trained_backbone_plans_no_feature_caches() -> None:
    o = replace(_options("cpu-finetune"), cached_features=False)
    steps = sr.plan(o)
    assert "features" not in {s.stage for s in steps}
    # nothing else changes
    assert [s for s in sr.plan(_options("cpu-finetune")) if s.stage != "features"] == steps
    assert with_backbone_caching(_options("cpu-finetune")).cached_features is False
    assert with_backbone_caching(_options("cpu-pretrained")).cached_features is True
    frozen = sr.Options(preset="cpu-finetune", settings=("freeze_backbone=true",))
    assert with_backbone_caching(frozen).cached_features is True
    r = CliRunner().invoke(main, ["spot", "reference", "--preset", "cpu-finetune", "--set", "freeze_backbone=true",
                                  "--dry-run"])
    assert r.exit_code == 0 and r.output.count("spvtp-bench spot features") == 2, r.output


def test_compares_need_the_same_seeds_on_both_sides() -> None:
    runs = (("vision_bbox_and_bbox", (42, 0)), ("none", (0, 42)), ("vision_bbox", (0, 42)), ("bbox", (42,)))
    assert sr.compares(sr.Options(runs=runs)) == [("vision_bbox_and_bbox", "none"),
                                                  ("vision_bbox_and_bbox", "prompt-retrieval"),
                                                  ("vision_bbox", "none")]  # same set, other order; bbox: one seed
    assert [s.name for s in sr.plan(sr.Options(runs=runs)) if s.stage == "compare"] == [
        "compare-vision_bbox_and_bbox-vs-none", "compare-vision_bbox_and_bbox-vs-prompt-retrieval",
        "compare-vision_bbox-vs-none"]


def test_a_step_of_another_program_is_shown_by_its_command() -> None:
    assert sr.Step("train", ("--x", "{W}/a b"), module="lerobot.scripts.lerobot_train").shown() == \
        'lerobot-train --x "$W/a b"'
    assert sr.Step("x", ("--y", "1"), module="some.module").shown() == "python -m some.module --y 1"


def test_shown_commands_parse_back_to_the_arguments(tmp_path: Path) -> None:
    work = tmp_path / "w k"  # a space: the quoting must hold
    for step in sr.plan():
        line = step.shown().replace("$W", str(work))
        assert shlex.split(line) == ["spvtp-bench", *step.argv(work)], line


def test_committed_commands_are_the_plan() -> None:
    """Regenerate with: spvtp-bench spot reference --scale small --work /tmp/spot-ref --jobs 2 --readme README.md"""
    assert (SPOT / "commands.md").read_text(encoding="utf-8") == sr.commands_text()
    runs = _load("runs.json")
    assert runs["preset"] == "cpu" and runs["settings"] == []
    assert sorted((r["variant"], r["seed"]) for r in runs["runs"]) == sorted(
        (v, s) for v, seeds in sr.RUNS for s in seeds)


@pytest.mark.parametrize("runs, message", [
    ((("vision_bbox_and_bbox", (42,)),), "must include 'none'"),
    ((("vision_bbox_and_bbox", (42, 0)), ("none", (42,))), "need the same seeds"),
    ((("vision_bbox_and_bbox", (0,)), ("none", (0,))), "interventions run on vision_bbox_and_bbox-s42"),
    ((("none", (42,)), ("none", (0,)), ("vision_bbox_and_bbox", (42,))), "listed twice"),
    ((("vision_bbox_and_bbox", (42, 42)), ("none", (42, 42))), "empty or repeat"),
    ((("vision_bbox_and_bbox", (42,)), ("none", (42,)), ("bbox", ())), "empty or repeat"),
])
def test_bad_plans_are_refused(runs: Any, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        sr.plan(sr.Options(runs=runs))


@pytest.mark.parametrize("args, message", [
    (["--run", "nonsense:1", "--dry-run"], "is not VARIANT:SEED"),
    (["--run", "none:a", "--dry-run"], "seeds must be integers"),
    (["--run", "none:42", "--dry-run"], "must include 'vision_bbox_and_bbox'"),
    (["--jobs", "0"], "--jobs must be >= 1"),
    (["--threads", "0", "--dry-run"], "threads must be >= 1"),
    (["--resamples", "999", "--dry-run"], "--resamples 999 is outside 1,000..1,000,000"),
    (["--run", "none:42,42", "--dry-run"], "empty or repeat"),
    (["--readme-only", "--collect-only"], "goes with neither"),
    (["--readme", "/nonexistent/README.md", "--readme-only"], "does not exist"),
    ([], "--work is required"),
    (["--collect-only", "--work", "/nonexistent/spot-ref"], "the work folder does not exist"),
])
def test_cli_refuses_bad_options_in_one_line(args: list[str], message: str) -> None:
    r = CliRunner().invoke(main, ["spot", "reference", *args])
    assert r.exit_code == 2 and message in r.output and "Traceback" not in r.output, r.output


def test_dry_run_prints_the_commands() -> None:
    r = CliRunner().invoke(main, ["spot", "reference", "--dry-run"])
    assert r.exit_code == 0 and r.output == sr.commands_text() + "\n"


def test_runner_skips_finished_stages_and_reports_failures(tmp_path: Path) -> None:
    done = tmp_path / "done.txt"
    done.write_text("x")
    lines: list[str] = []
    runner = sr.Runner(tmp_path, echo=lines.append)
    runner.run([sr.Step("synth", ("synth", "{W}/never-written"), "{W}/done.txt", "synth")])
    assert lines == [f"synth: done already ({done})"] and not (tmp_path / "never-written").exists()
    with pytest.raises(ConfigError, match=r"failed \(exit 2\).*No such option '--no-such-option'"):
        runner.run([sr.Step("score", ("score", "--no-such-option"), name="score-x")])
    assert "No such option" in (tmp_path / "logs" / "score-x.log").read_text()


def _finished(run_dir: Path, step: int = 10) -> Path:
    ck = run_dir / "checkpoints" / f"step-{step:08d}"
    ck.mkdir(parents=True)
    (ck / "state.json").write_text(json.dumps({"finished": True, "global_step": step}))
    return ck


def test_a_training_is_done_when_its_newest_checkpoint_is_finished(tmp_path: Path) -> None:
    runner = sr.Runner(tmp_path)
    train = sr.Step("train", ("spot", "train", "--out", "{W}/runs/none-s42", "--resume"), name="t")
    assert runner.done(train) is None
    ck = _finished(tmp_path / "runs" / "none-s42", 10)
    assert runner.done(train) == "finished at step-00000010"
    later = tmp_path / "runs" / "none-s42" / "checkpoints" / "step-00000020"
    later.mkdir()
    (later / "state.json").write_text(json.dumps({"finished": False}))
    assert runner.done(train) is None  # resumed past the finished one: not done
    # a SPOT prediction older than its checkpoint is made again
    pred = sr.Step("predict", ("predict", "--predictor-arg", "checkpoint={W}/runs/none-s{seed}", "--seed", "42",
                               "--out", "{W}/preds/none/seed42.parquet"), "{W}/preds/none/seed42.parquet", "p")
    out = tmp_path / "preds" / "none" / "seed42.parquet"
    out.parent.mkdir(parents=True)
    out.write_bytes(b"x")
    assert runner.done(pred) is None  # its run is not finished
    shutil.rmtree(later)
    os.utime(ck, (out.stat().st_mtime + 10, out.stat().st_mtime + 10))
    assert runner.done(pred) is None  # the checkpoint is newer
    os.utime(ck, (out.stat().st_mtime - 10, out.stat().st_mtime - 10))
    assert runner.done(pred) == str(out)


def test_a_failed_training_starts_no_more_and_reports_every_failure(tmp_path: Path) -> None:
    started: list[str] = []

    class Failing(sr.Runner):
        def run_one(self, step: sr.Step) -> None:
            started.append(step.name)
            time.sleep(0.05)
            raise ConfigError(f"{step.name} broke")

    steps = [sr.Step("train", ("spot", "train", "--out", f"{{W}}/runs/r{i}"), name=f"r{i}") for i in range(6)]
    with pytest.raises(ConfigError, match=r"2 training\(s\) failed: r\d broke; r\d broke"):
        Failing(tmp_path, jobs=2, echo=lambda _: None).run(steps)
    assert sorted(started) == ["r0", "r1"]  # the two running ones finished; the queued four never started


def test_collect_refuses_missing_outputs_and_keeps_the_old_folder(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    old = ref / "synthetic-small" / "spot"
    old.mkdir(parents=True)
    (old / "runs.json").write_text("{}")
    work = tmp_path / "work"
    _finished(work / "runs" / "vision_bbox_and_bbox-s42")  # no run.json: the first input missing
    with pytest.raises(ConfigError, match="no training run"):
        sr.collect(sr.Options(), work, ref)
    assert (old / "runs.json").read_text() == "{}"
    assert sorted(p.name for p in (ref / "synthetic-small").iterdir()) == ["spot"]  # nothing half-written beside


def test_scrub_replaces_machine_paths_in_keys_and_values(tmp_path: Path) -> None:
    work = tmp_path / "work"
    work.mkdir()
    data = tmp_path / "elsewhere" / "tiny"
    data.mkdir(parents=True)
    (work / "egospt-tiny").symlink_to(data)
    doc = {"checkpoint": f"{work}/runs/x-s{{seed}}", f"{work}/k": [f"{data}/scene1", "plain"],
           "repo": str(rp.PROTOCOLS_ROOT.parent / "protocols")}
    assert rp.scrub(doc, rp.machine_roots(work)) == {"checkpoint": "$W/runs/x-s{seed}", "$W/k": ["$W/egospt-tiny/scene1", "plain"],
                                               "repo": "$REPO/protocols"}


def test_scrub_of_a_markdown_text_replaces_the_escaped_paths_too(tmp_path: Path) -> None:
    from spvtp_bench.reporting.paper.tables import md_escape

    work = tmp_path / "spot_ref" / "w_1"
    work.mkdir(parents=True)
    text = f"see {md_escape(str(work))}/runs/vision\\_bbox-s42 and `{work}/gt`"
    out = rp.scrub(text, rp.markdown_roots(rp.machine_roots(work)))
    assert out == "see \\$W/runs/vision\\_bbox-s42 and `$W/gt`"
    assert "spot" not in out and rp.scrub(text, rp.machine_roots(work)) != out  # the plain roots miss it


# ----------------------------------------------------------------------------------------------------------
# the committed results


def test_committed_folder_is_complete() -> None:
    for v, seeds in sr.RUNS:
        s = _load(f"{v}/all/summary.json")
        assert s["variant"] == v and s["seeds"] == sorted(seeds) and s["model"] == f"spot-{v}"
        for part in ("phases/summary.json", "pick_place/summary.json"):
            assert (SPOT / v / part).is_file()
        assert "$W/runs/" in json.dumps(s)  # the scratch folder is scrubbed, the option kept
    import pyarrow.parquet as pq

    for v, seeds in sr.RUNS:
        assert sorted(p.name for p in (SPOT / sr.PREDICTIONS_DIR / v).iterdir()) == sorted(f"seed{s}.parquet"
                                                                                          for s in seeds)
    for f in SPOT.rglob("*"):
        if f.is_file():
            if f.suffix == ".parquet":
                meta = {k.decode(): v.decode() for k, v in (pq.read_schema(f).metadata or {}).items()}
                text = json.dumps(meta)
                if f.is_relative_to(SPOT / sr.PREDICTIONS_DIR):
                    assert "$W/runs/" in meta["spvtp.predictor_options"]
                else:  # the per-sample values of the interventions and of each variant
                    assert f == SPOT / "interventions" / "vision_bbox_and_bbox-s42" / "per_sample.parquet" or (
                        f.name == "per_sample.parquet" and f.parent.name in dict(sr.RUNS)), f
            else:
                text = f.read_text(encoding="utf-8").replace("export W=/tmp/spot-ref", "")  # commands.md's example
            for machine in ("/tmp/", "/root/", "/home/", str(REFERENCE.parent)):
                assert machine not in text, (f, machine)
    protocol = json.loads((REFERENCE / "synthetic-small" / "prompt-retrieval.json").read_text())["protocol_id"]
    assert {r["protocol_id"] for r in _load("runs.json")["runs"]} == {protocol}
    assert all(r["global_step"] > 0 and r["validation"] for r in _load("runs.json")["runs"])


def test_committed_predictions_are_the_scored_ones(tmp_path: Path) -> None:
    """What `demo` shows for SPOT is what `spot reference` scored: the committed prediction files of each variant,
    scored on the synthetic-small ground truth (built from the generator, no video), give the committed summary."""
    from spvtp_bench.demo import spot_reference_rows

    gt = tmp_path / "gt"
    r = CliRunner().invoke(main, ["gt", "--synthetic", "small", "--manifest", str(PROTOCOLS / "split_manifest.json"),
                                  "--out", str(gt), "--no-register"])
    assert r.exit_code == 0, r.output
    pid = json.loads((gt / "protocol.json").read_text())["protocol_id"]
    rows = spot_reference_rows(gt, tmp_path / "eval", pid, echo=lambda _line: None)
    assert sorted(rows) == sorted(f"SPOT {v}" for v, _ in sr.RUNS)
    for v, _ in sr.RUNS:
        committed = _load(f"{v}/all/summary.json")
        assert rows[f"SPOT {v}"]["seeds"] == committed["seeds"] and rows[f"SPOT {v}"]["protocol_id"] == pid
        for k, value in committed["metrics"].items():
            assert rows[f"SPOT {v}"]["metrics"][k] == pytest.approx(value, rel=1e-9, abs=1e-12), (v, k)


def test_committed_results_show_the_finding() -> None:
    """Section 4 of the SPOT issue: what must hold on synthetic-small."""
    prompted = _load("vision_bbox_and_bbox/all/summary.json")["metrics"]
    unprompted = _load("none/all/summary.json")["metrics"]
    assert prompted["fde_cm"] < unprompted["fde_cm"]
    c = _load("compare/vision_bbox_and_bbox-vs-none.json")
    r = c["metrics"]["fde_cm"]
    assert r["delta"] < 0 and r["ci_high"] < 0 and r["excludes_zero"]
    assert c["seeds"] == [0, 1, 42]
    for base in TABLE_LABELS:
        m = json.loads((REFERENCE / "synthetic-small" / f"{base}.json").read_text())["metrics"]
        assert prompted["fde_cm"] < m["fde_cm"], base
        assert prompted["combined10_pct"] > m["combined10_pct"], base
    vs_best = _load("compare/vision_bbox_and_bbox-vs-prompt-retrieval.json")["metrics"]["fde_cm"]
    assert vs_best["ci_high"] < 0
    fde = {k: v["metrics"]["fde_cm"] for k, v in _load("interventions/vision_bbox_and_bbox-s42.json")["per_condition"].items()}
    assert len(fde) == 14
    assert fde["shuffle-object"] > fde["correct"] and fde["shuffle-target"] > fde["correct"]
    # swap raises FDE more than the shuffled object but less than the shuffled target here: the README's
    # "SPOT's reference runs" explains why (the swapped target sits where the hand already is)
    assert fde["shuffle-object"] < fde["swap"] < fde["shuffle-target"]


@pytest.mark.parametrize("preset", ["cpu-pretrained", "cpu-finetune"])
def test_each_encoders_committed_folder_is_its_whole_plan(preset: str) -> None:
    """The pretrained encoders' folders hold every planned run (the issue's variants and seeds), the predictions
    scored, and the interventions' phases and per-sample values beside their summary, so the intervention claims
    in claims.md have their intervals."""
    import pyarrow.parquet as pq

    from spvtp_bench.metrics.core import VALUE_KEYS

    folder = REFERENCE / "synthetic-small" / sr.reference_folder(preset)
    runs = json.loads((folder / "runs.json").read_text())
    assert runs["preset"] == preset and runs.get("complete", True) and runs["settings"] == []
    planned = sorted((v, s) for v, seeds in sr.default_runs(preset) for s in seeds)
    assert sorted((r["variant"], r["seed"]) for r in runs["runs"]) == planned
    for v, seeds in sr.default_runs(preset):
        assert json.loads((folder / v / "all" / "summary.json").read_text())["seeds"] == sorted(seeds)
        assert sorted(p.name for p in (folder / sr.PREDICTIONS_DIR / v).iterdir()) == sorted(
            f"seed{s}.parquet" for s in seeds)
    iv = folder / "interventions" / sr.run_name(*sr.INTERVENTION_RUN)
    per_sample = pq.read_table(iv / "per_sample.parquet")
    assert per_sample.column_names == [*rp.SAMPLE_KEYS, *VALUE_KEYS]
    assert len(set(per_sample.column("condition").to_pylist())) == 14 and set(per_sample.column("seed").to_pylist()) == {42}
    assert json.loads((iv / "phases" / "summary.json").read_text())["schema"] == "spvtp-phase-summary"
    text = (folder / "claims.md").read_text(encoding="utf-8")
    assert "per\\_sample.parquet missing" not in text and "no phases/summary.json" not in text
    row = next(x for x in text.splitlines() if "`pi-shuffle-raises-fde`" in x)
    assert row.split("|")[4].count("[") == 3  # its three differences, each with an interval


def test_committed_pretrained_results_answer_the_issue() -> None:
    """Section 4's expectations with the frozen pretrained encoder, three seeds: the visual prompt alone lowers
    FDE against no prompt (an interval that excludes zero), BBox + visual is at least as good as BBox (FDE, point
    values: the README says its interval includes zero)."""
    folder = REFERENCE / "synthetic-small" / "spot-cpu-pretrained"
    c = json.loads((folder / "compare" / "vision_bbox-vs-none.json").read_text())
    assert c["seeds"] == [0, 1, 42]
    assert c["metrics"]["fde_cm"]["ci_high"] < 0 and c["metrics"]["fde_cm"]["excludes_zero"]
    fde = {v: json.loads((folder / v / "all" / "summary.json").read_text())["metrics"]["fde_cm"]
           for v in ("vision_bbox_and_bbox", "bbox", "vision_bbox", "none")}
    assert fde["vision_bbox_and_bbox"] <= fde["bbox"] and fde["vision_bbox"] < fde["none"]
    assert json.loads((folder / "compare" / "vision_bbox_and_bbox-vs-bbox.json").read_text())["seeds"] == [0, 1, 42]


def test_committed_claims_reports_name_their_encoder() -> None:
    for preset in sr.PRESET_RUNS:
        text = (REFERENCE / "synthetic-small" / sr.reference_folder(preset) / "claims.md").read_text(encoding="utf-8")
        assert text.startswith(sr.claims_header(sr.Options(preset=preset, scale="small")))
        assert sr.ENCODER_LABELS[preset] in text.splitlines()[0] and "DINOv2" in text
        assert text.splitlines()[4].startswith("| claim | verdict |")


def test_committed_claims_report_checks_the_papers_prompting_claims() -> None:
    text = (SPOT / "claims.md").read_text(encoding="utf-8")
    for cid in ("pb-bbv-lowers-pos-fde", "abstract-prompting-reduces-errors", "pi-shuffle-raises-fde"):
        assert cid in text
    row = next(x for x in text.splitlines() if "pb-bbv-lowers-pos-fde" in x)
    assert row.split("|")[2].strip() == "reproduced"


def test_paper_tables_take_the_spot_reference_rows() -> None:
    from spvtp_bench.reporting.paper.render import make_tables

    prompting, interventions, phases = make_tables(["baseline-results", "prompt-interventions", "phase-analysis"],
                                                   reference="small")

    def ref_rows(view: Any) -> dict[str, Any]:
        return {r.name: r for p in view.parts for g in p.groups for r in g.rows if r.origin == "reference synthetic-small"}

    rows = ref_rows(prompting)
    assert {f"SPOT ({v})" for v, _ in sr.RUNS} <= set(rows)
    fde = _load("vision_bbox_and_bbox/all/summary.json")["metrics"]["fde_cm"]
    col = [c.metrics for c in prompting.parts[0].columns].index(("fde_cm",))
    assert rows["SPOT (vision_bbox_and_bbox)"].cells[col][0].value == pytest.approx(fde)
    iv = ref_rows(interventions)
    swap = _load("interventions/vision_bbox_and_bbox-s42.json")["per_condition"]["swap"]["metrics"]
    row = iv["SPOT (vision_bbox_and_bbox-s42, interventions), role swap"]
    assert row.cells[[c.metrics for c in interventions.parts[0].columns].index(("fde_cm",))][0].value == \
        pytest.approx(swap["fde_cm"])
    assert {f"SPOT ({v})" for v, _ in sr.RUNS} <= set(ref_rows(phases))  # the score folders carry phases/
    assert not any("/work/" in n or "/tmp/" in n for n in prompting.notes + interventions.notes)


def test_the_training_times_say_what_they_measure(tmp_path: Path) -> None:
    from spvtp_bench.reference.spot_readme import _training_times

    def sentence(runs: list[dict]) -> str:
        (tmp_path / "runs.json").write_text(json.dumps({"runs": runs}))
        return _training_times(tmp_path)

    timed = [{"variant": "bbox", "train_s": 600.0, "wall_s": 9000.0}, {"variant": "vision_bbox", "train_s": 900.0,
                                                                      "wall_s": 900.0, "rendering": 3}]
    assert "2 trainings (`runs.json`), 10.0-15.0 min of training each, on the machine" in sentence(timed)
    assert "rendering version 3" in sentence(timed) and "pause" not in sentence(timed)
    mixed = sentence([*timed, {"variant": "none", "wall_s": 1800.0}])
    assert ("3 trainings (`runs.json`): 2 timed in training alone, 10.0-15.0 min each; 1 recorded before training "
            "time was, 30.0 min each from start to finish (a training resumed in a later session counts the pause); "
            "on the machine") in mixed
    assert "counts the pause" in sentence([{"variant": "none", "wall_s": 60.0}])
    assert sentence([{"variant": "none"}]) == ""


def test_spot_blocks_render_the_committed_results() -> None:
    blocks = srm.spot_blocks(REFERENCE)
    # a pair per complete encoder folder (random init, pretrained frozen, fine-tuned) and the encoders' table
    assert set(blocks) == {"spot-small", "spot-finding-small", "spot-cpu-pretrained-small",
                           "spot-finding-cpu-pretrained-small", "spot-cpu-finetune-small",
                           "spot-finding-cpu-finetune-small", "spot-encoders-small"}
    table = blocks["spot-small"]
    prompted = _load("vision_bbox_and_bbox/all/summary.json")
    assert f"{prompted['metrics']['fde_cm']:.2f} ± {prompted['metrics_std']['fde_cm']:.2f}" in table
    assert len([x for x in table.splitlines() if x.startswith("| SPOT")]) == len(sr.RUNS)
    r = _load("compare/vision_bbox_and_bbox-vs-none.json")["metrics"]["fde_cm"]
    assert f"FDE {r['delta']:+.2f} cm [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}]" in blocks["spot-finding-small"]


def test_the_encoder_block_has_each_encoders_prompted_and_unprompted_rows(tmp_path: Path) -> None:
    src = REFERENCE / "synthetic-small"
    dst = tmp_path / "synthetic-small"
    shutil.copytree(src / "spot", dst / "spot", ignore=shutil.ignore_patterns("predictions"))
    assert srm.encoder_table(dst) is None  # one encoder: nothing to compare
    shutil.copytree(src / "spot", dst / "spot-cpu-finetune", ignore=shutil.ignore_patterns("predictions"))
    (dst / "spot-cpu-pretrained").mkdir()
    (dst / "spot-cpu-pretrained" / "runs.json").write_text(json.dumps({"complete": False}))  # skipped
    table = srm.encoder_table(dst)
    assert table is not None
    lines = table.splitlines()
    assert lines[0].startswith("| encoder | prompt | seeds | Pos.L2 cm | FDE cm |") and len(lines) == 2 + 4
    prompted = _load("vision_bbox_and_bbox/all/summary.json")
    fde = f"{prompted['metrics']['fde_cm']:.2f} ± {prompted['metrics_std']['fde_cm']:.2f}"
    for row, preset, prompt in zip(lines[2:], ("cpu", "cpu", "cpu-finetune", "cpu-finetune"),
                                   ("BBox + visual (`vision_bbox_and_bbox`)", "no prompt (`none`)") * 2):
        assert row.startswith(f"| {sr.ENCODER_LABELS[preset]} (`{preset}`) | {prompt} | 0, 1, 42 | "), row
        assert (fde in row) == prompt.startswith("BBox"), row
    assert srm.spot_blocks(tmp_path)["spot-encoders-small"] == table
