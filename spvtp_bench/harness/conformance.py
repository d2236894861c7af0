"""``spvtp-bench conformance``: does a predictor keep the protocol's promises?

Checks, on validation samples of a (synthetic) protocol: output shape and dtype; the contract checks of
``validate`` (finite as float32, non-degenerate rot6d, gripper width in range); determinism under a fixed seed;
invariance to batch size and to sample order; and a cross-sample leakage probe (a sample's output must not
change when the other samples of its batch are replaced by noise, their source-resolution first frames included).

One predictor instance serves every check, with the lifecycle of ``spvtp_bench.harness.api``: ``setup`` once,
then ``reset(seed)`` before each probe pass (the full batch, its repeat, the batch-size probe, the order probe,
and one pass per sample of the leakage probe).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import SubmissionError
from .api import SampleBatch, ensure_setup, predict_batch, predictor_attr, reset_predictor
from .runner import BatchBuilder, RunSpec, check_spec, make_context, open_validation

MAX_CONFORMANCE_SAMPLES = 10_000  # each sample is one more predict pass of the leakage probe


@dataclass
class CheckResult:
    name: str
    ok: bool
    detail: str
    fix: str = ""

    def line(self) -> str:
        return f"[{'ok' if self.ok else 'FAIL'}] {self.name}: {self.detail}" + ("" if self.ok else f" (fix: {self.fix})")


def _noise_batch(b: SampleBatch, keep: int, rng: np.random.Generator) -> SampleBatch:
    """Replace every sample but ``keep`` by noise (frames, source frames, history, prompts, state)."""
    def scramble(x: np.ndarray, kind: str) -> np.ndarray:
        y = x.copy()
        others = [i for i in range(len(b)) if i != keep]
        if kind == "u8":
            y[others] = rng.integers(0, 256, size=y[others].shape, dtype=np.uint8)
        elif kind == "f":
            y[others] = rng.normal(0, 1, size=y[others].shape).astype(y.dtype)
        else:
            y[others] = rng.random(size=y[others].shape) < 0.5
        return y

    source = None
    if b.first_frame_source is not None:  # one array per sample: each other sample's becomes noise of its size
        source = [s if i == keep else rng.integers(0, 256, size=s.shape, dtype=np.uint8)
                  for i, s in enumerate(b.first_frame_source)]
    return replace(b, first_frame=scramble(b.first_frame, "u8"), current_frame=scramble(b.current_frame, "u8"),
                   history=scramble(b.history, "f"), prompt_object=scramble(b.prompt_object, "f"),
                   prompt_target=scramble(b.prompt_target, "f"), prompt_mask=scramble(b.prompt_mask, "b"),
                   first_frame_source=source, state=None if b.state is None else scramble(b.state, "f"))


def _run(predictor: Any, batch: SampleBatch) -> np.ndarray:
    return np.asarray(predict_batch(predictor, batch))


def run_conformance(predictor: Any, spec: RunSpec, n_samples: int = 24, atol: float = 1e-5) -> list[CheckResult]:
    """Run every check; returns one result per check (all ok means conformant).

    Raises:
        ConfigError: settings out of range (``check_spec``; ``n_samples`` in ``[1, MAX_CONFORMANCE_SAMPLES]``).
        PredictorError: a hook raised or exited (``SystemExit``): one line, the command exits non-zero.
    """
    from ..values import parse_int

    check_spec(spec)
    n_samples = parse_int("--samples", n_samples, 1, MAX_CONFORMANCE_SAMPLES)
    ds, protocol = open_validation(spec)
    pid = protocol["protocol_id"]
    ds.prepare_frames()
    ensure_setup(predictor, make_context(spec, ds, pid))
    builder = BatchBuilder(ds, pid, spec.variant, spec.condition, spec.seed,
                           bool(predictor_attr(predictor, "wants_source_first_frame", False)))
    idx = list(range(min(n_samples, len(ds))))
    H = ds.config.horizon
    results: list[CheckResult] = []

    def reset(seed: int) -> None:
        reset_predictor(predictor, seed)

    reset(spec.seed)
    full = builder.batch(idx)
    out = _run(predictor, full)
    shape_ok = out.shape == (len(idx), H, 10) and np.issubdtype(out.dtype, np.floating)
    results.append(CheckResult("shape and dtype", shape_ok, f"got {out.shape} {out.dtype}, want ({len(idx)}, {H}, 10) float",
                               "return an (B, H, 10) float array"))
    if not shape_ok:
        return results
    from ..submission import check_actions_batch

    try:
        check_actions_batch(out, full.sample_ids)
        results.append(CheckResult("output contract (as validate)", True,
                                   "finite as float32, non-degenerate rotations, gripper widths in range"))
    except SubmissionError as exc:
        results.append(CheckResult("output contract (as validate)", False, f"{exc.where}: {exc.what}", exc.fix or ""))
        return results
    reset(spec.seed)
    again = _run(predictor, full)
    same = bool(np.array_equal(out, again))
    results.append(CheckResult("deterministic under a fixed seed", same,
                               "identical after reset(seed)" if same else f"max diff {np.abs(out - again).max():.3g}",
                               "derive all randomness from the seed passed to reset() (or from sample ids)"))

    def compare(name: str, other: np.ndarray, fix: str) -> None:
        diff = float(np.abs(other - out).max())
        results.append(CheckResult(name, diff <= atol, f"max diff {diff:.3g}", fix))

    reset(spec.seed)
    ones = np.concatenate([_run(predictor, builder.batch([i])) for i in idx])
    compare("batch-size invariance (1 vs all)", ones, "compute each sample independently (no batch statistics)")
    perm = np.random.default_rng(0).permutation(len(idx))
    reset(spec.seed)
    permuted = _run(predictor, builder.batch([idx[p] for p in perm]))
    inv = np.empty_like(permuted)
    inv[perm] = permuted
    compare("sample-order invariance", inv, "do not let a sample's output depend on its position in the batch")
    rng = np.random.default_rng(1)
    leak = np.empty_like(out)
    for j in range(len(idx)):
        reset(spec.seed)
        leak[j] = _run(predictor, _noise_batch(full, j, rng))[j]
    compare("cross-sample leakage probe", leak, "a sample's output must use only that sample's inputs")
    return results
