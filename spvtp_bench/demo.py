"""The main job on the embedded default: synthetic EgoSPT end to end, with a leaderboard at the end."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import click

from .harness.registry import PREDICTORS

DEMO_BASELINES = ("zero-motion", "constant-velocity", "mean-chunk", "nearest-neighbour", "prompt-retrieval")


def _reusable(root: Path, scale: str, seed: int, width: int | None = None, height: int | None = None,
              frames: str = "rendered") -> bool:
    from .synth.generator import GENERATOR_VERSION

    try:
        meta = json.loads((root / "synth_truth.json").read_text())
    except (OSError, ValueError):
        return False
    return (meta.get("scale") == scale and meta.get("seed") == seed
            and meta.get("generator_version") == GENERATOR_VERSION
            and (width is None or meta.get("width") == width) and (height is None or meta.get("height") == height)
            and meta.get("frames", "rendered") == frames)


#: the committed reference models whose predictions ``demo`` scores: (row label, folder under synthetic-small/).
#: SPOT's label names its encoder: each stands in for the paper's DINOv2 ViT-B/14, which no package ships
REFERENCE_MODELS = (("SPOT random ViT-S", "spot"), ("SPOT EfficientNet-Lite0 frozen", "spot-cpu-pretrained"),
                    ("SPOT EfficientNet-Lite0 fine-tuned", "spot-cpu-finetune"), ("LeRobot", "lerobot"))
#: said under the demo's table when SPOT rows are shown
ENCODER_NOTE = ("SPOT's encoders are substitutes: a randomly initialised ViT-S/14 and ImageNet EfficientNet-Lite0 "
                "(frozen or fine-tuned) stand in for the paper's DINOv2 ViT-B/14, whose weights no package ships")


def reference_model_rows(gt_dir: Path, eval_dir: Path, protocol_id: str, echo: Any = click.echo,
                         root: Path | None = None) -> dict[str, dict[str, Any]]:
    """:func:`spot_reference_rows` for every committed reference model of :data:`REFERENCE_MODELS` (SPOT with each
    encoder, LeRobot's ACT) that has predictions under ``root`` (default ``reference_results/synthetic-small``)."""
    import json

    from .paths import REFERENCE_ROOT

    root = REFERENCE_ROOT / "synthetic-small" if root is None else root
    rows: dict[str, dict[str, Any]] = {}
    for label, name in REFERENCE_MODELS:
        try:  # an unfinished plan's folder (spot reference --collect-only --partial) is not shown, as in the README
            if json.loads((root / name / "runs.json").read_text(encoding="utf-8")).get("complete") is False:
                continue
        except (OSError, ValueError, AttributeError):
            pass
        rows.update(spot_reference_rows(gt_dir, eval_dir, protocol_id, echo, folder=root / name / "predictions",
                                        label=label, tag=name))
    return rows


def spot_reference_rows(gt_dir: Path, eval_dir: Path, protocol_id: str, echo: Any = click.echo,
                        folder: Path | None = None, label: str = "SPOT", tag: str = "spot") -> dict[str, dict[str, Any]]:
    """Score a reference model's committed predictions (``folder``, by default SPOT's,
    ``reference_results/synthetic-small/spot/predictions/<variant>/seed<seed>.parquet``) on the ground truth in
    ``gt_dir`` (protocol ``protocol_id``), writing ``eval_dir/<tag>-<variant>/``: one row per sub-folder (a prompt
    variant, or a policy), ``"<label> <sub-folder>"``, mean ± std over its seeds. No torch: these are prediction
    files. Nothing (and a note) when they were made for another protocol."""
    from .paths import REFERENCE_ROOT
    from .scoring import score
    from .submission import read_protocol_id

    folder = REFERENCE_ROOT / "synthetic-small" / "spot" / "predictions" if folder is None else folder
    variants = sorted(d for d in folder.iterdir() if d.is_dir()) if folder.is_dir() else []
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for vdir in variants:  # every file checked before any is scored: a stale model is skipped whole
        files = sorted(vdir.glob("seed*.parquet"))
        if not files:
            continue
        made_for = next((m for m in map(read_protocol_id, files) if m != protocol_id), protocol_id)
        if made_for != protocol_id:
            echo(f"      {label}'s reference predictions ({folder}) are for protocol {str(made_for)[:16]}, this run's "
                 f"is {protocol_id[:16]}: not shown (regenerate them with `spvtp-bench "
                 f"{'lerobot' if tag == 'lerobot' else 'spot'} reference`)")
            return {}
        todo.append((vdir, files))
    for vdir, files in todo:
        echo(f"[5/6] score {label}'s reference predictions: {vdir.name}, {len(files)} seed(s)")
        rows[f"{label} {vdir.name}"] = score(files, gt_dir=gt_dir, out=eval_dir / f"{tag}-{vdir.name}")["all"]
    return rows


def run_demo(out: str | Path = "spvtp_demo", scale: str = "small", seed: int = 0, variant: str = "vision_bbox_and_bbox",
             baselines: tuple[str, ...] = DEMO_BASELINES, echo: Any = click.echo,
             reference_dir: str | Path | None = None, width: int | None = None, height: int | None = None,
             timing: dict[str, float] | None = None, frames: str = "rendered") -> dict[str, dict[str, Any]]:
    """Synthesise (or reuse) a dataset, check it, freeze its split, build the ground truth, run the simple
    baselines under the correct prompt, score them and return their overall summaries.

    ``width``/``height`` override the scale's video resolution (``synth --width``); ``timing``, if given, receives
    the wall-clock seconds of each stage; ``frames="blank"`` synthesises gray videos (``synth --frames blank``:
    the same ground truth, and the simple baselines never look at a frame)."""
    import time

    timing = {} if timing is None else timing
    t0 = time.perf_counter()
    out = Path(out)
    root = out / f"egospt-{scale}"
    _synthesised(out, root, scale, seed, width, height, frames, timing, t0, echo)
    manifest = _checked_split(out, root, scale, seed, echo)
    protocol = _ground_truth(out, root, manifest, timing, echo)
    summaries = _baseline_rows(out, root, manifest, variant, baselines, timing, echo)
    spot = {} if variant != "vision_bbox_and_bbox" else reference_model_rows(out / "gt", out / "eval",
                                                                            str(protocol["protocol_id"]), echo)
    _leaderboard(out, variant, summaries, spot, echo)
    if reference_dir is not None:
        from .io import atomic_write_json

        for name, s in summaries.items():
            atomic_write_json(Path(reference_dir) / f"{name}.json", s)
        echo(f"wrote reference summaries to {reference_dir}")
    return summaries


def _synthesised(out: Path, root: Path, scale: str, seed: int, width: int | None, height: int | None, frames: str,
                 timing: dict[str, float], t0: float, echo: Any) -> None:
    """[1/6] The synthetic data in ``root``: reused when it matches, else generated (``timing["synth_s"]``: how
    long it took, counted from ``t0``, or took when it was made)."""
    import time

    from .synth import generate

    if _reusable(root, scale, seed, width, height, frames):
        echo(f"[1/6] reusing synthetic EgoSPT ({scale}, seed {seed}) at {root}")
        try:  # how long the reused data took to make, for the record
            timing["synth_s"] = float(json.loads((out / "synth_timing.json").read_text())["synth_s"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
        return
    from tqdm import tqdm

    from .synth import plan_episodes

    echo(f"[1/6] synthesising EgoSPT ({scale}, seed {seed}{', blank frames' if frames == 'blank' else ''}) into {root}")
    with tqdm(total=len(plan_episodes(scale, seed)), desc="synth", unit="ep") as bar:
        generate(root, scale=scale, seed=seed, force=True, progress=lambda i, n: bar.update(1),
                 workers=os.cpu_count() or 1, width=width, height=height, frames=frames)
    timing["synth_s"] = time.perf_counter() - t0
    from .io import atomic_write_json

    atomic_write_json(out / "synth_timing.json", {"synth_s": round(timing["synth_s"], 1), "workers": os.cpu_count()})


def _checked_split(out: Path, root: Path, scale: str, seed: int, echo: Any) -> Any:
    """[2/6] the data's checks, [3/6] its split manifest (the frozen protocol's for seed 0), written with the
    dataset statistics; returns the manifest."""
    from .data.check import check_data_root
    from .data.stats import compute_stats
    from .errors import DataError
    from .protocol import write_manifest
    from .synth import synthetic_manifest

    report = check_data_root(root)
    if not report.ok:
        raise DataError(f"synthetic data failed its checks: {report.problems[0].line()}", where=str(root))
    echo(f"[2/6] check: {report.n_usable}/{report.n_found} episodes clean")
    manifest = synthetic_manifest(scale, data_seed=seed)
    frozen = Path(__file__).resolve().parents[1] / "protocols" / f"synthetic-{scale}" / "split_manifest.json"
    if seed == 0 and frozen.is_file():
        from .protocol import UNHASHED_FIELDS, load_manifest

        def split_of(content: dict[str, Any]) -> dict[str, Any]:  # the tool version that wrote it aside
            return {k: v for k, v in content.items() if k not in UNHASHED_FIELDS}

        if split_of(load_manifest(frozen).content) != split_of(manifest.content):
            raise DataError("split differs from the frozen protocol manifest", where=str(frozen),
                            fix="regenerate protocols/ (see CONTRIBUTING.md)")
    write_manifest(manifest, out / "split_manifest.json")
    n = manifest.content["n_episodes"]
    echo(f"[3/6] split: {n['train']} train / {n['val']} val episodes, manifest sha256 {manifest.sha256[:16]}")
    compute_stats(root, manifest, out / "stats", image_stats=False)
    return manifest


def _ground_truth(out: Path, root: Path, manifest: Any, timing: dict[str, float], echo: Any) -> dict[str, Any]:
    """[4/6] The ground-truth bundle in ``out/gt`` (registered unless this protocol's already is); returns its
    protocol record."""
    import time

    from .submission import build_gt, register_gt

    t1 = time.perf_counter()
    protocol = build_gt(root, manifest, out / "gt", register=False)
    kept = register_gt(str(protocol["protocol_id"]), out / "gt", replace=False)  # never re-point silently
    if kept is not None:
        echo(f"      this protocol's ground truth was already registered on this machine, at {kept}: `score` without "
             f"--gt keeps finding that copy (the same protocol id, so the same bundle); this run's copy is "
             f"{out / 'gt'} (the registry is $SPVTP_HOME/gt_registry.json, shared by every user of $SPVTP_HOME)")
    timing["gt_s"] = time.perf_counter() - t1
    echo(f"[4/6] ground truth: {protocol['n_samples']} validation samples, protocol {protocol['protocol_id'][:16]}")
    return protocol


def _baseline_rows(out: Path, root: Path, manifest: Any, variant: str, baselines: tuple[str, ...],
                   timing: dict[str, float], echo: Any) -> dict[str, dict[str, Any]]:
    """[5/6] Each baseline's predictions under ``variant``'s prompts, scored: its overall summary, by name."""
    import time

    from .errors import DataError
    from .harness.registry import load_predictor, model_name
    from .harness.runner import RunSpec, open_validation, run_predictor
    from .scoring import score

    spec = RunSpec(data_root=str(root), manifest=manifest, variant=variant, cache_dir=str(out / "cache"))
    prepared = open_validation(spec)
    summaries: dict[str, dict[str, Any]] = {}
    t2 = time.perf_counter()
    for name in baselines:
        if name not in PREDICTORS:
            raise DataError(f"unknown baseline {name!r}", fix=f"use {', '.join(PREDICTORS)}")
        p = load_predictor(name)
        echo(f"[5/6] predict {name}")
        path = run_predictor(p, spec, out / "predictions" / f"{name}.parquet", model_name(p, name), prepared=prepared)
        summaries[name] = score([path], gt_dir=out / "gt", out=out / "eval" / name)["all"]
    timing["baselines_s"] = time.perf_counter() - t2
    return summaries


def _leaderboard(out: Path, variant: str, summaries: dict[str, dict[str, Any]], spot: dict[str, dict[str, Any]],
                 echo: Any) -> None:
    """[6/6] The leaderboard of the baselines and the reference models' rows."""
    from .reporting.text import leaderboard_table

    echo(f"[6/6] leaderboard (validation, correct prompt; the baselines with {variant}'s prompts, each reference "
         "model's row names its prompt variant)" if spot else f"[6/6] leaderboard (validation, correct prompt, {variant})")
    echo(leaderboard_table({**summaries, **spot}))
    if any(name.startswith("SPOT") for name in spot):
        echo(f"note: {ENCODER_NOTE}")
    echo(f"outputs in {out}/ (eval/<baseline>/all/summary.json, stats/, gt/)")
