"""The closed-loop reference: every reference model rolled out in the synthetic twin, and whether the open-loop
metrics rank the models as closed-loop success does. A plan on the plan engine (``reference.plan``).

The models (:data:`MODELS`): the five simple baselines; SPOT with the randomly initialised encoder (preset
``cpu``) under every prompt variant at seed 42; SPOT with the pretrained frozen encoder (``cpu-pretrained``) under
``vision_bbox_and_bbox``, ``bbox``, ``vision_bbox`` and ``none`` at seeds 42, 0, 1; LeRobot's ACT at the LeRobot
round trip's seeds; and the seed-42 ``vision_bbox_and_bbox`` checkpoints of both frozen encoders under shuffled
target, shuffled object, swap and missing target. For each model and seed: its checkpoint (the SPOT plan's own run folder in
the same work folder when that training finished, else a training of this plan's in ``$W/closed-loop/runs/``;
ACT's is always the LeRobot plan's ``$W/lerobot/runs/``, as this plan cannot run ``lerobot-train``), its
open-loop predictions and their
per-sample scores (this plan's own, so the numbers compared are those of the very checkpoint that is rolled out),
and its rollouts. Then the calibration. :func:`collect` writes ``reference_results/synthetic-<scale>/closed-loop/``
from what is finished, with the agreement of every open-loop metric with success over the models it holds, and
the paired findings; a model not finished yet is listed as missing, never guessed.

ACT needs the ``[lerobot]`` extra (Python 3.12) to predict and roll out: run this plan from that environment,
after ``spvtp-bench lerobot reference --work`` the same folder; from any other environment its steps wait, saying
so, and it is listed as missing.

The committed folder::

    closed-loop/
      calibration/                   `closed-loop calibrate` (replay, zero motion, the oracle expert)
      models/<model>/seed<S>/        one closed-loop run: summary.json, rollouts.parquet
      open-loop/<model>/             the open-loop score of the same checkpoints: seed<S>/all/summary.json, and
                                     per_sample.parquet (every finished seed's scalar values)
      agreement.json                 Pearson, Spearman, MMRV of each open-loop metric against success (and against
                                     the grasp of the task's fork), with intervals
      findings.json                  the paper's findings as paired bootstraps of success over episodes
      models.json                    every planned model: finished or missing, and where its checkpoint came from
      commands.md, timing.json
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..paths import REFERENCE_ROOT
from ..reporting.paper.results import CLOSED_LOOP_FOLDER
from . import lerobot as lerobot_plan
from . import plan as engine
from .plan import Step, W, data_options, data_root, machine_roots, manifest_path, scrub, timing_kept, timing_record
from .spot import finished_run as _newest_finished
from .spot import run_name

#: the simple baselines rolled out (registry names), at seed 0 under the prompted variant
BASELINES = ("zero-motion", "constant-velocity", "mean-chunk", "nearest-neighbour", "prompt-retrieval")
#: SPOT's prompt variants with the randomly initialised encoder, at seed 42
CPU_VARIANTS = ("vision_bbox_and_bbox", "bbox", "point", "vision_bbox", "object_only", "target_only", "none")
#: SPOT's prompt variants with the pretrained frozen encoder, and their seeds
PRETRAINED_VARIANTS = ("vision_bbox_and_bbox", "bbox", "vision_bbox", "none")
PRETRAINED_SEEDS = (42, 0, 1)
#: the interventions run closed loop on the seed-42 ``vision_bbox_and_bbox`` checkpoints of both frozen encoders
#: (the random-init one the issue names, whose correct prompt succeeds nowhere, and the pretrained one, which does)
CONDITIONS = ("shuffle-target", "shuffle-object", "swap", "missing-target")
INTERVENTION_PRESETS = ("cpu", "cpu-pretrained")
PROMPTED = "vision_bbox_and_bbox"
FOLDER = CLOSED_LOOP_FOLDER  # the reference folder's name, as the tables read it
#: LeRobot's ACT from the LeRobot round trip (``spvtp-bench lerobot reference``): its variant, seeds and steps
ACT = "lerobot-act"


@dataclass(frozen=True)
class Model:
    """One model of the plan: ``name`` (its folder), a baseline's registry name or SPOT's preset and variant,
    its seeds and the prompt condition of its rollouts."""

    name: str
    predictor: str  # a registry name, "spot" or "lerobot"
    variant: str = PROMPTED
    seeds: tuple[int, ...] = (0,)
    preset: str | None = None  # SPOT's
    condition: str = "correct"

    @property
    def tag(self) -> str:
        return "" if self.preset in (None, "cpu") else f"{self.preset}/"


def models() -> tuple[Model, ...]:
    """Every model of the plan, in the order of the README's table."""
    out = [Model(b, b, seeds=(0,)) for b in BASELINES]
    out += [Model(f"spot-cpu-{v}", "spot", v, (42,), "cpu") for v in CPU_VARIANTS]
    out += [Model(f"spot-cpu-pretrained-{v}", "spot", v, PRETRAINED_SEEDS, "cpu-pretrained")
            for v in PRETRAINED_VARIANTS]
    out.append(Model(ACT, "lerobot", lerobot_plan.VARIANT, lerobot_plan.SEEDS))
    out += [Model(f"spot-{p}-{PROMPTED}-{c}", "spot", PROMPTED, (42,), p, c)
            for p in INTERVENTION_PRESETS for c in CONDITIONS]
    return tuple(out)


@dataclass(frozen=True)
class Options:
    """``closed-loop reference``'s options."""

    scale: str = "small"
    train: bool = True  # False: plan no training; a SPOT model without a finished checkpoint stays missing
    threads: int = 1
    resamples: int = 10_000


def finished_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a finished ``spot train`` run (its newest checkpoint says so)."""
    return _newest_finished(run_dir) is not None


def checkpoint(work: Path, m: Model, seed: int) -> tuple[str, str]:
    """(the run folder with ``{W}``, where it comes from): the SPOT plan's when it holds a training of its own
    (finished, or still running there: never start a second training of it), else this plan's."""
    spot = f"{W}/runs/{m.tag}{run_name(m.variant, seed)}"
    if (Path(spot.replace(W, str(work))) / "run.json").is_file():
        return spot, "spot reference"
    return f"{W}/{FOLDER}/runs/{m.tag}{run_name(m.variant, seed)}", FOLDER


def act_policy(seed: int) -> str:
    """The ``pretrained_model/`` of the LeRobot round trip's ACT run at ``seed`` (with ``{W}``)."""
    o = lerobot_plan.Options()
    return str(lerobot_plan.final_checkpoint(f"{W}/lerobot/runs/{lerobot_plan.POLICY}-s{seed}", o.steps))


def _predictor_args(work: Path, m: Model, seed: int) -> tuple[str, ...]:
    if m.predictor == "lerobot":  # the protocol's frames resized to the policy's side, as the round trip predicts
        return ("--predictor", "lerobot", "--predictor-arg", f"policy={act_policy(seed)}", "--predictor-arg",
                "resize_images=true")
    if m.predictor != "spot":
        return ("--predictor", m.predictor)
    return ("--predictor", "spot", "--predictor-arg", f"checkpoint={checkpoint(work, m, seed)[0]}")


def open_loop_dir(m: Model) -> str:
    return f"{W}/{FOLDER}/open-loop/{m.name}"


def score_dir(m: Model, seed: int) -> str:
    return f"{open_loop_dir(m)}-eval/seed{seed}"


def rollout_dir(m: Model, seed: int) -> str:
    return f"{W}/{FOLDER}/rollouts/{m.name}/seed{seed}"


def plan(o: Options, work: str | Path) -> list[Step]:
    """Every command, in order: data and ground truth, the calibration, the trainings a model still needs, then
    per model its open-loop predictions, their score, its rollouts."""
    work = Path(work)
    data, manifest, common = data_root(o.scale), manifest_path(o.scale), data_options(o.scale)
    steps = [Step("synth", ("synth", data, "--scale", o.scale, "--seed", "0"), f"{data}/synth_truth.json", "synth"),
             Step("gt", ("gt", data, "--manifest", manifest, "--out", f"{W}/gt", "--no-register"),
                  f"{W}/gt/protocol.json", "gt"),
             Step("calibrate", ("closed-loop", "calibrate", *common, "--quiet", "--out", f"{W}/{FOLDER}/calibration"),
                  f"{W}/{FOLDER}/calibration/calibration.json", "calibrate")]
    trains: dict[str, Step] = {}
    for m in models():
        for s in m.seeds if m.predictor == "spot" and o.train else ():
            run, source = checkpoint(work, m, s)
            if source == FOLDER and run not in trains:  # a SPOT plan's training is left to that plan
                trains[run] = Step("train", ("spot", "train", *common, "--variant", m.variant, "--seed", str(s),
                                             "--preset", str(m.preset), "--threads", str(o.threads), "--quiet",
                                             "--out", run, "--resume"), name=f"train-{Path(run).name}-{m.preset}")
    steps += list(trains.values())
    for m in models():
        for s in m.seeds:
            pred = f"{open_loop_dir(m)}/seed{s}.parquet"
            steps.append(Step("predict", ("predict", *_predictor_args(work, m, s), *common, "--variant", m.variant,
                                          "--condition", m.condition, "--seed", str(s), "--quiet", "--out", pred),
                              pred, f"predict-{m.name}-s{s}"))
        for s in m.seeds:
            steps.append(Step("score", ("score", f"{open_loop_dir(m)}/seed{s}.parquet", "--gt", f"{W}/gt",
                                        "--no-phases", "--out", score_dir(m, s)), f"{score_dir(m, s)}/all/summary.json",
                              f"score-{m.name}-s{s}"))
        for s in m.seeds:
            out = rollout_dir(m, s)
            steps.append(Step("rollout", ("closed-loop", *_predictor_args(work, m, s), *common, "--variant",
                                          m.variant, "--condition", m.condition, "--seed", str(s), "--threads",
                                          str(o.threads), "--quiet", "--out", out), f"{out}/summary.json",
                              f"rollout-{m.name}-s{s}"))
    return steps


class Runner(engine.Runner):
    """The engine's runner; a training is done once its newest checkpoint says finished, and a step that needs a
    checkpoint that does not exist (``--no-train``) is left for later."""

    def done(self, step: Step) -> str | None:
        out = step.out(self.work)
        if step.stage == "train" and out is not None:
            return "finished" if finished_run(out) else None
        return super().done(step)

    def _one(self, step: Step) -> None:
        argv = step.argv(self.work)
        run = next((a.removeprefix("checkpoint=") for a in argv if a.startswith("checkpoint=")), None)
        if run is not None and not finished_run(Path(run)) and self.done(step) is None:
            self.echo(f"{step.name}: not yet (no finished checkpoint at {run})")
            return
        policy = next((a.removeprefix("policy=") for a in argv if a.startswith("policy=")), None)
        if policy is not None and self.done(step) is None:
            if not (Path(policy) / "model.safetensors").is_file():
                self.echo(f"{step.name}: not yet (no finished LeRobot checkpoint at {policy}: run `spvtp-bench "
                          f"lerobot reference --work {self.work}` first, in the [lerobot] environment)")
                return
            if importlib.util.find_spec("lerobot") is None:
                self.echo(f"{step.name}: not yet (the lerobot predictor needs the [lerobot] extra, Python 3.12: "
                          "rerun `spvtp-bench closed-loop reference` from that environment)")
                return
        if step.stage == "score" and not Path(step.argv(self.work)[1]).is_file():
            self.echo(f"{step.name}: not yet (predictions missing)")
            return
        super()._one(step)


def run_plan(o: Options, work: str | Path, jobs: int = 1, echo: Callable[[str], None] = print) -> None:
    """Run the plan in ``work`` (resumable), trainings ``jobs`` at a time."""
    work = Path(work).expanduser()
    (work / FOLDER).mkdir(parents=True, exist_ok=True)
    runner = Runner(work, jobs=jobs, echo=echo)
    with timing_kept(runner, work / FOLDER):
        runner.run(plan(o, work))


def commands_text(o: Options, work: str | Path) -> str:
    return engine.commands_text(
        "# Closed-loop reference: commands", "What `spvtp-bench closed-loop reference` ran (`$W` is its work "
        "folder; a SPOT model reads the SPOT plan's checkpoint where that training finished in the same folder).",
        plan(o, work), "/tmp/closed-loop-ref", "the frame cache and SPOT's feature caches")


# ---- collecting ----------------------------------------------------------------------------------------------


def finished_seeds(work: Path, m: Model) -> tuple[int, ...]:
    """The seeds of ``m`` whose open-loop score and rollouts are both finished."""
    return tuple(s for s in m.seeds
                 if (Path(score_dir(m, s).replace(W, str(work))) / "per_sample.parquet").is_file()
                 and (Path(rollout_dir(m, s).replace(W, str(work))) / "summary.json").is_file())


def collect(o: Options, work: str | Path, reference_root: str | Path = REFERENCE_ROOT,
            n_resamples: int | None = None) -> Path:
    """Write ``reference_results/synthetic-<scale>/closed-loop/`` from the finished models; returns it.

    Raises:
        ConfigError: the calibration or fewer than three models are finished.
    """
    import pandas as pd

    from ..closed_loop.agreement import agreement, model_record
    from ..closed_loop.run import read_rollouts
    from ..metrics.core import VALUE_KEYS

    work = Path(work).expanduser()
    cal = work / FOLDER / "calibration"
    if not (cal / "calibration.json").is_file():
        raise ConfigError("the calibration is not finished", where=str(cal),
                          fix="run `spvtp-bench closed-loop reference` first")
    seeds_done = {m.name: finished_seeds(work, m) for m in models()}
    done = [m for m in models() if seeds_done[m.name]]
    if len(done) < 3:
        raise ConfigError(f"{len(done)} model(s) finished: the agreement needs at least three", where=str(work),
                          fix="run `spvtp-bench closed-loop reference` until more are")
    dest = Path(reference_root) / f"synthetic-{o.scale}" / FOLDER
    tmp = dest.with_name(f".{dest.name}-new")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(cal, tmp / "calibration")
    roots = machine_roots(work)
    columns = ["condition", "seed", "sample_id", "episode_key", "scene", *VALUE_KEYS]
    records, listed = {}, []
    for m in models():
        finished = seeds_done[m.name]
        entry: dict[str, Any] = {"model": m.name, "predictor": m.predictor, "variant": m.variant,
                                 "condition": m.condition, "seeds": list(m.seeds), "preset": m.preset,
                                 "finished_seeds": list(finished), "finished": bool(finished)}
        if m.predictor == "spot":
            entry["checkpoints"] = {str(s): scrub(checkpoint(work, m, s)[0].replace(W, str(work)), roots)
                                    for s in m.seeds}
        elif m.predictor == "lerobot":
            entry["checkpoints"] = {str(s): act_policy(s) for s in m.seeds}
        listed.append(entry)
        if not finished:
            continue
        rows, tables = [], []
        for s in finished:
            src = Path(rollout_dir(m, s).replace(W, str(work)))
            (tmp / "models" / m.name / f"seed{s}").mkdir(parents=True)
            into = tmp / "models" / m.name / f"seed{s}"  # the checkpoint paths of the run's identity scrubbed
            engine.atomic_write_json(into / "summary.json", scrub(json.loads((src / "summary.json").read_text()), roots))
            engine.copy_predictions(src / "rollouts.parquet", into / "rollouts.parquet", roots)
            rows += read_rollouts(src)
            ev = Path(score_dir(m, s).replace(W, str(work)))
            (tmp / "open-loop" / m.name / f"seed{s}" / "all").mkdir(parents=True)
            engine.atomic_write_json(tmp / "open-loop" / m.name / f"seed{s}" / "all" / "summary.json",
                                     scrub(json.loads((ev / "all" / "summary.json").read_text()), roots))
            tables.append(pd.read_parquet(ev / "per_sample.parquet", columns=columns))
        ps = pd.concat(tables, ignore_index=True)
        ps.to_parquet(tmp / "open-loop" / m.name / "per_sample.parquet", index=False)
        records[m.name] = model_record(m.name, ps, rows, condition=m.condition)
    B = n_resamples or o.resamples
    correct = [records[m.name] for m in done if m.condition == "correct"]
    doc = {outcome: agreement(correct, n_resamples=B, outcome=outcome) for outcome in ("success", "grasp")}
    engine.atomic_write_json(tmp / "agreement.json", doc)
    engine.atomic_write_json(tmp / "findings.json", {"findings": findings(records, B)})
    engine.atomic_write_json(tmp / "models.json", {"scale": o.scale, "models": listed})
    engine.atomic_write_text(tmp / "commands.md", commands_text(o, work))
    engine.atomic_write_json(tmp / "timing.json", timing_record(engine.read_timing(work / FOLDER),
                                                                "wall-clock seconds of each stage, 2-core machine"))
    old = dest.with_name(f".{dest.name}-old")
    shutil.rmtree(old, ignore_errors=True)
    if dest.exists():
        dest.rename(old)
    tmp.rename(dest)
    shutil.rmtree(old, ignore_errors=True)
    return dest


#: the paper's findings checked in the loop: (id, what, model A, model B), success of A minus B
FINDINGS = (
    ("prompted-vs-none-cpu", "prompted (BBox + visual) against no prompt, random-init encoder",
     f"spot-cpu-{PROMPTED}", "spot-cpu-none"),
    ("prompted-vs-none-pretrained", "prompted (BBox + visual) against no prompt, pretrained frozen encoder",
     f"spot-cpu-pretrained-{PROMPTED}", "spot-cpu-pretrained-none"),
    ("visual-prompt-pretrained", "the visual prompt with the pretrained encoder: BBox + visual against BBox",
     f"spot-cpu-pretrained-{PROMPTED}", "spot-cpu-pretrained-bbox"),
    *[(f"intervention-{c}", f"the correct prompt against {c}, random-init encoder", f"spot-cpu-{PROMPTED}",
       f"spot-cpu-{PROMPTED}-{c}") for c in CONDITIONS],
    *[(f"intervention-pretrained-{c}", f"the correct prompt against {c}, pretrained frozen encoder",
       f"spot-cpu-pretrained-{PROMPTED}", f"spot-cpu-pretrained-{PROMPTED}-{c}") for c in CONDITIONS],
)


def findings(records: dict[str, Any], n_resamples: int) -> list[dict[str, Any]]:
    """Each of :data:`FINDINGS` as a paired bootstrap of success (percentage points), or why it is missing."""
    from ..closed_loop.agreement import paired_success

    out = []
    for fid, what, a, b in FINDINGS:
        if a in records and b in records and set(records[a].seeds) & set(records[b].seeds):
            out.append({"id": fid, "what": what, **paired_success(records[a], records[b], n_resamples)})
        elif a in records and b in records:
            out.append({"id": fid, "what": what, "a": a, "b": b, "missing": [],
                        "no_common_seed": [list(records[a].seeds), list(records[b].seeds)]})
        else:
            out.append({"id": fid, "what": what, "a": a, "b": b,
                        "missing": [x for x in (a, b) if x not in records]})
    return out


def summary_rows(folder: Path) -> list[dict[str, Any]]:
    """One row per finished model of a committed folder: open-loop FDE, Pos.L2, S@10, C@10 and closed-loop
    success (mean and std over seeds)."""
    listed = json.loads((folder / "models.json").read_text())["models"]
    rows = []
    for e in listed:
        if not e["finished"]:
            rows.append({**e})
            continue
        seeds = e["finished_seeds"]
        ol = [json.loads((folder / "open-loop" / e["model"] / f"seed{s}" / "all" / "summary.json").read_text())
              ["metrics"] for s in seeds]
        rates = [json.loads((folder / "models" / e["model"] / f"seed{s}" / "summary.json").read_text())
                 ["summary"]["all"]["rates"] for s in seeds]
        rows.append({**e, "open_loop": {k: sum(x[k] for x in ol) / len(ol) for k in ol[0]},
                     "success": [r["success"] for r in rates], "grasp": [r["grasp"] for r in rates]})
    return rows


def readme_block(folder: Path) -> str:
    """The README's closed-loop table, agreement and findings, from a committed folder."""
    import numpy as np

    rows = summary_rows(folder)
    lines = ["| model | variant | condition | seeds | FDE (cm) | S@10 (%) | C@10 (%) | grasp (%) | success (%) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        seeds = r.get("finished_seeds") or r["seeds"]
        head = f"| {r['model']} | `{r['variant']}` | {r['condition']} | {'/'.join(map(str, seeds))} |"
        if not r["finished"]:
            lines.append(head + " not finished yet | | | | |")
            continue
        m = r["open_loop"]
        succ, grasp = 100 * np.array(r["success"]), 100 * np.array(r["grasp"])
        sd = f" ± {succ.std(ddof=1):.1f}" if len(succ) > 1 else ""
        lines.append(head + f" {m['fde_cm']:.2f} | {m['s10_pct']:.1f} | {m['combined10_pct']:.1f} | "
                     f"{grasp.mean():.1f} | {succ.mean():.1f}{sd} |")
    doc = json.loads((folder / "agreement.json").read_text())
    for outcome, what in (("success", "closed-loop success"), ("grasp", "the closed-loop grasp of the task's fork")):
        ag = doc[outcome]
        lines += ["", f"Each open-loop metric against {what}, across the {ag['n_models']} models with the correct "
                  f"prompt ({ag['n_episodes']} validation episodes, {ag['n_resamples']:,} episode resamples; "
                  "\"undefined\": every model has the same rate):", "",
                  "| open-loop metric | Spearman | Pearson | MMRV |", "|---|---|---|---|"]
        for r in ag["metrics"]:
            lines.append(f"| {r['label']} | {_stat(r['spearman'])} | {_stat(r['pearson'])} | {_stat(r['mmrv'])} |")
    return "\n".join(lines)


def _stat(s: dict[str, Any]) -> str:
    if s["point"] is None:
        return "undefined"
    ci = f" [{s['lo']:.2f}, {s['hi']:.2f}]" if s["lo"] is not None else ""
    return f"{s['point']:.2f}{ci}"


