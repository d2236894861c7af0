"""SPOT on the CPU: training and inference samples/s of a preset, the feature cache against online backbone
steps, backbone calls per unique frame, the data/compute split of a step, peak memory, cache size per frame.

Usage: python benchmarks/bench_spot.py [--root DATA_ROOT --scale small] [--preset cpu] [--steps 30]

Goals (2-core machine, ``cpu`` preset): backbone calls per unique frame 1 during the cache build and 0 in a
cached epoch; a cached training step >= 5x faster than an online one (frozen ViT); data loading < 10% of a
cached step; peak memory of a training run < 8 GiB. ``--preset cpu-pretrained`` measures the pretrained
EfficientNet-Lite0's cache build (frames/s) the same way; ``--preset cpu-finetune`` (a trainable backbone, no
cache) measures training samples/s with the backbone in every step and the minutes a seed takes.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", default=None, help="existing synthetic root (default: synthesise --scale)")
    ap.add_argument("--scale", default="tiny")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--steps", type=int, default=30, help="cached training steps to time")
    ap.add_argument("--online-steps", type=int, default=4, help="online (no cache) training steps to time")
    ap.add_argument("--infer", type=int, default=256, help="validation samples to predict")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's, the core count)")
    ap.add_argument("--weights", default=None, help="--backbone-weights (default: the preset's, else random init)")
    args = ap.parse_args()
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)

    from spvtp_baselines.spot.configuration import PRESET_WEIGHTS, preset
    from spvtp_baselines.spot.features import FeatureStore, frame_keys
    from spvtp_baselines.spot.predictor import SpotPredictor
    from spvtp_baselines.spot.training import TrainJob, build_feature_cache, train

    from spvtp_bench.data.config import SampleConfig
    from spvtp_bench.harness.runner import RunSpec, run_predictor
    from spvtp_bench.synth import generate, synthetic_manifest

    work = Path(tempfile.mkdtemp(prefix="spvtp-spot-bench-"))
    try:
        root = Path(args.root) if args.root else generate(work / "data", scale=args.scale, seed=0)
        manifest = synthetic_manifest(args.scale)
        model, tc = preset(args.preset)
        weights = args.weights or PRESET_WEIGHTS.get(args.preset)
        frames_dir, feats = str(work / "frames"), str(work / "features")
        if not model.freeze_backbone:
            finetune(args, root, manifest, model, tc, weights, work, frames_dir)
            return

        # 1. the cache build: every unique frame through the backbone once
        from spvtp_baselines.spot.data import HarnessSamples

        train_s = HarnessSamples(str(root), manifest, "train", model.variant, SampleConfig(), frames_dir)
        train_s.prepare()
        t0 = time.perf_counter()
        fdir, encoded = build_feature_cache(str(root), manifest, model, splits=("train",), feature_cache=feats,
                                            frame_cache_dir=frames_dir, device="cpu", progress=False,
                                            backbone_weights=weights)
        build_s = time.perf_counter() - t0
        keys = set()
        for s in range(0, len(train_s), 256):
            b = train_s.batch(list(range(s, min(len(train_s), s + 256))))
            keys |= {k.tobytes() for k in frame_keys(b.first_frame)} | {k.tobytes() for k in frame_keys(b.current_frame)}
        store = FeatureStore(fdir, json.loads((Path(fdir) / "cache.json").read_text()))
        print(f"{args.preset} preset: {model.backbone} ({weights or 'random init'}) at {model.backbone_image_size} px, "
              f"D={model.dim}, global batch {tc.global_batch}; {len(train_s)} training samples, {len(keys)} unique frames")
        print(f"cache build: {encoded} frames in {build_s:.1f} s ({encoded / build_s:.1f} frames/s), "
              f"backbone calls per unique frame {encoded / len(keys):.2f} (goal 1)")
        print(f"cache on disk: {store.bytes_on_disk() / len(store) / 1024:.1f} KiB per frame "
              f"({store.bytes_on_disk() / 2**20:.1f} MiB for {len(store)} frames)")

        encode_threads_cost(model, weights, train_s)

        # 2. cached training steps (the val split is cached too, inside train)
        job = TrainJob(str(root), manifest, str(work / "run"), model, tc, seed=0, feature_cache=feats,
                       backbone_weights=weights,
                       frame_cache_dir=frames_dir, device="cpu", progress=False, stop_after_steps=args.steps)
        t0 = time.perf_counter()
        r = train(job)
        wall = time.perf_counter() - t0
        step_s = r.seconds_data + r.seconds_compute
        cached_rate = r.samples / step_s
        rss_gib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
        epoch_min = len(train_s) / cached_rate / 60
        print(f"cached training: {cached_rate:.0f} samples/s over {r.global_step} steps "
              f"(~{epoch_min:.1f} min per epoch, ~{epoch_min * tc.epochs:.0f} min for {tc.epochs} epochs); "
              f"run wall {wall:.0f} s incl. setup")
        print(f"  backbone calls per unique frame during the cached steps: "
              f"{r.backbone_frames_in_steps / len(keys):.2f} (goal 0)")
        print(f"  data loading {100 * r.seconds_data / step_s:.1f}% of a step (goal < 10%)")
        print(f"  peak memory of the process so far: {rss_gib:.2f} GiB (goal < 8)")

        # 3. online steps: the frozen backbone runs every step
        job_online = TrainJob(str(root), manifest, str(work / "run-online"), model, tc, seed=0, backbone_weights=weights,
                              use_feature_cache=False, frame_cache_dir=frames_dir, device="cpu", progress=False,
                              stop_after_steps=args.online_steps)
        ro = train(job_online)
        online_rate = ro.samples / (ro.seconds_data + ro.seconds_compute)
        print(f"online training: {online_rate:.1f} samples/s -> cached step {cached_rate / online_rate:.1f}x faster "
              f"(goal >= 5x)")

        # 4. inference through the harness, cold token memo
        spec = RunSpec(data_root=str(root), manifest=manifest, variant=model.variant, limit=args.infer, batch_size=64,
                       cache_dir=frames_dir)
        for label, cache in (("cold: backbone on every frame", None), ("warm: tokens from the feature cache", feats)):
            pred = SpotPredictor(str(work / "run"), device="cpu", feature_cache=cache)
            t0 = time.perf_counter()
            run_predictor(pred, spec, work / f"p-{cache is None}.parquet", pred.name, progress=False)
            dt = time.perf_counter() - t0
            print(f"inference: {args.infer / dt:.1f} samples/s through `predict` ({label})")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def encode_threads_cost(model: object, weights: str | None, samples: object, n: int = 128, repeats: int = 3) -> None:
    """What the cache's fixed encode thread count (``backbone.ENCODE_THREADS``) costs: frames/s of the frozen
    backbone as the cache encodes (the fixed count) against the naive encode at torch's thread count (the core
    count, what ``--threads`` would give), the same frames in the same run, best of ``repeats``; and how far
    the two encodes' tokens lie apart (why the count is fixed)."""
    import os

    import numpy as np
    import torch
    from spvtp_baselines.spot.backbone import ENCODE_THREADS, Backbone

    bb = Backbone(model, weights)
    frames = torch.from_numpy(samples.batch(list(range(min(n, len(samples))))).current_frame)  # type: ignore[attr-defined]
    cores = os.cpu_count() or 1
    before = torch.get_num_threads()

    def best(fn: object) -> tuple[float, np.ndarray]:
        times, out = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = fn()  # type: ignore[operator]
            times.append(time.perf_counter() - t0)
        return min(times), out  # type: ignore[return-value]

    def naive() -> np.ndarray:  # the tokens at torch's thread count, rounded as the cache rounds them
        with torch.no_grad():
            return bb.round(bb._tokens(bb.preprocess(frames))).numpy()

    try:
        torch.set_num_threads(cores)
        t_fixed, fixed = best(lambda: bb(frames).numpy())
        t_naive, free = best(naive)
    finally:
        torch.set_num_threads(before)
    diff = float(np.abs(fixed.astype(np.float32) - free.astype(np.float32)).max())
    print(f"encode threads: {len(frames) / t_fixed:.1f} frames/s at the cache's fixed {ENCODE_THREADS} thread(s) "
          f"against {len(frames) / t_naive:.1f} at {cores} (the naive encode): {t_fixed / t_naive:.2f}x the time; "
          f"the two encodes' tokens differ by up to {diff:.2g}")


def finetune(args: argparse.Namespace, root: Path, manifest: object, model: object, tc: object, weights: str | None,
             work: Path, frames_dir: str) -> None:
    """A trainable backbone: every step runs it forward and backward on the first and current frames."""
    from spvtp_baselines.spot.data import HarnessSamples
    from spvtp_baselines.spot.training import TrainJob, train

    from spvtp_bench.data.config import SampleConfig

    train_s = HarnessSamples(str(root), manifest, "train", model.variant, SampleConfig(), frames_dir)  # type: ignore[attr-defined]
    train_s.prepare()
    job = TrainJob(str(root), manifest, str(work / "run-ft"), model, tc, seed=0, backbone_weights=weights,  # type: ignore[arg-type]
                   use_feature_cache=False, frame_cache_dir=frames_dir, device="cpu", progress=False,
                   stop_after_steps=args.steps)
    r = train(job)
    rate = r.samples / (r.seconds_data + r.seconds_compute)
    per_seed = len(train_s) * tc.epochs / rate / 60  # type: ignore[attr-defined]
    print(f"{args.preset} preset: {model.backbone} ({weights or 'random init'}) at {model.backbone_image_size} px, "  # type: ignore[attr-defined]
          f"frozen blocks {model.backbone_frozen_blocks}, D={model.dim}; {len(train_s)} training samples")  # type: ignore[attr-defined]
    print(f"fine-tuned training: {rate:.1f} samples/s over {r.global_step} steps (backbone forward and backward "
          f"every step); ~{per_seed:.0f} min per seed for {tc.epochs} epochs; data loading "  # type: ignore[attr-defined]
          f"{100 * r.seconds_data / (r.seconds_data + r.seconds_compute):.1f}% of a step")
    print(f"  peak memory of the process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GiB")


if __name__ == "__main__":
    main()
