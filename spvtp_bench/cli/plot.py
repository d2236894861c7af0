"""``spvtp-bench plot KIND ... --out DIR``: the paper's figures as PNG and PDF (the ``[plots]`` extra)."""

from __future__ import annotations

from typing import Any

import click

from ..io import refuse_protected_output
from ..reporting import figures


def _done(paths: list[Any]) -> None:
    click.echo("wrote " + ", ".join(str(p) for p in paths))


def _checked_out(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """``--out``, refused before any work when it lies in a ground-truth bundle or a data root."""
    refuse_protected_output(value, "figures")
    return value


def _out_option(f: Any) -> Any:
    return click.option("--out", type=click.Path(file_okay=False), default="figures", show_default=True,
                        callback=_checked_out, help="Output folder (each figure as PNG and PDF).")(f)


def _common(f: Any) -> Any:
    f = _out_option(f)
    return click.option("--gt", "gt_dir", type=click.Path(), default=None,
                        help="Ground-truth bundle (default: registered one).")(f)


@click.group("plot")
def command() -> None:
    """The paper's figures: episode, chunk, horizon, interventions, phases, prompts; closed-loop rollouts."""


@command.command("episode")
@click.argument("predictions", nargs=-1, required=True, type=click.Path())
@_common
@click.option("--episode", default=None, help="Validation episode key (default: the first).")
@click.option("--condition", default="correct", show_default=True)
@click.option("--seed", type=int, default=None, help="Which seed's predictions (default: the first).")
@click.option("--data-root", type=click.Path(), default=None, help="Data root, for the first-frame picture.")
def episode(predictions: tuple[str, ...], gt_dir: str | None, out: str, episode: str | None, condition: str,
            seed: int | None, data_root: str | None) -> None:
    """Predicted chunks stitched over one episode against the ground-truth 3D trajectory.

    Each chunk is composed with the ground-truth pose at its t, so no drift accumulates.
    """
    _done(figures.plot_episode(list(predictions), out, gt_dir=gt_dir, episode=episode, condition=condition, seed=seed,
                             data_root=data_root))


@command.command("chunk")
@click.argument("predictions", nargs=-1, required=True, type=click.Path())
@_common
@click.option("--sample-id", default=None, help="Sample id (default: the first sample of the first episode).")
@click.option("--condition", default="correct", show_default=True)
@click.option("--seed", type=int, default=None, help="Which seed's predictions (default: the first).")
@click.option("--data-root", type=click.Path(), default=None, help="Data root, for the first and current frames.")
def chunk(predictions: tuple[str, ...], gt_dir: str | None, out: str, sample_id: str | None, condition: str,
          seed: int | None, data_root: str | None) -> None:
    """One sample: prompts, current frame, predicted vs ground-truth chunk and per-step errors."""
    _done(figures.plot_chunk(list(predictions), out, gt_dir=gt_dir, sample_id=sample_id, condition=condition, seed=seed,
                           data_root=data_root))


@command.command("horizon")
@click.argument("models", nargs=-1, required=True, type=click.Path())
@_common
@click.option("--condition", default="correct", show_default=True)
def horizon(models: tuple[str, ...], gt_dir: str | None, out: str, condition: str) -> None:
    """Error against future step h; each MODELS argument is one model's predictions file or folder.

    A submission folder (holding submission.json) stands for its ranked variant's files at any depth, as the
    leaderboard reads it.
    """
    _done(figures.plot_horizon(list(models), out, gt_dir=gt_dir, condition=condition))


@command.command("interventions")
@click.argument("models", nargs=-1, required=True, type=click.Path())
@_common
@click.option("--resamples", default=10_000, show_default=True, help="Bootstrap resamples.")
@click.option("--seed", default=0, show_default=True, help="Bootstrap seed.")
def interventions(models: tuple[str, ...], gt_dir: str | None, out: str, resamples: int, seed: int) -> None:
    """FDE change per prompt condition with paired bootstrap intervals, one marker per model.

    Each MODELS argument is a predictions file, a folder, or a submission folder (read as the leaderboard reads
    it: its interventions/ files count); a model with nothing besides the correct prompt is refused.
    """
    _done(figures.plot_interventions(list(models), out, gt_dir=gt_dir, resamples=resamples, seed=seed))


@command.command("phases")
@click.argument("gt_dir", type=click.Path())
@_out_option
@click.option("--episode", default=None, help="Validation episode key (default: the first).")
@click.option("--data-root", type=click.Path(), default=None,
              help="Synthetic data root, to draw the true boundaries (synth_truth.json).")
def phases(gt_dir: str, out: str, episode: str | None, data_root: str | None) -> None:
    """Gripper openness and EE speed with the detected phases and contacts (the segmentation diagnostic)."""
    _done(figures.plot_phases(gt_dir, out, episode=episode, data_root=data_root))


@command.command("prompts")
@click.argument("data_root", type=click.Path())
@click.option("--manifest", required=True, type=click.Path(), help="Split manifest (split_manifest.json).")
@_out_option
@click.option("--episode", default=None, help="Validation episode key (default: the first).")
@click.option("--seed", default=0, show_default=True, help="Run seed of the interventions.")
def prompts(data_root: str, manifest: str, out: str, episode: str | None, seed: int) -> None:
    """A first frame with the boxes as each prompt variant and condition renders them."""
    _done(figures.plot_prompts(data_root, manifest, out, episode=episode, seed=seed))


@command.command("rollouts")
@click.argument("runs", nargs=-1, required=True, type=click.Path())
@_out_option
@click.option("--episode", default=None, help="Validation episode key for the paths (default: the first).")
@click.option("--data-root", type=click.Path(), default=None, help="The synthetic root, for the demonstration.")
def rollouts(runs: tuple[str, ...], out: str, episode: str | None, data_root: str | None) -> None:
    """Closed-loop runs: success by scene, and one episode's executed paths against the demonstration's."""
    from ..reporting.rollouts import plot_rollouts

    _done(plot_rollouts(list(runs), out, episode=episode, data_root=data_root))


@command.command("agreement")
@click.argument("folder", type=click.Path())
@_out_option
def agreement(folder: str, out: str) -> None:
    """A closed-loop reference folder: each open-loop metric against closed-loop success, one point per model."""
    from ..reporting.rollouts import plot_agreement

    _done(plot_agreement(folder, out))
