"""SPOT on one GPU, ``paper`` preset (DINOv2 ViT-B/14 at 224 px, D = 768), bf16: training and inference samples/s
and the feature-cache build rate. Finishes in a few minutes (well under ten) on an H100-class card.

Usage: python benchmarks/gpu_spot.py [--out DIR] [--seconds 20]

Backbone weights are random (nothing is downloaded): speed does not depend on their values. Training steps use
cached tokens (the frozen-backbone path of a real run); inference runs the backbone on every frame (cold) and on
cached tokens; the cache build encodes the frames of a synthesised tiny EgoSPT at the paper's 224 px.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def _timed(fn, seconds: float, sync) -> tuple[int, float]:  # type: ignore[no-untyped-def]
    fn()  # warm up (cuDNN/cuBLAS autotuning, allocator)
    sync()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    sync()
    return n, time.perf_counter() - t0


def main() -> None:
    import torch
    from spvtp_baselines.spot.configuration import preset
    from spvtp_baselines.spot.data import initial_noise
    from spvtp_baselines.spot.modeling import SpotPolicy

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None, help="folder for gpu_spot.json (default: print only)")
    ap.add_argument("--seconds", type=float, default=20.0, help="timing window per measurement")
    ap.add_argument("--batch", type=int, default=128, help="training batch (the paper's global batch)")
    ap.add_argument("--infer-batch", type=int, default=256)
    ap.add_argument("--device", default="cuda", help="cpu for a dry run of the script (with small batches)")
    ap.add_argument("--no-cache-build", action="store_true", help="skip the cache-build measurement")
    args = ap.parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("gpu_spot.py needs a CUDA GPU (or --device cpu for a dry run)")
    dev = torch.device(args.device)
    cuda = dev.type == "cuda"
    torch.backends.cuda.matmul.allow_tf32 = True
    torch.backends.cudnn.allow_tf32 = True

    def sync() -> None:
        if cuda:
            torch.cuda.synchronize()

    cfg, tc = preset("paper")
    torch.manual_seed(0)
    model = SpotPolicy(cfg).to(dev)
    T, C = model.n_backbone_tokens, model.backbone_dim
    report: dict[str, object] = {"device": torch.cuda.get_device_name(0) if cuda else "cpu", "preset": "paper",
                                 "dtype": "bf16", "backbone": cfg.backbone, "tokens": T, "torch": torch.__version__}
    amp = torch.autocast(dev.type, dtype=torch.bfloat16)

    def batch(B: int, tokens: bool) -> dict[str, torch.Tensor]:
        d = {"history": torch.randn(B, 4, 10, device=dev) * 0.01, "prompt_object": torch.rand(B, 4, device=dev),
             "prompt_target": torch.rand(B, 4, device=dev), "prompt_mask": torch.ones(B, 2, dtype=torch.bool, device=dev),
             "future": torch.randn(B, 16, 10, device=dev) * 0.05, "noise": torch.randn(B, 16, 10, device=dev),
             "time": torch.rand(B, device=dev), "timestep": torch.zeros(B, dtype=torch.long, device=dev)}
        if tokens:
            d["first_tokens"] = torch.randn(B, T, C, device=dev).half()
            d["current_tokens"] = torch.randn(B, T, C, device=dev).half()
        else:
            d["first_frame"] = torch.randint(0, 256, (B, 224, 224, 3), dtype=torch.uint8, device=dev)
            d["current_frame"] = torch.randint(0, 256, (B, 224, 224, 3), dtype=torch.uint8, device=dev)
        return d

    # training: cached tokens, AdamW, clip 1.0, bf16 autocast
    opt = torch.optim.AdamW(model.trainable_parameters(), lr=tc.lr)
    tb = batch(args.batch, tokens=True)

    def step() -> None:
        with amp:
            loss = model(tb)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.trainable_parameters(), 1.0)
        opt.step()
        opt.zero_grad(set_to_none=True)

    model.train()
    n, dt = _timed(step, args.seconds, sync)
    report["train_samples_per_s"] = round(n * args.batch / dt, 1)
    if cuda:
        report["train_peak_gib"] = round(torch.cuda.max_memory_allocated() / 2**30, 2)
    model.eval()

    # inference: 10 Euler steps, condition encoded once; cold (backbone on both frames) and from cached tokens
    ids = [f"s/t/e@{i}" for i in range(args.infer_batch)]
    noise = initial_noise(ids, 0, 16).to(dev)
    for name, tokens in (("infer_cold_samples_per_s", False), ("infer_cached_samples_per_s", True)):
        ib = batch(args.infer_batch, tokens)

        def infer(ib=ib) -> None:
            with torch.inference_mode(), amp:
                model.predict(ib, noise)

        n, dt = _timed(infer, args.seconds, sync)
        report[name] = round(n * args.infer_batch / dt, 1)

    # feature-cache build on a synthesised tiny EgoSPT at 224 px (decode + render + backbone + fp16 write)
    from spvtp_baselines.spot.training import build_feature_cache

    from spvtp_bench.synth import generate, synthetic_manifest

    if args.no_cache_build:
        print(json.dumps(report, indent=2))
        return
    with tempfile.TemporaryDirectory(prefix="spvtp-gpu-") as tmp:
        root = generate(Path(tmp) / "tiny", scale="tiny", seed=0)
        manifest = synthetic_manifest("tiny")
        from spvtp_baselines.spot.data import HarnessSamples

        from spvtp_bench.data.config import SampleConfig

        for split in ("train", "val"):  # decode videos first: the rate below is the backbone's side
            HarnessSamples(str(root), manifest, split, cfg.variant, SampleConfig(), str(Path(tmp) / "frames")).prepare()
        t0 = time.perf_counter()
        _, frames = build_feature_cache(str(root), manifest, cfg, feature_cache=str(Path(tmp) / "features"),
                                        frame_cache_dir=str(Path(tmp) / "frames"), device=args.device, progress=False)
        sync()
        report["cache_build_frames"] = frames
        report["cache_build_frames_per_s"] = round(frames / (time.perf_counter() - t0), 1)

        x = torch.randint(0, 256, (args.infer_batch, 224, 224, 3), dtype=torch.uint8, device=dev)

        def encode() -> None:
            with torch.inference_mode(), amp:
                model.backbone(x)

        n, dt = _timed(encode, args.seconds / 2, sync)
        report["backbone_only_frames_per_s"] = round(n * args.infer_batch / dt, 1)

    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "gpu_spot.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
