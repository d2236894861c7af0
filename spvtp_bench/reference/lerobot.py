"""LeRobot's round trip on a synthetic scale: the plan of commands and its collection, on the plan engine.

EgoSPT -> ``spvtp-bench export lerobot`` (the training episodes) -> ``lerobot-train`` (ACT, on CPU, for a bounded
number of steps, one run per seed) -> ``spvtp-bench predict --predictor lerobot`` -> ``score`` -> ``compare``
(hierarchical paired bootstrap) against the best simple baseline and against SPOT's committed reference
predictions. :func:`plan` lists the commands; :func:`run_plan` runs them with the engine's runner
(``reference.plan``: each in its own process, in the Python environment running this, which needs the
``[lerobot]`` extra), skipping what is complete, so an interrupted regeneration resumes (an unfinished
``lerobot-train`` resumes from its last checkpoint, :class:`LeRobotRunner`); :func:`collect` writes
``reference_results/synthetic-<scale>/lerobot/``; :func:`verify_run` retrains one committed run;
:func:`lerobot_blocks` renders the README's blocks from the committed JSON and the code. Nothing here imports
torch or lerobot: the commands do.

The committed folder::

    lerobot/
      commands.md                      the commands, verbatim (``$W`` is the scratch folder)
      runs.json                        each lerobot-train run: policy, steps, batch, wall time, final loss, the
                                       policy's parameter count; lerobot's version
      <policy>/all/summary.json ...    `spvtp-bench score` of the per-seed predictions (all/, scenes, phases/)
      compare/<a>-vs-<b>.json          `spvtp-bench compare --out`
      predictions/<policy>/seed<seed>.parquet   the scored predictions (paths as $W/...), for `demo` and `score`
      timing.json                      wall-clock seconds of each stage, for the record

Regenerate (about an hour on a 2-core machine; needs Python 3.12 and ``pip install -e ".[lerobot]"``)::

    spvtp-bench lerobot reference --scale small --work /tmp/lerobot-ref --readme README.md
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io import atomic_write_json
from ..paths import PROTOCOLS_ROOT, REFERENCE_ROOT
from ..reporting.paper.results import NOT_ROLLED_OUT, closed_loop_rates, closed_loop_text
from ..values import quote
from . import plan as engine
from .baselines import scale_dir
from .plan import (
    PREDICTIONS_DIR,
    Step,
    W,
    check_resamples,
    committed_file_ok,
    existing_work,
    option_flags,
    read_json,
    read_timing,
    score_files,
    timing_kept,
    timing_record,
    write_reference_folder,
)
from .spot import BASELINE

#: the seeds of the round trip (one lerobot-train run each), the same as SPOT's prompted runs
SEEDS = (42, 0, 1)
#: the prompt variant of the export and of the predictions: the first frame with the boxes drawn, the box
#: coordinates in ``observation.environment_state``
VARIANT = "vision_bbox_and_bbox"
#: the image side of the export and of the policy's inputs
IMAGE_SIZE = 64
#: SPOT's committed predictions the policy is bootstrapped against (same variant, same seeds)
SPOT_PREDICTIONS = f"spot/{PREDICTIONS_DIR}/{VARIANT}"
#: ACT as it trains on two CPU cores in minutes. What is given up against LeRobot's defaults, and why:
#: - ``pretrained_backbone_weights=null``: no download (the ResNet-18 trains from scratch with the rest);
#: - ``chunk_size = n_action_steps = 16``: the protocol's horizon (the default 100 would be refused);
#: - ``dim_model 256``, ``dim_feedforward 1024``, ``n_heads 8``, 2 encoder layers (defaults 512, 3200, 8, 4): a
#:   quarter of the transformer's compute, for 5k training frames;
#: - batch 32 and a bounded number of steps (``Options.steps``); LeRobot's own optimiser preset (AdamW, lr 1e-5,
#:   backbone lr 1e-5) is kept.
ACT_SETTINGS: tuple[tuple[str, str], ...] = (
    ("policy.type", "act"), ("policy.device", "cpu"), ("policy.push_to_hub", "false"),
    ("policy.pretrained_backbone_weights", "null"), ("policy.chunk_size", "16"), ("policy.n_action_steps", "16"),
    ("policy.dim_model", "256"), ("policy.dim_feedforward", "1024"), ("policy.n_heads", "8"),
    ("policy.n_encoder_layers", "2"),
)
POLICY = "act"
LEROBOT_TRAIN = "lerobot.scripts.lerobot_train"


@dataclass(frozen=True)
class Options:
    """What the round trip runs with. The defaults are the committed reference runs; tests shrink them."""

    scale: str = "small"
    seeds: tuple[int, ...] = SEEDS
    steps: int = 300
    batch_size: int = 16
    threads: int = 1
    num_workers: int = 1
    image_size: int = IMAGE_SIZE
    resamples: int = 10_000
    allow_few_episodes: bool = False
    settings: tuple[tuple[str, str], ...] = ACT_SETTINGS
    width: int | None = None
    height: int | None = None


def parse_seeds(text: str) -> tuple[int, ...]:
    """``--seeds 42,0,1`` as seeds."""
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--seeds {quote(text, 80)} is not a comma-separated list of integers",
                          fix="pass --seeds 42,0,1") from None


def merged_settings(pairs: Sequence[str]) -> tuple[tuple[str, str], ...]:
    """:data:`ACT_SETTINGS` with each ``--set key=value`` of ``pairs`` replacing (or adding) its key's value."""
    merged = dict(ACT_SETTINGS)
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {quote(pair, 80)} is not key=value", fix="pass e.g. --set policy.dim_model=128")
        merged[key.strip()] = value.strip()
    return tuple(merged.items())


def check_options(o: Options) -> None:
    """Refuse options that cannot give the round trip, in one line."""
    if not o.seeds or len(set(o.seeds)) != len(o.seeds):
        raise ConfigError(f"the seeds ({', '.join(map(str, o.seeds))}) are empty or repeat", fix="pass --seeds 42,0,1")
    for name in ("steps", "batch_size", "threads", "image_size"):
        if getattr(o, name) < 1:
            raise ConfigError(f"{name.replace('_', '-')} must be >= 1", fix=f"pass --{name.replace('_', '-')} 1 or more")
    check_resamples(o.resamples)
    if o.num_workers < 0:
        raise ConfigError("num-workers must be >= 0", fix="pass --num-workers 0")


def _run_dir(seed: int | str) -> str:
    return f"{W}/lerobot/runs/{POLICY}-s{seed}"


def _pred(model: str, seed: int) -> str:
    return f"{W}/lerobot/preds/{model}/seed{seed}.parquet"


def final_checkpoint(run_dir: str | Path, steps: int) -> Path:
    """The ``pretrained_model/`` of the last step of a ``lerobot-train`` run (LeRobot's checkpoint naming)."""
    return Path(run_dir) / "checkpoints" / f"{steps:0{max(6, len(str(steps)))}d}" / "pretrained_model"


def spot_predictions(o: Options, reference_root: str | Path = REFERENCE_ROOT) -> Path:
    """SPOT's committed prediction folder the policy is compared with."""
    return scale_dir(o.scale, reference_root) / SPOT_PREDICTIONS


def compares(o: Options, reference_root: str | Path = REFERENCE_ROOT) -> list[tuple[str, str, str]]:
    """(name, A folder, B folder) of the paired bootstraps, A - B (SPOT's folder relative to the repository
    when it is inside it, as the commands run from its root)."""
    spot = spot_predictions(o, reference_root).resolve()
    repo = PROTOCOLS_ROOT.parent.resolve()
    shown = spot.relative_to(repo).as_posix() if spot.is_relative_to(repo) else str(spot)
    return [(f"{POLICY}-vs-{BASELINE}", f"{W}/lerobot/preds/{POLICY}", f"{W}/lerobot/preds/{BASELINE}"),
            (f"{POLICY}-vs-spot-{VARIANT}", f"{W}/lerobot/preds/{POLICY}", shown)]


def plan(o: Options = Options(), reference_root: str | Path = REFERENCE_ROOT) -> list[Step]:
    """Every command of the round trip, in order: data, ground truth, export, trainings, predictions, scores,
    paired bootstraps (against SPOT's predictions under ``reference_root``)."""
    check_options(o)
    data = f"{W}/egospt-{o.scale}"
    manifest = f"{PROTOCOLS_ROOT.name}/synthetic-{o.scale}/split_manifest.json"
    export = f"{W}/lerobot/egospt-{o.scale}-train-{o.image_size}"
    common = ("--data-root", data, "--manifest", manifest)
    size = (*(("--width", str(o.width)) if o.width else ()), *(("--height", str(o.height)) if o.height else ()))
    steps = [Step("synth", ("synth", data, "--scale", o.scale, "--seed", "0", *size), f"{data}/synth_truth.json",
                  "synth"),
             Step("gt", ("gt", data, "--manifest", manifest, "--out", f"{W}/gt", "--no-register"),
                  f"{W}/gt/protocol.json", "gt"),
             Step("export", ("export", "lerobot", data, "--manifest", manifest, "--split", "train", "--variant",
                             VARIANT, "--image-size", str(o.image_size), "--no-progress", "--out", export),
                  f"{export}/meta/spvtp_export.json", "export")]
    for s in o.seeds:
        args = (f"--dataset.repo_id=spvtp/egospt-{o.scale}", f"--dataset.root={export}",
                *(f"--{k}={v}" for k, v in o.settings), f"--batch_size={o.batch_size}", f"--steps={o.steps}",
                f"--save_freq={o.steps}", f"--log_freq={max(1, min(100, o.steps // 10))}",
                f"--num_workers={o.num_workers}", "--trackio.enable=false", f"--seed={s}",
                f"--output_dir={_run_dir(s)}")
        steps.append(Step("lerobot-train", args, f"{final_checkpoint(_run_dir(s), o.steps)}/model.safetensors",
                          f"train-{POLICY}-s{s}", module=LEROBOT_TRAIN))
    for s in o.seeds:
        # the protocol's frames (224 px: the image size is part of the protocol id), resized to the policy's side
        steps.append(Step("predict", ("predict", "--predictor", "lerobot", "--predictor-arg",
                                      f"policy={final_checkpoint(_run_dir('{seed}'), o.steps)}", "--predictor-arg",
                                      "resize_images=true", *common, "--variant", VARIANT, "--seed", str(s),
                                      "--quiet", "--out", _pred(POLICY, s)), _pred(POLICY, s),
                          f"predict-{POLICY}-s{s}"))
        steps.append(Step("predict", ("predict", "--predictor", BASELINE, *common, "--variant", VARIANT, "--seed",
                                      str(s), "--quiet", "--out", _pred(BASELINE, s)), _pred(BASELINE, s),
                          f"predict-{BASELINE}-s{s}"))
    steps.append(Step("score", ("score", *[_pred(POLICY, s) for s in o.seeds], "--gt", f"{W}/gt", "--out",
                                f"{W}/lerobot/eval/{POLICY}"), name=f"score-{POLICY}"))
    boot = ("--resamples", str(o.resamples), *(("--allow-few-episodes",) if o.allow_few_episodes else ()))
    for name, a, b in compares(o, reference_root):
        steps.append(Step("compare", ("compare", a, b, "--gt", f"{W}/gt", *boot, "--out",
                                      f"{W}/lerobot/compare/{name}.json"), name=f"compare-{name}"))
    return steps


def reference_command(o: Options) -> str:
    """The ``spvtp-bench lerobot reference`` line that runs ``o``'s plan."""
    d = Options()
    parts = ["spvtp-bench lerobot reference", f"--scale {o.scale}", "--work $W"]
    if o.seeds != d.seeds:
        parts.append(f"--seeds {','.join(map(str, o.seeds))}")
    parts += option_flags(o, d, ("steps", "batch_size", "threads", "num_workers", "image_size", "resamples", "width",
                                 "height"))
    if o.allow_few_episodes:
        parts.append("--allow-few-episodes")
    parts += [f"--set {shlex.quote(f'{k}={v}')}" for k, v in o.settings if (k, v) not in d.settings]
    return " ".join(parts)


def commands_text(o: Options = Options(), reference_root: str | Path = REFERENCE_ROOT) -> str:
    """``commands.md``: the plan as a shell session."""
    return engine.commands_text(
        f"# LeRobot round trip on synthetic-{o.scale}: {POLICY.upper()} trained with lerobot-train, scored by "
        "spvtp-bench",
        f"Run from the repository root in a Python 3.12 environment with the `[lerobot]` extra; `$W` is any scratch "
        f"folder. `{reference_command(o)}` runs exactly these commands (each lerobot-train with "
        f"OMP_NUM_THREADS={o.threads}), skips those whose output is complete and then writes this folder.",
        plan(o, reference_root), "/tmp/lerobot-ref", "frame cache")


# ----------------------------------------------------------------------------------------------------------
# running


def _walls(work: Path) -> dict[str, float]:
    """Seconds each lerobot-train run took, summed over its resumed parts (``lerobot/walls.json``)."""
    try:
        return {k: float(v) for k, v in json.loads((work / "lerobot" / "walls.json").read_text(encoding="utf-8")).items()}
    except (OSError, ValueError, TypeError, AttributeError):
        return {}


@dataclass
class LeRobotRunner(engine.Runner):
    """The engine's runner, with ``lerobot-train`` resumed from its last checkpoint, given its thread count and
    timed per run."""

    #: torch threads of each lerobot-train (``OMP_NUM_THREADS``)
    threads: int = 2

    def env(self) -> dict[str, str]:
        return {**super().env(), "OMP_NUM_THREADS": str(self.threads), "MKL_NUM_THREADS": str(self.threads),
                "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}

    def run_one(self, step: Step) -> None:
        if step.stage != "lerobot-train":
            super().run_one(step)
            return
        argv = step.argv(self.work)
        out = Path(next(a for a in argv if a.startswith("--output_dir=")).split("=", 1)[1])
        last = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        if last.is_file():  # LeRobot's resume: the saved config, the optimiser and the step counter
            step = Step(step.stage, (f"--config_path={last}", "--resume=true"), step.done_when, step.name,
                        module=step.module)
        elif out.exists():  # a run killed before its first checkpoint: lerobot-train refuses an existing folder
            shutil.rmtree(out)
        t0 = time.perf_counter()
        try:
            super().run_one(step)
        finally:
            walls = _walls(self.work)
            walls[step.name] = round(walls.get(step.name, 0.0) + time.perf_counter() - t0, 1)
            atomic_write_json(self.work / "lerobot" / "walls.json", walls)


def run_plan(o: Options, work: str | Path, echo: Callable[[str], None] = print,
             reference_root: str | Path = REFERENCE_ROOT) -> dict[str, float]:
    """Run the plan in ``work``; returns the seconds each stage took, summed over every (resumed) run."""
    work = Path(work).expanduser().resolve()
    runner = LeRobotRunner(work, 1, echo, threads=o.threads)
    with timing_kept(runner, work / "lerobot") as total:
        runner.run(plan(o, reference_root))
    return total


# ----------------------------------------------------------------------------------------------------------
# collecting

_LOSS = re.compile(r"step:\s*(\d+)\S*\s.*?loss:\s*([0-9.eE+-]+)")


def _train_record(o: Options, work: Path, seed: int) -> dict[str, Any]:
    """One lerobot-train run, from its saved config, its training state and its log."""
    run = Path(_run_dir(seed).replace(W, str(work)))
    ck = final_checkpoint(run, o.steps)
    if not (ck / "model.safetensors").is_file():
        raise ConfigError(f"lerobot-train of seed {seed} has not finished {o.steps} steps", where=str(run),
                          fix="rerun `spvtp-bench lerobot reference` with the same options: the training resumes")
    config = read_json(ck / "config.json", "policy config", "lerobot reference")
    train = read_json(ck / "train_config.json", "training config", "lerobot reference")
    log = work / "logs" / f"train-{POLICY}-s{seed}.log"
    losses = [(int(m.group(1)), float(m.group(2)))
              for m in _LOSS.finditer(log.read_text(encoding="utf-8", errors="replace"))] if log.is_file() else []
    from ..io import sha256_bytes
    from ..provenance import conditions

    return {"policy": config.get("type"), "seed": seed, "steps": train.get("steps"),
            "batch_size": train.get("batch_size"),
            "config_sha256": sha256_bytes(json.dumps(config, sort_keys=True).encode()),
            "final_logged_loss": losses[-1][1] if losses else None,
            "logged_losses": [{"step": s, "loss": v} for s, v in losses],
            "wall_s": _walls(work).get(f"train-{POLICY}-s{seed}"),
            "policy_settings": {k: v for k, v in o.settings},
            # what decides the bits, as the collecting machine (the one that trained, in `regenerate`) has them:
            # versions, CPU capability, lerobot-train's and the prediction's threads, the data-loader workers
            "conditions": conditions("cpu", train=o.threads, predict=o.threads, data_workers=o.num_workers)}


def collect(o: Options, work: str | Path, reference_root: str | Path = REFERENCE_ROOT,
            timing: dict[str, float] | None = None) -> Path:
    """Write ``reference_results/synthetic-<scale>/lerobot/`` from the outputs of the plan in ``work``.

    Every input is checked before anything is written; the folder is built aside and swapped in whole."""
    from ..interop.lerobot import lerobot_version

    check_options(o)
    work = existing_work(work, "lerobot reference")
    runs = [_train_record(o, work, s) for s in o.seeds]
    files = score_files(work / "lerobot" / "eval" / POLICY, POLICY, o.seeds, f"scores of {POLICY}",
                        "lerobot reference")
    for name, _, _ in compares(o, reference_root):
        f = work / "lerobot" / "compare" / f"{name}.json"
        files[f"compare/{name}.json"] = read_json(f, f"paired bootstrap {name}", "lerobot reference")
    files["runs.json"] = {"lerobot": lerobot_version(), "variant": VARIANT, "image_size": o.image_size,
                          "runs": runs}
    predictions = {}
    for s in o.seeds:
        f = Path(_pred(POLICY, s).replace(W, str(work)))
        if not f.is_file():
            raise ConfigError(f"no predictions of {POLICY} seed {s}", where=str(f),
                              fix="rerun `spvtp-bench lerobot reference` with the same options")
        predictions[f"{PREDICTIONS_DIR}/{POLICY}/seed{s}.parquet"] = f
    if timing is None:
        timing = read_timing(work / "lerobot")
    files["timing.json"] = timing_record(timing, "wall-clock seconds on the machine that ran the plan, summed over "
                                                 "resumed runs; for the record, not compared by any test")
    return write_reference_folder(scale_dir(o.scale, reference_root) / "lerobot", work, files, predictions,
                                  {"commands.md": commands_text(o, reference_root)})


def regenerate(o: Options, work: str | Path, reference_root: str | Path = REFERENCE_ROOT,
               echo: Callable[[str], None] = print) -> Path:
    """Run the plan in ``work``, then write the reference folder; returns it."""
    timing = run_plan(o, work, echo, reference_root)
    return collect(o, work, reference_root, timing)


# ----------------------------------------------------------------------------------------------------------
# verifying one committed run on this machine

def committed_options(o: Options, seed: int, reference_root: str | Path = REFERENCE_ROOT) -> Options:
    """``o`` with the committed folder's run of ``seed``: its steps, batch size, lerobot-train settings and the
    export's image side (from runs.json), one seed."""
    from dataclasses import replace

    from .verify import committed_record

    folder = scale_dir(o.scale, reference_root) / "lerobot"
    record = committed_record(folder, "policy", POLICY, seed)
    doc = json.loads((folder / "runs.json").read_text(encoding="utf-8"))
    settings = record.get("policy_settings")
    return replace(o, seeds=(seed,), steps=int(record.get("steps") or o.steps),
                   batch_size=int(record.get("batch_size") or o.batch_size),
                   image_size=int(doc.get("image_size") or o.image_size),
                   settings=tuple((str(k), str(v)) for k, v in settings.items()) if isinstance(settings, dict)
                   else o.settings)


def verify_steps(o: Options, seed: int, reference_root: str | Path = REFERENCE_ROOT) -> list[Step]:
    """The commands of the round trip that remake one seed's predictions: data, ground truth, the export, its
    lerobot-train run and its prediction."""
    return [x for x in plan(o, reference_root) if x.stage in ("synth", "gt", "export")
            or x.name in (f"train-{POLICY}-s{seed}", f"predict-{POLICY}-s{seed}")]


def verify_run(o: Options, seed: int, work: str | Path, reference_root: str | Path = REFERENCE_ROOT,
               echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Retrain the committed ACT run of ``seed`` from its commands in ``work`` and compare it with the committed
    record and predictions (``reference.verify``); the report is also written to
    ``work/lerobot/verify/act-s<seed>.json``."""
    from . import verify

    folder = scale_dir(o.scale, reference_root) / "lerobot"
    record = verify.committed_record(folder, "policy", POLICY, seed)
    committed = folder / PREDICTIONS_DIR / POLICY / f"seed{seed}.parquet"
    if not committed_file_ok(committed, record):
        raise ConfigError(f"the committed predictions of {POLICY} seed {seed} are missing or not the file runs.json "
                          "records", where=str(committed), fix="restore reference_results/ from git")
    work = Path(work).expanduser().resolve()
    LeRobotRunner(work, 1, echo, threads=o.threads).run(verify_steps(o, seed, reference_root))
    new_record = _train_record(o, work, seed)
    spread_name, spread = verify.spread_files(folder, POLICY)
    report = verify.verify(Path(_pred(POLICY, seed).replace(W, str(work))), committed, new_record, record, spread,
                           work / "gt", work / "lerobot" / "verify" / "scratch", o.resamples, o.allow_few_episodes,
                           what=f"lerobot {POLICY}:{seed}")
    report["seed_spread_variant"] = spread_name
    verify.write_report(report, work / "lerobot" / "verify" / f"{POLICY}-s{seed}.json")
    return report


# ----------------------------------------------------------------------------------------------------------
# the README's recipe: the commands a user types, as the reference runs them

#: Diffusion Policy as it trains and predicts on the protocol: one observation step (the predictor serves one),
#: a 16-step horizon and chunk (the protocol's), a crop that fits the 64 px export, no download, and a U-Net a
#: quarter of LeRobot's default width (``down_dims`` 512-1024-2048) so that a CPU trains it in minutes
DIFFUSION_SETTINGS: tuple[tuple[str, str], ...] = (
    ("policy.type", "diffusion"), ("policy.device", "cpu"), ("policy.push_to_hub", "false"),
    ("policy.n_obs_steps", "1"), ("policy.horizon", "16"), ("policy.n_action_steps", "16"),
    ("policy.drop_n_last_frames", "0"), ("policy.crop_shape", "[56,56]"),
    ("policy.pretrained_backbone_weights", "null"), ("policy.down_dims", "[128,256,512]"),
)
#: the denoising steps the recipe predicts with (LeRobot's default is its 100 training timesteps: about 20 s a
#: sample on a CPU)
DIFFUSION_INFERENCE_STEPS = 10
#: the placeholders of the recipe: the data root, its manifest and the export folder
RECIPE_ROOT, RECIPE_MANIFEST, RECIPE_EXPORT = "R", "M", "egospt-lerobot"


def recipe_commands(o: Options = Options(), policy: str = "act", seed: int = 42,
                    python_bin: str = ".venv312/bin/") -> list[list[str]]:
    """The README's commands from an EgoSPT root to a scored LeRobot policy (``act``, as the reference trains
    it, or ``diffusion``): export, ``lerobot-train``, predict, ground truth, score. Paths are the placeholders
    ``R`` (data root), ``M`` (manifest) and ``egospt-lerobot``; ``o`` gives the schedule."""
    settings = dict(o.settings) if policy == "act" else dict(DIFFUSION_SETTINGS)
    run = f"runs/{policy}-s{seed}"
    pred = f"preds/{policy}/seed{seed}.parquet"
    train = [f"{python_bin}lerobot-train", "--dataset.repo_id=spvtp/egospt", f"--dataset.root={RECIPE_EXPORT}",
             *(f"--{k}={v}" for k, v in settings.items()), f"--batch_size={o.batch_size}", f"--steps={o.steps}",
             f"--save_freq={o.steps}", f"--num_workers={o.num_workers}", "--trackio.enable=false", f"--seed={seed}",
             f"--output_dir={run}"]
    predict = [f"{python_bin}spvtp-bench", "predict", "--predictor", "lerobot", "--predictor-arg",
               f"policy={final_checkpoint(run, o.steps)}", "--predictor-arg", "resize_images=true",
               *(("--predictor-arg", f"inference_steps={DIFFUSION_INFERENCE_STEPS}", "--batch-size", "1")
                 if policy == "diffusion" else ()),
               "--data-root", RECIPE_ROOT, "--manifest", RECIPE_MANIFEST, "--variant", VARIANT, "--seed", str(seed),
               "--out", pred]
    return [[f"{python_bin}spvtp-bench", "export", "lerobot", RECIPE_ROOT, "--manifest", RECIPE_MANIFEST, "--split",
             "train", "--variant", VARIANT, "--image-size", str(o.image_size), "--out", RECIPE_EXPORT],
            train, predict,
            [f"{python_bin}spvtp-bench", "gt", RECIPE_ROOT, "--manifest", RECIPE_MANIFEST, "--out", "gt"],
            [f"{python_bin}spvtp-bench", "score", pred, "--gt", "gt"]]


def _shell(argv: Sequence[str], width: int = 110) -> str:
    """One command as the README prints it: wrapped with ``\\`` at ``width``."""
    units: list[str] = []  # an option and its value stay on one line
    quoted = [shlex.quote(x) for x in argv]
    i = 0
    while i < len(quoted):
        a = quoted[i]
        if a.startswith("--") and "=" not in a and i + 1 < len(quoted) and not quoted[i + 1].startswith("-"):
            a, i = f"{a} {quoted[i + 1]}", i + 1
        units.append(a)
        i += 1
    lines, line = [], ""
    for a in units:
        if line and len(line) + 1 + len(a) > width - 2:
            lines.append(line + " \\")
            line = "    " + a
        else:
            line = f"{line} {a}" if line else a
    return "\n".join([*lines, line])


def recipe_block(o: Options = Options()) -> str:
    """The README's ``lerobot-recipe`` block: ACT as ``lerobot reference`` trains it, then Diffusion Policy."""
    act, diffusion = recipe_commands(o, "act"), recipe_commands(o, "diffusion")
    return "\n".join(["```bash", "python3.12 -m venv .venv312 && .venv312/bin/pip install -e \".[lerobot]\"",
                      *(_shell(c) for c in act), "# Diffusion Policy on the same export:",
                      *(_shell(c) for c in diffusion[1:3]), _shell(diffusion[4]), "```"])


def _timing_sentence(runs: dict[str, Any], timing_file: Path) -> str:
    """How long the plan's steps took, from the committed runs.json (each training) and timing.json (the other
    stages, and each step where the plan recorded it)."""
    try:
        timing = json.loads(timing_file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        timing = {}
    parts = [", ".join(f"seed {r['seed']} {r['wall_s'] / 60:.1f} min" for r in runs.get("runs") or []
                       if isinstance(r.get("wall_s"), (int, float)))]
    parts = [f"each {runs['runs'][0]['steps']}-step `lerobot-train` (`runs.json`): {parts[0]}"] if parts[0] else []
    steps = {k.removeprefix("step:"): v for k, v in timing.items() if k.startswith("step:")}
    if "export" in steps:
        parts.append(f"the export {steps['export'] / 60:.1f} min")
    act = [v for k, v in steps.items() if k.startswith(f"predict-{POLICY}-")]
    if act:
        parts.append(f"predicting the validation samples with ACT {sum(act) / len(act):.0f} s a seed")
    elif isinstance(timing.get("predict"), (int, float)):
        parts.append(f"every prediction (ACT's and {BASELINE}'s, each seed) {timing['predict']:.0f} s in all")
    if not parts:
        return ""
    return ("Wall-clock time on the machine that ran the plan (other jobs may have shared its cores): "
            + "; ".join(parts) + ".")


def lerobot_blocks(reference_root: str | Path = REFERENCE_ROOT, scales: Sequence[str] = ("small",)) -> dict[str, str]:
    """The README's LeRobot blocks, by name, from the committed JSON (none before the folder exists), and the
    recipe (``lerobot-recipe``) from the code."""
    from .spot_readme import _delta, metrics_table

    blocks = {"lerobot-recipe": recipe_block()}
    for scale in scales:
        folder = scale_dir(scale, reference_root)
        lr = folder / "lerobot"
        if not (lr / "runs.json").is_file():
            continue
        runs = json.loads((lr / "runs.json").read_text(encoding="utf-8"))
        # (label, summary, the closed-loop model that is this row's model)
        rows = [(f"LeRobot ACT (`{VARIANT}`), {runs['runs'][0]['steps']} steps", lr / POLICY / "all" / "summary.json",
                 f"lerobot-{POLICY}"),
                (f"SPOT, BBox + visual (`{VARIANT}`), random-init encoder", folder / "spot" / VARIANT / "all" /
                 "summary.json", f"spot-cpu-{VARIANT}"),
                (f"{BASELINE} (best simple baseline)", folder / f"{BASELINE}.json", BASELINE)]
        # the closed-loop success where the scale has a closed-loop reference of the very checkpoints scored here
        # (as in the SPOT tables: ``results.closed_loop_text``); no column before the closed loop rolled any out
        rates = closed_loop_rates(folder)
        table = [(label, doc["seeds"], doc["metrics"], doc.get("metrics_std"), closed_loop_text(rates, model, doc))
                 for label, f, model in rows if f.is_file() and (doc := json.loads(f.read_text(encoding="utf-8")))]
        text = metrics_table(table, any(r[-1] != NOT_ROLLED_OUT for r in table))
        sentences = []
        for name, what in ((f"{POLICY}-vs-{BASELINE}", f"ACT minus {BASELINE}"),
                           (f"{POLICY}-vs-spot-{VARIANT}", "ACT minus SPOT (BBox + visual)")):
            f = lr / "compare" / f"{name}.json"
            if f.is_file():
                c = json.loads(f.read_text(encoding="utf-8"))
                sentences.append(f"{what}: FDE {_delta(c, 'fde_cm')}, C@10 "
                                 f"{_delta(c, 'combined10_pct', unit=' points')}")
        if sentences:
            text += ("\n\nHierarchical paired bootstrap over the seeds and the validation episodes (95% intervals): "
                     + "; ".join(sentences) + ".")
        timing = _timing_sentence(runs, lr / "timing.json")
        if timing:
            text += "\n\n" + timing
        blocks[f"lerobot-{scale}"] = text
    return blocks
