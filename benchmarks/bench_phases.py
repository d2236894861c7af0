"""Phase analysis benchmark: detector accuracy against the synthetic truth, and the cost of the phase groups.

Usage: python benchmarks/bench_phases.py [--scale small] [--chunks 10024] [--repeats 3]

- accuracy on every episode of a synthetic scale (default small, seed 0), from ``synth.simulate_episode`` (the
  exact arrays a written root holds, without rendering video; ``tests/analysis`` checks they are identical):
  five-phase boundary errors against the true boundaries (median, 90th percentile and max of |error|, median
  signed error, in strided steps), detector-vs-fallback counts and whether the fallback takes exactly the
  defective recordings, contact and apex errors in raw frames, and high-confidence episodes versus the rest;
- readings: where the appendix is loose (``protocols/phases.md``, "Readings"), what the other reading would
  change on the same episodes: fallbacks, episodes whose boundaries move, and chunk endpoints (t in [4, M - 16),
  endpoint t + 16) whose phase changes, over every episode and over the frozen manifest's validation split;
- speed: ``score`` of one seed over ``--chunks`` chunks (the paper's 10,024, from synthetic full-scale episodes,
  257 or so) without and with every phase output (five phases, pick/place, horizon curves, their files), in the
  same run; validation of a predictions file, scoring and writing are timed, loading the bundle is not (the
  same in both). Goal: with / without <= 2.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np


def simulated(scale: str, seed: int = 0) -> list[dict]:  # type: ignore[type-arg]
    from spvtp_bench.synth.generator import SCALES, plan_episodes, simulate_episode

    out = []
    for plan in plan_episodes(scale, seed):
        sim = simulate_episode(plan, seed, SCALES[scale])
        out.append({"key": plan.key, "scene": plan.scene, "task": plan.task, "gripper_m": sim["gripper_widths"][::3],
                    "poses": sim["pose_interp"][::3], "frame_index": sim["valid_indices"][::3], "truth": sim["truth"]})
    return out


def stats(x: list[float] | np.ndarray) -> str:
    a = np.abs(np.asarray(x, dtype=np.float64))
    return f"median {np.median(a):4.1f}  p90 {np.percentile(a, 90):4.1f}  max {a.max():4.0f}"


def accuracy(scale: str) -> None:
    from spvtp_bench.analysis.five_phase import segment_five_phase_batch
    from spvtp_bench.analysis.pick_place import detect_pick_place_batch

    eps = simulated(scale)
    names = ["pregrasp_start", "grasp_onset", "transport_start", "placement_start"]
    err: dict[str, list[int]] = {n: [] for n in names}
    paths, cross = Counter(), Counter()
    contact: dict[bool, dict[str, list[int]]] = {True: {"pick": [], "place": [], "apex": []},
                                                 False: {"pick": [], "place": [], "apex": []}}
    cpaths = Counter()
    signals = [(e["gripper_m"], e["poses"][:, :3, 3]) for e in eps]
    for e, r, c in zip(eps, segment_five_phase_batch(signals), detect_pick_place_batch(signals)):
        paths[r.reason or "detector"] += 1
        cross[(e["truth"]["defect"] is not None, r.path == "fallback")] += 1
        if r.path == "detector":
            for n, b in zip(names, r.boundaries):
                err[n].append(b - e["truth"]["phase_steps"][n])
        cpaths[c.reason or "gripper"] += 1
        f, tf = e["frame_index"], e["truth"]["phase_frames"]
        for k, s, t in (("pick", c.pick_step, "pick_contact"), ("place", c.place_step, "place_contact"),
                        ("apex", c.apex_step, "transport_apex")):
            contact[c.high_confidence][k].append(int(f[s]) - int(tf[t]))
    n = len(eps)
    print(f"accuracy on synthetic-{scale} (every episode: {n}, seed 0)")
    n_fb = n - paths["detector"]
    reasons = ", ".join(f"{k} {v}" for k, v in sorted(paths.items()) if k != "detector")
    exact = cross[(True, False)] == 0 and cross[(False, True)] == 0
    print(f"  five-phase: detector {paths['detector']} of {n}, fallback {n_fb} ({reasons}); fallback on exactly the "
          f"{cross[(True, True)] + cross[(True, False)]} defective recordings: {'yes' if exact else 'no'}")
    print("  boundary |error| vs truth, strided steps (detector episodes):")
    for name in names:
        a = np.array(err[name])
        print(f"    {name:16s} {stats(a)}  median signed {np.median(a):+.1f}  within 2: {np.mean(np.abs(a) <= 2):.0%}")
    print(f"  pick/place: gripper path {cpaths['gripper']}, position-only fallback {n - cpaths['gripper']} "
          f"({', '.join(f'{k} {v}' for k, v in sorted(cpaths.items()) if k != 'gripper')})")
    for hc in (True, False):
        m = len(contact[hc]["pick"])
        print(f"  {'high-confidence' if hc else 'the rest':15s} ({m:3d} episodes), |error| in raw frames:")
        for k in ("pick", "place", "apex"):
            a = np.array(contact[hc][k])
            if len(a):
                print(f"    {k:5s} {stats(a)}  within 15: {np.mean(np.abs(a) <= 15):.1%}")


def _order_on(phases: tuple[int, ...]):  # type: ignore[no-untyped-def]
    """``enforce_order`` keeping ``min_steps`` only in the given phases (the others only ordered)."""

    def enforce(b: list[int], n_steps: int, min_steps: int = 2) -> tuple[tuple[int, int, int, int], bool]:
        need = [min_steps if k in phases else 0 for k in range(5)]  # phase k = [b_k, b_k+1), b_0 = 0, b_5 = M
        out = list(b)
        out[0] = max(out[0], need[0])
        for k in range(1, 4):
            out[k] = max(out[k], out[k - 1] + need[k])
        out[3] = min(out[3], n_steps - need[4])
        for k in range(2, -1, -1):
            out[k] = min(out[k], out[k + 1] - need[k + 1])
        return (out[0], out[1], out[2], out[3]), out != list(b)

    return enforce


def readings(scale: str) -> None:
    """The other reading of each loose place in the appendix, against the protocol's, on the same episodes."""
    import dataclasses
    import json

    from spvtp_bench.analysis import five_phase

    eps = simulated(scale)
    manifest = Path(__file__).resolve().parents[1] / "protocols" / f"synthetic-{scale}" / "split_manifest.json"
    val = set(json.loads(manifest.read_text())["val"]["episodes"]) if manifest.is_file() else set()
    P = five_phase.DEFAULT_FIVE_PHASE

    def run(params=P):  # type: ignore[no-untyped-def]
        return five_phase.segment_five_phase_batch([(e["gripper_m"], e["poses"][:, :3, 3]) for e in eps], params)

    base = run()
    H, K = 16, 4

    def compare(other: list) -> str:  # type: ignore[type-arg]
        parts = []
        for name, keep in (("all", lambda k: True), ("val", lambda k: k in val)):
            if name == "val" and not val:
                continue
            n_end = n_changed = n_moved = n_fb = n_eps = n_defect = 0
            for e, x, y in zip(eps, base, other):
                if not keep(e["key"]):
                    continue
                end = np.arange(K, x.n_steps - H) + H
                n_changed += int(np.sum(x.phases()[end] != y.phases()[end]))
                n_end += len(end)
                n_moved += x.boundaries != y.boundaries
                n_fb += y.path == "fallback"
                n_defect += y.path == "detector" and e["truth"]["defect"] is not None
                n_eps += 1
            parts.append(f"{name} {n_eps}: fallback {n_fb} (detector on {n_defect} defective recordings), boundaries "
                         f"moved in {n_moved}, endpoints changing phase {n_changed}/{n_end} = "
                         f"{100 * n_changed / max(n_end, 1):.1f}%")
        return "; ".join(parts)

    n_fb = sum(r.path == "fallback" for r in base)
    print(f"readings on synthetic-{scale} (the protocol's: fallback {n_fb}; order rule moved a boundary in "
          f"{sum(r.adjusted for r in base)} episodes)")
    print("  neighbourhoods as windows of 5 and 7 steps (+-2 / +-3) instead of +-5 / +-7:\n    "
          + compare(run(dataclasses.replace(P, pregrasp_radius=2, placement_radius=3))))
    print("  no 0.05 per step minimum on the late derivative (any positive one):\n    "
          + compare(run(dataclasses.replace(P, derivative_min=float(np.nextafter(0.0, 1.0))))))
    import math
    import types

    half_up = types.SimpleNamespace(ceil=lambda x: math.floor(x + 0.5), floor=math.floor, isfinite=math.isfinite)
    n_open = sum(max(5, math.ceil(0.12 * r.n_steps)) != max(5, math.floor(0.12 * r.n_steps + 0.5)) for r in base)
    try:
        five_phase.math = half_up  # type: ignore[assignment]  # five_phase calls math.ceil only for this window
        other = run()
    finally:
        five_phase.math = math
    print(f"  open-level window of 12% of M rounded half up instead of up (a different window in {n_open}):\n    "
          + compare(other))
    original = five_phase.enforce_order
    try:
        five_phase.enforce_order = _order_on((1, 2, 4))  # type: ignore[assignment]
        other = run()
    finally:
        five_phase.enforce_order = original
    print("  two steps only in Pre-grasp, Grasp/occl. and Placement (Approach, Transport only ordered):\n    "
          + compare(other))


def bundle(n_chunks: int):  # type: ignore[no-untyped-def]
    """An in-memory ground truth of ``n_chunks`` chunks from synthetic full-scale episodes (every 11th)."""
    from spvtp_bench.geometry import actions_from_relative, relative_pose
    from spvtp_bench.submission import GroundTruth
    from spvtp_bench.synth.generator import SCALES, plan_episodes, simulate_episode

    H, K = 16, 4
    ids, keys, scenes, ts, acts, episodes = [], [], [], [], [], {}
    for plan in plan_episodes("full", 0)[::11]:
        sim = simulate_episode(plan, 0, SCALES["full"])
        P, g = sim["pose_interp"][::3], sim["gripper_widths"][::3]
        t = np.arange(K, len(P) - H)
        t = t[: n_chunks - len(ids)]
        idx = t[:, None] + np.arange(1, H + 1)[None]
        acts.append(actions_from_relative(relative_pose(P[t][:, None], P[idx]), g[idx]))
        ids += [f"{plan.key}@{x}" for x in t]
        keys += [plan.key] * len(t)
        scenes += [plan.scene] * len(t)
        ts += t.tolist()
        episodes[plan.key] = {"scene": plan.scene, "task": plan.task, "frame_index": sim["valid_indices"][::3],
                              "positions": P[:, :3, 3], "rotations": P[:, :3, :3], "gripper_m": g}
        if len(ids) >= n_chunks:
            break
    protocol = {"protocol_id": "0" * 64, "gt_sha256": "bench", "horizon": H, "version": 2,
                "scenes": sorted(set(scenes))}
    t_arr = np.array(ts)
    return GroundTruth(Path("."), protocol, np.array(ids, dtype=object), np.array(keys, dtype=object),
                       np.array(scenes, dtype=object), t_arr, t_arr + H, np.concatenate(acts).astype(np.float32),
                       episodes)


def speed(n_chunks: int, repeats: int) -> None:
    from spvtp_bench.analysis import segmentation
    from spvtp_bench.analysis.report import phase_report, write_phase_outputs
    from spvtp_bench.scoring import score_predictions, validated, write_outputs
    from spvtp_bench.submission import write_predictions

    gt = bundle(n_chunks)
    rng = np.random.default_rng(0)
    pred = gt.actions.astype(np.float64)
    pred[..., :3] += rng.normal(0, 0.05, pred[..., :3].shape)
    tmp = Path(tempfile.mkdtemp(prefix="bench_phases_"))
    try:
        pfile = write_predictions(tmp / "p.parquet", gt.sample_ids, pred, gt.protocol_id, "bench", seed=0)
        base, full, seg_t = [], [], []
        for i in range(repeats):
            t0 = time.perf_counter()
            result = score_predictions(validated([pfile], gt, False), gt)
            write_outputs(tmp / f"a{i}", result)
            base.append(time.perf_counter() - t0)

            segmentation._CACHE.clear()  # segment from scratch, as a fresh `score` does
            t0 = time.perf_counter()
            result = score_predictions(validated([pfile], gt, False), gt)
            write_outputs(tmp / f"b{i}", result)
            t1 = time.perf_counter()
            seg = segmentation.segment_bundle(gt)
            seg_t.append(time.perf_counter() - t1)
            write_phase_outputs(tmp / f"b{i}", phase_report(result, seg))
            full.append(time.perf_counter() - t0)
        b, f = min(base), min(full)
        print(f"speed: {len(gt.sample_ids):,} chunks, {len(gt.episodes)} episodes, 1 seed (best of {repeats})")
        print(f"  score without phase groups {b:.3f} s, with every phase output {f:.3f} s: ratio {f / b:.2f}x "
              f"(goal <= 2x); segmenting the bundle {1000 * min(seg_t):.0f} ms")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default="small")
    ap.add_argument("--chunks", type=int, default=10_024)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    accuracy(args.scale)
    readings(args.scale)
    speed(args.chunks, args.repeats)


if __name__ == "__main__":
    main()
