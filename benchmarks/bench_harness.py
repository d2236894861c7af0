"""Harness overhead: samples/s through `predict` from a warm frame cache, and the share of time spent outside
predict() for a predictor that costs 10 ms a batch.

Usage: python benchmarks/bench_harness.py [--batch-size 64]

Goal: the harness feeds at least 2,000 samples/s on a 2-core machine (zero-motion predictor).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


class Sleepy:
    """Zero motion that costs 10 ms per batch, and measures its own time."""

    name = "sleepy"

    def __init__(self) -> None:
        self.inside = 0.0

    def predict(self, batch):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        time.sleep(0.010)
        out = np.zeros((len(batch), 16, 10), np.float32)
        out[..., 3] = out[..., 7] = 1
        self.inside += time.perf_counter() - t0
        return out


def main() -> None:
    from spvtp_bench.harness.registry import load_predictor
    from spvtp_bench.harness.runner import RunSpec, open_validation, run_predictor
    from spvtp_bench.synth import generate, synthetic_manifest

    ap = argparse.ArgumentParser()
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--root", default=None, help="existing synthetic root (default: synthesise tiny)")
    ap.add_argument("--scale", default="tiny")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="spvtp-harness-"))
    try:
        root = Path(args.root) if args.root else generate(work / "data", scale=args.scale, seed=0)
        spec = RunSpec(data_root=str(root), manifest=synthetic_manifest(args.scale), batch_size=args.batch_size,
                       cache_dir=str(work / "cache"))
        prepared = open_validation(spec)
        prepared[0].prepare_frames()  # warm cache
        n = len(prepared[0])
        for variant in ("bbox", "vision_bbox_and_bbox"):
            spec.variant = variant
            best = 0.0
            for rep in range(5):  # best of 5: one run is ~0.1-0.3 s, so a busy machine shows in single runs
                t0 = time.perf_counter()
                # one file per run: predict refuses to overwrite another run's predictions
                run_predictor(load_predictor("zero-motion"), spec, work / f"z-{variant}-{rep}.parquet", "z",
                              progress=False, prepared=prepared)
                best = max(best, n / (time.perf_counter() - t0))
            print(f"zero-motion, {variant}: {best:,.0f} samples/s over {n} samples (goal >= 2,000)")
        spec.variant = "bbox"
        t0 = time.perf_counter()
        for i in range(2):  # two ranks, one --out: each writes its shard, the second joins them
            shard = RunSpec(**{**spec.__dict__, "shard": (i, 2)})
            run_predictor(load_predictor("zero-motion"), shard, work / "sharded.parquet", "z", progress=False,
                          prepared=prepared)
        print(f"zero-motion, bbox, 2 shards joined into one --out: {n / (time.perf_counter() - t0):,.0f} samples/s")
        spec.variant = "vision_bbox_and_bbox"
        s = Sleepy()
        t0 = time.perf_counter()
        run_predictor(s, spec, work / "s.parquet", "s", progress=False, prepared=prepared)
        total = time.perf_counter() - t0
        print(f"10 ms/batch predictor: {total:.2f} s total, {100 * (total - s.inside) / total:.1f}% outside predict()")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
