"""Closed-loop figures: success by scene for each run, and the executed paths against the demonstration's.

``plot_rollouts(runs, out)`` draws ``rollouts.png``/``.pdf`` from closed-loop output folders: on the left the
success rate of each run overall and per scene (mean over seeds; the bars' whiskers the seeds' standard
deviation where there are several); on the right one episode seen from above (x, z on the table, meters): the
demonstration's camera path (from the data root, when given), each run's executed camera path at its first seed, the
task's fork at its start and the target receptacle's rim.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..closed_loop.run import SUMMARY, read_rollouts
from ..errors import ConfigError
from .figures import close, new_figure, save_figure


def _load(run: str | Path) -> tuple[str, dict[str, Any], list[dict[str, Any]]]:
    folder = Path(run).expanduser()
    if not (folder / SUMMARY).is_file():
        raise ConfigError(f"{folder} holds no closed-loop {SUMMARY}", where=str(folder),
                          fix="pass the --out folder of a finished spvtp-bench closed-loop run")
    doc = json.loads((folder / SUMMARY).read_text())
    return str(doc.get("model") or folder.name), doc, read_rollouts(folder)


def plot_rollouts(runs: Sequence[str | Path], out: str | Path, episode: str | None = None,
                  data_root: str | Path | None = None) -> list[Path]:
    """Write OUT/rollouts.png and .pdf; see the module docstring.

    Raises:
        ConfigError: a folder is not a finished run, a run is given twice, or ``episode`` is in none (runs of one
            model are labelled by their folders).
    """
    folders = [Path(r).expanduser().resolve() for r in runs]
    if len(set(folders)) != len(folders):
        twice = sorted({str(f) for f in folders if folders.count(f) > 1})
        raise ConfigError(f"the same run is given twice ({', '.join(twice)})", fix="name each run folder once")
    loaded = [_load(r) for r in runs]
    names = [n for n, _, _ in loaded]
    loaded = [(f"{n} ({f.parent.name}/{f.name})" if names.count(n) > 1 else n, doc, rows)
              for (n, doc, rows), f in zip(loaded, folders)]  # one model's runs told apart by their folders
    episodes = [r["episode"] for _, _, rows in loaded for r in rows]
    key = episode or episodes[0]
    if key not in episodes:
        raise ConfigError(f"episode {key} is in none of the runs", fix=f"pass one of them, e.g. {episodes[0]}")
    fig = new_figure(12.0, 4.6)
    left, right = fig.subplots(1, 2, width_ratios=[1.3, 1.0])
    _success_bars(left, loaded)
    _paths(right, loaded, key, data_root)
    try:
        return save_figure(fig, out, "rollouts")
    finally:
        close(fig)


def _success_bars(ax: Any, loaded: list[tuple[str, dict[str, Any], list[dict[str, Any]]]]) -> None:
    scopes = ["all", *sorted({s for _, doc, _ in loaded for s in doc["summary"]["scenes"]})]
    width = 0.8 / len(loaded)
    for k, (name, doc, _) in enumerate(loaded):
        blocks = [doc["summary"]["all"] if s == "all" else doc["summary"]["scenes"].get(s) for s in scopes]
        mean = [100 * b["rates"]["success"] if b else np.nan for b in blocks]
        std = [100 * (b["rates_std"]["success"] or 0.0) if b else 0.0 for b in blocks]
        x = np.arange(len(scopes)) + (k - (len(loaded) - 1) / 2) * width
        ax.bar(x, mean, width, yerr=std if any(std) else None, capsize=2, label=name)
    ax.set_xticks(np.arange(len(scopes)), scopes)
    ax.set_ylim(0, 105)
    ax.set_ylabel("closed-loop success (%)")
    ax.set_title("success by scene")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2)


def _paths(ax: Any, loaded: list[tuple[str, dict[str, Any], list[dict[str, Any]]]], key: str,
           data_root: str | Path | None) -> None:
    from ..closed_loop.twin import SyntheticTwin
    from ..synth.scene import RECEPTACLE_DIMS, parse_task

    if data_root is not None:
        twin = SyntheticTwin(data_root)
        sim = twin.simulate(key)
        demo = sim["pose_interp"][::3, :3, 3]
        ax.plot(demo[:, 0], demo[:, 2], color="black", lw=2, label="demonstration")
        layout = sim["layout"]
        obj, tgt = parse_task(key.split("/")[1])
        f, r = layout.objects[obj], layout.objects[tgt]
        ax.plot([f.x], [f.z], marker="x", color="black", ms=8, ls="none", label=f"{obj} (start)")
        ax.add_patch(_circle(r.x, r.z, RECEPTACLE_DIMS[r.kind][0]))
        ax.annotate(tgt, (r.x, r.z), fontsize=7, ha="center")
    for name, _, rows in loaded:
        row = next((r for r in rows if r["episode"] == key), None)
        if row is None:
            continue
        xyz = np.asarray(row["executed_xyz_m"]).reshape(-1, 3)
        outcome = "success" if row["success"] else row["failure"]
        ax.plot(xyz[:, 0], xyz[:, 2], lw=1.2, label=f"{name} (seed {row['seed']}: {outcome})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("camera x (m)")
    ax.set_ylabel("camera z (m)")
    ax.set_title(f"camera paths from above: {key}", fontsize=8)
    ax.legend(fontsize=6, loc="best")


def _circle(x: float, z: float, r: float) -> Any:
    from matplotlib.patches import Circle

    return Circle((x, z), r, fill=False, ls="--", color="tab:green")


def plot_agreement(folder: str | Path, out: str | Path) -> list[Path]:
    """OUT/closed-loop-agreement.png/.pdf from a ``closed-loop reference`` folder: each open-loop metric (x) against
    closed-loop success (y), one point per model with the correct prompt, 95% episode-bootstrap intervals as bars,
    Spearman's rho in each panel's title."""
    import pandas as pd

    from ..closed_loop.agreement import OPEN_LOOP_METRICS, model_intervals, model_record

    folder = Path(folder).expanduser()
    if not (folder / "agreement.json").is_file():
        raise ConfigError(f"{folder} holds no agreement.json", where=str(folder),
                          fix="pass a reference_results/synthetic-<scale>/closed-loop folder")
    ag = json.loads((folder / "agreement.json").read_text())["success"]
    listed = json.loads((folder / "models.json").read_text())["models"]
    recs = []
    for e in listed:
        if not e["finished"] or e["condition"] != "correct":
            continue
        rows = [r for s in e["finished_seeds"] for r in read_rollouts(folder / "models" / e["model"] / f"seed{s}")]
        ps = pd.read_parquet(folder / "open-loop" / e["model"] / "per_sample.parquet")
        recs.append(model_record(e["model"], ps, rows))
    by = {r["metric"]: r for r in ag.get("metrics", [])}
    fig = new_figure(14.0, 4.2)
    axes = fig.subplots(1, len(OPEN_LOOP_METRICS), sharey=True)
    for ax, (column, label, _) in zip(axes, OPEN_LOOP_METRICS):
        for rec in recs:
            iv = model_intervals(rec)
            x, y = rec.open_metric(column), 100 * rec.success_rate
            ax.errorbar([x], [y], xerr=[[x - iv[column][0]], [iv[column][1] - x]],
                        yerr=[[y - 100 * iv["success"][0]], [100 * iv["success"][1] - y]], fmt="o", ms=4,
                        capsize=2, label=rec.name)
        rho = by.get(column, {}).get("spearman", {}).get("point")
        ax.set_title(f"{label}: Spearman {rho:.2f}" if rho is not None else label, fontsize=9)
        ax.set_xlabel(f"open-loop {label}")
    axes[0].set_ylabel("closed-loop success (%)")
    axes[-1].legend(fontsize=6, loc="center left", bbox_to_anchor=(1.02, 0.5))
    try:
        return save_figure(fig, out, "closed-loop-agreement")
    finally:
        close(fig)
