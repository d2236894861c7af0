"""SPOT's reference runs reuse committed ones: which committed run stands for a planned one, what reusing it puts in
the scratch folder, the partial folder an unfinished plan leaves, and the CLI around them. No training here: the
reference folders are built by hand in tmp_path from the committed synthetic-small protocol id."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.cli.spot import planned_config_shas
from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.prompts import RENDERING
from spvtp_bench.reference import plan as rp
from spvtp_bench.reference import spot as sr
from spvtp_bench.reference import spot_readme as srm

REFERENCE = Path(__file__).resolve().parents[1] / "reference_results"
SMALL = REFERENCE / "synthetic-small"
PID = json.loads((SMALL / "prompt-retrieval.json").read_text(encoding="utf-8"))["protocol_id"]
NO = object()  # a record without the field
IV = sr.run_name(*sr.INTERVENTION_RUN)


def _options(preset: str = "cpu", **kw: Any) -> sr.Options:
    return sr.Options(preset=preset, runs=sr.default_runs(preset), **kw)


def _sha(o: sr.Options, variant: str) -> str:
    return planned_config_shas(o)[variant]


def _reusable(o: sr.Options, ref: Path) -> dict[tuple[str, int], dict[str, Any]]:
    """What ``spot reference`` reuses: the hashes are the CLI's, from the preset and the settings."""
    return sr.reusable_runs(o, planned_config_shas(o), ref)


def _reuse(o: sr.Options, work: Path, ref: Path, echo: Any = None) -> list[str]:
    return sr.reuse_committed(o, work, planned_config_shas(o), ref, echo or (lambda _: None))


def _record(o: sr.Options, variant: str, seed: int, rendering: Any = NO, **kw: Any) -> dict[str, Any]:
    """A committed run record as `_run_record` writes it (rendering: NO for the records made before version 2)."""
    r = {"variant": variant, "seed": seed, "protocol_id": PID, "config_sha256": _sha(o, variant),
         "global_step": 100 + seed, "final_loss": 0.5, "wall_s": 60.0, "n_train_samples": 1000,
         "validation": [{"epoch": 1, "n_samples": 10, "fde_cm": 5.0, "pos_l2_cm": 3.0}]}
    if rendering is not NO:
        r["rendering"] = rendering
    return {**r, **kw}


def _parquet(path: Path, tag: str, work: Path | None = None) -> bytes:
    """A tiny predictions file; its metadata names ``work`` like a real one's checkpoint option."""
    path.parent.mkdir(parents=True, exist_ok=True)
    options = json.dumps({"checkpoint": f"{work or '$W'}/runs/x-s{{seed}}"})
    table = pa.table({"sample_id": [f"{tag}-a", f"{tag}-b"]}).replace_schema_metadata(
        {"spvtp.predictor_options": options})
    pq.write_table(table, path)
    return path.read_bytes()


def _reference(tmp_path: Path, records: list[Any], o: sr.Options | None = None, predictions: bool = True,
               interventions: dict[str, Any] | None = None, complete: bool = True) -> Path:
    """A reference root with the committed synthetic-small protocol and ``o``'s SPOT folder holding ``records``
    (and a predictions file for each record, unless ``predictions`` is false)."""
    o = o or _options()
    ref = tmp_path / "ref"
    folder = ref / f"synthetic-{o.scale}" / sr.reference_folder(o.preset)
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(SMALL / "prompt-retrieval.json", folder.parent / "prompt-retrieval.json")
    doc: dict[str, Any] = {"preset": o.preset, "settings": list(o.settings), "runs": records}
    if not complete:  # the folder of an earlier collect_partial
        doc["complete"] = False
    for r in records:
        if predictions and isinstance(r, dict):
            f = folder / sr.PREDICTIONS_DIR / r["variant"] / f"seed{r['seed']}.parquet"
            _parquet(f, sr.run_name(r["variant"], r["seed"]))
            if r.get("predictions_sha256", "") is not None:  # None: a record without the sha256
                r.setdefault("predictions_sha256", hashlib.sha256(f.read_bytes()).hexdigest())
            else:
                del r["predictions_sha256"]
    (folder / "runs.json").write_text(json.dumps(doc))
    if interventions is not None:
        (folder / "interventions").mkdir(exist_ok=True)
        (folder / "interventions" / f"{IV}.json").write_text(json.dumps(interventions))
    return ref


def _as_committed_today(o: sr.Options) -> list[dict[str, Any]]:
    """Every planned run, recorded before the rendering version existed (as reference_results/ holds them)."""
    return [_record(o, v, s) for v, seeds in o.runs for s in seeds]


def _trained(run_dir: Path, o: sr.Options, variant: str, seed: int, finished: bool = True) -> None:
    """A training run folder as `spot train` leaves it: run.json, the newest checkpoint's state, val.jsonl."""
    from spvtp_baselines.spot.configuration import parse_overrides, preset

    cfg, tc = preset(o.preset, variant, parse_overrides(o.settings))
    run_dir.mkdir(parents=True)
    (run_dir / "run.json").write_text(json.dumps({
        "model": cfg.to_dict(), "train": tc.to_dict(), "seed": seed,
        "data": {"variant": variant, "protocol_id": PID, "n_train_samples": 1000}}))
    ck = run_dir / "checkpoints" / "step-00000010"
    ck.mkdir(parents=True)
    (ck / "state.json").write_text(json.dumps({"finished": finished, "global_step": 10, "last_loss": 0.25}))
    (run_dir / "val.jsonl").write_text(
        json.dumps({"epoch": 1, "n_samples": 10, "all": {"fde_cm": 9.0, "pos_l2_cm": 4.0}}) + "\n"
        + json.dumps({"epoch": 1, "n_samples": 10, "all": {"fde_cm": 8.0, "pos_l2_cm": 3.5}}) + "\n")


def _step(o: sr.Options, name: str) -> sr.Step:
    return next(s for s in sr.plan(o) if s.name == name)


# ----------------------------------------------------------------------------------------------------------
# which committed run stands for a planned one


def test_the_committed_random_init_runs_reuse_only_the_non_visual_ones() -> None:
    """A committed visual run stands for today's plan only when it was drawn under today's rendering version;
    the runs that draw nothing are reused whatever the version."""
    from spvtp_bench.harness.prompts import VARIANTS

    committed = {(r["variant"], r["seed"]): r for r in json.loads((SMALL / "spot" / "runs.json").read_text())["runs"]}
    got = sr.reusable_runs(sr.Options(), planned_config_shas(sr.Options()))  # the repository's folder
    draws = {k for k in committed if VARIANTS[k[0]][0] or VARIANTS[k[0]][1]}
    assert got == {k: r for k, r in committed.items() if k not in draws or r.get("rendering") == RENDERING}
    assert {("bbox", 42), ("none", 0), ("none", 1), ("none", 42)} <= set(got)


def test_a_record_of_the_plan_is_reusable(tmp_path: Path) -> None:
    o = _options()
    records = _as_committed_today(o)
    ref = _reference(tmp_path, records, o)
    assert sorted(_reusable(o, ref)) == [("bbox", 42), ("none", 0), ("none", 1), ("none", 42)]
    assert _reusable(o, ref)[("none", 0)] == records[4]


@pytest.mark.parametrize("change, why", [
    ({"protocol_id": "b" * 64}, "another protocol"),
    ({"config_sha256": "0" * 64}, "another configuration"),
    ({"seed": 7}, "a seed the plan has not"),
    ({"variant": "point"}, "a variant the plan has not"),
    ({"predictions": False}, "its predictions are not committed"),
], ids=["protocol", "config-sha", "seed", "variant", "predictions"])
def test_one_broken_rule_is_enough_to_retrain(tmp_path: Path, change: dict[str, Any], why: str) -> None:
    o = _options()
    keep = _record(o, "none", 42)
    broken = {**_record(o, "none", 0), **{k: v for k, v in change.items() if k != "predictions"}}
    ref = _reference(tmp_path, [keep, broken], o)
    if change.get("predictions") is False:
        (ref / "synthetic-small" / "spot" / sr.PREDICTIONS_DIR / "none" / "seed0.parquet").unlink()
    assert _reusable(o, ref) == {("none", 42): keep}, why


@pytest.mark.parametrize("damage", ["truncated", "edited", "no-sha"])
def test_a_committed_file_stands_for_a_run_only_while_it_is_the_one_recorded(tmp_path: Path, damage: str) -> None:
    """runs.json records each committed predictions file's sha256: a truncated file, or a valid one edited since,
    or a record that names no sha256, is retrained rather than reused."""
    o = _options()
    keep = _record(o, "none", 42)
    other = _record(o, "none", 0, **({"predictions_sha256": None} if damage == "no-sha" else {}))
    ref = _reference(tmp_path, [keep, other], o)
    f = ref / "synthetic-small" / "spot" / sr.PREDICTIONS_DIR / "none" / "seed0.parquet"
    if damage == "truncated":
        f.write_bytes(f.read_bytes()[:100])
    elif damage == "edited":  # still a valid file, other rows
        _parquet(f, "forged")
    assert _reusable(o, ref) == {("none", 42): keep}
    names = _reuse(o, tmp_path / "w", ref)
    assert names == ["none-s42"]


def test_collect_records_the_sha256_of_each_committed_file(tmp_path: Path) -> None:
    doc = {"runs": [{"variant": "none", "seed": 0}, {"policy": "act", "seed": 42}, {"variant": "bbox", "seed": 1}]}
    _parquet(tmp_path / sr.PREDICTIONS_DIR / "none" / "seed0.parquet", "a")
    _parquet(tmp_path / sr.PREDICTIONS_DIR / "act" / "seed42.parquet", "b")
    got = rp.with_predictions_sha(doc, tmp_path)["runs"]
    assert got[0]["predictions_sha256"] == hashlib.sha256(
        (tmp_path / sr.PREDICTIONS_DIR / "none" / "seed0.parquet").read_bytes()).hexdigest()
    assert got[1]["predictions_sha256"] == hashlib.sha256(
        (tmp_path / sr.PREDICTIONS_DIR / "act" / "seed42.parquet").read_bytes()).hexdigest()
    assert "predictions_sha256" not in got[2]  # no file committed


@pytest.mark.parametrize("variant, rendering, reusable", [
    ("none", NO, True), ("none", 1, True), ("bbox", NO, True), ("bbox", RENDERING, True),
    ("vision_bbox_and_bbox", NO, False), ("vision_bbox_and_bbox", 1, False), ("vision_bbox_and_bbox", RENDERING, True),
    ("vision_bbox", NO, False), ("vision_bbox", RENDERING, True),
    ("target_only", NO, False), ("target_only", 1, False), ("target_only", RENDERING, True),
])
def test_a_visual_run_needs_todays_rendering(tmp_path: Path, variant: str, rendering: Any, reusable: bool) -> None:
    """Only the variants that draw boxes (target_only draws the target) depend on the outline rule; a record
    without ``rendering`` stands for version 1."""
    o = _options()
    ref = _reference(tmp_path, [_record(o, variant, 42, rendering)], o)
    assert sorted(_reusable(o, ref)) == ([(variant, 42)] if reusable else [])


def test_the_settings_are_part_of_the_configuration(tmp_path: Path) -> None:
    o = _options()
    longer = _options(settings=("epochs=3",))
    assert _sha(o, "none") != _sha(longer, "none")
    assert _sha(o, "none") != _sha(o, "bbox")  # the variant too
    assert _sha(o, "none") != _sha(_options("cpu-pretrained"), "none")  # the preset
    ref = _reference(tmp_path, [_record(o, "none", 42)], o)
    assert _reusable(longer, ref) == {}
    ref = _reference(tmp_path / "b", [_record(longer, "none", 42)], longer)
    assert sorted(_reusable(longer, ref)) == [("none", 42)] and _reusable(o, ref) == {}


def test_the_hashes_are_those_runs_record(tmp_path: Path) -> None:
    """The CLI's planned hashes are what a training's run.json gives `_run_record`; a variant without a hash
    reuses nothing."""
    o = _options()
    shas = planned_config_shas(o)
    assert sorted(shas) == sorted(v for v, _ in o.runs) and len(set(shas.values())) == len(shas)
    _trained(tmp_path / "run", o, "bbox", 42)
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert sr.config_sha(run["model"], run["train"]) == shas["bbox"] == sr._run_record(tmp_path / "run")["config_sha256"]
    ref = _reference(tmp_path, [_record(o, "none", 42), _record(o, "bbox", 42)], o)
    assert sorted(sr.reusable_runs(o, {"bbox": shas["bbox"]}, ref)) == [("bbox", 42)]
    assert sr.reusable_runs(o, {}, ref) == {}


def test_an_unreadable_folder_reuses_nothing(tmp_path: Path) -> None:
    o = _options()
    assert _reusable(o, tmp_path / "nothing") == {}
    ref = _reference(tmp_path, ["junk", 3, _record(o, "none", 42)], o)  # entries that are no record are skipped
    assert sorted(_reusable(o, ref)) == [("none", 42)]
    (ref / "synthetic-small" / "prompt-retrieval.json").unlink()  # no protocol to check against
    assert _reusable(o, ref) == {}
    ref = _reference(tmp_path / "b", [_record(o, "none", 42)], o)
    (ref / "synthetic-small" / "spot" / "runs.json").write_text("{not json")
    assert _reusable(o, ref) == {}


def test_each_preset_reads_its_own_folder(tmp_path: Path) -> None:
    cpu, fine = _options(), _options("cpu-finetune")
    ref = _reference(tmp_path, [_record(cpu, "none", 42)], cpu)
    assert _reusable(fine, ref) == {}  # spot/ holds random-init runs, never the fine-tuned encoder's
    _reference(tmp_path, [_record(fine, "none", 42)], fine)  # spot-cpu-finetune/ beside
    assert sorted(_reusable(fine, ref)) == [("none", 42)]
    assert sorted(_reusable(cpu, ref)) == [("none", 42)]
    assert _reusable(cpu, ref)[("none", 42)]["config_sha256"] == _sha(cpu, "none")


# ----------------------------------------------------------------------------------------------------------
# reusing them in the scratch folder


def test_reused_runs_are_finished_in_work(tmp_path: Path) -> None:
    o = _options()
    records = _as_committed_today(o)
    ref = _reference(tmp_path, records, o, interventions={"seeds": [42], "per_condition": {}})
    folder = ref / "synthetic-small" / "spot"
    work = tmp_path / "work"
    lines: list[str] = []
    names = _reuse(o, work, ref, lines.append)
    reused = ["bbox-s42", "none-s0", "none-s1", "none-s42"]
    assert names == reused and lines == [f"reused 4 committed run(s) of {folder}: {', '.join(reused)}"]
    by_name = {sr.run_name(r["variant"], r["seed"]): r for r in records}
    for name in reused:
        v, s = name.rsplit("-s", 1)
        assert json.loads((work / "runs" / name / sr.REUSED).read_text()) == by_name[name]
        assert sr._run_record(work / "runs" / name) == by_name[name]  # what collect records for it
        # the same predictions, the checkpoint option naming this scratch folder as a file predicted here does
        # (so it scores with the seeds trained here as one model), and committed again as it was
        mine, committed = work / "preds" / v / f"seed{s}.parquet", folder / sr.PREDICTIONS_DIR / v / f"seed{s}.parquet"
        assert pq.read_table(mine).equals(pq.read_table(committed))
        options = json.loads(pq.read_schema(mine).metadata[b"spvtp.predictor_options"])
        assert options == {"checkpoint": f"{work.resolve()}/runs/x-s{{seed}}"}
        rp.copy_predictions(mine, tmp_path / "again.parquet", rp.machine_roots(work.resolve()))
        assert (tmp_path / "again.parquet").read_bytes() == committed.read_bytes()
    assert sorted(p.name for p in (work / "runs").iterdir()) == reused  # nothing for the visual runs
    assert sorted(p.name for p in (work / "preds").iterdir()) == ["bbox", "none"]
    assert not (work / "interventions").exists()  # their checkpoint is not reused: neither are they
    runner = sr.Runner(work)
    for step in sr.plan(o):
        why = runner.done(step)
        if step.stage == "train":
            run = step.name.removeprefix("train-")
            assert why == ("reused from the committed results" if run in reused else None), step.name
        elif step.stage == "predict" and "spot" in step.args:
            run = step.name.removeprefix("predict-")
            assert why == (f"{step.argv(work)[-1]} (reused)" if run in reused else None), step.name
        elif step.stage not in ("synth", "gt"):
            assert why is None, step.name  # baseline predictions, scores, compares, interventions, claims
    assert sr._finished_runs(o, work) == [("none", 42), ("none", 0), ("none", 1), ("bbox", 42)]
    # a second call finds the same runs and leaves the same files
    assert _reuse(o, work, ref) == reused
    assert json.loads((work / "runs" / "none-s0" / sr.REUSED).read_text()) == by_name["none-s0"]


def test_a_feature_cache_is_built_only_for_a_training_still_to_run(tmp_path: Path) -> None:
    o = _options()
    ref = _reference(tmp_path, _as_committed_today(o), o)
    work = tmp_path / "work"
    assert _reuse(o, work, ref) == ["bbox-s42", "none-s0", "none-s1", "none-s42"]
    steps = sr.plan(o)
    runner = sr.Runner(work, steps=steps)
    why = {s.option("--variant"): runner.done(s) for s in steps if s.stage == "features"}
    every = "every training that reads this cache is done or reused (predictions run without it)"
    assert why == {"vision_bbox_and_bbox": None, "none": every, "bbox": every, "vision_bbox": None,
                   "target_only": None}
    # one seed still to train is enough to build it
    shutil.rmtree(work / "runs" / "none-s1")
    assert runner.done(_step(o, "features-none")) is None
    _trained(work / "runs" / "none-s1", o, "none", 1)
    assert runner.done(_step(o, "features-none")) == every
    # without a plan a features step always runs (its command is cheap once the cache is built) ...
    assert sr.Runner(work).done(_step(o, "features-none")) is None
    # ... and Runner.run hands done() the plan it runs
    ran: list[str] = []
    runner = sr.Runner(work, echo=lambda line: None)
    runner.run_one = lambda step: ran.append(step.name)  # type: ignore[method-assign]
    runner.run([s for s in steps if s.stage in ("features", "train")])
    assert [n for n in ran if n.startswith("features-")] == ["features-vision_bbox_and_bbox", "features-vision_bbox",
                                                             "features-target_only"]


def test_the_intervention_checkpoint_brings_its_interventions(tmp_path: Path) -> None:
    o = _options()
    summary = {"seeds": [42], "per_condition": {"correct": {"metrics": {"fde_cm": 1.0}}}}
    records = [_record(o, v, s, RENDERING) for v, seeds in o.runs for s in seeds]  # all drawn by today's rule
    ref = _reference(tmp_path, records, o, interventions=summary)
    work = tmp_path / "work"
    assert len(_reuse(o, work, ref)) == 9
    iv = work / "interventions" / IV
    assert json.loads((work / "interventions" / f"{IV}-eval" / "all" / "summary.json").read_text()) == summary
    assert (iv / sr.REUSED).is_file()
    runner = sr.Runner(work)
    assert runner.done(_step(o, f"interventions-{IV}")) == "reused from the committed results"
    assert runner.done(_step(o, f"score-interventions-{IV}")) == "reused from the committed results"
    assert runner.done(_step(o, "score-vision_bbox_and_bbox")) is None  # the variants' scores run again
    assert runner.done(_step(o, "claims")) is None
    # without a committed summary the checkpoint is reused, the interventions are not
    ref = _reference(tmp_path / "b", records, o)
    work = tmp_path / "work-b"
    _reuse(o, work, ref)
    assert (work / "runs" / IV / sr.REUSED).is_file() and not (work / "interventions").exists()
    assert sr.Runner(work).done(_step(o, f"interventions-{IV}")) is None


def test_a_run_trained_in_work_is_left_alone(tmp_path: Path) -> None:
    o = _options()
    ref = _reference(tmp_path, _as_committed_today(o), o)
    work = tmp_path / "work"
    _trained(work / "runs" / "none-s42", o, "none", 42)  # finished here
    mine = _parquet(work / "preds" / "none" / "seed42.parquet", "mine", work)
    _trained(work / "runs" / "none-s0", o, "none", 0, finished=False)  # interrupted: the committed run replaces it
    names = _reuse(o, work, ref)
    assert names == ["bbox-s42", "none-s0", "none-s1"]
    assert (work / "preds" / "none" / "seed42.parquet").read_bytes() == mine
    assert not (work / "runs" / "none-s42" / sr.REUSED).exists()
    assert sr.Runner(work).done(_step(o, "train-none-s42")) == "finished at step-00000010"
    assert sorted(p.name for p in (work / "runs" / "none-s0").iterdir()) == [sr.REUSED]
    assert sr.Runner(work).done(_step(o, "train-none-s0")) == "reused from the committed results"
    assert _reuse(o, work, tmp_path / "no-ref") == []  # nothing committed: nothing


def test_a_preset_reuses_into_its_tagged_paths(tmp_path: Path) -> None:
    o = _options("cpu-finetune")
    summary = {"seeds": [42], "per_condition": {}}
    ref = _reference(tmp_path, [_record(o, "vision_bbox_and_bbox", 42, RENDERING), _record(o, "none", 42)], o,
                     interventions=summary)
    work = tmp_path / "work"
    assert _reuse(o, work, ref) == ["none-s42", "vision_bbox_and_bbox-s42"]
    t = work / "runs" / "cpu-finetune"
    assert sorted(p.name for p in t.iterdir()) == ["none-s42", "vision_bbox_and_bbox-s42"]
    assert (work / "preds" / "cpu-finetune" / "none" / "seed42.parquet").is_file()
    assert json.loads((work / "interventions" / "cpu-finetune" / f"{IV}-eval" / "all" / "summary.json").read_text()) \
        == summary
    runner = sr.Runner(work)
    assert runner.done(_step(o, "train-cpu-finetune-none-s42")) == "reused from the committed results"
    pred = _step(o, "predict-cpu-finetune-none-s42")
    assert runner.done(pred) == f"{pred.argv(work)[-1]} (reused)"
    assert runner.done(_step(o, f"interventions-cpu-finetune-{IV}")) == "reused from the committed results"
    assert runner.done(_step(o, "predict-cpu-finetune-prompt-retrieval-s42")) is None
    assert not (work / "runs" / "none-s42").exists()  # the random-init plan's paths stay free


# ----------------------------------------------------------------------------------------------------------
# the partial folder of an unfinished plan


def _half_done_work(tmp_path: Path, o: sr.Options, ref: Path) -> Path:
    """A scratch folder where the committed non-visual runs were reused, vision_bbox_and_bbox-s42 trained and
    predicted, vision_bbox_and_bbox-s0 trained but not predicted and vision_bbox-s42 still training."""
    work = tmp_path / "work"
    _reuse(o, work, ref)
    _trained(work / "runs" / "vision_bbox_and_bbox-s42", o, "vision_bbox_and_bbox", 42)
    _parquet(work / "preds" / "vision_bbox_and_bbox" / "seed42.parquet", "trained", work)
    _trained(work / "runs" / "vision_bbox_and_bbox-s0", o, "vision_bbox_and_bbox", 0)
    _trained(work / "runs" / "vision_bbox-s42", o, "vision_bbox", 42, finished=False)
    _parquet(work / "preds" / "vision_bbox" / "seed42.parquet", "stale", work)
    return work


def test_collect_partial_writes_the_finished_runs_marked_incomplete(tmp_path: Path) -> None:
    o = _options()
    records = _as_committed_today(o)
    ref = _reference(tmp_path, records, o, complete=False)
    work = _half_done_work(tmp_path, o, ref)
    summary = {"seeds": [42], "per_condition": {"correct": {}}, "checkpoint": f"{work}/runs/x"}
    (work / "interventions" / f"{IV}-eval" / "all").mkdir(parents=True)
    (work / "interventions" / f"{IV}-eval" / "all" / "summary.json").write_text(json.dumps(summary))
    dest = sr.collect_partial(o, work, ref)
    assert dest == ref / "synthetic-small" / "spot"
    runs = json.loads((dest / "runs.json").read_text())
    assert runs["complete"] is False and runs["preset"] == "cpu" and runs["settings"] == []
    assert runs["planned"] == [{"variant": v, "seeds": list(seeds)} for v, seeds in sr.RUNS]
    done = [("vision_bbox_and_bbox", 42), ("none", 42), ("none", 0), ("none", 1), ("bbox", 42)]
    assert [(r["variant"], r["seed"]) for r in runs["runs"]] == done
    trained = runs["runs"][0]
    assert trained["rendering"] == RENDERING and trained["protocol_id"] == PID
    assert trained["config_sha256"] == _sha(o, "vision_bbox_and_bbox")
    assert trained["global_step"] == 10 and trained["final_loss"] == 0.25
    assert trained["validation"] == [{"epoch": 1, "n_samples": 10, "fde_cm": 8.0, "pos_l2_cm": 3.5}]  # the last stands
    assert runs["runs"][1:] == records[3:7]  # the reused records as committed
    assert sorted(p.relative_to(dest / sr.PREDICTIONS_DIR).as_posix() for p in (dest / sr.PREDICTIONS_DIR).rglob("*")
                  if p.is_file()) == sorted(f"{v}/seed{s}.parquet" for v, s in done)
    meta = pq.read_schema(dest / sr.PREDICTIONS_DIR / "vision_bbox_and_bbox" / "seed42.parquet").metadata
    assert json.loads(meta[b"spvtp.predictor_options"]) == {"checkpoint": "$W/runs/x-s{seed}"}  # scrubbed
    assert json.loads((dest / "interventions" / f"{IV}.json").read_text()) == {**summary, "checkpoint": "$W/runs/x"}
    assert (dest / "commands.md").read_text() == sr.commands_text(o)
    assert sorted(p.name for p in dest.iterdir()) == ["commands.md", "interventions", sr.PREDICTIONS_DIR, "runs.json"]
    # the README and the tables skip it; a later plan reuses its runs, the one trained under today's rule too
    assert not sr.is_complete(dest)
    assert srm.load_spot(dest.parent) == {"variants": {}, "compare": {}, "interventions": {}, "runs": None}
    assert srm.spot_blocks(ref) == {}
    assert sorted(_reusable(o, ref)) == sorted(done)
    fresh = tmp_path / "elsewhere"
    assert _reuse(o, fresh, ref) == [
        "bbox-s42", "none-s0", "none-s1", "none-s42", "vision_bbox_and_bbox-s42"]
    assert (fresh / "interventions" / f"{IV}-eval" / "all" / "summary.json").is_file()


def _intervention_score(ev: Path, work: Path) -> pa.Table:
    """A score output of the interventions as `spvtp-bench score` writes it: the summary, the phases, and a
    per-sample file with per-step columns beside the values; returns that file's table."""
    from spvtp_bench.metrics.core import VALUE_KEYS

    conditions = ["correct", "swap"]
    n = 6
    cols: dict[str, Any] = {"condition": [c for c in conditions for _ in range(n)], "seed": [42] * (2 * n),
                            "sample_id": [f"e{i // 2}:{i}" for i in range(n)] * 2,
                            "episode_key": [f"scene1/e{i // 2}" for i in range(n)] * 2, "scene": ["scene1"] * (2 * n),
                            "pos_err_cm_steps": [[float(i)] * 16 for i in range(2 * n)]}
    for j, k in enumerate(VALUE_KEYS):
        cols[k] = [0.25 * i + j for i in range(2 * n)]
    table = pa.table(cols).replace_schema_metadata({"spvtp.model": "spot-vision_bbox_and_bbox",
                                                    "spvtp.note": f"scored in {work}/interventions"})
    (ev / "all").mkdir(parents=True)
    (ev / "phases").mkdir()
    pq.write_table(table, ev / "per_sample.parquet")
    shutil.copyfile(SMALL / "spot-cpu-pretrained" / "interventions" / f"{IV}.json", ev / "all" / "summary.json")
    (ev / "phases" / "summary.json").write_text(json.dumps(
        {"schema": "spvtp-phase-summary", "scopes": {"all": {"swap": {"approach": {"metrics": {"fde_cm": 2.0}}}}},
         "note": f"{work}/x"}))
    return table


def test_the_interventions_score_is_committed_and_reused_whole(tmp_path: Path) -> None:
    """The claims on the interventions resample their per-sample values and read their phases: a plan that
    reuses the checkpoint gets both back (the per-step columns, most of the file, are not committed)."""
    from spvtp_bench.metrics.core import VALUE_KEYS
    from spvtp_bench.reporting.paper.claims import _per_sample
    from spvtp_bench.reporting.paper.results import load_score_folder

    o = _options()
    ref = _reference(tmp_path, _as_committed_today(o), o, complete=False)
    work = _half_done_work(tmp_path, o, ref)
    table = _intervention_score(work / "interventions" / f"{IV}-eval", work)
    dest = sr.collect_partial(o, work, ref)
    committed = dest / "interventions" / IV / "per_sample.parquet"
    kept = [*rp.SAMPLE_KEYS, *VALUE_KEYS]
    assert pq.read_schema(committed).names == kept
    assert pq.read_table(committed).select(kept).equals(table.select(kept))
    assert pq.read_schema(committed).metadata[b"spvtp.note"] == b"scored in $W/interventions"  # scrubbed
    phases = json.loads((dest / "interventions" / IV / "phases" / "summary.json").read_text())
    assert phases["note"] == "$W/x" and phases["scopes"]["all"]["swap"]["approach"]["metrics"] == {"fde_cm": 2.0}
    assert sorted(p.relative_to(dest / "interventions").as_posix() for p in (dest / "interventions").rglob("*")
                  if p.is_file()) == [f"{IV}.json", f"{IV}/per_sample.parquet", f"{IV}/phases/summary.json"]
    # reused elsewhere: the score folder the claims read, per-sample values and phases included
    fresh = tmp_path / "elsewhere"
    assert "vision_bbox_and_bbox-s42" in _reuse(o, fresh, ref)
    ev = fresh / "interventions" / f"{IV}-eval"
    back = pq.read_table(ev / "per_sample.parquet")
    assert back.select(kept).equals(table.select(kept))
    assert back.schema.metadata[b"spvtp.note"] == f"scored in {fresh.resolve()}/interventions".encode()
    assert json.loads((ev / "phases" / "summary.json").read_text()) == phases
    res = load_score_folder(ev, "iv")
    assert res.per_sample == ev / "per_sample.parquet" and res.phases == phases
    df = _per_sample(str(res.per_sample))
    assert list(df["condition"].unique()) == ["correct", "swap"] and len(df) == 12
    assert df["fde_cm"].tolist() == table.column("fde_cm").to_pylist()
    assert sr.Runner(fresh).done(_step(o, f"score-interventions-{IV}")) == "reused from the committed results"
    # the committed folders' loaders see the summary only, as before
    (dest / "runs.json").write_text(json.dumps({**json.loads((dest / "runs.json").read_text()), "complete": True}))
    assert list(srm.load_spot(dest.parent)["interventions"]) == [IV]


def test_an_interventions_score_without_phases_or_samples_is_committed_as_its_summary(tmp_path: Path) -> None:
    o = _options()
    ref = _reference(tmp_path, _as_committed_today(o), o, complete=False)
    work = _half_done_work(tmp_path, o, ref)
    (work / "interventions" / f"{IV}-eval" / "all").mkdir(parents=True)
    (work / "interventions" / f"{IV}-eval" / "all" / "summary.json").write_text(json.dumps({"seeds": [42]}))
    dest = sr.collect_partial(o, work, ref)
    assert sorted(p.name for p in (dest / "interventions").iterdir()) == [f"{IV}.json"]
    fresh = tmp_path / "elsewhere"
    _reuse(o, fresh, ref)
    ev = fresh / "interventions" / f"{IV}-eval"
    assert sorted(p.relative_to(ev).as_posix() for p in ev.rglob("*") if p.is_file()) == ["all/summary.json"]


def test_each_preset_keeps_its_own_timing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two presets' plans in one scratch folder: each sums the seconds of its own earlier runs only."""
    def fake_run(self: sr.Runner, steps: Any) -> None:
        self.timing["train"] = 10.0 if "cpu-finetune" in str(steps[-1].args) else 1.0

    monkeypatch.setattr(sr.Runner, "run", fake_run)
    work = tmp_path / "work"
    work.mkdir()
    assert sr.run_plan(_options(), work) == {"train": 1.0}
    assert sr.run_plan(_options("cpu-finetune"), work) == {"train": 10.0}
    assert sr.run_plan(_options("cpu-finetune"), work) == {"train": 20.0}
    assert sr.run_plan(_options(), work) == {"train": 2.0}
    assert json.loads((work / "timing.json").read_text()) == {"train": 2.0}
    assert json.loads((work / "cpu-finetune" / "timing.json").read_text()) == {"train": 20.0}


def test_collect_partial_never_replaces_a_complete_folder(tmp_path: Path) -> None:
    o = _options()
    ref = _reference(tmp_path, _as_committed_today(o), o)  # a complete plan's folder
    before = (ref / "synthetic-small" / "spot" / "runs.json").read_bytes()
    work = _half_done_work(tmp_path, o, ref)
    with pytest.raises(ConfigError, match="holds a complete plan; a partial one would replace it"):
        sr.collect_partial(o, work, ref)
    assert (ref / "synthetic-small" / "spot" / "runs.json").read_bytes() == before


def test_collect_partial_needs_a_finished_run(tmp_path: Path) -> None:
    o = _options()
    for work in (tmp_path / "missing", tmp_path):
        with pytest.raises(ConfigError, match="no finished run with predictions"):
            sr.collect_partial(o, work, tmp_path / "ref")
    _trained(tmp_path / "runs" / "none-s42", o, "none", 42)  # trained, not predicted
    with pytest.raises(ConfigError, match="no finished run with predictions"):
        sr.collect_partial(o, tmp_path, tmp_path / "ref")
    assert not (tmp_path / "ref").exists()


def test_is_complete_reads_the_marker(tmp_path: Path) -> None:
    f = tmp_path / "spot"
    assert not sr.is_complete(f)  # no folder
    f.mkdir()
    assert not sr.is_complete(f)  # no runs.json
    for text, complete in (('{"runs": []}', True), ('{"complete": true}', True), ('{"complete": false}', False),
                           ("[]", False), ("{broken", False)):
        (f / "runs.json").write_text(text)
        assert sr.is_complete(f) is complete, text


def test_the_readme_blocks_skip_a_partial_folder_beside_a_complete_one(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    shutil.copytree(SMALL / "spot", ref / "synthetic-small" / "spot", ignore=shutil.ignore_patterns("*.parquet"))
    shutil.copyfile(SMALL / "prompt-retrieval.json", ref / "synthetic-small" / "prompt-retrieval.json")
    shutil.copytree(SMALL / "closed-loop", ref / "synthetic-small" / "closed-loop",  # the tables' closed-loop column
                    ignore=shutil.ignore_patterns("*.parquet"))
    partial = ref / "synthetic-small" / "spot-cpu-pretrained"
    partial.mkdir()
    (partial / "runs.json").write_text(json.dumps({"preset": "cpu-pretrained", "complete": False, "runs": []}))
    whole = srm.spot_blocks(REFERENCE)
    assert srm.spot_blocks(ref) == {k: whole[k] for k in ("spot-small", "spot-finding-small")}
    assert srm.load_spot(ref / "synthetic-small", "cpu-pretrained")["runs"] is None
    assert srm.load_spot(ref / "synthetic-small")["variants"]  # the complete one is read
    # marked complete, the same folder would be rendered (and has nothing to show)
    (partial / "runs.json").write_text(json.dumps({"preset": "cpu-pretrained", "runs": []}))
    with pytest.raises(ConfigError, match="no SPOT reference summaries"):
        srm.spot_blocks(ref)


# ----------------------------------------------------------------------------------------------------------
# the command line


@pytest.fixture()
def nothing_runs(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """Replace the plan's runner: a CLI test must never start a training. Returns the regenerate calls."""
    calls: list[dict[str, Any]] = []

    def regenerate(o: sr.Options, work: str, jobs: int, root: Any, echo: Any = print, reuse: Any = None) -> Path:
        calls.append({"o": o, "work": work, "jobs": jobs, "reuse": reuse})
        return Path("/fake/dest")

    def never(*_a: Any, **_k: Any) -> None:
        raise AssertionError("the plan ran")

    monkeypatch.setattr(sr, "regenerate", regenerate)
    monkeypatch.setattr(sr, "run_plan", never)
    return calls


def test_cli_partial_goes_with_collect_only(tmp_path: Path, nothing_runs: list[dict[str, Any]]) -> None:
    work, ref = tmp_path / "work", tmp_path / "ref"
    r = CliRunner().invoke(main, ["spot", "reference", "--partial", "--work", str(work), "--reference-root", str(ref)])
    assert r.exit_code == 2 and "--partial goes with --collect-only" in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1 and "Traceback" not in r.output
    assert nothing_runs == [] and not work.exists() and not ref.exists()


def test_cli_collects_a_partial_folder(tmp_path: Path, nothing_runs: list[dict[str, Any]]) -> None:
    o = _options()
    ref = _reference(tmp_path, _as_committed_today(o), o, complete=False)
    work = _half_done_work(tmp_path, o, ref)
    r = CliRunner().invoke(main, ["spot", "reference", "--collect-only", "--partial", "--work", str(work),
                                  "--reference-root", str(ref)])
    assert r.exit_code == 0, r.output
    dest = ref / "synthetic-small" / "spot"
    assert r.output.splitlines()[-1] == f"wrote {dest}"
    assert json.loads((dest / "runs.json").read_text())["complete"] is False
    assert nothing_runs == []


@pytest.mark.parametrize("args, reuse, runs", [
    ([], True, sr.RUNS), (["--retrain"], False, sr.RUNS),
    (["--preset", "cpu-pretrained"], True, sr.PRETRAINED_RUNS),
    (["--preset", "cpu-finetune", "--retrain"], False, sr.FINETUNE_RUNS),
])
def test_cli_reuses_unless_told_to_retrain(tmp_path: Path, nothing_runs: list[dict[str, Any]], args: list[str],
                                           reuse: bool, runs: sr.Runs) -> None:
    r = CliRunner().invoke(main, ["spot", "reference", "--work", str(tmp_path / "w"), "--jobs", "2",
                                  "--reference-root", str(tmp_path / "ref"), *args])
    assert r.exit_code == 0 and r.output == "wrote /fake/dest\n", r.output
    assert [(c["o"].runs, c["jobs"]) for c in nothing_runs] == [(runs, 2)]
    o = nothing_runs[0]["o"]
    # reusing: the planned hashes of the preset's variants; retraining: none, so nothing is reused
    assert nothing_runs[0]["reuse"] == (planned_config_shas(o) if reuse else None)
