"""A closed-loop run's files: ``rollouts.parquet`` and ``summary.json``, written atomically, resumable.

``OUT/`` holds, once finished, ``rollouts.parquet`` (one row per episode and seed, in manifest then seed order,
with the executed trajectory), ``summary.json`` (the rates of ``rollout.summarize`` with the run's identity) and,
with ``video``, ``videos/<scene>__<task>__<episode>-s<seed>.mp4``. While it runs, ``OUT/.parts/`` keeps the run's
identity and one JSON record per finished rollout: a rerun of the same run (same predictor and options, data,
variant, condition, rules and settings) takes them and does only the rest; another run there is refused unless
``overwrite``. The parts go once both files are written; a rerun of a finished run writes nothing.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import OutputError
from ..harness.api import ensure_setup
from ..harness.prompts import RENDERING
from ..io import atomic_path, atomic_write_json, atomic_write_text, dumps_pretty
from . import world as rules
from .rollout import EpisodeSetting, RolloutSpec, open_setting, rollout_episode, summarize

ROLLOUTS, SUMMARY, PARTS, VIDEOS = "rollouts.parquet", "summary.json", ".parts", "videos"
FORMAT, VERSION = "spvtp-closed-loop", 1
#: the world's rules, recorded in every run: a run under other rules is another run
RULES = {name: getattr(rules, name) for name in ("GRASP_RADIUS_M", "CLOSE_TRAVEL_M", "OPEN_TRAVEL_M", "WIDTH_WINDOW",
                                                  "CONFIRM_STEPS", "PLACED_CLEARANCE_M")}


def run_identity(spec: RolloutSpec, setting: EpisodeSetting, model: str, video: bool) -> dict[str, Any]:
    """What makes two runs the same run (the parts of one can finish the other)."""
    return {
        "format": FORMAT, "version": VERSION, "model": model, "predictor_options": spec.predictor_options,
        "protocol_id": setting.protocol_id, "variant": spec.variant, "condition": spec.condition,
        "seeds": list(spec.seeds), "config": asdict(spec.config), "replan_every": spec.replan_every,
        "time_limit_factor": spec.time_limit_factor, "max_steps": spec.max_steps,
        "start_offset_m": spec.start_offset_m, "limit": spec.limit, "rules": RULES, "rendering": RENDERING,
        "generator": {"scale": setting.twin.scale_name, "seed": setting.twin.seed, "version": setting.twin.version},
        "video": video,
    }


def _comparable(identity: dict[str, Any]) -> str:
    return json.dumps(identity, sort_keys=True, default=str)


def _part_name(seed: int, ep_i: int) -> str:
    return f"s{seed}-e{ep_i:05d}.json"


def run_closed_loop(predictor: Any, spec: RolloutSpec, out: str | Path, model: str, video: bool = False,
                    overwrite: bool = False, progress: Callable[[int, int], None] | None = None) -> Path:
    """Roll out every validation episode (the first ``spec.limit``) at every seed; write OUT's files.

    Returns:
        OUT.

    Raises:
        OutputError: OUT holds another run (its parts or finished files) and ``overwrite`` is False.
    """
    from dataclasses import replace

    from ..harness.runner import RunSpec, make_context

    out = Path(out).expanduser()
    spec = spec.check()
    setting = open_setting(spec)
    identity = run_identity(spec, setting, model, video)
    if _finished(out, identity, overwrite):
        return out
    parts = out / PARTS
    _open_parts(parts, identity, overwrite)
    n_eps = len(setting.ds.episodes) if spec.limit is None else min(spec.limit, len(setting.ds.episodes))
    jobs = [(seed, ep_i) for seed in spec.seeds for ep_i in range(n_eps)]
    todo = [(s, e) for s, e in jobs if not (parts / _part_name(s, e)).is_file()]
    if todo:
        ctx = make_context(RunSpec(data_root=spec.data_root, manifest=spec.manifest, variant=spec.variant,
                                   condition=spec.condition, seed=todo[0][0], cache_dir=spec.cache_dir,
                                   config=spec.config), setting.ds, setting.protocol_id)
    for n, (seed, ep_i) in enumerate(jobs):
        f = parts / _part_name(seed, ep_i)
        if (seed, ep_i) in todo:
            ensure_setup(predictor, replace(ctx, seed=seed))
            writer = _video_writer(out, setting, ep_i, seed) if video else None
            try:
                row = rollout_episode(predictor, setting, ep_i, seed,
                                      on_frame=writer.frame if writer is not None else None)
            except BaseException:
                if writer is not None:
                    writer.abandon()
                raise
            if writer is not None:
                writer.close()
            atomic_write_text(f, json.dumps(row, sort_keys=True, allow_nan=True))
        if progress is not None:
            progress(n + 1, len(jobs))
    rows = [json.loads((parts / _part_name(s, e)).read_text()) for s, e in jobs]
    _write_rollouts(out / ROLLOUTS, rows, identity)
    atomic_write_text(out / SUMMARY, dumps_pretty({**identity, "tool_version": __version__,
                                                   "summary": summarize(rows)}))
    shutil.rmtree(parts, ignore_errors=True)
    return out


def _finished(out: Path, identity: dict[str, Any], overwrite: bool) -> bool:
    """OUT already holds this run's finished files (nothing to do); another run's are refused or removed."""
    summary = out / SUMMARY
    if not summary.is_file():
        return False
    try:
        doc = json.loads(summary.read_text())
        same = _comparable({k: doc.get(k) for k in identity}) == _comparable(identity)
    except (OSError, ValueError):
        same = False
    if same and (out / ROLLOUTS).is_file() and not overwrite:
        return True
    if not overwrite:
        raise OutputError(f"{out} holds another closed-loop run (its {SUMMARY} names other settings)", where=str(out),
                          fix="choose another --out, or pass --overwrite to replace it")
    for name in (ROLLOUTS, SUMMARY):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / VIDEOS, ignore_errors=True)
    return False


def _open_parts(parts: Path, identity: dict[str, Any], overwrite: bool) -> None:
    """OUT/.parts/ for this run: new, or a previous try of the same run (resumed), or (``overwrite``) replaced."""
    run = parts / "run.json"
    if run.is_file():
        try:
            same = _comparable(json.loads(run.read_text())) == _comparable(identity)
        except (OSError, ValueError):
            same = False
        if same:
            return
        if not overwrite:
            raise OutputError(f"{parts} holds the unfinished parts of another closed-loop run", where=str(parts),
                              fix="rerun that run to finish it, choose another --out, or pass --overwrite")
        shutil.rmtree(parts)
    elif parts.parent.is_dir() and any(p.name not in (PARTS,) for p in parts.parent.iterdir()) and not overwrite:
        raise OutputError(f"{parts.parent} is not empty and holds no closed-loop run", where=str(parts.parent),
                          fix="choose a new or empty --out, or pass --overwrite")
    parts.mkdir(parents=True, exist_ok=True)
    atomic_write_json(run, identity)


def _write_rollouts(path: Path, rows: list[dict[str, Any]], identity: dict[str, Any]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows)
    meta = {b"spvtp.closed_loop": json.dumps(identity, sort_keys=True).encode(),
            b"spvtp.tool_version": __version__.encode()}
    table = table.replace_schema_metadata(meta)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_rollouts(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a ``rollouts.parquet`` (or of the one in a run folder)."""
    import pyarrow.parquet as pq

    p = Path(path).expanduser()
    if p.is_dir():
        p = p / ROLLOUTS
    if not p.is_file():
        raise OutputError(f"no {ROLLOUTS} at {p}", where=str(p), fix="pass a closed-loop output folder")
    try:
        return pq.read_table(p).to_pylist()
    except Exception as exc:  # pyarrow's errors for a file that is not parquet
        raise OutputError(f"{p} is not a rollouts file ({type(exc).__name__})", where=str(p),
                          fix="pass the rollouts.parquet a closed-loop run wrote") from None


def _video_writer(out: Path, setting: EpisodeSetting, ep_i: int, seed: int) -> Any:
    from .video import RolloutVideo

    ep = setting.ds.episodes[ep_i]
    name = f"{ep.key.scene}__{ep.key.task}__{ep.key.episode}-s{seed}.mp4"
    return RolloutVideo(out / VIDEOS / name, setting.renderer.cam, setting.spec.replan_every)
