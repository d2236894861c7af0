"""``spvtp-bench spot train|features|probe|migrate|presets|reference``: the SPOT reference model (extra ``[spot]``).

Thin: each command parses options and calls one library function: of ``spvtp_baselines.spot`` (train, features,
probe, migrate, presets), or ``reference.request.SpotRequest`` (reference), which checks the options and runs the
reference plan with SPOT's configuration from here (:func:`spot_configuration`: only the CLI imports the
baselines). torch is imported only when a command runs, so ``import spvtp_bench`` and scoring stay light.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import click

from ..errors import ConfigError
from ..harness.prompts import VARIANTS
from .options import config_from, sample_options

if TYPE_CHECKING:
    from ..reference.spot import Options, SpotConfiguration


def _spot() -> Any:
    try:
        import spvtp_baselines.spot.training as training
    except ImportError as exc:
        raise ConfigError(f"SPOT needs the [spot] extra ({exc})", fix="pip install -e '.[spot]'") from None
    return training


def _configs(preset: str, variant: str, settings: tuple[str, ...]) -> Any:
    from spvtp_baselines.spot.configuration import parse_overrides
    from spvtp_baselines.spot.configuration import preset as make

    return make(preset, variant, parse_overrides(settings))


def _weights(kw: dict[str, Any]) -> str | None:
    """``--backbone-weights``, else the preset's packaged weights (None: random init)."""
    from spvtp_baselines.spot.configuration import PRESET_WEIGHTS

    return kw["backbone_weights"] or PRESET_WEIGHTS.get(kw["preset"])


def _model_options(f: Any) -> Any:
    for opt in reversed([
        click.option("--data-root", required=True, type=click.Path()),
        click.option("--manifest", required=True, type=click.Path()),
        click.option("--variant", default="vision_bbox_and_bbox", show_default=True, type=click.Choice(list(VARIANTS))),
        click.option("--preset", default="paper", show_default=True,
                     help="paper, cpu, cpu-pretrained, cpu-finetune or tiny (see `spot presets`)."),
        click.option("--set", "settings", multiple=True,
                     help="Override a config field, e.g. --set head=diffusion --set history=0 (repeatable)."),
        click.option("--backbone-weights", type=click.Path(), default=None,
                     help="Local weights file of the timm backbone, or the name of packaged weights "
                          "(efficientnet-lite0, extra [spot-pretrained]); nothing is downloaded. Default: the "
                          "preset's (cpu-pretrained, cpu-finetune: efficientnet-lite0), else random init."),
        click.option("--feature-cache", type=click.Path(), default=None,
                     help="Feature-cache folder (default: $SPVTP_CACHE_DIR/spot-features/<backbone identity>)."),
        click.option("--cache-dir", type=click.Path(), default=None, help="Frame cache (default $SPVTP_CACHE_DIR)."),
        click.option("--cpu", is_flag=True, help="Stay on the CPU even if a GPU is present."),
        click.option("--threads", type=int, default=None,
                     help="Torch CPU threads (default: all cores; 1 is faster on a machine busy with other jobs)."),
        click.option("--quiet", is_flag=True, help="No progress bars."),
    ]):
        f = opt(f)
    return sample_options(f)


@click.group("spot")
def command() -> None:
    """SPOT, the reference model: train it, build its feature cache, list presets."""


@command.command("train")
@_model_options
@click.option("--seed", default=42, show_default=True, type=click.IntRange(0, (1 << 63) - 1))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Run folder.")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its newest checkpoint.")
@click.option("--no-feature-cache", is_flag=True, help="Run the frozen backbone online every step.")
@click.option("--stop-after-steps", type=int, default=None, help="Stop with a checkpoint after N steps (resume later).")
def train_command(seed: int, out: str, resume: bool, no_feature_cache: bool, stop_after_steps: int | None,
                  **kw: Any) -> None:
    """Train SPOT on the training split (one process, or under `accelerate launch` / `torchrun`)."""
    from ..io import refuse_cache_location, refuse_protected_output

    refuse_protected_output(out, "SPOT run folder")
    refuse_cache_location(kw["feature_cache"], "SPOT feature cache", option="--feature-cache")
    training = _spot()
    model, train = _configs(kw["preset"], kw["variant"], kw["settings"])
    job = training.TrainJob(
        data_root=kw["data_root"], manifest=kw["manifest"], out=out, model=model, train=train, seed=seed,
        sample_config=config_from(kw), backbone_weights=_weights(kw), feature_cache=kw["feature_cache"],
        use_feature_cache=not no_feature_cache, frame_cache_dir=kw["cache_dir"], resume=resume,
        stop_after_steps=stop_after_steps, device="cpu" if kw["cpu"] else None, threads=kw["threads"],
        progress=not kw["quiet"])
    result = training.train(job)
    state = "finished" if result.finished else "stopped (resume with --resume)"
    click.echo(f"{state} at step {result.global_step}, loss {result.last_loss:.4f}: {out}")


@command.command("features")
@_model_options
@click.option("--split", "splits", multiple=True, type=click.Choice(["train", "val"]), default=("train", "val"),
              show_default=True)
@click.option("--shard", default="0/1", show_default=True, help="Build chunk slice i of n, or 'auto' (RANK/WORLD_SIZE).")
def features_command(splits: tuple[str, ...], shard: str, **kw: Any) -> None:
    """Compute frozen-backbone tokens once per unique frame (resumable; split across processes with --shard)."""
    from ..harness.runner import parse_shard
    from ..io import refuse_cache_location

    refuse_cache_location(kw["feature_cache"], "SPOT feature cache", option="--feature-cache")
    training = _spot()
    if kw["threads"]:
        import torch

        torch.set_num_threads(kw["threads"])
    model, _ = _configs(kw["preset"], kw["variant"], kw["settings"])
    folder, n = training.build_feature_cache(
        kw["data_root"], kw["manifest"], model, config_from(kw), tuple(splits), parse_shard(shard),
        _weights(kw), kw["feature_cache"], kw["cache_dir"], "cpu" if kw["cpu"] else None, not kw["quiet"])
    click.echo(f"encoded {n} new frame(s) into {folder}")


@command.command("probe")
@_model_options
@click.option("--probe-variant", "probe_variants", multiple=True, default=("vision_bbox", "bbox"), show_default=True,
              type=click.Choice(list(VARIANTS)), help="Renderings to probe (bbox: the first frame without boxes).")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="Also write the result as JSON.")
def probe_command(probe_variants: tuple[str, ...], out: str | None, **kw: Any) -> None:
    """Can the frozen encoder read the drawn boxes? Ridge probe from its tokens to the box centres (R^2 on the
    validation episodes), against the first frame without boxes."""
    _spot()
    if kw["threads"]:
        import torch

        torch.set_num_threads(kw["threads"])
    from spvtp_baselines.spot.probe import run_probe

    from ..io import atomic_write_json
    from ..protocol import load_manifest
    from ..reference.probe import probe_table

    if out:
        from ..io import refuse_protected_output

        refuse_protected_output(out, "probe result")
    model, _ = _configs(kw["preset"], kw["variant"], kw["settings"])
    result = run_probe(kw["data_root"], load_manifest(kw["manifest"]), model, _weights(kw), config_from(kw),
                       kw["cache_dir"], tuple(probe_variants))
    click.echo(probe_table([result]))
    if out:
        atomic_write_json(out, result)
        click.echo(f"wrote {out}")


@command.command("migrate")
@click.argument("run_dir", type=click.Path(file_okay=False))
def migrate_command(run_dir: str) -> None:
    """Re-save a run folder written by spvtp-bench 0.2 (pickled training_state.pt) in the pickle-free format.

    The old file is read with torch's restricted loader (weights_only=True: tensors and plain containers only),
    so a crafted file is refused without running anything.
    """
    try:
        from spvtp_baselines.spot.checkpoint import migrate_run
    except ImportError as exc:
        raise ConfigError(f"SPOT needs the [spot] extra ({exc})", fix="pip install -e '.[spot]'") from None
    done = migrate_run(run_dir)
    click.echo(f"migrated {len(done)} checkpoint(s) of {run_dir}" if done else f"{run_dir} needs no migration")


@command.command("presets")
def presets_command() -> None:
    """Print the presets' model and training configs as JSON."""
    from spvtp_baselines.spot.configuration import PRESETS, preset

    out = {}
    for name in PRESETS:
        m, t = preset(name)
        out[name] = {"model": m.to_dict(), "train": t.to_dict()}
    click.echo(json.dumps(out, indent=2, sort_keys=True))


def config_records(preset_name: str, variant: str, settings: Sequence[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """SPOT's configuration of a preset, variant and ``--set`` settings as a run's ``run.json`` records it (model,
    training): ``reference.spot.ConfigRecords``."""
    from spvtp_baselines.spot.configuration import parse_overrides, preset

    cfg, tc = preset(preset_name, variant, parse_overrides(list(settings)))
    return cfg.to_dict(), tc.to_dict()


def spot_configuration() -> SpotConfiguration:
    """SPOT's configuration as ``spot reference`` plans with it."""
    from ..reference.spot import SpotConfiguration

    return SpotConfiguration(config_records)


def planned_config_shas(o: Options) -> dict[str, str]:
    """The configuration hash each variant of a reference plan will record, as ``spot reference`` reuses by."""
    return spot_configuration().config_shas(o)


def with_backbone_caching(o: Options) -> Options:
    """``o`` with ``cached_features`` set from its preset's configuration, as ``spot reference`` plans it."""
    return spot_configuration().with_backbone_caching(o)


@command.command("reference")
@click.option("--scale", type=click.Choice(["tiny", "small", "full"]), default="small", show_default=True)
@click.option("--work", type=click.Path(file_okay=False), default=None,
              help="Scratch folder for data, caches, runs and predictions (finished stages are reused).")
@click.option("--jobs", default=1, show_default=True, help="Trainings run at the same time.")
@click.option("--threads", default=1, show_default=True, help="Torch threads per training.")
@click.option("--feature-threads", default=2, show_default=True, help="Torch threads of the feature-cache builds.")
@click.option("--run", "runs", multiple=True,
              help="VARIANT:SEED[,SEED...] (repeatable; default: the preset's section-4 runs).")
@click.option("--preset", default="cpu", show_default=True,
              help="The encoder: cpu (random-init ViT-S), cpu-pretrained (EfficientNet-Lite0, frozen) or "
                   "cpu-finetune (fine-tuned); each writes its own folder, spot/ or spot-<preset>/.")
@click.option("--set", "settings", multiple=True, help="Config override key=value for every run (repeatable).")
@click.option("--resamples", default=10_000, show_default=True, help="Bootstrap resamples of the compares.")
@click.option("--allow-few-episodes", is_flag=True, help="Pass --allow-few-episodes to the compares (tiny scale).")
@click.option("--width", type=int, default=None, help="Video width of the synthetic data (as `synth --width`).")
@click.option("--height", type=int, default=None, help="Video height of the synthetic data (as `synth --height`).")
@click.option("--reference-root", type=click.Path(file_okay=False), default=None,
              help="Where synthetic-<scale>/spot/ is written (default: the repository's reference_results/).")
@click.option("--readme", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Also rewrite this README's generated blocks (the SPOT blocks quote synthetic-small).")
@click.option("--readme-only", is_flag=True, help="Only rewrite the README blocks; run nothing.")
@click.option("--collect-only", is_flag=True, help="Write the reference folder from --work's outputs; run nothing.")
@click.option("--partial", is_flag=True,
              help="With --collect-only: write the finished runs of an unfinished plan (their predictions and "
                   "records, marked incomplete), for a later run, here or on another machine, to reuse.")
@click.option("--retrain", is_flag=True,
              help="Train every planned run, even those the committed folder already holds (by default those "
                   "with the plan's variant, seed, protocol, configuration and rendering are reused).")
@click.option("--dry-run", is_flag=True, help="Print the commands and exit.")
@click.option("--verify", default=None, metavar="VARIANT:SEED",
              help="Retrain this one committed run from its commands in --work (an empty folder) and report how "
                   "far it lands from the committed record: bit-identical, within the committed seeds' spread "
                   "(exit 0), or outside it (exit 1).")
def reference_command(**kw: Any) -> None:
    """Run SPOT's reference runs (train, predict, score, compare, interventions) and write
    reference_results/synthetic-SCALE/spot/ with the exact commands."""
    from ..reference.request import SpotRequest

    if not SpotRequest(spot_configuration(), **kw).run(click.echo):
        raise SystemExit(1)
