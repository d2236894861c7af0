"""Closed-loop benchmark: what one rollout step costs, the world against the model.

Usage: python benchmarks/bench_closed_loop.py [--data-root R --manifest M] [--spot CHECKPOINT] [--replan-every 8]

Without ``--data-root`` it writes the tiny synthetic scale at 256x144 (the small scale's frame size) to a
temporary folder. On one thread (torch and BLAS limited to 1), over every validation episode:

- zero-motion: the world's own cost (rendering the frames the policy sees, building its batch, stepping the
  rules), as rollout steps per second and policy steps (predict calls) per second, and the share of the time
  spent rendering;
- the same with every step rendered (what a twin that drew each frame would cost), measured in the same run;
- SPOT (``--spot``, a ``spvtp-bench spot train`` run folder, e.g. the ``cpu`` preset's): the same figures with a
  model in the loop.

Goal: zero-motion >= 50 policy steps/s at 256x144 on one core.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any


def timed_rollouts(predictor: Any, setting: Any, render_every_step: bool) -> dict[str, float]:
    from spvtp_bench.closed_loop.rollout import rollout_episode

    renderer = setting.renderer
    spent = {"render": 0.0, "n_render": 0}
    plain = renderer.render

    def render(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        out = plain(*a, **k)
        spent["render"] += time.perf_counter() - t0
        spent["n_render"] += 1
        return out

    renderer.render = render  # type: ignore[method-assign]
    steps = calls = 0
    t0 = time.perf_counter()
    try:
        for i in range(len(setting.ds.episodes)):
            row = rollout_episode(predictor, setting, i, 0,
                                  on_frame=(lambda *a: None) if render_every_step else None)
            steps += row["steps"]
            calls += row["predict_calls"]
    finally:
        renderer.render = plain  # type: ignore[method-assign]
    wall = time.perf_counter() - t0
    return {"steps_per_s": steps / wall, "policy_steps_per_s": calls / wall, "render_share": spent["render"] / wall,
            "wall_s": wall, "steps": steps, "calls": calls, "renders": spent["n_render"]}


def line(name: str, r: dict[str, float]) -> str:
    return (f"{name:<34} {r['steps_per_s']:8.1f} steps/s  {r['policy_steps_per_s']:7.1f} policy steps/s  "
            f"render {100 * r['render_share']:5.1f}%  ({r['steps']:.0f} steps, {r['calls']:.0f} calls, "
            f"{r['renders']:.0f} frames, {r['wall_s']:.1f} s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-root")
    ap.add_argument("--manifest")
    ap.add_argument("--spot", help="a spot train run folder")
    ap.add_argument("--replan-every", type=int, default=8)
    args = ap.parse_args()

    from spvtp_bench.closed_loop.rollout import RolloutSpec, open_setting
    from spvtp_bench.data.config import SampleConfig
    from spvtp_bench.harness.api import PredictorContext, ensure_setup
    from spvtp_bench.harness.registry import load_predictor
    from spvtp_bench.harness.runner import limit_threads
    from spvtp_bench.protocol import load_manifest, manifest_for_root, write_manifest
    from spvtp_bench.synth import generate

    limit_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        if args.data_root:
            root, manifest = Path(args.data_root), Path(args.manifest)
        else:
            root = generate(Path(tmp) / "tiny-256", scale="tiny", seed=0, width=256, height=144)
            manifest = Path(tmp) / "split_manifest.json"
            write_manifest(manifest_for_root(root, seed=42, val_ratio=0.34), manifest)
        spec = RolloutSpec(str(root), load_manifest(manifest), config=SampleConfig(),
                           replan_every=args.replan_every).check()
        setting = open_setting(spec)
        w, h = setting.twin.scale.width, setting.twin.scale.height
        print(f"closed loop on {len(setting.ds.episodes)} validation episodes at {w}x{h}, replan every "
              f"{args.replan_every}, one thread")

        def ready(p: Any) -> Any:
            ensure_setup(p, PredictorContext(str(root), spec.manifest, spec.config, setting.protocol_id))
            return p

        zero = ready(load_predictor("zero-motion", {}))
        fast = timed_rollouts(zero, setting, render_every_step=False)
        naive = timed_rollouts(zero, setting, render_every_step=True)
        print(line("zero-motion (policy frames only)", fast))
        print(line("zero-motion (every step rendered)", naive))
        print(f"rendering only the policy's frames: {fast['steps_per_s'] / naive['steps_per_s']:.2f}x the steps/s; "
              f"goal >= 50 policy steps/s: {'met' if fast['policy_steps_per_s'] >= 50 else 'NOT met'} "
              f"({fast['policy_steps_per_s']:.1f})")
        if args.spot:
            spot = ready(load_predictor("spot", {"checkpoint": args.spot, "allow_mismatch": True}))  # another protocol: speed only
            model = timed_rollouts(spot, setting, render_every_step=False)
            print(line("SPOT (policy frames only)", model))
            share = 1.0 / fast["policy_steps_per_s"] / (1.0 / model["policy_steps_per_s"])
            print(f"the world's share of a SPOT policy step: {100 * share:.1f}%")


if __name__ == "__main__":
    main()
