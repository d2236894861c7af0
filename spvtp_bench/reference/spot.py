"""SPOT's reference runs on a synthetic scale: the plan of commands and its collection, on the plan engine.

:func:`plan` lists every command, in order, as the argument lists ``spvtp-bench`` is run with; :func:`run_plan`
runs them with the engine's runner (``reference.plan``: each command in its own process, the trainings ``jobs`` at
a time, skipping a stage whose output is already complete, so an interrupted regeneration resumes where it
stopped; a training resumes from its newest checkpoint) under SPOT's rules of completeness (:class:`Runner`);
:func:`reuse_committed` first takes the committed runs that stand for planned ones; :func:`collect` writes
``reference_results/synthetic-<scale>/spot/`` from the outputs; :func:`verify_run` retrains one committed run;
the README's SPOT blocks are ``reference.spot_readme``'s. What a plan needs of SPOT's configuration comes from
the caller (:class:`SpotConfiguration`): nothing here imports torch or the baselines.

The committed folder::

    spot/
      commands.md                      the commands, verbatim (``$W`` is the scratch folder)
      runs.json                        each training run: configuration hash, steps, final loss, last validation
      <variant>/                       `spvtp-bench score` of the variant's per-seed predictions (no per-sample
        all/summary.json ...           parquet): all/ and per-scene summaries, phases/, pick_place/
      compare/<a>-vs-<b>.json          `spvtp-bench compare --out` (hierarchical paired bootstrap, phase groups)
      interventions/<variant>-s<seed>.json   the all/summary.json of the checkpoint under every condition
      interventions/<variant>-s<seed>/  what the claims read of that score besides: phases/summary.json and
        per_sample.parquet             per_sample.parquet's scalar values (no per-step columns), so a plan that
                                       reuses the checkpoint checks the intervention claims with intervals
      predictions/<variant>/seed<seed>.parquet   the predictions that were scored (checkpoint paths as $W/...),
                                       so `demo` and `score` reproduce SPOT's rows without torch
      claims.md                        `spvtp-bench claims` on these results: which of the paper's claims hold here
      timing.json                      wall-clock seconds of each stage, for the record

Regenerate (about an hour on a 2-core machine, see CONTRIBUTING.md)::

    spvtp-bench spot reference --scale small --work /tmp/spot-ref --jobs 2 --readme README.md
"""

from __future__ import annotations

import json
import shlex
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io import atomic_write_json
from ..paths import REFERENCE_ROOT
from . import plan as engine
from .baselines import scale_dir
from .plan import (
    PREDICTIONS_DIR,
    Step,
    W,
    check_resamples,
    checked_seeds,
    committed_file_ok,
    copy_predictions,
    existing_work,
    machine_roots,
    markdown_roots,
    option_flags,
    read_json,
    read_timing,
    score_files,
    scrub,
    timing_kept,
    timing_record,
    unscrub_roots,
    write_reference_folder,
)

Runs = tuple[tuple[str, tuple[int, ...]], ...]
#: the runs with the randomly initialised ViT-S (preset ``cpu``): (variant, seeds)
RUNS: Runs = (
    ("vision_bbox_and_bbox", (42, 0, 1)),
    ("none", (42, 0, 1)),
    ("bbox", (42,)),
    ("vision_bbox", (42,)),
    ("target_only", (42,)),
)
#: the pretrained EfficientNet-Lite0, frozen: every prompt variant of the paper's baseline table, three seeds for
#: the four the visual-prompt claims compare
PRETRAINED_RUNS: Runs = (
    ("vision_bbox_and_bbox", (42, 0, 1)),
    ("none", (42, 0, 1)),
    ("bbox", (42, 0, 1)),
    ("vision_bbox", (42, 0, 1)),
    ("point", (42,)),
    ("object_only", (42,)),
    ("target_only", (42,)),
)
#: that encoder fine-tuned (its last stage trains, ``cpu-finetune``): with and without the prompt
FINETUNE_RUNS: Runs = (
    ("vision_bbox_and_bbox", (42,)),
    ("none", (42,)),
)
#: each encoder preset's default runs; a preset's results go to ``synthetic-<scale>/<reference_folder>/``
PRESET_RUNS: dict[str, Runs] = {"cpu": RUNS, "cpu-pretrained": PRETRAINED_RUNS, "cpu-finetune": FINETUNE_RUNS}
#: the encoder each preset stands for, in the words of the paper's ablation-vision-encoder-type table
ENCODER_LABELS = {"cpu": "randomly initialised ViT-S/14, frozen", "cpu-pretrained": "pretrained EfficientNet-Lite0, frozen",
                  "cpu-finetune": "pretrained EfficientNet-Lite0, fine-tuned"}
PROMPTED, UNPROMPTED = "vision_bbox_and_bbox", "none"
#: the interventions run on this (variant, seed) checkpoint
INTERVENTION_RUN = (PROMPTED, 42)
#: the simple baseline the prompted model is bootstrapped against (the best of them, predicted for every seed)
BASELINE = "prompt-retrieval"
#: the paired bootstraps: (A, B), A - B; a pair runs where both are planned with the same seeds (the baseline is
#: predicted for the prompted variant's seeds)
COMPARES = ((PROMPTED, UNPROMPTED), (PROMPTED, BASELINE), ("vision_bbox", UNPROMPTED), (PROMPTED, "bbox"))
#: the README table's order and labels
VARIANT_LABELS = {
    "vision_bbox_and_bbox": "SPOT, BBox + visual (`vision_bbox_and_bbox`)",
    "bbox": "SPOT, BBox (`bbox`)",
    "point": "SPOT, point (`point`)",
    "vision_bbox": "SPOT, visual prompt (`vision_bbox`)",
    "object_only": "SPOT, object only (`object_only`)",
    "target_only": "SPOT, target only (`target_only`)",
    "none": "SPOT, no prompt (`none`)",
}


def default_runs(preset: str) -> Runs:
    """The runs ``spot reference --preset P`` plans when no ``--run`` is given."""
    return PRESET_RUNS.get(preset, RUNS)


def reference_folder(preset: str) -> str:
    """The folder of a preset's results under ``synthetic-<scale>/``: ``spot`` (``cpu``), else ``spot-<preset>``."""
    return "spot" if preset == "cpu" else f"spot-{preset}"


def compares(o: Options) -> list[tuple[str, str]]:
    """The paired bootstraps the plan runs: those of :data:`COMPARES` both sides of which it has, same seeds."""
    runs = dict(o.runs)
    runs[BASELINE] = runs[PROMPTED]
    return [(a, b) for a, b in COMPARES if a in runs and b in runs and set(runs[a]) == set(runs[b])]


@dataclass(frozen=True)
class Options:
    """What the plan runs with. The defaults are the committed reference runs; tests shrink them."""

    scale: str = "small"
    runs: Runs = ()  # empty: the preset's default runs (default_runs)
    preset: str = "cpu"
    settings: tuple[str, ...] = ()
    threads: int = 1
    feature_threads: int = 2
    resamples: int = 10_000
    allow_few_episodes: bool = False
    width: int | None = None
    height: int | None = None
    #: the backbone is frozen, so its tokens are cached ahead (``features`` steps); False for a trained one,
    #: which has no cache. Only the preset's configuration knows (:meth:`SpotConfiguration.with_backbone_caching`
    #: sets it, as ``spot reference`` does)
    cached_features: bool = True

    def __post_init__(self) -> None:
        if not self.runs:
            object.__setattr__(self, "runs", default_runs(self.preset))

    @property
    def tag(self) -> str:
        """The preset's sub-folder of the scratch folder's runs/, preds/, eval/... ('' for ``cpu``)."""
        return "" if self.preset == "cpu" else f"{self.preset}/"


def run_name(variant: str, seed: int) -> str:
    return f"{variant}-s{seed}"


def _variants(o: Options) -> list[str]:
    return [v for v, _ in o.runs]


def _seeds(o: Options, variant: str) -> tuple[int, ...]:
    return dict(o.runs)[variant]


def parse_run(text: str) -> tuple[str, tuple[int, ...]]:
    """``VARIANT:SEED[,SEED...]`` (a ``--run`` or ``--verify``) as (variant, seeds)."""
    from ..harness.prompts import VARIANTS

    variant, sep, seeds = text.partition(":")
    if not sep or variant not in VARIANTS:
        raise ConfigError(f"--run {text!r} is not VARIANT:SEED[,SEED...]", fix="write e.g. --run none:42,0,1")
    try:
        return variant, tuple(int(s) for s in seeds.split(","))
    except ValueError:
        raise ConfigError(f"--run {text!r}: seeds must be integers", fix="write e.g. --run none:42,0,1") from None


def check_options(o: Options) -> None:
    """Refuse a plan that could not give the finding's comparisons, in one line."""
    variants = _variants(o)
    if len(set(variants)) != len(variants):
        raise ConfigError("a variant is listed twice in the runs", fix="list each variant once with its seeds")
    for v, seeds in o.runs:
        if not seeds or len(set(seeds)) != len(seeds):
            raise ConfigError(f"the seeds of {v} ({', '.join(map(str, seeds))}) are empty or repeat",
                              fix="give each variant distinct seeds, e.g. --run none:42,0,1")
    for v in (PROMPTED, UNPROMPTED):
        if v not in variants:
            raise ConfigError(f"the runs must include {v!r} (the finding compares {PROMPTED} with {UNPROMPTED})",
                              fix=f"add --run {v}:42")
    if set(_seeds(o, PROMPTED)) != set(_seeds(o, UNPROMPTED)):
        raise ConfigError(f"{PROMPTED} and {UNPROMPTED} need the same seeds to be paired",
                          fix="give both the same seed list")
    if INTERVENTION_RUN[1] not in _seeds(o, PROMPTED):
        raise ConfigError(f"the interventions run on {run_name(*INTERVENTION_RUN)}, which is not in the runs",
                          fix=f"include seed {INTERVENTION_RUN[1]} for {PROMPTED}")
    if o.threads < 1 or o.feature_threads < 1:
        raise ConfigError("threads must be >= 1", fix="pass --threads 1")
    check_resamples(o.resamples)


# ----------------------------------------------------------------------------------------------------------
# what the plan needs of SPOT's configuration

#: SPOT's configuration of (preset, variant, ``--set`` settings) as the records a run's ``run.json`` holds:
#: (model section, training section). ``spvtp_baselines.spot.configuration`` makes them; only the CLI imports it,
#: so the caller supplies the function
ConfigRecords = Callable[[str, str, Sequence[str]], tuple[dict[str, Any], dict[str, Any]]]
#: the configuration hash a planned run of a variant will record (:meth:`SpotConfiguration.config_shas`)
ConfigShas = dict[str, str]


def config_sha(model: dict[str, Any], train: dict[str, Any]) -> str:
    """The ``config_sha256`` of a run's records: of its ``run.json``'s model and training sections."""
    from ..io import sha256_bytes

    return sha256_bytes(json.dumps({"model": model, "train": train}, sort_keys=True).encode())


@dataclass(frozen=True)
class SpotConfiguration:
    """What a plan reads of SPOT's configuration, from ``records`` (:data:`ConfigRecords`)."""

    records: ConfigRecords

    def config_shas(self, o: Options) -> ConfigShas:
        """The configuration hash each variant of ``o``'s plan will record (the preset with ``--set`` applied),
        by which the committed runs it can reuse are recognised."""
        out = {}
        for v, _ in o.runs:
            model, train = self.records(o.preset, v, list(o.settings))
            out[v] = config_sha(model, train)
        return out

    def with_backbone_caching(self, o: Options) -> Options:
        """``o`` with ``cached_features`` set from its preset's configuration: a trained backbone has no feature
        cache, so its plan has no ``features`` steps."""
        model, _ = self.records(o.preset, PROMPTED, list(o.settings))
        return replace(o, cached_features=bool(model["freeze_backbone"]))


# ----------------------------------------------------------------------------------------------------------
# the plan


def _pred(o: Options, variant: str, seed: int) -> str:
    return f"{W}/preds/{o.tag}{variant}/seed{seed}.parquet"


def _data(o: Options) -> str:
    return engine.data_root(o.scale)


def _manifest(o: Options) -> str:
    return engine.manifest_path(o.scale)


def _common(o: Options) -> tuple[str, ...]:
    """The data options of every command that reads samples."""
    return engine.data_options(o.scale)


def _interventions(o: Options) -> str:
    return f"{W}/interventions/{o.tag}{run_name(*INTERVENTION_RUN)}"


def plan(o: Options = Options()) -> list[Step]:
    """Every command of the reference runs, in order: data, ground truth, features, trainings, predictions,
    scores, paired bootstraps, interventions, the claims."""
    check_options(o)
    steps = [*_data_steps(o), *_training_steps(o), *_prediction_steps(o), *_evaluation_steps(o)]
    return [Step(x.stage, x.args, x.done_when, x.name.replace("/", "-"), x.module) for x in steps]


def _data_steps(o: Options) -> list[Step]:
    """The synthetic data and its ground truth (passed to every score and compare: the user's registry is left
    alone)."""
    data, manifest = _data(o), _manifest(o)
    size = (*(("--width", str(o.width)) if o.width else ()), *(("--height", str(o.height)) if o.height else ()))
    return [Step("synth", ("synth", data, "--scale", o.scale, "--seed", "0", *size), f"{data}/synth_truth.json",
                 "synth"),
            Step("gt", ("gt", data, "--manifest", manifest, "--out", f"{W}/gt", "--no-register"),
                 f"{W}/gt/protocol.json", "gt")]


def _model(o: Options) -> tuple[str, ...]:
    return ("--preset", o.preset, *[x for s in o.settings for x in ("--set", s)])


def _training_steps(o: Options) -> list[Step]:
    """Each variant's feature cache (a frozen backbone's), then the trainings."""
    steps = []
    for v in _variants(o) if o.cached_features else ():
        steps.append(Step("features", ("spot", "features", *_common(o), "--variant", v, *_model(o), "--threads",
                                       str(o.feature_threads), "--quiet"), name=f"features-{o.tag}{v}"))
    # seed-major: every variant's first seed before any second one, so the first finished trainings already give
    # each comparison one paired seed
    for v, s in sorted(((v, s) for v, seeds in o.runs for s in seeds),
                       key=lambda vs: dict(o.runs)[vs[0]].index(vs[1])):
        steps.append(Step("train", ("spot", "train", *_common(o), "--variant", v, "--seed", str(s), *_model(o),
                                    "--threads", str(o.threads), "--quiet", "--out",
                                    f"{W}/runs/{o.tag}{run_name(v, s)}", "--resume"),
                          name=f"train-{o.tag}{run_name(v, s)}"))
    return steps


def _prediction_steps(o: Options) -> list[Step]:
    """Each run's predictions, then the simple baseline's for the prompted variant's seeds."""
    common, steps = _common(o), []
    for v, seeds in o.runs:
        for s in seeds:
            steps.append(Step("predict", ("predict", "--predictor", "spot", "--predictor-arg",
                                          f"checkpoint={W}/runs/{o.tag}{v}-s{{seed}}", *common, "--variant", v,
                                          "--seed", str(s), "--quiet", "--out", _pred(o, v, s)), _pred(o, v, s),
                              f"predict-{o.tag}{run_name(v, s)}"))
    for s in _seeds(o, PROMPTED):
        steps.append(Step("predict", ("predict", "--predictor", BASELINE, *common, "--variant", PROMPTED, "--seed",
                                      str(s), "--quiet", "--out", _pred(o, BASELINE, s)), _pred(o, BASELINE, s),
                          f"predict-{o.tag}{BASELINE}-s{s}"))
    return steps


def _evaluation_steps(o: Options) -> list[Step]:
    """The scores, the paired bootstraps, the interventions and their score, the paper's claims."""
    from ..harness.prompts import CONDITIONS

    steps = []
    for v, seeds in o.runs:  # the planned files, never whatever else a reused folder holds
        steps.append(Step("score", ("score", *[_pred(o, v, s) for s in seeds], "--gt", f"{W}/gt", "--out",
                                    f"{W}/eval/{o.tag}{v}"), name=f"score-{o.tag}{v}"))
    boot = ("--resamples", str(o.resamples), *(("--allow-few-episodes",) if o.allow_few_episodes else ()))
    for a, b in compares(o):
        steps.append(Step("compare", ("compare", f"{W}/preds/{o.tag}{a}", f"{W}/preds/{o.tag}{b}", "--gt",
                                      f"{W}/gt", *boot, "--out", f"{W}/compare/{o.tag}{a}-vs-{b}.json"),
                          name=f"compare-{o.tag}{a}-vs-{b}"))
    v, s = INTERVENTION_RUN
    iv = _interventions(o)
    steps.append(Step("interventions", ("interventions", "--predictor", "spot", "--predictor-arg",
                                        f"checkpoint={W}/runs/{o.tag}{v}-s{{seed}}", *_common(o), "--variant", v,
                                        "--seed", str(s), "--quiet", "--out", iv), f"{iv}/{CONDITIONS[-1]}.parquet",
                      f"interventions-{o.tag}{run_name(v, s)}"))
    steps.append(Step("score", ("score", iv, "--gt", f"{W}/gt", "--out", f"{iv}-eval"),
                      name=f"score-interventions-{o.tag}{run_name(v, s)}"))
    # the paper's claims on these results: each variant's folder stands for its row, the interventions for theirs
    results = [x for v in _variants(o) for x in ("--results", f"{W}/eval/{o.tag}{v}")]
    # the ground truth too: a phase claim counts its groups' episodes on it
    steps.append(Step("claims", ("claims", *results, "--results", f"{iv}-eval", "--gt", f"{W}/gt", "--resamples",
                                 str(o.resamples), "--format", "markdown", "--out", f"{W}/{o.tag}claims.md"),
                      name=f"{o.tag}claims"))
    return steps


def reference_command(o: Options) -> str:
    """The ``spvtp-bench spot reference`` line that runs ``o``'s plan."""
    d = Options()
    parts = ["spvtp-bench spot reference", f"--scale {o.scale}", "--work $W", "--jobs 2"]
    if o.runs != default_runs(o.preset):
        parts += [f"--run {v}:{','.join(map(str, seeds))}" for v, seeds in o.runs]
    if o.preset != d.preset:
        parts.append(f"--preset {o.preset}")
    parts += [f"--set {shlex.quote(s)}" for s in o.settings]
    parts += option_flags(o, d, ("threads", "feature_threads", "resamples", "width", "height"))
    if o.allow_few_episodes:
        parts.append("--allow-few-episodes")
    return " ".join(parts)


def commands_text(o: Options = Options()) -> str:
    """``commands.md``: the plan as a shell session."""
    return engine.commands_text(
        f"# SPOT reference runs on synthetic-{o.scale}: {ENCODER_LABELS.get(o.preset, o.preset)} (`{o.preset}`)",
        f"Run from the repository root; `$W` is any scratch folder. `{reference_command(o)}` runs exactly these "
        "commands (the trainings two at a time), skips those whose output is complete and then writes this folder.",
        plan(o), "/tmp/spot-ref", "frame and feature caches")


# ----------------------------------------------------------------------------------------------------------
# reusing committed runs

#: the marker a reused run leaves in its run folder (and the interventions in theirs): the committed record
REUSED = "reused.json"


def reusable_runs(o: Options, shas: ConfigShas,
                  reference_root: str | Path = REFERENCE_ROOT) -> dict[tuple[str, int], dict[str, Any]]:
    """The planned runs the committed folder already holds, by (variant, seed): their records.

    A committed run stands for a planned one when its variant, seed, protocol id and configuration hash
    (``shas[variant]``) are the plan's, its committed predictions file has the sha256 its record names
    (``predictions_sha256``), and, for a variant that draws boxes, it was rendered by today's rule
    (``harness.prompts.RENDERING``; a record without one was rendered by version 1)."""
    from ..harness.prompts import RENDERING
    from ..submission import DRAWN_VARIANTS

    folder = scale_dir(o.scale, reference_root) / reference_folder(o.preset)
    try:
        doc = json.loads((folder / "runs.json").read_text(encoding="utf-8"))
        # the scale's protocol, as the committed simple baselines (regenerated with it) record it
        protocol = json.loads((folder.parent / f"{BASELINE}.json").read_text(encoding="utf-8"))["protocol_id"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    planned = {(v, s) for v, seeds in o.runs for s in seeds}
    out = {}
    for r in doc.get("runs") or []:
        if not isinstance(r, dict):
            continue
        key = (r.get("variant"), r.get("seed"))
        if not (isinstance(key[0], str) and isinstance(key[1], int)) or key not in planned or r.get("protocol_id") != protocol or r.get("config_sha256") != shas.get(key[0]):
            continue
        if key[0] in DRAWN_VARIANTS and r.get("rendering", 1) != RENDERING:
            continue
        if committed_file_ok(folder / PREDICTIONS_DIR / key[0] / f"seed{key[1]}.parquet", r):
            out[key] = r
    return out


def reuse_committed(o: Options, work: str | Path, shas: ConfigShas, reference_root: str | Path = REFERENCE_ROOT,
                    echo: Callable[[str], None] = print) -> list[str]:
    """Put the committed runs that stand for planned ones into ``work`` as finished: the predictions file where
    the plan's prediction goes, the record as ``runs/<run>/reused.json``; the interventions' summary too when
    their checkpoint is reused. Returns the reused run names. A run already trained in ``work`` is left alone."""
    work = Path(work).expanduser().resolve()
    folder = scale_dir(o.scale, reference_root) / reference_folder(o.preset)
    names = []
    for (v, s), record in sorted(reusable_runs(o, shas, reference_root).items()):
        run_dir = work / "runs" / f"{o.tag}{run_name(v, s)}"
        if finished_run(run_dir) is not None:
            continue
        shutil.rmtree(run_dir, ignore_errors=True)  # an unfinished training of the same run: not needed now
        pred = Path(_pred(o, v, s).replace(W, str(work)))
        # the committed file names the scratch folder $W: put this one's back, so the file scores with the
        # seeds trained here as one model (score refuses files of different predictor options)
        copy_predictions(folder / PREDICTIONS_DIR / v / f"seed{s}.parquet", pred, unscrub_roots(work))
        atomic_write_json(run_dir / REUSED, record)
        names.append(run_name(v, s))
        if (v, s) == INTERVENTION_RUN and (folder / "interventions" / f"{run_name(v, s)}.json").is_file():
            _reuse_interventions(folder / "interventions" / run_name(v, s),
                                 work / "interventions" / f"{o.tag}{run_name(v, s)}", work)
    if names:
        echo(f"reused {len(names)} committed run(s) of {folder}: {', '.join(names)}")
    return names


def _reuse_interventions(committed: Path, iv: Path, work: Path) -> None:
    """The committed score of the interventions (``<committed>.json`` and what ``<committed>/`` holds) as the
    score step would have left it in ``<iv>-eval``, and ``iv`` marked reused."""
    ev = Path(f"{iv}-eval")
    summary = json.loads(committed.with_suffix(".json").read_text(encoding="utf-8"))
    atomic_write_json(ev / "all" / "summary.json", summary)
    if (committed / "phases" / "summary.json").is_file():
        atomic_write_json(ev / "phases" / "summary.json",
                          json.loads((committed / "phases" / "summary.json").read_text(encoding="utf-8")))
    if (committed / "per_sample.parquet").is_file():
        copy_predictions(committed / "per_sample.parquet", ev / "per_sample.parquet", unscrub_roots(work))
    atomic_write_json(iv / REUSED, {"from": str(committed.with_suffix(".json"))})


# ----------------------------------------------------------------------------------------------------------
# running


def finished_run(run_dir: Path) -> Path | None:
    """The newest checkpoint of a finished training run, else None."""
    ck = sorted((run_dir / "checkpoints").glob("step-*/state.json"))
    if not ck:
        return None
    try:
        return ck[-1].parent if json.loads(ck[-1].read_text(encoding="utf-8")).get("finished") else None
    except (OSError, ValueError):
        return None


class Runner(engine.Runner):
    """The engine's runner with SPOT's rules of completeness: a training is done when its newest checkpoint says
    finished, or when it was reused; a feature cache once every training that reads it is; the interventions and
    their score when reused; a SPOT prediction (or intervention) only while it is newer than its checkpoint."""

    def done(self, step: Step) -> str | None:
        """Why ``step`` need not run, or None."""
        out = step.out(self.work)
        if step.stage == "train" and out is not None:
            if (out / REUSED).is_file():
                return "reused from the committed results"
            ck = finished_run(out)
            return f"finished at {ck.name}" if ck is not None else None
        if step.stage == "features":
            trains = [x for x in self.steps if x.stage == "train" and x.option("--variant") == step.option("--variant")]
            if trains and all(self.done(x) is not None for x in trains):
                return "every training that reads this cache is done or reused (predictions run without it)"
            return None
        if step.stage == "interventions" and out is not None and (out / REUSED).is_file():
            return "reused from the committed results"
        if step.stage == "score" and out is not None and out.name.endswith("-eval") \
                and (out.with_name(out.name.removesuffix("-eval")) / REUSED).is_file():
            return "reused from the committed results"
        why = super().done(step)
        return None if why is None else self._unless_stale(step, Path(why))

    def _unless_stale(self, step: Step, path: Path) -> str | None:
        """``path``, the done file of ``step``, unless it is older than the checkpoint that ``step`` reads."""
        argv = step.argv(self.work)
        run = next((a.removeprefix("checkpoint=") for a in argv if a.startswith("checkpoint=")), None)
        if run is not None:  # SPOT's predictions are stale once their checkpoint is newer
            run_dir = Path(run.replace("{seed}", argv[argv.index("--seed") + 1]))
            if (run_dir / REUSED).is_file():
                return f"{path} (reused)"
            ck = finished_run(run_dir)
            if ck is None or path.stat().st_mtime < ck.stat().st_mtime:
                return None
        return str(path)


def run_plan(o: Options, work: str | Path, jobs: int = 1, echo: Callable[[str], None] = print) -> dict[str, float]:
    """Run the plan in ``work``; returns the seconds each stage took, summed over every (resumed) run in ``work``
    (the scratch folder's timing.json for preset ``cpu``, its preset's sub-folder's for another: each plan its
    own)."""
    work = Path(work).expanduser().resolve()
    runner = Runner(work, jobs, echo)
    with timing_kept(runner, work / o.tag) as total:
        runner.run(plan(o))
    return total


# ----------------------------------------------------------------------------------------------------------
# collecting


def _prediction_file(work: Path, variant: str, seed: int) -> Path:
    f = work / "preds" / variant / f"seed{seed}.parquet"
    if not f.is_file():
        raise ConfigError(f"no predictions of {variant} seed {seed}", where=str(f),
                          fix="rerun `spvtp-bench spot reference` with the same options: it runs what is missing")
    return f



#: the steps between two losses of a run's record (its log.jsonl has one every 10 steps)
LOSS_EVERY = 100


def _run_record(run_dir: Path) -> dict[str, Any]:
    from ..harness.prompts import RENDERING

    reused = run_dir / REUSED
    if reused.is_file():  # a committed run of an earlier regeneration (see reuse_committed)
        return read_json(reused, "reused run record")
    run = read_json(run_dir / "run.json", "training run")
    ck = finished_run(run_dir)
    if ck is None:
        raise ConfigError("the training run has not finished", where=str(run_dir),
                          fix="rerun `spvtp-bench spot reference`: the training resumes")
    state = read_json(ck / "state.json", "checkpoint state")
    by_epoch = {}  # a resumed run may validate an epoch twice: the last one stands
    for line in (run_dir / "val.jsonl").read_text(encoding="utf-8").splitlines():
        if line.strip():
            r = json.loads(line)
            by_epoch[r["epoch"]] = r
    val = [by_epoch[e] for e in sorted(by_epoch)]
    conditions = run.get("conditions")
    losses = {}  # the loss curve every LOSS_EVERY steps (and the last logged step), for `--verify`
    log = run_dir / "log.jsonl"
    for line in (log.read_text(encoding="utf-8").splitlines() if log.is_file() else []):
        if line.strip():
            r = json.loads(line)
            losses[int(r["step"])] = r["loss"]
    kept = [s for s in sorted(losses) if s % LOSS_EVERY == 0 or s == max(losses)]
    at_end = state.get("conditions")
    return {"variant": run["data"]["variant"], "seed": run["seed"], "protocol_id": run["data"]["protocol_id"],
            "config_sha256": config_sha(run["model"], run["train"]),
            "rendering": RENDERING,
            # what decides the bits: the conditions the run started under, and those of its last segment where a
            # resume changed them (provenance.conditions)
            **({"conditions": conditions} if conditions else {}),
            **({"conditions_at_end": at_end} if at_end and at_end != conditions else {}),
            "global_step": state["global_step"], "final_loss": state.get("last_loss"),
            "losses": [{"step": s, "loss": losses[s]} for s in kept],
            # for the record: run.json is written when the run starts, the final state when it ends (a resumed
            # run's pause included)
            "wall_s": round((ck / "state.json").stat().st_mtime - (run_dir / "run.json").stat().st_mtime, 1),
            # the seconds spent training, summed over resumed processes, where the checkpoint records them
            **({"train_s": state["train_s"]} if isinstance(state.get("train_s"), (int, float)) else {}),
            "n_train_samples": run["data"]["n_train_samples"],
            "validation": [{"epoch": r["epoch"], "n_samples": r["n_samples"], "fde_cm": r["all"]["fde_cm"],
                            "pos_l2_cm": r["all"]["pos_l2_cm"]} for r in val]}



def _finished_runs(o: Options, work: Path) -> list[tuple[str, int]]:
    """The planned runs whose training is finished (or reused) and whose predictions are written."""
    out = []
    for v, seeds in o.runs:
        for s in seeds:
            run_dir = work / "runs" / f"{o.tag}{run_name(v, s)}"
            pred = Path(_pred(o, v, s).replace(W, str(work)))
            if not pred.is_file():
                continue
            ck = finished_run(run_dir)
            # predictions older than their checkpoint are stale (the run was retrained after predicting)
            if (run_dir / REUSED).is_file() or (ck is not None and pred.stat().st_mtime >= ck.stat().st_mtime):
                out.append((v, s))
    return out


def collect_partial(o: Options, work: str | Path, reference_root: str | Path = REFERENCE_ROOT) -> Path:
    """Write the finished part of an unfinished plan: ``runs.json`` (``"complete": false``, the planned runs
    beside the finished ones), their predictions and, when done, the interventions' summary. A later
    ``spvtp-bench spot reference`` (on this machine or another) reuses them and runs only the rest; the README
    and the tables show only complete folders."""
    check_options(o)
    work = Path(work).expanduser()
    dest = scale_dir(o.scale, reference_root) / reference_folder(o.preset)
    if is_complete(dest):
        raise ConfigError("the reference folder holds a complete plan; a partial one would replace it",
                          where=str(dest), fix="finish the plan with `spvtp-bench spot reference` instead, or "
                          "collect the partial results into another --reference-root")
    done = _finished_runs(o, work) if work.is_dir() else []
    if not done:
        raise ConfigError("no finished run with predictions in the work folder", where=str(work),
                          fix="let `spvtp-bench spot reference` finish a training and its prediction first")
    files: dict[str, Any] = {"runs.json": {
        "preset": o.preset, "settings": list(o.settings), "complete": False,
        "planned": [{"variant": v, "seeds": list(seeds)} for v, seeds in o.runs],
        "runs": [_run_record(work / "runs" / f"{o.tag}{run_name(v, s)}") for v, s in done]}}
    samples: dict[str, Path] = {}
    if INTERVENTION_RUN in done and (_intervention_eval(o, work) / "all" / "summary.json").is_file():
        samples = _intervention_files(o, work, files)
    predictions = {f"{PREDICTIONS_DIR}/{v}/seed{s}.parquet": _prediction_file(work, f"{o.tag}{v}", s) for v, s in done}
    return _write_folder(o, work, reference_root, files, predictions, None, samples)


def _intervention_eval(o: Options, work: Path) -> Path:
    return work / "interventions" / f"{o.tag}{run_name(*INTERVENTION_RUN)}-eval"


def _intervention_files(o: Options, work: Path, files: dict[str, Any]) -> dict[str, Path]:
    """Add the interventions' score to ``files``: its summary (checked to hold the seed) and, where the score
    wrote it, the phase summary; returns the per-sample file to commit (its ``SAMPLE_KEYS`` and values)."""
    name, ev = run_name(*INTERVENTION_RUN), _intervention_eval(o, work)
    f = ev / "all" / "summary.json"
    files[f"interventions/{name}.json"] = checked_seeds(read_json(f, "intervention scores"), [INTERVENTION_RUN[1]], f)
    if (ev / "phases" / "summary.json").is_file():
        files[f"interventions/{name}/phases/summary.json"] = read_json(ev / "phases" / "summary.json",
                                                                   "intervention phase scores")
    per_sample = ev / "per_sample.parquet"
    return {f"interventions/{name}/per_sample.parquet": per_sample} if per_sample.is_file() else {}


def collect(o: Options, work: str | Path, reference_root: str | Path = REFERENCE_ROOT,
            timing: dict[str, float] | None = None) -> Path:
    """Write ``reference_results/synthetic-<scale>/<reference_folder>/`` from the outputs of the plan in ``work``.

    Every input is checked before anything is written; the folder is built aside and swapped in whole."""
    check_options(o)
    work = existing_work(work)
    files: dict[str, Any] = {}  # relative path -> JSON document
    runs = [_run_record(work / "runs" / f"{o.tag}{run_name(v, s)}") for v, seeds in o.runs for s in seeds]
    for v, seeds in o.runs:
        files.update(score_files(work / "eval" / f"{o.tag}{v}", v, seeds, f"scores of {v}"))
    for a, b in compares(o):
        f = work / "compare" / f"{o.tag}{a}-vs-{b}.json"
        files[f"compare/{f.name}"] = checked_seeds(read_json(f, f"paired bootstrap {a} vs {b}"), _seeds(o, a), f)
    samples = _intervention_files(o, work, files)
    for v, _ in o.runs:  # each sample's metric values: the claims and compares of the folders get intervals
        f = work / "eval" / f"{o.tag}{v}" / "per_sample.parquet"
        if f.is_file():
            samples[f"{v}/per_sample.parquet"] = f
    files["runs.json"] = {"preset": o.preset, "settings": list(o.settings), "runs": runs}
    predictions = {f"{PREDICTIONS_DIR}/{v}/seed{s}.parquet": _prediction_file(work, f"{o.tag}{v}", s)
                   for v, seeds in o.runs for s in seeds}
    try:
        claims = (work / f"{o.tag}claims.md").read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("no claims report", where=str(work / f"{o.tag}claims.md"),
                          fix="rerun `spvtp-bench spot reference` with the same options: it runs what is missing") from None
    if timing is None:
        timing = read_timing(work / o.tag)
    files["timing.json"] = timing_record(timing, "wall-clock seconds on the machine that ran the plan, summed over "
                                                 "resumed runs (reused committed runs cost nothing here: their wall_s "
                                                 "in runs.json is the session's that trained them); for the record, "
                                                 "not compared by any test")
    return _write_folder(o, work, reference_root, files, predictions, claims, samples)


def claims_header(o: Options) -> str:
    """The lines above a SPOT folder's ``claims.md`` table: which encoder the claims were checked on, and that it
    stands in for the paper's."""
    return (f"# The paper's claims on SPOT, {ENCODER_LABELS.get(o.preset, o.preset)} (`{o.preset}`), "
            f"synthetic-{o.scale}\n\n`spvtp-bench claims` on this folder's scores. The encoder stands in for the "
            "paper's DINOv2 ViT-B/14 (no pretrained DINOv2 weights can be downloaded here): a verdict on SPOT is a "
            "verdict on this stand-in, on synthetic data.\n\n")


def _write_folder(o: Options, work: Path, reference_root: str | Path, files: dict[str, Any],
                  predictions: dict[str, Path], claims: str | None, samples: dict[str, Path]) -> Path:
    """SPOT's reference folder from ``files`` (JSON), ``predictions``, per-sample ``samples``, the commands and
    the claims report."""
    texts = {"commands.md": commands_text(o),
             **({"claims.md": claims_header(o) + scrub(claims, markdown_roots(machine_roots(work)))}
                if claims is not None else {})}
    return write_reference_folder(scale_dir(o.scale, reference_root) / reference_folder(o.preset), work, files,
                                  predictions, texts, samples)


def regenerate(o: Options, work: str | Path, jobs: int = 1, reference_root: str | Path = REFERENCE_ROOT,
               echo: Callable[[str], None] = print, reuse: ConfigShas | None = None) -> Path:
    """Run the plan in ``work`` (first taking the committed runs that stand for planned ones when ``reuse``
    gives the planned configuration hashes), then write the reference folder; returns it."""
    if reuse is not None:
        reuse_committed(o, work, reuse, reference_root, echo)
    timing = run_plan(o, work, jobs, echo)
    return collect(o, work, reference_root, timing)


# ----------------------------------------------------------------------------------------------------------
# verifying one committed run on this machine

#: the stages of the plan that remake one run's predictions
VERIFY_STAGES = ("synth", "gt", "features", "train", "predict")


def committed_plan(o: Options, reference_root: str | Path = REFERENCE_ROOT) -> tuple[Runs, tuple[str, ...]]:
    """The runs (by variant, seeds in their order) and the ``--set`` settings of the committed folder of ``o``'s
    preset, from its runs.json: the plan its commands.md ran."""
    f = scale_dir(o.scale, reference_root) / reference_folder(o.preset) / "runs.json"
    try:
        doc = json.loads(f.read_text(encoding="utf-8"))
        runs: dict[str, list[int]] = {}
        for r in doc.get("runs") or []:
            if isinstance(r, dict) and isinstance(r.get("variant"), str) and isinstance(r.get("seed"), int):
                runs.setdefault(r["variant"], []).append(r["seed"])
        return tuple((v, tuple(seeds)) for v, seeds in runs.items()), tuple(str(x) for x in doc.get("settings") or ())
    except (OSError, ValueError, AttributeError) as exc:
        raise ConfigError(f"no committed runs to verify against ({exc.__class__.__name__})", where=str(f),
                          fix="pass --reference-root naming a reference folder with runs.json") from None


def verify_steps(o: Options, variant: str, seed: int) -> list[Step]:
    """The commands of ``o``'s plan that remake one run's predictions: data, ground truth, the variant's
    features, the training and its prediction (no other run, baseline, score, compare or interventions)."""
    keep = {f"{stage}-{o.tag}{run_name(variant, seed)}".replace("/", "-") for stage in ("train", "predict")}
    return [x for x in plan(o) if x.stage in VERIFY_STAGES and x.option("--variant") in (None, variant)
            and (x.stage not in ("train", "predict") or x.name in keep)]


def verify_run(o: Options, variant: str, seed: int, work: str | Path, shas: ConfigShas,
               reference_root: str | Path = REFERENCE_ROOT, echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Retrain run ``variant``:``seed`` of ``o``'s plan (the committed folder's, ``committed_plan``) from its
    commands in ``work`` (nothing reused) and compare it with the committed record and predictions
    (``reference.verify``); the report is also written to ``work/verify/<preset>/<run>.json``."""
    from . import verify

    v, s = variant, seed
    folder = scale_dir(o.scale, reference_root) / reference_folder(o.preset)
    record = verify.committed_record(folder, "variant", v, s)
    if record.get("config_sha256") != shas.get(v):
        raise ConfigError(f"the committed run {v}:{s} was trained with another configuration than this plan's",
                          where=str(folder / "runs.json"),
                          fix="pass the --set settings of its commands.md (by default the folder's are used)")
    committed = folder / PREDICTIONS_DIR / v / f"seed{s}.parquet"
    if not committed_file_ok(committed, record):
        raise ConfigError(f"the committed predictions of {v}:{s} are missing or not the file runs.json records",
                          where=str(committed), fix="restore reference_results/ from git")
    work = Path(work).expanduser().resolve()
    if (work / "runs" / f"{o.tag}{run_name(v, s)}" / REUSED).is_file():
        raise ConfigError("the scratch folder holds a reused run, not a training", where=str(work),
                          fix="pass an empty --work folder")
    Runner(work, 1, echo).run(verify_steps(o, v, s))
    new_record = _run_record(work / "runs" / f"{o.tag}{run_name(v, s)}")
    spread_variant, spread = verify.spread_files(folder, v)
    report = verify.verify(Path(_pred(o, v, s).replace(W, str(work))), committed, new_record, record, spread,
                           work / "gt", work / "verify" / "scratch", o.resamples, o.allow_few_episodes,
                           what=f"{reference_folder(o.preset)} {v}:{s}")
    report["seed_spread_variant"] = spread_variant
    verify.write_report(report, work / "verify" / f"{o.tag}{run_name(v, s)}.json")
    return report


# ----------------------------------------------------------------------------------------------------------
# the committed folder


def is_complete(spot_folder: Path) -> bool:
    """Whether a committed SPOT folder holds a whole plan (a partial one, ``collect_partial``'s, does not)."""
    try:
        return json.loads((spot_folder / "runs.json").read_text(encoding="utf-8")).get("complete", True) is not False
    except (OSError, ValueError, AttributeError):
        return False
