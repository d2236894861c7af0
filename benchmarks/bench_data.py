"""Data-layer benchmark: decode passes per video, frame-cache build rate, cached sample throughput.

Usage: python benchmarks/bench_data.py [--scale tiny|small] [--root DIR]

Prints, measured in the same run:
- decode passes per video during one full pass over the samples (goal: exactly 1);
- frame-cache build rate against a raw PyAV decode-and-resize of the same frames (ratio; goal >= 0.7);
- cached sample throughput through EgoSPTDataset.__getitem__ (goal >= 2,000 samples/s).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def raw_pyav(videos: list[tuple[Path, np.ndarray]], size: int) -> float:
    """The naive baseline: PyAV decode, reformat to size x size, keep the wanted frames; seconds."""
    import av

    t0 = time.perf_counter()
    for path, idx in videos:
        want = set(idx.tolist())
        last = int(idx.max())
        with av.open(str(path)) as c:
            out = []
            for i, f in enumerate(c.decode(c.streams.video[0])):
                if i in want:
                    out.append(f.reformat(width=size, height=size, format="rgb24", interpolation="AREA").to_ndarray())
                if i >= last:
                    break
    return time.perf_counter() - t0


def main() -> None:
    from spvtp_bench.data import SampleConfig
    from spvtp_bench.data.dataset import EgoSPTDataset
    from spvtp_bench.data.video import DECODE_PASSES
    from spvtp_bench.synth import generate

    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", default="tiny")
    ap.add_argument("--root", default=None, help="existing data root (default: synthesise one)")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="spvtp-bench-"))
    try:
        root = Path(args.root) if args.root else generate(work / "data", scale=args.scale, seed=0)
        cfg = SampleConfig()
        ds = EgoSPTDataset(root, config=cfg)
        print(f"data: {len(ds.episodes)} episodes, {len(ds)} samples, image {cfg.image_size}")

        DECODE_PASSES.clear()
        for i in range(len(ds)):
            ds[i]
        passes = np.array(list(DECODE_PASSES.values()))
        print(f"decode passes per video in a full pass: min {passes.min()} max {passes.max()} (goal: 1)")

        videos = [(e.video_path, e.strided_frames) for e in ds.episodes]
        t_raw = raw_pyav(videos, cfg.image_size)
        cached = EgoSPTDataset(root, config=cfg, cache_dir=work / "cache")
        t0 = time.perf_counter()
        cached.prepare_frames()
        t_build = time.perf_counter() - t0
        n_frames = sum(len(i) for _, i in videos)
        print(f"raw PyAV decode+resize: {n_frames / t_raw:,.0f} frames/s; cache build: {n_frames / t_build:,.0f} frames/s; "
              f"ratio {t_raw / t_build:.2f} (goal >= 0.7)")

        warm = EgoSPTDataset(root, config=cfg, cache_dir=work / "cache")
        for i in range(len(warm.episodes)):
            warm.episode_frames(i)
        order = np.random.default_rng(0).permutation(len(warm))
        reps = max(1, 20_000 // len(warm))
        t0 = time.perf_counter()
        for _ in range(reps):
            for i in order:
                warm[int(i)]
        dt = time.perf_counter() - t0
        print(f"cached sample throughput (shuffled): {reps * len(warm) / dt:,.0f} samples/s (goal >= 2,000)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
