"""``spvtp-bench predict``, ``interventions`` and ``merge``."""

from __future__ import annotations

from pathlib import Path

import click

from ..harness.prompts import CONDITIONS, VARIANTS, check_condition
from ..harness.registry import load_predictor, model_name, parse_args
from ..harness.runner import (
    MAX_SEED,
    RunSpec,
    check_run_output,
    check_spec,
    limit_threads,
    merge_predictions,
    open_validation,
    parse_shard,
    refuse_input_files,
    run_input_files,
    run_predictor,
)
from ..protocol import load_manifest
from .options import config_from, sample_options


def _common(f):  # type: ignore[no-untyped-def]
    for opt in reversed([
        click.option("--predictor", "predictor_spec", required=True,
                     help="Registered name, package.module:Class or path/to/file.py:Class."),
        click.option("--predictor-arg", "predictor_args", multiple=True,
                     help="Constructor option key=value (repeatable; the value is JSON when it parses, else a string)."),
        click.option("--data-root", required=True, type=click.Path()),
        click.option("--manifest", required=True, type=click.Path()),
        click.option("--variant", default="vision_bbox_and_bbox", show_default=True, type=click.Choice(list(VARIANTS))),
        click.option("--seed", default=0, show_default=True, help=f"Run seed, 0 to {MAX_SEED} (2**32 - 1)."),
        click.option("--batch-size", default=32, show_default=True, help="Samples per predict call (at least 1)."),
        click.option("--limit", type=int, default=None, help="Only the first N samples (N >= 0)."),
        click.option("--cache-dir", type=click.Path(), default=None, help="Frame cache (default $SPVTP_CACHE_DIR)."),
        click.option("--threads", type=int, default=None,
                     help="CPU threads for inference (torch intra-op and BLAS threads; default: the libraries' own)."),
        click.option("--overwrite", is_flag=True,
                     help="Replace an existing output that holds something else than this run's own predictions."),
        click.option("--quiet", is_flag=True, help="No progress bar."),
    ]):
        f = opt(f)
    return sample_options(f)


def _spec(kw: dict, condition: str, shard: str = "0/1") -> RunSpec:  # type: ignore[type-arg]
    from ..data.frames import default_cache_dir

    cache_dir = str(Path(kw["cache_dir"]).expanduser()) if kw["cache_dir"] else str(default_cache_dir())
    spec = RunSpec(data_root=str(Path(kw["data_root"]).expanduser()), manifest=load_manifest(Path(kw["manifest"]).expanduser()),
                   variant=kw["variant"], condition=condition, seed=kw["seed"], batch_size=kw["batch_size"],
                   limit=kw["limit"], shard=parse_shard(shard), cache_dir=cache_dir, config=config_from(kw),
                   predictor_options=parse_args(kw["predictor_args"]))
    return check_spec(spec)  # before the predictor is built (which may load a checkpoint)


def _inputs(kw: dict) -> list[str]:  # type: ignore[type-arg]
    """The files the run reads (manifest, predictor file, checkpoints): no --out replaces one, --overwrite or not."""
    return run_input_files(str(kw["manifest"]), str(kw["predictor_spec"]), parse_args(kw["predictor_args"]))


def _load(kw: dict) -> object:  # type: ignore[type-arg]
    if kw["threads"] is not None:
        limit_threads(kw["threads"])
    return load_predictor(str(kw["predictor_spec"]), parse_args(kw["predictor_args"]))


@click.command("predict")
@_common
@click.option("--condition", default="correct", show_default=True, type=click.Choice(list(CONDITIONS)))
@click.option("--shard", default="0/1", show_default=True, help="Run slice i of n, or 'auto' (RANK/WORLD_SIZE, e.g. under accelerate launch); join with `merge`.")
@click.option("--out", required=True, type=click.Path(dir_okay=False))
def predict_command(out: str, condition: str, shard: str, **kw: object) -> None:
    """Run a predictor over the validation samples and write predictions.parquet.

    With --shard, give every rank the same --out: each keeps its own state in OUT.partial/, and the rank that
    finishes last joins all shards into OUT. An existing OUT is replaced only when it holds this run's own
    predictions (a rerun: same model, options, variant, condition, seed and protocol) or with --overwrite;
    never inside a ground-truth bundle or a data root, and never over an input (the --manifest, the predictor's
    file), --overwrite or not.
    """
    from ..io import refuse_protected_output

    spec = _spec(kw, condition, shard)
    refuse_protected_output(out, "predictions")
    refuse_input_files(out, _inputs(kw))
    predictor = _load(kw)
    done = run_predictor(predictor, spec, out, model_name(predictor, str(kw["predictor_spec"])),
                         progress=not kw["quiet"], overwrite=bool(kw["overwrite"]))
    if done == Path(out).expanduser():
        click.echo(f"wrote {done}")
    else:
        i, n = spec.shard
        click.echo(f"wrote shard {i}/{n} to {done}; the last shard to finish joins all {n} into {out} "
                   f"(on separate machines: spvtp-bench merge {done.parent}/shard-*-of-{n}.parquet --out {out})")


@click.command("interventions")
@_common
@click.option("--conditions", default=",".join(CONDITIONS), show_default=True, help="Comma-separated conditions.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Folder: one <condition>.parquet each.")
def interventions_command(out: str, conditions: str, **kw: object) -> None:
    """Run the correct prompt and every prompt intervention, one predictions file per condition.

    One predictor instance serves every condition: setup runs once, reset(seed) before each condition.
    """
    from ..errors import ConfigError
    from ..io import check_output_path, refuse_protected_output

    names = [c.strip() for c in conditions.split(",") if c.strip()]
    if not names:
        raise ConfigError("--conditions names no condition", fix=f"pass e.g. --conditions correct,swap (any of {', '.join(CONDITIONS)})")
    for c in names:  # every name, before anything runs
        check_condition(c)
    repeated = sorted({c for c in names if names.count(c) > 1})
    if repeated:
        raise ConfigError(f"--conditions repeats {', '.join(repeated)}", fix="name each condition once")
    specs = [_spec(kw, c) for c in names]
    refuse_protected_output(out, "interventions")
    check_output_path(Path(out).expanduser(), folder=True)
    predictor = _load(kw)
    model = model_name(predictor, str(kw["predictor_spec"]))
    prepared = open_validation(specs[0])
    paths = [Path(out) / f"{c}.parquet" for c in names]
    inputs = _inputs(kw)
    for spec, path in zip(specs, paths):  # every file, before the first condition runs
        refuse_input_files(path, inputs)
        check_run_output(predictor, spec, path, model, prepared, overwrite=bool(kw["overwrite"]))
    for spec, path in zip(specs, paths):
        run_predictor(predictor, spec, path, model, progress=not kw["quiet"], prepared=prepared,
                      overwrite=bool(kw["overwrite"]))
        click.echo(f"wrote {path}")
    click.echo(f"score them together: spvtp-bench score {out} --out {Path(out)}-eval")


@click.command("merge")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--out", required=True, type=click.Path(dir_okay=False))
@click.option("--overwrite", is_flag=True, help="Replace an existing OUT that holds another run's predictions.")
def merge_command(inputs: tuple[str, ...], out: str, overwrite: bool) -> None:
    """Join the shard files of one run (one model, seed and condition) into one predictions file.

    OUT must not be one of the inputs, nor lie in a ground-truth bundle or a data root.
    """
    merge_predictions(list(inputs), out, overwrite=overwrite)
    click.echo(f"wrote {out}")
