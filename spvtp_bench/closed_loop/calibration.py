"""The twin's rules measured on the demonstrations themselves, before any model is judged by them.

- ``replay``: each validation episode's recorded poses and gripper widths stepped through the world, as
  recorded (no predictor). The rules must let at least :data:`REPLAY_MIN_SUCCESS` of them succeed; the episodes
  that fail are listed with their recording defect (``release_lost`` never opens: its sensor froze closed).
- ``replay-physical``: the same with the generator's physical gripper widths (the sensor's errors removed).
- ``demonstration-future``: the replay through a predictor (``DemonstrationFuture``) in the rollout loop.
- ``zero-motion``: the zero-motion baseline; it must succeed in none.
- ``expert`` and ``expert-perturbed``: the scripted expert (an oracle that reads the synthetic truth), from the
  demonstration's hand-over pose and from one moved by :data:`PERTURBATION_M`; near 100%.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import OutputError
from ..io import atomic_write_text, dumps_pretty
from .rollout import RolloutSpec, open_setting
from .run import RULES, SUMMARY, run_closed_loop

#: the share of validation episodes whose recorded actions must succeed
REPLAY_MIN_SUCCESS = 0.95
#: the scripted expert must succeed in at least this share, also from a perturbed start
EXPERT_MIN_SUCCESS = 0.95
#: how far (m) the perturbed expert's hand-over pose is moved
PERTURBATION_M = 0.05
CALIBRATION = "calibration.json"


def replay_episode(setting: Any, ep_i: int, physical: bool = False) -> dict[str, Any]:
    """Step the world through episode ``ep_i``'s recorded poses and widths (the generator's physical widths with
    ``physical``); its outcome."""
    ep = setting.ds.episodes[ep_i]
    world, sim = setting.twin.world(ep)
    widths = ep.strided_gripper_m
    if physical:
        widths = sim["g"][sim["valid_indices"]][:: ep.stride]
    for T, g in zip(ep.strided_poses, widths):
        world.step(T, float(g))
        if world.placed is not None:
            break
    placed = world.placed
    success = placed is not None and placed.fork == world.object_id and placed.onto == world.target_id
    truth = setting.twin.truth[str(ep.key)]
    return {"episode": str(ep.key), "success": bool(success), "defect": truth.get("defect"),
            "hesitations": truth.get("hesitations", []), "events": [vars(e) for e in world.events]}


def calibrate(spec: RolloutSpec, out: str | Path, overwrite: bool = False, progress: bool = True) -> dict[str, Any]:
    """Run every check of the module docstring into OUT (one run folder per rollout check) and write
    OUT/calibration.json; returns its content."""
    from ..harness.registry import load_predictor
    from .expert import DemonstrationFuture, ScriptedExpert

    out = Path(out).expanduser()
    if out.is_file():
        raise OutputError(f"{out} is a file", where=str(out), fix="pass a folder for --out")
    setting = open_setting(spec)
    n_eps = len(setting.ds.episodes) if spec.limit is None else min(spec.limit, len(setting.ds.episodes))
    checks: list[dict[str, Any]] = []
    for name, physical in (("replay", False), ("replay-physical", True)):
        rows = [replay_episode(setting, i, physical) for i in range(n_eps)]
        ok = sum(r["success"] for r in rows) / len(rows)
        want = REPLAY_MIN_SUCCESS
        checks.append({"check": name, "success": ok, "n": len(rows), "expect": f">= {100 * want:.0f}%",
                       "passes": ok >= want,
                       "failures": [{k: r[k] for k in ("episode", "defect", "hesitations", "events")}
                                    for r in rows if not r["success"]]})
    runs = (("demonstration-future", DemonstrationFuture(), 0.0, f">= {100 * REPLAY_MIN_SUCCESS:.0f}%",
             lambda s: s >= REPLAY_MIN_SUCCESS),
            ("zero-motion", load_predictor("zero-motion", {}), 0.0, "0%", lambda s: s == 0.0),
            ("expert", ScriptedExpert(), 0.0, f">= {100 * EXPERT_MIN_SUCCESS:.0f}%",
             lambda s: s >= EXPERT_MIN_SUCCESS),
            ("expert-perturbed", ScriptedExpert(), PERTURBATION_M, f">= {100 * EXPERT_MIN_SUCCESS:.0f}%",
             lambda s: s >= EXPERT_MIN_SUCCESS))
    from dataclasses import replace

    for name, predictor, offset, expect, passes in runs:
        folder = out / name
        run_closed_loop(predictor, replace(spec, start_offset_m=offset), folder, name, overwrite=overwrite)
        doc = json.loads((folder / SUMMARY).read_text())
        rates = doc["summary"]["all"]["rates"]
        n = doc["summary"]["all"]["n_episodes"] * len(doc["summary"]["all"]["seeds"])
        checks.append({"check": name, "success": rates["success"], "n": n, "expect": expect,
                       "passes": bool(passes(rates["success"])), "rates": rates, "folder": name,
                       **({"start_offset_m": offset} if offset else {})})
    doc = {"format": "spvtp-closed-loop-calibration", "tool_version": __version__,
           "protocol_id": setting.protocol_id, "data": {"scale": setting.twin.scale_name, "seed": setting.twin.seed},
           "seeds": list(spec.seeds), "rules": RULES, "replan_every": spec.replan_every,
           "time_limit_factor": spec.time_limit_factor, "checks": checks,
           "passes": all(c["passes"] for c in checks)}
    atomic_write_text(out / CALIBRATION, dumps_pretty(doc))
    return doc
