"""The main job on the embedded default: synthetic EgoSPT end to end, with a leaderboard at the end."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import click

from .harness.registry import PREDICTORS

DEMO_BASELINES = ("zero-motion", "constant-velocity", "mean-chunk", "nearest-neighbour", "prompt-retrieval")


def _reusable(root: Path, scale: str, seed: int, width: int | None = None, height: int | None = None) -> bool:
    from .synth.generator import GENERATOR_VERSION

    try:
        meta = json.loads((root / "synth_truth.json").read_text())
    except (OSError, ValueError):
        return False
    return (meta.get("scale") == scale and meta.get("seed") == seed
            and meta.get("generator_version") == GENERATOR_VERSION
            and (width is None or meta.get("width") == width) and (height is None or meta.get("height") == height))


def run_demo(out: str | Path = "spvtp_demo", scale: str = "small", seed: int = 0, variant: str = "vision_bbox_and_bbox",
             baselines: tuple[str, ...] = DEMO_BASELINES, echo: Any = click.echo,
             reference_dir: str | Path | None = None, width: int | None = None, height: int | None = None,
             timing: dict[str, float] | None = None) -> dict[str, dict[str, Any]]:
    """Synthesise (or reuse) a dataset, check it, freeze its split, build the ground truth, run the simple
    baselines under the correct prompt, score them and return their overall summaries.

    ``width``/``height`` override the scale's video resolution (``synth --width``); ``timing``, if given, receives
    the wall-clock seconds of each stage."""
    import time

    timing = {} if timing is None else timing
    t0 = time.perf_counter()
    from .data.check import check_data_root
    from .data.stats import compute_stats
    from .errors import DataError
    from .harness.registry import load_predictor, model_name
    from .harness.runner import RunSpec, open_validation, run_predictor
    from .protocol import write_manifest
    from .reporting.text import leaderboard_table
    from .scoring import score
    from .submission import build_gt, register_gt
    from .synth import generate, synthetic_manifest

    out = Path(out)
    root = out / f"egospt-{scale}"
    if _reusable(root, scale, seed, width, height):
        echo(f"[1/6] reusing synthetic EgoSPT ({scale}, seed {seed}) at {root}")
        try:  # how long the reused data took to make, for the record
            timing["synth_s"] = float(json.loads((out / "synth_timing.json").read_text())["synth_s"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
    else:
        from tqdm import tqdm

        from .synth import plan_episodes

        echo(f"[1/6] synthesising EgoSPT ({scale}, seed {seed}) into {root}")
        with tqdm(total=len(plan_episodes(scale, seed)), desc="synth", unit="ep") as bar:
            generate(root, scale=scale, seed=seed, force=True, progress=lambda i, n: bar.update(1),
                     workers=os.cpu_count() or 1, width=width, height=height)
        timing["synth_s"] = time.perf_counter() - t0
        from .io import atomic_write_json

        atomic_write_json(out / "synth_timing.json", {"synth_s": round(timing["synth_s"], 1), "workers": os.cpu_count()})
    report = check_data_root(root)
    if not report.ok:
        raise DataError(f"synthetic data failed its checks: {report.problems[0].line()}", where=str(root))
    echo(f"[2/6] check: {report.n_usable}/{report.n_found} episodes clean")
    manifest = synthetic_manifest(scale, data_seed=seed)
    frozen = Path(__file__).resolve().parents[1] / "protocols" / f"synthetic-{scale}" / "split_manifest.json"
    if seed == 0 and frozen.is_file():
        from .protocol import load_manifest

        if load_manifest(frozen).content != manifest.content:
            raise DataError("split differs from the frozen protocol manifest", where=str(frozen),
                            fix="regenerate protocols/ (see CONTRIBUTING.md)")
    write_manifest(manifest, out / "split_manifest.json")
    n = manifest.content["n_episodes"]
    echo(f"[3/6] split: {n['train']} train / {n['val']} val episodes, manifest sha256 {manifest.sha256[:16]}")
    compute_stats(root, manifest, out / "stats", image_stats=False)
    t1 = time.perf_counter()
    protocol = build_gt(root, manifest, out / "gt", register=False)
    kept = register_gt(str(protocol["protocol_id"]), out / "gt", replace=False)  # never re-point silently
    if kept is not None:
        echo(f"      this protocol's ground truth was already registered on this machine, at {kept}: `score` without "
             f"--gt keeps finding that copy (the same protocol id, so the same bundle); this run's copy is "
             f"{out / 'gt'} (the registry is $SPVTP_HOME/gt_registry.json, shared by every user of $SPVTP_HOME)")
    timing["gt_s"] = time.perf_counter() - t1
    echo(f"[4/6] ground truth: {protocol['n_samples']} validation samples, protocol {protocol['protocol_id'][:16]}")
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
    echo("[6/6] leaderboard (validation, correct prompt, " + variant + ")")
    echo(leaderboard_table(summaries))
    echo(f"outputs in {out}/ (eval/<baseline>/all/summary.json, stats/, gt/)")
    if reference_dir is not None:
        from .io import atomic_write_json

        for name, s in summaries.items():
            atomic_write_json(Path(reference_dir) / f"{name}.json", s)
        echo(f"wrote reference summaries to {reference_dir}")
    return summaries
