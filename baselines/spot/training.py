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
    _begin(job)
    run = _Training(job)
    run.prepare()
    finished = run.optimiser()
    return finished if finished is not None else run.epochs()


def _begin(job: TrainJob) -> None:
    """Refuse a job that cannot run, before anything is written; set the process's torch threads."""
    cfg, sc = job.model, job.sample_config
    refuse_cache_location(job.feature_cache, "SPOT feature cache", option="--feature-cache")  # before any write
    if job.threads:
        torch.set_num_threads(job.threads)
    if cfg.history > sc.history:
        raise ConfigError(f"the model uses K = {cfg.history} history steps but samples carry {sc.history}",
                          fix=f"pass --history {cfg.history}")
    if cfg.horizon != sc.horizon:
        raise ConfigError(f"the model predicts H = {cfg.horizon} but samples carry H = {sc.horizon}",
                          fix=f"pass --horizon {cfg.horizon}")


class _Training:
    """One training process between the stages of :func:`train`: opened (accelerator, data, model, ``run.json``),
    :meth:`prepare` (frames, normalisation, feature cache), :meth:`optimiser` (and the resume), :meth:`epochs`."""

    def __init__(self, job: TrainJob) -> None:
        from accelerate import Accelerator

        from spvtp_bench.data.frames import default_cache_dir
        from spvtp_bench.submission import dataset_protocol_id

        from .backbone import state_sha256
        from .modeling import SpotPolicy

        self.job, self.cfg, self.tc, self.sc = job, job.model, job.train, job.sample_config
        self.acc = Accelerator(mixed_precision=resolve_mixed_precision(self.tc.mixed_precision), cpu=job.device == "cpu")
        self.rank, self.world, self.main = self.acc.process_index, self.acc.num_processes, self.acc.is_main_process
        self.progress = job.progress and self.main
        self.manifest = _load_manifest(job.manifest)
        frame_cache = job.frame_cache_dir or str(default_cache_dir())
        self.run_dir = Path(job.out)

        self.val = HarnessSamples(str(job.data_root), self.manifest, "val", self.cfg.variant, self.sc, frame_cache)
        self.protocol_id = dataset_protocol_id(self.val.ds)
        self.data = HarnessSamples(str(job.data_root), self.manifest, "train", self.cfg.variant, self.sc, frame_cache,
                                   self.protocol_id)

        model_layout(self.cfg, "SPOT config")  # a configuration too large to build is one line, before any allocation
        torch.manual_seed(job.seed)
        self.model = SpotPolicy(self.cfg, job.backbone_weights)
        self.weights_sha = state_sha256(self.model.backbone.model)
        self.run = self._run_record()
        self.resuming = start_run(self.run_dir, self.run, job.resume, write=False)  # every process checks first
        self.acc.wait_for_everyone()
        if self.main and not self.resuming:
            write_run(self.run_dir, self.run)
        self.acc.wait_for_everyone()

    def _run_record(self) -> dict[str, Any]:
        """``run.json``: what the run is (configuration, seed, data, backbone) and what decides its bits."""
        job, cfg, sc = self.job, self.cfg, self.sc
        return {
            "format": "spot-run", "version": 1, "created_with": f"spvtp-bench {__version__}",
            "model": cfg.to_dict(), "train": self.tc.to_dict(), "seed": job.seed,
            "data": {"manifest_sha256": self.manifest.sha256, "protocol_id": self.protocol_id, "variant": cfg.variant,
                     "sample_config": sc.to_dict(), "n_train_samples": len(self.data), "n_val_samples": len(self.val)},
            "backbone": {"weights_file_name": Path(job.backbone_weights).name if job.backbone_weights else None,
                         "weights_sha256": self.weights_sha},
            # what decides the run's bits beyond its configuration (not compared on --resume: see checkpoint.start_run)
            "conditions": run_conditions(self.acc.device, cfg),
        }

    def prepare(self) -> None:
        """The frames, the action normalisation (train futures) and, for a frozen backbone, the feature cache."""
        from .features import FeatureStore, build_features, cache_identity, default_feature_dir

        acc, cfg, model, job = self.acc, self.cfg, self.model, self.job
        if self.main:
            self.data.prepare(progress=self.progress)
            self.val.prepare(progress=self.progress)
        acc.wait_for_everyone()
        self.mean, self.std = action_statistics(self.data.all_futures())
        model.set_normalization(self.mean, self.std)
        model.to(acc.device)
        if self.main and cfg.freeze_backbone:
            save_backbone(self.run_dir, model)
        self.store: Any = None
        self.encoded = 0
        if cfg.freeze_backbone and job.use_feature_cache:
            identity = cache_identity(cfg, self.weights_sha, model.backbone)
            fdir = Path(job.feature_cache) if job.feature_cache else default_feature_dir(identity)
            if self.main:
                FeatureStore(fdir, identity)  # checks or writes cache.json first
            acc.wait_for_everyone()
            self.store = FeatureStore(fdir, identity)
            tag = sha256_bytes(json.dumps([self.manifest.sha256, self.sc.to_dict()], sort_keys=True).encode())[:10]
            for split, src in (("train", self.data), ("val", self.val)):
                self.encoded += build_features(self.store, src, model.backbone, f"{split}-{cfg.variant}-{tag}",
                                               shard=(self.rank, self.world), progress=self.progress)
            acc.wait_for_everyone()
            self.store.refresh()
        self.items = TrainItems(self.data, cfg, job.seed, self.store)

    def optimiser(self) -> TrainResult | None:
        """AdamW over the trainable parameters and the scheduler, restored from the newest checkpoint when the run
        resumes; the result of a run already finished, else None."""
        from diffusers.optimization import get_scheduler

        tc, G = self.tc, self.tc.global_batch
        self.steps_per_epoch = GlobalBatchSampler.steps_per_epoch(len(self.data), G)
        if self.steps_per_epoch == 0:
            raise ConfigError(f"the training split has {len(self.data)} samples, fewer than one global batch ({G})",
                              fix="lower global_batch (--set global_batch=...)")
        self.params = self.model.trainable_parameters()
        self.optimizer = torch.optim.AdamW(self.params, lr=tc.lr, betas=tc.betas, weight_decay=tc.weight_decay)
        self.scheduler = get_scheduler(tc.scheduler, self.optimizer, num_warmup_steps=tc.warmup_steps,
                                       num_training_steps=tc.epochs * self.steps_per_epoch)
        self.epoch, self.step_in_epoch, self.global_step = 0, 0, 0
        self.trained_before: float | None = 0.0  # seconds of training before this process (None: not recorded)
        if self.resuming:
            ck = latest_checkpoint(self.run_dir)
            if ck is not None:
                state = self._restore(ck)
                self.epoch, self.step_in_epoch, self.global_step = (state["epoch"], state["step_in_epoch"],
                                                                    state["global_step"])
                before = state.get("train_s")
                self.trained_before = float(before) if isinstance(before, (int, float)) else None
                if state.get("finished"):
                    return TrainResult(self.run_dir, self.global_step, True, float(state.get("last_loss", float("nan"))))
        self.ddp, self.optimizer = self.acc.prepare(self.model, self.optimizer)
        return None

    def _restore(self, ck: Path) -> dict[str, Any]:
        """Load checkpoint ``ck``'s weights, optimiser, scheduler and RNG states; returns its state."""
        state = verify_checkpoint(ck)
        from safetensors.torch import load_file

        try:
            sd = load_file(str(ck / MODEL_FILE), device=str(self.acc.device))
        except Exception as exc:
            raise ConfigError(f"cannot read the checkpoint weights ({type(exc).__name__})", where=str(ck),
                              fix="delete this checkpoint or train into another --out") from None
        check_tensors(self.model.state_dict(), sd, ck, strict=not self.cfg.freeze_backbone)
        self.model.load_state_dict(sd, strict=False)
        ts = read_training_state(ck)
        try:
            self.optimizer.load_state_dict(ts["optimizer"])
            self.scheduler.load_state_dict(ts["scheduler"])
            torch.random.set_rng_state(ts["rng_cpu"])
            if torch.cuda.is_available() and ts.get("rng_cuda"):
                torch.cuda.set_rng_state_all(ts["rng_cuda"])
        except Exception as exc:
            raise ConfigError(f"the checkpoint's optimiser or RNG state does not fit this run ({type(exc).__name__})",
                              where=str(ck), fix="delete this checkpoint or train into another --out") from None
        return state

    def checkpoint(self, finished: bool) -> None:
        """Save the weights, optimiser, scheduler, RNG and position (the main process; all wait)."""
        if self.main:
            name = f"step-{self.global_step:08d}"
            save_checkpoint(self.run_dir, name, policy_state(self.model), {
                "optimizer": self.optimizer.state_dict(), "scheduler": self.scheduler.state_dict(),
                "rng_cpu": torch.random.get_rng_state(),
                "rng_cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []},
                {"epoch": self.epoch, "step_in_epoch": self.step_in_epoch, "global_step": self.global_step,
                 "finished": finished, "last_loss": self.last_loss, "protocol_id": self.protocol_id,
                 # seconds spent training up to here, summed over resumed processes (not the pauses between)
                 "train_s": None if self.trained_before is None else
                 round(self.trained_before + time.perf_counter() - self.started, 1),
                 "variant": self.cfg.variant, "conditions": self.run["conditions"],
                 "normalization": {"mean": self.mean.tolist(), "std": self.std.tolist()}}, self.tc.keep_checkpoints)
        self.acc.wait_for_everyone()

    def epochs(self) -> TrainResult:
        """The epochs from where the run stands: steps, validation every ``val_every`` epochs, checkpoints."""
        from tqdm import tqdm

        from .features import TokenMemo

        tc = self.tc
        memo = TokenMemo(self.model.backbone, self.store)
        self.result = TrainResult(self.run_dir, self.global_step, False, float("nan"), frames_encoded=self.encoded,
                                  feature_dir=str(self.store.directory) if self.store else None)
        self.bar = tqdm(total=tc.epochs * self.steps_per_epoch, initial=self.global_step,
                        desc=f"train {self.cfg.variant} seed {self.job.seed}", unit="step", disable=not self.progress)
        self.last_loss = float("nan")
        self.frames_before = self.model.backbone.frames_encoded
        self.started = time.perf_counter()
        while self.epoch < tc.epochs:
            if self._steps():
                return self._finish(False)
            if self.step_in_epoch == self.steps_per_epoch:
                self.epoch, self.step_in_epoch = self.epoch + 1, 0
            done = self.epoch >= tc.epochs
            if self.main and (self.epoch % tc.val_every == 0 or done):
                self._validation(memo)
            self.acc.wait_for_everyone()
            if done or self.epoch % tc.checkpoint_every == 0:
                self.checkpoint(done)
        return self._finish(True)

    def _finish(self, finished: bool) -> TrainResult:
        self.bar.close()
        result = self.result
        result.global_step, result.last_loss, result.finished = self.global_step, self.last_loss, finished
        result.backbone_frames_in_steps = self.model.backbone.frames_encoded - self.frames_before
        return result

    def _steps(self) -> bool:
        """The current epoch's steps from ``step_in_epoch`` on, or until a step checkpoint rolls the epoch over;
        True when the job's ``stop_after_steps`` is reached (a checkpoint written)."""
        tc, job, G = self.tc, self.job, self.tc.global_batch
        sampler = GlobalBatchSampler(len(self.items), G, self.rank, self.world, job.seed, self.epoch, self.step_in_epoch)
        # the loader's own generator: each new iterator draws a base seed from it, and drawing it from the global
        # RNG would shift dropout after a resume (a resumed epoch opens one iterator more than a straight one)
        loader = torch.utils.data.DataLoader(self.items, batch_sampler=sampler, num_workers=tc.num_workers,
                                             pin_memory=self.acc.device.type == "cuda",
                                             generator=torch.Generator().manual_seed(stable_int("spot-loader", job.seed, self.epoch) % (1 << 63)))
        self.ddp.train()
        t_wait = time.perf_counter()
        for batch in loader:
            t_got = time.perf_counter()
            self._step(batch)
            t_done = time.perf_counter()
            self.result.seconds_data += t_got - t_wait
            self.result.seconds_compute += t_done - t_got
            self.result.samples += G
            self.bar.update(1)
            self.bar.set_postfix(loss=f"{self.last_loss:.4f}", samples_s=f"{G / max(t_done - t_wait, 1e-9):.0f}")
            if self.main and (self.global_step % 10 == 0 or self.global_step == 1):
                self._log_loss()
            stop = job.stop_after_steps is not None and self.global_step >= job.stop_after_steps
            if stop or (tc.checkpoint_every_steps and self.global_step % tc.checkpoint_every_steps == 0):
                if self.step_in_epoch == self.steps_per_epoch:  # the position after an epoch's last step is the next epoch
                    self.epoch, self.step_in_epoch = self.epoch + 1, 0
                self.checkpoint(False)
            if stop:
                return True
            if self.step_in_epoch == 0:  # a step checkpoint just rolled the epoch over
                break
            t_wait = time.perf_counter()
        return False

    def _step(self, batch: dict[str, torch.Tensor]) -> None:
        """One optimiser step on one global batch; a loss that is no longer finite stops the training."""
        acc, tc = self.acc, self.tc
        batch = _to(batch, acc.device)
        with acc.autocast():
            loss = self.ddp(batch)
        acc.backward(loss)
        if tc.grad_clip > 0 and acc.sync_gradients:
            acc.clip_grad_norm_(self.params, tc.grad_clip)
        self.optimizer.step()
        self.scheduler.step()
        self.optimizer.zero_grad(set_to_none=True)
        self.last_loss = float(acc.reduce(loss.detach(), reduction="mean").item())
        self.global_step += 1
        self.step_in_epoch += 1
        if not np.isfinite(self.last_loss):  # every process sees the same reduced loss, so all stop here
            if self.main:
                self._log_loss()
            self.bar.close()
            raise diverged(self.global_step, f"the training loss is {self.last_loss}", self.run_dir)

    def _log_loss(self) -> None:
        _append_jsonl(self.run_dir / "log.jsonl", {"step": self.global_step, "epoch": self.epoch, "loss": self.last_loss,
                                                   "lr": self.scheduler.get_last_lr()[0]})

    def _validation(self, memo: Any) -> None:
        """Validate (capped batches), record it in ``val.jsonl`` and print it; non-finite metrics stop the run."""
        metrics = validate(self.model, self.val, max(1, self.tc.global_batch // self.world), self.tc.val_batches, memo,
                           self.acc.autocast)
        _append_jsonl(self.run_dir / "val.jsonl", {"epoch": self.epoch, "step": self.global_step, **metrics})
        a = metrics["all"]
        bad = [k for k in ("fde_cm", "pos_l2_cm", "s10_pct") if not isinstance(a.get(k), (int, float))
               or not np.isfinite(a[k])]
        if bad:
            self.bar.close()
            raise diverged(self.global_step, f"the validation {', '.join(bad)} is not a finite number "
                                             "(the model predicts NaN or Inf)", self.run_dir)
        self.bar.write(f"epoch {self.epoch}: val FDE {a['fde_cm']:.2f} cm, Pos.L2 {a['pos_l2_cm']:.2f} cm, "
                       f"S@10 {a['s10_pct']:.1f}% ({metrics['n_samples']} samples)")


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
