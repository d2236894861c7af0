"""Training data for SPOT: samples built by the harness's own batch builder, per-sample noise, global batches.

Training samples of a visual variant get their first frame from ``spvtp_bench.harness.runner.BatchBuilder``, the
code that renders validation samples at test time (boxes drawn at source resolution, then resized), so a model
is trained on exactly the pixels it is evaluated on.

Randomness never depends on the process or call order: the flow time / diffusion step and the noise of a
training sample derive from ``(seed, epoch, sample index)``; the epoch's sample order from ``(seed, epoch)``;
the initial noise of a prediction from ``(sample id, seed)``. So the global batch of a step, and each sample's
loss terms, are the same on one process or eight, and an interrupted run replays exactly.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import torch

from spvtp_bench.data.config import SampleConfig
from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import SampleBatch
from spvtp_bench.io import stable_int

from .configuration import ACTION_DIM, FLOW_BETA, FLOW_T_SCALE, FLOW_T_SHIFT, SpotConfig


class HarnessSamples:
    """The samples of one split under one prompt variant (``correct`` prompt), batched like the harness.

    Args:
        data_root, manifest: the data and its split manifest.
        split: ``train`` or ``val``.
        variant: the prompt variant.
        config: sample construction (the protocol's H, K, stride, image size, resize).
        cache_dir: the frame cache folder (None decodes directly).
        protocol_id: the protocol's id (seeds prompt interventions; unused under ``correct``).
    """

    def __init__(self, data_root: str, manifest: Any, split: str, variant: str, config: SampleConfig,
                 cache_dir: str | None, protocol_id: str = "") -> None:
        from spvtp_bench.data.dataset import EgoSPTDataset
        from spvtp_bench.harness.runner import BatchBuilder

        self.ds = EgoSPTDataset(data_root, manifest=manifest, split=split, config=config, cache_dir=cache_dir)
        if not len(self.ds):
            raise ConfigError(f"the {split} split has no samples", where=str(data_root),
                              fix="check the manifest, the data root and --history/--horizon")
        self.split = split
        self.variant = variant
        self.builder = BatchBuilder(self.ds, protocol_id, variant, "correct", 0)

    def __len__(self) -> int:
        return len(self.ds)

    def prepare(self, progress: bool = False) -> None:
        """Fill the frame cache (decode every episode once)."""
        self.ds.prepare_frames(progress=progress)

    def batch(self, indices: list[int]) -> SampleBatch:
        return self.builder.batch(indices)

    def future(self, indices: list[int] | np.ndarray) -> np.ndarray:
        """(n, H, 10) float32 target chunks."""
        out = []
        for i in indices:
            ref = self.ds.samples[int(i)]
            t0, fut, _ = self.ds.actions(ref.episode)
            out.append(fut[ref.t - int(t0[0])])
        return np.stack(out)

    def scenes(self, indices: list[int] | np.ndarray) -> list[str]:
        return [self.ds.episodes[self.ds.samples[int(i)].episode].key.scene for i in indices]

    def all_futures(self) -> np.ndarray:
        """(N, H, 10) float64 every target chunk of the split (for the normalisation statistics)."""
        return np.concatenate([self.ds.actions(e)[1] for e in range(len(self.ds.episodes))]).astype(np.float64)


def action_statistics(futures: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and std (10,) of (N, H, 10) chunks, std clamped at 1e-4."""
    flat = futures.reshape(-1, ACTION_DIM)
    return flat.mean(axis=0), np.maximum(flat.std(axis=0), 1e-4)


def inputs_from_batch(batch: SampleBatch) -> dict[str, torch.Tensor]:
    """The model inputs of a harness batch (frames stay uint8)."""
    return {
        "first_frame": torch.from_numpy(np.ascontiguousarray(batch.first_frame)),
        "current_frame": torch.from_numpy(np.ascontiguousarray(batch.current_frame)),
        "history": torch.from_numpy(np.ascontiguousarray(batch.history, np.float32)),
        "prompt_object": torch.from_numpy(np.ascontiguousarray(batch.prompt_object, np.float32)),
        "prompt_target": torch.from_numpy(np.ascontiguousarray(batch.prompt_target, np.float32)),
        "prompt_mask": torch.from_numpy(np.ascontiguousarray(batch.prompt_mask, bool)),
    }


def initial_noise(sample_ids: list[str], seed: int, horizon: int) -> torch.Tensor:
    """(B, H, 10) standard normal noise, sample b's from ``(sample id, seed)`` alone."""
    out = torch.empty(len(sample_ids), horizon, ACTION_DIM)
    g = torch.Generator()
    for b, sid in enumerate(sample_ids):
        g.manual_seed(stable_int("spot-initial-noise", sid, seed) % (2**63))
        out[b] = torch.randn(horizon, ACTION_DIM, generator=g)
    return out


def training_draws(cfg: SpotConfig, seed: int, epoch: int, index: int) -> dict[str, Any]:
    """A training sample's noise (H, 10), flow time t ~ 0.999 Beta(1.5, 1) + 0.001 and diffusion step."""
    rng = np.random.default_rng(stable_int("spot-train-draws", seed, epoch, index))
    noise = rng.standard_normal((cfg.horizon, ACTION_DIM)).astype(np.float32)
    t = rng.beta(*FLOW_BETA) * FLOW_T_SCALE + FLOW_T_SHIFT
    k = rng.integers(0, cfg.diffusion_train_steps)
    return {"noise": noise, "time": np.float32(t), "timestep": np.int64(k)}


class TrainItems(torch.utils.data.Dataset):  # type: ignore[misc]
    """Training items ``(epoch, index) -> dict``: tokens from a feature store, or frames.

    With ``store`` the frame keys of every sample are resolved once here (one pass over the pixels, no backbone),
    and an item is two memory-mapped token rows plus small arrays; without it, an item is built by the harness's
    batch builder (frames decoded from the frame cache, boxes rendered).
    """

    def __init__(self, samples: HarnessSamples, cfg: SpotConfig, seed: int, store: Any | None = None,
                 chunk: int = 256) -> None:
        from .features import frame_keys

        self.samples = samples
        self.cfg = cfg
        self.seed = seed
        self.store = store
        n = len(samples)
        self.future = samples.future(np.arange(n)).astype(np.float32)
        self.first_keys: np.ndarray | None = None
        self.current_keys: np.ndarray | None = None
        if store is not None:
            fk, ck, hist, po, pt, pm = [], [], [], [], [], []
            for s in range(0, n, chunk):
                b = samples.batch(list(range(s, min(n, s + chunk))))
                fk.append(frame_keys(b.first_frame))
                ck.append(frame_keys(b.current_frame))
                hist.append(b.history)
                po.append(b.prompt_object)
                pt.append(b.prompt_target)
                pm.append(b.prompt_mask)
            self.first_keys, self.current_keys = np.concatenate(fk), np.concatenate(ck)
            missing = int((~store.contains(self.first_keys)).sum() + (~store.contains(self.current_keys)).sum())
            if missing:
                raise ConfigError(f"{missing} frame(s) of the {samples.split} split are not in the feature cache",
                                  where=str(store.directory), fix="run `spvtp-bench spot features` first")
            self.history = np.concatenate(hist).astype(np.float32)
            self.prompt_object = np.concatenate(po).astype(np.float32)
            self.prompt_target = np.concatenate(pt).astype(np.float32)
            self.prompt_mask = np.concatenate(pm)

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, item: tuple[int, int]) -> dict[str, Any]:
        epoch, i = item
        out: dict[str, Any] = training_draws(self.cfg, self.seed, epoch, i)
        out["future"] = self.future[i]
        out["index"] = np.int64(i)
        if self.store is not None:
            assert self.first_keys is not None and self.current_keys is not None
            out["first_tokens"] = np.array(self.store.get(self.first_keys[i]))  # a copy out of the memory map
            out["current_tokens"] = np.array(self.store.get(self.current_keys[i]))
            out["history"] = self.history[i]
            out["prompt_object"] = self.prompt_object[i]
            out["prompt_target"] = self.prompt_target[i]
            out["prompt_mask"] = self.prompt_mask[i]
            return out
        b = self.samples.batch([i])
        out.update({"first_frame": b.first_frame[0], "current_frame": b.current_frame[0], "history": b.history[0],
                    "prompt_object": b.prompt_object[0], "prompt_target": b.prompt_target[0],
                    "prompt_mask": b.prompt_mask[0]})
        return out


class GlobalBatchSampler:
    """This process's share of each global batch: ``[(epoch, index), ...]`` of length global_batch / processes.

    The epoch's order is a permutation drawn from ``(seed, epoch)``; global batch s is its slice
    ``[s G, (s + 1) G)`` (the incomplete tail is dropped) and process r takes the r-th of its equal parts, so
    the set of samples of a step does not depend on the number of processes. ``start_step`` skips steps
    already done (resume) without loading them.
    """

    def __init__(self, n: int, global_batch: int, rank: int, world: int, seed: int, epoch: int,
                 start_step: int = 0) -> None:
        if global_batch % world:
            raise ConfigError(f"global batch {global_batch} is not divisible by {world} processes",
                              fix="pick a global batch that is a multiple of the process count")
        if n < global_batch:
            raise ConfigError(f"the training split has {n} samples, fewer than one global batch ({global_batch})",
                              fix="lower global_batch (--set global_batch=...)")
        self.n, self.G, self.rank, self.world = n, global_batch, rank, world
        self.seed, self.epoch, self.start_step = seed, epoch, start_step

    @staticmethod
    def steps_per_epoch(n: int, global_batch: int) -> int:
        return n // global_batch

    def __len__(self) -> int:
        return max(0, self.n // self.G - self.start_step)

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        perm = np.random.default_rng(stable_int("spot-order", self.seed, self.epoch)).permutation(self.n)
        b = self.G // self.world
        for s in range(self.start_step, self.n // self.G):
            part = perm[s * self.G + self.rank * b : s * self.G + (self.rank + 1) * b]
            yield [(self.epoch, int(i)) for i in part]
