"""The baselines' reference results: regenerate ``reference_results/synthetic-<scale>/`` from the code (the demo's
pipeline, then prompt-retrieval under every prompt condition) and render the README passages that quote them.

A scale's folder holds ``<baseline>.json`` (the baseline's ``all/summary.json``), ``stats.json`` (the dataset's
``stats/summary.json``), ``timing.json`` (how long each stage took on the machine that ran it, for the record) and
``interventions/prompt-retrieval.json`` (prompt-retrieval under the correct prompt and every intervention).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from .. import wording
from ..errors import ConfigError, SpvtpError
from ..io import atomic_write_json
from ..paths import PROTOCOLS_ROOT, README, REFERENCE_ROOT
from ..reporting.paper.results import BASELINE_LABELS as TABLE_LABELS
from ..reporting.paper.results import INTERVENTION_MODEL, closed_loop_rates, closed_loop_text

__all__ = [
    "INTERVENTION_MODEL", "PROTOCOLS_ROOT", "README", "REFERENCE_ROOT", "TABLE_COLUMNS", "TABLE_LABELS",
    "freeze_manifest", "intervention_changes", "intervention_sentence", "reference_table", "regenerate", "scale_dir",
    "stats_sentence",
]

#: the README reference table's columns: (metric key, header), from the shared wording
TABLE_COLUMNS = [(c.key, c.header) for c in wording.metric_columns(
    ("pos_l2_cm", "fde_cm", "rot_geo_deg", "grip_l1_mm", "s10_pct", "g_end_pct", "combined10_pct"))]


def scale_dir(scale: str, reference_root: str | Path = REFERENCE_ROOT) -> Path:
    return Path(reference_root) / f"synthetic-{scale}"


def freeze_manifest(scale: str, protocols_root: str | Path = PROTOCOLS_ROOT) -> Path:
    """Write ``protocols/synthetic-<scale>/split_manifest.json`` from the episode plan (seed 0, split seed 42); a
    frozen file with the same split (its ``sha256``) is left as it is, ``created_with`` naming the version that
    froze it."""
    from ..protocol import load_manifest, write_manifest
    from ..synth import synthetic_manifest

    path = Path(protocols_root) / f"synthetic-{scale}" / "split_manifest.json"
    manifest = synthetic_manifest(scale)
    try:
        if load_manifest(path).sha256 == manifest.sha256:
            return path
    except (OSError, SpvtpError, ValueError):
        pass  # missing or not a valid manifest: written anew
    write_manifest(manifest, path)
    return path


def regenerate(scale: str, work: str | Path, reference_root: str | Path = REFERENCE_ROOT, seed: int = 0,
               width: int | None = None, height: int | None = None, echo: Any = print,
               protocols_root: str | Path | None = PROTOCOLS_ROOT, frames: str = "rendered") -> Path:
    """Freeze the scale's split manifest, run the demo's pipeline and write its reference folder; returns it.

    ``protocols_root=None`` leaves the frozen manifests alone (the demo then checks the split against them).
    ``frames="blank"`` synthesises gray videos: the baselines read no frame, so every file written is the same.
    """
    from ..demo import run_demo
    from ..harness.prompts import CONDITIONS
    from ..harness.registry import load_predictor, model_name
    from ..harness.runner import RunSpec, open_validation, run_predictor
    from ..protocol import load_manifest
    from ..scoring import score

    work = Path(work).expanduser()
    dest = scale_dir(scale, reference_root)
    if protocols_root is not None and seed == 0:
        echo(f"froze {freeze_manifest(scale, protocols_root)}")
    t0 = time.perf_counter()
    timing: dict[str, float] = {}
    run_demo(out=work, scale=scale, seed=seed, echo=echo, reference_dir=dest, width=width, height=height,
             timing=timing, frames=frames)
    stats = json.loads((work / "stats" / "summary.json").read_text())
    stats["data_root"] = f"<synthetic {scale}, seed {seed}>"  # the scratch path would make the file machine-specific
    atomic_write_json(dest / "stats.json", stats)
    t1 = time.perf_counter()
    manifest = load_manifest(work / "split_manifest.json")
    predictor = load_predictor(INTERVENTION_MODEL)
    name = model_name(predictor, INTERVENTION_MODEL)
    spec = RunSpec(data_root=str(work / f"egospt-{scale}"), manifest=manifest, variant="vision_bbox_and_bbox",
                   cache_dir=str(work / "cache"))
    prepared = open_validation(spec)
    paths = []
    for condition in CONDITIONS:
        cspec = RunSpec(data_root=spec.data_root, manifest=manifest, variant=spec.variant, condition=condition,
                        cache_dir=spec.cache_dir)
        paths.append(run_predictor(predictor, cspec, work / "interventions" / f"{condition}.parquet", name,
                                   progress=False, prepared=prepared))
    summary = score(paths, gt_dir=work / "gt", out=work / "interventions-eval")["all"]
    atomic_write_json(dest / "interventions" / f"{INTERVENTION_MODEL}.json", summary)
    timing["interventions_s"] = time.perf_counter() - t1
    timing["total_s"] = time.perf_counter() - t0
    atomic_write_json(dest / "timing.json", {"scale": scale, "width": width, "height": height, "frames": frames,
                                             **{k: round(v, 1) for k, v in sorted(timing.items())},
                                             "note": "wall-clock seconds on the machine that regenerated this "
                                                     "folder; for the record, not compared by any test"})
    echo(f"wrote {dest}")
    return dest


def _load(folder: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for name in TABLE_LABELS:
        p = folder / f"{name}.json"
        if p.is_file():
            out[name] = json.loads(p.read_text())
    return out


def reference_table(folder: Path) -> str:
    """The README's baseline table of one scale, best FDE first; with the closed-loop success of each baseline
    where the scale has a closed-loop reference (of the very runs scored: ``results.closed_loop_text``)."""
    summaries = _load(folder)
    if not summaries:
        raise ConfigError(f"no reference summaries in {folder}", where=str(folder),
                          fix="run `spvtp-bench reference --scale ...` first")
    loop = closed_loop_rates(folder)
    extra = " closed-loop success % (seeds) |" if loop else ""
    lines = ["| model | " + " | ".join(label for _, label in TABLE_COLUMNS) + " |" + extra,
             "|---|" + "---|" * (len(TABLE_COLUMNS) + bool(loop))]
    for name in sorted(summaries, key=lambda n: summaries[n]["metrics"]["fde_cm"]):
        m = summaries[name]["metrics"]
        cells = [f"{m[k]:.{wording.UNIFORM_DECIMALS}f}" for k, _ in TABLE_COLUMNS]
        if loop:
            cells.append(closed_loop_text(loop, name, summaries[name]))
        lines.append(f"| {TABLE_LABELS[name]} | " + " | ".join(cells) + " |")
    any_summary = next(iter(summaries.values()))
    n = any_summary["metrics"]["n_samples"]
    head = (f"{n:,} validation samples, protocol `{any_summary['protocol_id'][:12]}`, correct prompt, "
            f"`vision_bbox_and_bbox`, seed 0:")
    return head + "\n\n" + "\n".join(lines)


def _pct(fde: dict[str, float], c: str) -> str:
    return f"{100 * (fde[c] / fde['correct'] - 1):+.0f}%"


def intervention_sentence(folder: Path) -> str:
    """The README's sentence on prompt-retrieval's FDE change under each intervention."""
    return intervention_changes(json.loads((folder / "interventions" / f"{INTERVENTION_MODEL}.json").read_text()))


def intervention_changes(summary: dict[str, Any]) -> str:
    """One model's FDE under the correct prompt and its change under every intervention, from an
    ``all/summary.json`` holding every condition."""
    fde = {c: v["metrics"]["fde_cm"] for c, v in summary["per_condition"].items()}
    jit = "/".join(_pct(fde, f"jitter-{f}") for f in ("0.02", "0.05", "0.10", "0.20"))
    scl = "/".join(_pct(fde, f"scale-{f}") for f in ("0.8", "0.9", "1.1", "1.2"))
    return (f"FDE {fde['correct']:.2f} cm with the correct prompt; {_pct(fde, 'shuffle-object')} with a shuffled "
            f"object, {_pct(fde, 'shuffle-target')} with a shuffled target, {_pct(fde, 'swap')} with object and "
            f"target swapped, {jit} under 2/5/10/20% jitter, {scl} under 0.8/0.9/1.1/1.2 scaling, "
            f"{_pct(fde, 'missing-object')} without the object and {_pct(fde, 'missing-target')} without the "
            f"target.")


def stats_sentence(folder: Path) -> str:
    """The README's sentence comparing a synthetic scale's statistics with the paper's."""
    s = json.loads((folder / "stats.json").read_text())
    e, n = s["episodes"], s["samples"]
    return (f"{e['train']:,} train / {e['val']:,} validation episodes (paper 2,584 / 257), {n['train']:,} / "
            f"{n['val']:,} samples (paper 102,832 / 10,024); mean relative translation "
            f"{s['mean_relative_translation_cm']:.1f} cm (paper 21.59), mean final displacement "
            f"{s['mean_final_displacement_cm']:.1f} cm (35.29), mean gripper width {s['mean_gripper_width_mm']:.1f} mm "
            f"(30.3), {s['mean_strided_length']:.1f} strided steps (59.7) and {s['mean_samples_per_episode']:.1f} "
            f"samples (39.7) per episode, scene total variation between the splits {s['scene_tv_episodes']:.4f} over "
            f"episodes (0.0015).")
