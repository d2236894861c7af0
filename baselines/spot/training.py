"""Train SPOT: accelerate on a CPU, one GPU or several, the same global batch whatever the process count.

``train(TrainJob(...))`` is the library entry point behind ``spvtp-bench spot train``. One run::

    frame cache ─► normalisation (train futures) ─► feature cache (frozen backbone: every unique frame once,
    split across processes) ─► epochs of global batches ─► AdamW over trainable parameters, clip 1.0,
    diffusers scheduler ─► validation every N epochs (capped batches, overall + per scene) ─► checkpoints

A run folder fixes its configuration in ``run.json``; ``resume=True`` continues from the newest checkpoint and,
because every random draw derives from (seed, epoch, sample) and the sample order from (seed, epoch), ends
with the same weights as an uninterrupted run.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spvtp_bench import __version__
from spvtp_bench.data.config import SampleConfig
from spvtp_bench.errors import ConfigError
from spvtp_bench.io import refuse_cache_location, sha256_bytes, stable_int

from .checkpoint import (
    MODEL_FILE,
    check_tensors,
    latest_checkpoint,
    model_layout,
    policy_state,
    read_training_state,
    save_backbone,
    save_checkpoint,
    start_run,
    verify_checkpoint,
    write_run,
)
from .configuration import SpotConfig, TrainConfig
from .data import GlobalBatchSampler, HarnessSamples, TrainItems, action_statistics, initial_noise, inputs_from_batch


@dataclass
class TrainJob:
    """What to train, on what, and where to write it.

    Attributes:
        data_root, manifest: the data and its split manifest (path or ``SplitManifest``).
        out: the run folder.
        model, train: the configs (``configuration.preset``).
        seed: training seed (model init, sample order, noise).
        sample_config: the protocol's sample construction (H, K, stride, image size, resize).
        backbone_weights: a local weights file for the backbone (None: random init from a fixed seed).
        feature_cache: the feature-cache folder (None: ``$SPVTP_CACHE_DIR/spot-features/<identity>``).
        use_feature_cache: cache frozen-backbone tokens (ignored for a trainable backbone).
        frame_cache_dir: the frame cache (None: ``$SPVTP_CACHE_DIR``).
        resume: continue the run in ``out``.
        stop_after_steps: stop (with a checkpoint) after this many optimiser steps in total, as an interruption
            would; ``resume`` continues from there.
        device: ``cpu`` to stay off GPUs; None lets accelerate choose.
        threads: torch intra-op threads (None: torch's default, the core count).
        progress: show progress bars.
    """

    data_root: str
    manifest: Any
    out: str
    model: SpotConfig
    train: TrainConfig
    seed: int = 42
    sample_config: SampleConfig = field(default_factory=SampleConfig)
    backbone_weights: str | None = None
    feature_cache: str | None = None
    use_feature_cache: bool = True
    frame_cache_dir: str | None = None
    resume: bool = False
    stop_after_steps: int | None = None
    device: str | None = None
    threads: int | None = None
    progress: bool = True


@dataclass
class TrainResult:
    run_dir: Path
    global_step: int
    finished: bool
    last_loss: float
    samples: int = 0
    seconds_data: float = 0.0
    seconds_compute: float = 0.0
    frames_encoded: int = 0
    backbone_frames_in_steps: int = 0
    feature_dir: str | None = None


def resolve_mixed_precision(name: str) -> str:
    """``auto`` -> ``bf16`` on a GPU that supports it, else ``no``."""
    if name != "auto":
        return name
    return "bf16" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else "no"


def _load_manifest(m: Any) -> Any:
    from spvtp_bench.protocol import load_manifest

    return load_manifest(m) if isinstance(m, (str, Path)) else m


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def validate(policy: Any, samples: HarnessSamples, batch_size: int, max_batches: int, memo: Any | None = None,
             autocast: Any = None) -> dict[str, Any]:
    """Metrics of a capped, evenly spread subset of ``samples`` (initial noise seed 0): overall and per scene.

    ``autocast``: a context-manager factory (e.g. ``Accelerator.autocast``) or None."""
    from contextlib import nullcontext

    from spvtp_bench.metrics.core import per_sample_values, summarize

    n = len(samples)
    m = min(n, max_batches * batch_size)
    idx = np.unique(np.linspace(0, n - 1, m).round().astype(np.int64))
    preds = []
    policy.eval()
    with torch.no_grad():
        for s in range(0, len(idx), batch_size):
            b = samples.batch([int(i) for i in idx[s : s + batch_size]])
            inputs = inputs_from_batch(b)
            if memo is not None:
                inputs["first_tokens"] = memo.tokens(b.first_frame)
                inputs["current_tokens"] = memo.tokens(b.current_frame)
            with autocast() if autocast is not None else nullcontext():
                preds.append(policy.predict(inputs, initial_noise(b.sample_ids, 0, policy.cfg.horizon)).float().cpu().numpy())
    values = per_sample_values(np.concatenate(preds).astype(np.float64), samples.future(idx).astype(np.float64))
    scenes = np.array(samples.scenes(idx))
    out: dict[str, Any] = {"n_samples": len(idx), "all": summarize(values)}
    for sc in sorted(set(scenes)):
        out[sc] = summarize(values[scenes == sc])
    return out


def _json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, Inf) as None, so the JSON written is JSON (``null``)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _append_jsonl(path: Path, row: dict[str, Any]) -> None:
    """Append one JSON line (non-finite numbers written as ``null``: JSON has no NaN)."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(_json_safe(row), sort_keys=True, allow_nan=False) + "\n")


def diverged(step: int, what: str, run_dir: Path) -> ConfigError:
    """The one-line stop of a training whose loss or validation metrics are no longer finite."""
    return ConfigError(f"training diverged at step {step}: {what}; no checkpoint holds this step", where=str(run_dir),
                       fix="lower the learning rate with --set lr=..., or check the backbone weights for NaN, and train "
                           "into a new --out")


def run_conditions(device: torch.device, cfg: SpotConfig) -> dict[str, Any]:
    """``provenance.conditions`` of a training process: its intra-op threads, and the frozen encoder's fixed
    ones (``backbone.ENCODE_THREADS``, the feature cache's too) on the CPU."""
    from spvtp_bench.provenance import conditions

    from .backbone import ENCODE_THREADS

    cpu = device.type == "cpu"
    name = "cpu" if cpu else f"{device.type}:{torch.cuda.get_device_name(device)}"
    encode = ENCODE_THREADS if cpu and cfg.freeze_backbone else None
    return conditions(name, train=torch.get_num_threads() if cpu else None, encode=encode)


def train(job: TrainJob) -> TrainResult:
    """Train (or resume) one SPOT run; returns where it stands. See the module docstring."""
    from accelerate import Accelerator
    from diffusers.optimization import get_scheduler
    from tqdm import tqdm

    from spvtp_bench.data.frames import default_cache_dir
    from spvtp_bench.submission import dataset_protocol_id

    from .backbone import state_sha256
    from .features import FeatureStore, TokenMemo, build_features, cache_identity, default_feature_dir
    from .modeling import SpotPolicy

    cfg, tc, sc = job.model, job.train, job.sample_config
    refuse_cache_location(job.feature_cache, "SPOT feature cache", option="--feature-cache")  # before any write
    if job.threads:
        torch.set_num_threads(job.threads)
    if cfg.history > sc.history:
        raise ConfigError(f"the model uses K = {cfg.history} history steps but samples carry {sc.history}",
                          fix=f"pass --history {cfg.history}")
    if cfg.horizon != sc.horizon:
        raise ConfigError(f"the model predicts H = {cfg.horizon} but samples carry H = {sc.horizon}",
                          fix=f"pass --horizon {cfg.horizon}")
    acc = Accelerator(mixed_precision=resolve_mixed_precision(tc.mixed_precision), cpu=job.device == "cpu")
    rank, world, main = acc.process_index, acc.num_processes, acc.is_main_process
    progress = job.progress and main
    manifest = _load_manifest(job.manifest)
    frame_cache = job.frame_cache_dir or str(default_cache_dir())
    run_dir = Path(job.out)

    val = HarnessSamples(str(job.data_root), manifest, "val", cfg.variant, sc, frame_cache)
    protocol_id = dataset_protocol_id(val.ds)
    data = HarnessSamples(str(job.data_root), manifest, "train", cfg.variant, sc, frame_cache, protocol_id)

    model_layout(cfg, "SPOT config")  # a configuration too large to build is one line, before any allocation
    torch.manual_seed(job.seed)
    model = SpotPolicy(cfg, job.backbone_weights)
    weights_sha = state_sha256(model.backbone.model)
    run = {
        "format": "spot-run", "version": 1, "created_with": f"spvtp-bench {__version__}",
        "model": cfg.to_dict(), "train": tc.to_dict(), "seed": job.seed,
        "data": {"manifest_sha256": manifest.sha256, "protocol_id": protocol_id, "variant": cfg.variant,
                 "sample_config": sc.to_dict(), "n_train_samples": len(data), "n_val_samples": len(val)},
        "backbone": {"weights_file_name": Path(job.backbone_weights).name if job.backbone_weights else None,
                     "weights_sha256": weights_sha},
        # what decides the run's bits beyond its configuration (not compared on --resume: see checkpoint.start_run)
        "conditions": run_conditions(acc.device, cfg),
    }
    resuming = start_run(run_dir, run, job.resume, write=False)  # every process checks before any writes
    acc.wait_for_everyone()
    if main and not resuming:
        write_run(run_dir, run)
    acc.wait_for_everyone()

    # frames, normalisation, features
    if main:
        data.prepare(progress=progress)
        val.prepare(progress=progress)
    acc.wait_for_everyone()
    mean, std = action_statistics(data.all_futures())
    model.set_normalization(mean, std)
    model.to(acc.device)
    if main and cfg.freeze_backbone:
        save_backbone(run_dir, model)
    store = None
    encoded = 0
    if cfg.freeze_backbone and job.use_feature_cache:
        identity = cache_identity(cfg, weights_sha, model.backbone)
        fdir = Path(job.feature_cache) if job.feature_cache else default_feature_dir(identity)
        if main:
            FeatureStore(fdir, identity)  # checks or writes cache.json first
        acc.wait_for_everyone()
        store = FeatureStore(fdir, identity)
        tag = sha256_bytes(json.dumps([manifest.sha256, sc.to_dict()], sort_keys=True).encode())[:10]
        for split, src in (("train", data), ("val", val)):
            encoded += build_features(store, src, model.backbone, f"{split}-{cfg.variant}-{tag}", shard=(rank, world),
                                      progress=progress)
        acc.wait_for_everyone()
        store.refresh()
    items = TrainItems(data, cfg, job.seed, store)

    # optimisation
    G = tc.global_batch
    steps_per_epoch = GlobalBatchSampler.steps_per_epoch(len(data), G)
    if steps_per_epoch == 0:
        raise ConfigError(f"the training split has {len(data)} samples, fewer than one global batch ({G})",
                          fix="lower global_batch (--set global_batch=...)")
    params = model.trainable_parameters()
    optimizer = torch.optim.AdamW(params, lr=tc.lr, betas=tc.betas, weight_decay=tc.weight_decay)
    scheduler = get_scheduler(tc.scheduler, optimizer, num_warmup_steps=tc.warmup_steps,
                              num_training_steps=tc.epochs * steps_per_epoch)
    epoch, step_in_epoch, global_step = 0, 0, 0
    if resuming:
        ck = latest_checkpoint(run_dir)
        if ck is not None:
            state = verify_checkpoint(ck)
            from safetensors.torch import load_file

            try:
                sd = load_file(str(ck / MODEL_FILE), device=str(acc.device))
            except Exception as exc:
                raise ConfigError(f"cannot read the checkpoint weights ({type(exc).__name__})", where=str(ck),
                                  fix="delete this checkpoint or train into another --out") from None
            check_tensors(model.state_dict(), sd, ck, strict=not cfg.freeze_backbone)
            model.load_state_dict(sd, strict=False)
            ts = read_training_state(ck)
            try:
                optimizer.load_state_dict(ts["optimizer"])
                scheduler.load_state_dict(ts["scheduler"])
                torch.random.set_rng_state(ts["rng_cpu"])
                if torch.cuda.is_available() and ts.get("rng_cuda"):
                    torch.cuda.set_rng_state_all(ts["rng_cuda"])
            except Exception as exc:
                raise ConfigError(f"the checkpoint's optimiser or RNG state does not fit this run ({type(exc).__name__})",
                                  where=str(ck), fix="delete this checkpoint or train into another --out") from None
            epoch, step_in_epoch, global_step = state["epoch"], state["step_in_epoch"], state["global_step"]
            if state.get("finished"):
                return TrainResult(run_dir, global_step, True, float(state.get("last_loss", float("nan"))))
    ddp, optimizer = acc.prepare(model, optimizer)

    def checkpoint(finished: bool, last_loss: float) -> None:
        if main:
            name = f"step-{global_step:08d}"
            save_checkpoint(run_dir, name, policy_state(model), {
                "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
                "rng_cpu": torch.random.get_rng_state(),
                "rng_cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []},
                {"epoch": epoch, "step_in_epoch": step_in_epoch, "global_step": global_step, "finished": finished,
                 "last_loss": last_loss, "protocol_id": protocol_id, "variant": cfg.variant,
                 "conditions": run["conditions"],
                 "normalization": {"mean": mean.tolist(), "std": std.tolist()}}, tc.keep_checkpoints)
        acc.wait_for_everyone()

    memo = TokenMemo(model.backbone, store)
    result = TrainResult(run_dir, global_step, False, float("nan"), frames_encoded=encoded,
                         feature_dir=str(store.directory) if store else None)
    bar = tqdm(total=tc.epochs * steps_per_epoch, initial=global_step, desc=f"train {cfg.variant} seed {job.seed}",
               unit="step", disable=not progress)
    last_loss = float("nan")
    frames_before = model.backbone.frames_encoded

    def finish(finished: bool) -> TrainResult:
        bar.close()
        result.global_step, result.last_loss, result.finished = global_step, last_loss, finished
        result.backbone_frames_in_steps = model.backbone.frames_encoded - frames_before
        return result

    while epoch < tc.epochs:
        sampler = GlobalBatchSampler(len(items), G, rank, world, job.seed, epoch, step_in_epoch)
        # the loader's own generator: each new iterator draws a base seed from it, and drawing it from the global
        # RNG would shift dropout after a resume (a resumed epoch opens one iterator more than a straight one)
        loader = torch.utils.data.DataLoader(items, batch_sampler=sampler, num_workers=tc.num_workers,
                                             pin_memory=acc.device.type == "cuda",
                                             generator=torch.Generator().manual_seed(stable_int("spot-loader", job.seed, epoch) % (1 << 63)))
        ddp.train()
        t_wait = time.perf_counter()
        for batch in loader:
            t_got = time.perf_counter()
            batch = _to(batch, acc.device)
            with acc.autocast():
                loss = ddp(batch)
            acc.backward(loss)
            if tc.grad_clip > 0 and acc.sync_gradients:
                acc.clip_grad_norm_(params, tc.grad_clip)
            optimizer.step()
            scheduler.step()
            optimizer.zero_grad(set_to_none=True)
            last_loss = float(acc.reduce(loss.detach(), reduction="mean").item())
            global_step += 1
            step_in_epoch += 1
            if not np.isfinite(last_loss):  # every process sees the same reduced loss, so all stop here
                if main:
                    _append_jsonl(run_dir / "log.jsonl", {"step": global_step, "epoch": epoch, "loss": last_loss,
                                                          "lr": scheduler.get_last_lr()[0]})
                bar.close()
                raise diverged(global_step, f"the training loss is {last_loss}", run_dir)
            t_done = time.perf_counter()
            result.seconds_data += t_got - t_wait
            result.seconds_compute += t_done - t_got
            result.samples += G
            bar.update(1)
            bar.set_postfix(loss=f"{last_loss:.4f}", samples_s=f"{G / max(t_done - t_wait, 1e-9):.0f}")
            if main and (global_step % 10 == 0 or global_step == 1):
                _append_jsonl(run_dir / "log.jsonl", {"step": global_step, "epoch": epoch, "loss": last_loss,
                                                      "lr": scheduler.get_last_lr()[0]})
            stop = job.stop_after_steps is not None and global_step >= job.stop_after_steps
            if stop or (tc.checkpoint_every_steps and global_step % tc.checkpoint_every_steps == 0):
                if step_in_epoch == steps_per_epoch:  # the position after an epoch's last step is the next epoch
                    epoch, step_in_epoch = epoch + 1, 0
                checkpoint(False, last_loss)
            if stop:
                return finish(False)
            if step_in_epoch == 0:  # a step checkpoint just rolled the epoch over
                break
            t_wait = time.perf_counter()
        if step_in_epoch == steps_per_epoch:
            epoch, step_in_epoch = epoch + 1, 0
        done = epoch >= tc.epochs
        if main and (epoch % tc.val_every == 0 or done):
            metrics = validate(model, val, max(1, G // world), tc.val_batches, memo, acc.autocast)
            _append_jsonl(run_dir / "val.jsonl", {"epoch": epoch, "step": global_step, **metrics})
            a = metrics["all"]
            bad = [k for k in ("fde_cm", "pos_l2_cm", "s10_pct") if not isinstance(a.get(k), (int, float))
                   or not np.isfinite(a[k])]
            if bad:
                bar.close()
                raise diverged(global_step, f"the validation {', '.join(bad)} is not a finite number "
                                            "(the model predicts NaN or Inf)", run_dir)
            bar.write(f"epoch {epoch}: val FDE {a['fde_cm']:.2f} cm, Pos.L2 {a['pos_l2_cm']:.2f} cm, "
                      f"S@10 {a['s10_pct']:.1f}% ({metrics['n_samples']} samples)")
        acc.wait_for_everyone()
        if done or epoch % tc.checkpoint_every == 0:
            checkpoint(done, last_loss)
    return finish(True)


def build_feature_cache(data_root: str, manifest: Any, cfg: SpotConfig, sample_config: SampleConfig | None = None,
                        splits: tuple[str, ...] = ("train", "val"), shard: tuple[int, int] = (0, 1),
                        backbone_weights: str | None = None, feature_cache: str | None = None,
                        frame_cache_dir: str | None = None, device: str | None = None,
                        progress: bool = True) -> tuple[Path, int]:
    """Fill the feature cache for ``splits`` under ``cfg.variant`` (this shard's chunks); returns (folder, frames encoded).

    Run it in n processes with ``shard=(i, n)`` to split the build; rerun it to resume.
    """
    from spvtp_bench.data.frames import default_cache_dir

    from .backbone import Backbone, state_sha256
    from .features import FeatureStore, build_features, cache_identity, default_feature_dir

    if not cfg.freeze_backbone:
        raise ConfigError("a trainable backbone has no feature cache", fix="use --set freeze_backbone=true")
    refuse_cache_location(feature_cache, "SPOT feature cache", option="--feature-cache")
    sc = sample_config or SampleConfig()
    manifest = _load_manifest(manifest)
    dev = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    backbone = Backbone(cfg, backbone_weights).to(dev)
    identity = cache_identity(cfg, state_sha256(backbone.model), backbone)
    fdir = Path(feature_cache) if feature_cache else default_feature_dir(identity)
    store = FeatureStore(fdir, identity)
    tag = sha256_bytes(json.dumps([manifest.sha256, sc.to_dict()], sort_keys=True).encode())[:10]
    encoded = 0
    for split in splits:
        src = HarnessSamples(str(data_root), manifest, split, cfg.variant, sc, frame_cache_dir or str(default_cache_dir()))
        src.prepare(progress=progress)
        encoded += build_features(store, src, backbone, f"{split}-{cfg.variant}-{tag}", shard=shard, progress=progress)
    return fdir, encoded
