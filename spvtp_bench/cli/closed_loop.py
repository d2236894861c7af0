"""``spvtp-bench closed-loop``: roll a predictor out in the synthetic twin; ``calibrate`` the twin's rules."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ..harness.prompts import CONDITIONS, VARIANTS
from .options import config_from, sample_options


def _run_options(f: Any) -> Any:
    for opt in reversed([
        click.option("--data-root", type=click.Path(), help="A synthetic EgoSPT root (made by spvtp-bench synth)."),
        click.option("--manifest", type=click.Path(), help="split_manifest.json; its validation episodes run."),
        click.option("--variant", default="vision_bbox_and_bbox", show_default=True, type=click.Choice(list(VARIANTS))),
        click.option("--condition", default="correct", show_default=True, type=click.Choice(list(CONDITIONS)),
                     help="Prompt condition (an intervention runs closed loop too)."),
        click.option("--seed", "seeds", type=int, multiple=True, help="Run seed (repeatable; default 0)."),
        click.option("--replan-every", default=8, show_default=True,
                     help="Actions executed of each chunk before the next prediction (16: whole chunks)."),
        click.option("--time-limit", "time_limit", default=2.0, show_default=True,
                     help="Time limit, as a multiple of each demonstration's strided steps."),
        click.option("--max-steps", type=int, default=None, help="A fixed time limit in strided steps instead."),
        click.option("--perturb-start", default=0.0, show_default=True,
                     help="Move the pose at the hand-over by this many meters, in a seeded random direction."),
        click.option("--limit", type=int, default=None, help="Only the first N validation episodes."),
        click.option("--cache-dir", type=click.Path(), default=None, help="Frame cache (default $SPVTP_CACHE_DIR)."),
        click.option("--out", type=click.Path(file_okay=False), help="Output folder."),
        click.option("--overwrite", is_flag=True, help="Replace another run's files in OUT."),
        click.option("--quiet", is_flag=True, help="No progress bar."),
    ]):
        f = opt(f)
    return sample_options(f)


def rollout_spec(kw: dict[str, Any], predictor_args: dict[str, Any] | None = None) -> Any:
    """The checked ``RolloutSpec`` of the command's options."""
    from ..closed_loop.rollout import RolloutSpec
    from ..data.frames import default_cache_dir
    from ..protocol import load_manifest

    cache_dir = str(Path(kw["cache_dir"]).expanduser()) if kw["cache_dir"] else str(default_cache_dir())
    return RolloutSpec(
        data_root=str(Path(kw["data_root"]).expanduser()), manifest=load_manifest(Path(kw["manifest"]).expanduser()),
        variant=kw["variant"], condition=kw["condition"], seeds=tuple(kw["seeds"] or (0,)), config=config_from(kw),
        replan_every=kw["replan_every"], time_limit_factor=kw["time_limit"], max_steps=kw["max_steps"],
        start_offset_m=kw["perturb_start"], limit=kw["limit"], cache_dir=cache_dir,
        predictor_options=predictor_args or {},
    ).check()


def _require(kw: dict[str, Any], *names: str) -> None:
    missing = [n for n in names if not kw.get(n)]
    if missing:
        raise click.UsageError(f"missing option {', '.join('--' + n.replace('_', '-') for n in missing)}")


def _progress(quiet: bool) -> Any:
    if quiet:
        return None

    def show(n: int, total: int) -> None:
        click.echo(f"\rclosed loop: {n}/{total} rollouts", nl=n == total, err=True)

    return show


@click.group("closed-loop", invoke_without_command=True)
@click.option("--predictor", "predictor_spec", help="Registered name, package.module:Class or path/to/file.py:Class.")
@click.option("--predictor-arg", "predictor_args", multiple=True,
              help="Constructor option key=value (repeatable; the value is JSON when it parses, else a string).")
@click.option("--video", is_flag=True, help="Also an MP4 per rollout: the gripper camera with the predicted chunks.")
@click.option("--threads", type=int, default=None, help="CPU threads for inference (torch and BLAS).")
@_run_options
@click.pass_context
def command(ctx: click.Context, predictor_spec: str | None, predictor_args: tuple[str, ...], video: bool,
            threads: int | None, **kw: Any) -> None:
    """Execute a predictor's chunks in the synthetic twin of each validation episode and measure task success.

    After a warm-up on the demonstration's first K steps the predictor drives: every --replan-every steps it
    sees the frame rendered where the gripper now is, and its chunk is executed. Writes OUT/rollouts.parquet
    (one row per episode and seed) and OUT/summary.json (success, grasp, wrong-object, wrong-target, drop and
    timeout rates, per scene, mean and std over seeds); resumable, and a rerun of a finished run writes nothing.
    """
    if ctx.invoked_subcommand is not None:
        return
    from ..closed_loop.run import run_closed_loop
    from ..harness.registry import load_predictor, model_name, parse_args
    from ..harness.runner import limit_threads
    from ..io import refuse_protected_output

    _require({"predictor": predictor_spec, **kw}, "predictor", "data_root", "manifest", "out")
    options = parse_args(predictor_args)
    spec = rollout_spec(kw, options)
    refuse_protected_output(kw["out"], "closed-loop")
    if threads is not None:
        limit_threads(threads)
    predictor = load_predictor(str(predictor_spec), options)
    out = run_closed_loop(predictor, spec, kw["out"], model_name(predictor, str(predictor_spec)), video=video,
                          overwrite=kw["overwrite"], progress=_progress(kw["quiet"]))
    _echo_summary(out)


def _echo_summary(out: Path) -> None:
    import json

    from ..closed_loop.run import SUMMARY

    doc = json.loads((Path(out) / SUMMARY).read_text())
    r = doc["summary"]["all"]
    rates = r["rates"]
    click.echo(f"{doc['model']}: success {100 * rates['success']:.1f}%, grasp {100 * rates['grasp']:.1f}% over "
               f"{r['n_episodes']} episodes x {len(r['seeds'])} seed(s); wrote {out}")


@command.command("calibrate")
@_run_options
def calibrate_command(**kw: Any) -> None:
    """Measure the twin's rules on the demonstrations: replay, zero motion, and the scripted expert (an oracle),
    also from a perturbed start; writes OUT/calibration.json and each check's run folder."""
    from ..closed_loop.calibration import calibrate

    _require(kw, "data_root", "manifest", "out")
    spec = rollout_spec(kw)
    doc = calibrate(spec, kw["out"], overwrite=kw["overwrite"], progress=not kw["quiet"])
    for row in doc["checks"]:
        click.echo(f"{row['check']}: success {100 * row['success']:.1f}% ({row['n']} rollouts; "
                   f"{row['expect']})")
    click.echo(f"wrote {Path(kw['out']) / 'calibration.json'}")


@command.command("reference")
@click.option("--scale", default="small", show_default=True, type=click.Choice(["tiny", "small"]))
@click.option("--work", required=True, type=click.Path(file_okay=False),
              help="Work folder (share the SPOT reference's: its finished checkpoints are used).")
@click.option("--jobs", default=1, show_default=True, help="Trainings at a time.")
@click.option("--threads", default=1, show_default=True, help="Threads per training and rollout.")
@click.option("--no-train", "no_train", is_flag=True, help="Train nothing: models without a checkpoint stay missing.")
@click.option("--resamples", default=10_000, show_default=True, help="Bootstrap resamples of the agreement.")
@click.option("--dry-run", is_flag=True, help="Print the commands and stop.")
@click.option("--collect-only", is_flag=True, help="Only write the reference folder from what is finished.")
def reference_command(scale: str, work: str, jobs: int, threads: int, no_train: bool, resamples: int, dry_run: bool,
                      collect_only: bool) -> None:
    """Roll every reference model out in the synthetic twin and write reference_results/synthetic-SCALE/closed-loop/:
    the calibration, each model's rollouts and open-loop score, the agreement of the open-loop metrics with
    closed-loop success, and the paper's findings in the loop. Resumable; a model not finished is listed as such."""
    from ..reference import closed_loop as ref

    o = ref.Options(scale=scale, train=not no_train, threads=threads, resamples=resamples)
    if dry_run:
        click.echo(ref.commands_text(o, work))
        return
    if not collect_only:
        ref.run_plan(o, work, jobs=jobs, echo=click.echo)
    dest = ref.collect(o, work)
    click.echo(f"wrote {dest}")
