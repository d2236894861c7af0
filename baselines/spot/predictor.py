"""``SpotPredictor``: a trained SPOT run as a harness ``Predictor`` (registered as ``spot``).

    spvtp-bench predict --predictor spot --predictor-arg checkpoint=RUN_DIR --data-root R --manifest M \\
        --variant vision_bbox_and_bbox --out preds.parquet

The model is loaded once per process (``interventions`` reuses it for every condition) and its backbone tokens
are memoised by frame, so the current frames shared by all conditions are encoded once. A checkpoint trained on
another protocol id or prompt variant than the run is refused unless ``allow_mismatch=true``; either way
``run_notes`` (the predictions' ``spvtp.notes``) records what it was trained on. The initial noise of a sample derives from
``(sample id, noise_seed)``, 0 by default as in the paper (``noise_seed=run`` uses the run's seed): a prediction
does not depend on batch size, order or device count.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import PredictorContext, SampleBatch
from spvtp_bench.values import parse_bool, parse_device, parse_float, parse_int, parse_path, quote

_LOADED: dict[tuple[str, str], tuple[Any, dict[str, Any], dict[str, Any]]] = {}
#: checkpoint loads per process (the tests check that a run loads the model once)
LOADS = {"count": 0}


def _feature_cache(value: Any) -> str | None:
    """``auto``, none, or an existing feature-cache folder (one holding ``cache.json``)."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("none", "")):
        return None
    if value == "auto":
        return "auto"
    p = parse_path("feature_cache", value)
    if not (p.is_dir() and (p / "cache.json").is_file()):
        raise ConfigError("feature_cache is not a feature-cache folder (no cache.json)", where=str(p),
                          fix="pass the folder `spvtp-bench spot features` built, auto (the default) or none")
    return str(p)


def _noise_seed(value: Any) -> int | None:
    """The seed of the initial action noise: an integer (the paper's rule is 0), or ``run`` for the run's seed."""
    if isinstance(value, str) and value.strip().lower() == "run":
        return None
    return parse_int("noise_seed", value, 0, (1 << 63) - 1)


def noise_rule(noise_seed: int | None) -> int | str:
    """The evaluation-noise rule a file records (``spot_noise_seed`` in its notes): the integer seed, or ``run``."""
    return "run" if noise_seed is None else noise_seed


def encoder_description(run: dict[str, Any]) -> str:
    """A run's image encoder in words, for the predictions' notes (one model name serves every encoder):
    ``tf_efficientnet_lite0, weights efficientnet-lite0, frozen``."""
    model, weights = run.get("model", {}), (run.get("backbone") or {}).get("weights_file_name")
    init = f"weights {weights}" if weights else "random init"
    blocks = model.get("backbone_frozen_blocks") or 0
    tuned = "frozen" if model.get("freeze_backbone", True) else (
        f"fine-tuned (first {blocks} blocks frozen)" if blocks else "fine-tuned")
    return f"{model.get('backbone', '?')}, {init}, {tuned}"


def load_cached(checkpoint: str, device: str) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """``checkpoint.load_policy`` memoised per (path, device) for the life of the process."""
    from .checkpoint import load_policy

    key = (str(Path(checkpoint).resolve()), device)
    if key not in _LOADED:
        _LOADED[key] = load_policy(checkpoint, device)
        LOADS["count"] += 1
    return _LOADED[key]


class SpotPredictor:
    """Predicts with a trained SPOT run.

    Args:
        checkpoint: a run folder (its newest checkpoint) or one checkpoint folder; ``{seed}`` in it is replaced by
            the run's seed (``checkpoint=runs/vbb-s{seed}``), so the per-seed predictions of a multi-seed model share
            one set of predictor options and score and compare as one model.
        device: ``auto`` (the process's GPU under ``accelerate launch``/``torchrun``, else CPU), ``cpu``, ``cuda:0``.
        allow_mismatch: accept a run whose protocol id or variant differs from the checkpoint's.
        feature_cache: a feature-cache folder of the same backbone, read for the tokens it holds (frames it lacks
            are encoded online); ``auto``: the backbone's default folder when it exists; None: none.
        memo_gib: memory budget of the in-process token memo (per checkpoint), in (0, 1024] GiB.
        noise_seed: seed of the initial action noise, drawn per sample from (sample id, noise_seed): ``0`` by
            default, the paper's "deterministic initial action noise with sample seed 0", so every run seed sees the
            same noise; ``run`` draws it from (sample id, run seed) instead (spvtp-bench 0.2's rule).

    Every option is checked when the predictor is built: booleans are true/false/1/0/yes/no, numbers finite and
    in range, paths have ``~`` expanded.
    """

    wants_source_first_frame = False

    def __init__(self, checkpoint: str, device: str = "auto", allow_mismatch: bool = False,
                 feature_cache: str | None = "auto", memo_gib: float = 1.0, noise_seed: int | str = 0) -> None:
        from .checkpoint import read_run

        self.device = parse_device(device)
        self.template = str(parse_path("checkpoint", checkpoint))
        self.allow_mismatch = parse_bool("allow_mismatch", allow_mismatch)
        self.feature_cache = _feature_cache(feature_cache)
        self.memo_gib = parse_float("memo_gib", memo_gib, 1e-6, 1024.0)
        self.noise_seed = _noise_seed(noise_seed)
        self._memos: dict[str, Any] = {}
        self.seed = 0
        self.checkpoint = ""
        if "{seed}" in self.template:
            import glob

            pattern = self.template.replace("{seed}", "*")
            found = sorted(p for p in glob.glob(pattern) if (Path(p) / "run.json").is_file()
                           or (Path(p) / "state.json").is_file())
            if not found:
                raise ConfigError("no run folder matches the checkpoint template", where=self.template,
                                  fix="train the seeds first, or check the path (use {seed} for the seed)")
            runs = [read_run(p if (Path(p) / "run.json").is_file() else Path(p).parent.parent) for p in found]
            variants = {r["data"]["variant"] for r in runs}
            pids = {r["data"]["protocol_id"] for r in runs}
            if len(variants) > 1:
                raise ConfigError(f"the runs matching the template were trained on different variants "
                                  f"({', '.join(sorted(variants))})", where=self.template,
                                  fix="one template per variant")
            self.variant = variants.pop()
            #: written into the predictions' ``spvtp.notes`` (beside the run's own protocol id and variant), so a
            #: mismatch accepted with ``allow_mismatch`` stays visible in the file
            encoders = sorted({encoder_description(r) for r in runs})
            self.run_notes: dict[str, Any] = {"spot_trained_protocol_id": sorted(pids)[0] if len(pids) == 1 else sorted(pids),
                                              "spot_trained_variant": self.variant, "spot_checkpoint": self.template,
                                              "spot_encoder": encoders[0] if len(encoders) == 1 else encoders,
                                              "spot_noise_seed": noise_rule(self.noise_seed)}
        else:
            self._select(self.template)
            self.variant = self.run["data"]["variant"]
            self.run_notes = {"spot_trained_protocol_id": self.run["data"]["protocol_id"],
                              "spot_trained_variant": self.variant, "spot_training_seed": self.run["seed"],
                              "spot_encoder": encoder_description(self.run),
                              "spot_checkpoint_step": self.state.get("global_step"),
                              "spot_noise_seed": noise_rule(self.noise_seed)}
        # one name for every training seed, so per-seed files of a model score and compare as one model
        self.name = f"spot-{self.variant}"

    def _select(self, path: str) -> None:
        """Load (once per process) and use the checkpoint at ``path``."""
        from .features import FeatureStore, TokenMemo, cache_identity, default_feature_dir

        self.policy, self.run, self.state = load_cached(path, self.device)
        self.checkpoint = path
        self.cfg = self.policy.cfg
        self.trained_protocol_id = self.run["data"]["protocol_id"]
        if path not in self._memos:
            store = None
            ident = cache_identity(self.cfg, self.run["backbone"]["weights_sha256"], self.policy.backbone)
            if self.feature_cache == "auto":  # the backbone's default folder, if a run or `spot features` made it
                auto = default_feature_dir(ident)
                store = FeatureStore(auto, ident) if (auto / "cache.json").is_file() else None
            elif self.feature_cache:
                store = FeatureStore(self.feature_cache, ident)
            self._memos[path] = TokenMemo(self.policy.backbone, store, int(self.memo_gib * (1 << 30)))
        self.memo = self._memos[path]
        mp = self.run["train"].get("mixed_precision", "auto")
        self._bf16 = self.device.startswith("cuda") and mp in ("auto", "bf16")

    def _for_seed(self, seed: int) -> None:
        if "{seed}" in self.template:
            path = self.template.replace("{seed}", str(seed))
            if path != self.checkpoint:
                if not (Path(path).exists()):
                    raise ConfigError(f"no checkpoint for seed {seed}", where=path,
                                      fix="train that seed, or predict with the seeds that were trained")
                self._select(path)

    def _mismatch(self, what: str, trained: str, asked: str, fix: str) -> None:
        if not self.allow_mismatch:
            raise ConfigError(f"checkpoint was trained on {what} {quote(trained, 80)}, this run uses {quote(asked, 80)}",
                              where=self.checkpoint, fix=f"{fix}, or pass --predictor-arg allow_mismatch=true")

    def setup(self, context: PredictorContext) -> None:
        self._for_seed(int(getattr(context, "seed", self.seed)))
        if context.protocol_id != self.trained_protocol_id:
            sc = self.run["data"]["sample_config"]
            opts = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in sorted(sc.items())
                            if getattr(context.config, k, v) != v)
            self._mismatch("protocol id", self.trained_protocol_id[:12], context.protocol_id[:12],
                           "evaluate on the data and manifest it was trained with"
                           + (f" and its sample options ({opts})" if opts else ""))
        variant = getattr(context, "variant", None)
        if variant is not None and variant != self.variant:
            self._mismatch("variant", self.variant, variant, f"pass --variant {self.variant}")

    def reset(self, seed: int) -> None:
        self.seed = int(seed)
        self._for_seed(self.seed)

    def predict(self, batch: SampleBatch) -> np.ndarray:
        import contextlib

        import torch

        from .data import initial_noise, inputs_from_batch

        if not self.checkpoint:
            self._for_seed(self.seed)
        if batch.variant != self.variant:
            self._mismatch("variant", self.variant, batch.variant, f"pass --variant {self.variant}")
        if batch.history.shape[1] < self.cfg.history:
            raise ConfigError(f"the model uses K = {self.cfg.history} history steps, the batch has "
                              f"{batch.history.shape[1]}", fix=f"pass --history {self.cfg.history}")
        inputs = inputs_from_batch(batch)
        inputs["first_tokens"] = self.memo.tokens(batch.first_frame)
        inputs["current_tokens"] = self.memo.tokens(batch.current_frame)
        noise = initial_noise(batch.sample_ids, self.seed if self.noise_seed is None else self.noise_seed,
                              self.cfg.horizon)
        amp = torch.autocast("cuda", dtype=torch.bfloat16) if self._bf16 else contextlib.nullcontext()
        with torch.inference_mode(), amp:
            out = self.policy.predict(inputs, noise)
        return contract_safe(out.float().cpu().numpy())


def contract_safe(actions: np.ndarray) -> np.ndarray:
    """(B, H, 10) chunks within the predictions contract: gripper clipped to [0, 0.2] m, and a degenerate 6D
    rotation (never seen from a trained model, possible from an untrained one) replaced by the identity."""
    from spvtp_bench.geometry import rot6d_is_degenerate
    from spvtp_bench.submission import GRIPPER_MAX_M

    out = np.array(actions, dtype=np.float32)
    top = np.float32(GRIPPER_MAX_M)
    if float(top) > GRIPPER_MAX_M:  # the largest float32 that is still <= the limit once widened
        top = np.nextafter(top, np.float32(0))
    out[..., 9] = np.clip(out[..., 9], np.float32(0), top)
    bad = rot6d_is_degenerate(out[..., 3:9].astype(np.float64))
    out[..., 3:9][bad] = np.array([1, 0, 0, 0, 1, 0], np.float32)
    return out
