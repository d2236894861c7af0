"""Hierarchical paired bootstrap over seeds and validation episodes (paper Appendix D).

For each resample b: draw S seeds with replacement (by index, shared by both models: seeds are paired by
value) and E validation episodes with replacement; compute every metric of A and of B on that draw and record
A - B. A metric on a draw is the mean of its per-sample values over every sample of every drawn episode under
every drawn seed, with multiplicity:

    metric_b = sum_s C[b, s] sum_e M[b, e] T[s, e] / (S * sum_e M[b, e] n_e)

where C and M count how often each seed and episode was drawn, T[s, e] is the sum of the per-sample values of
episode e under seed s and n_e its sample count. Because A and B share C and M, the difference is the same
formula applied to T_A - T_B. Everything is matrix algebra over the resamples: no Python loop over them.
The interval is the 2.5th and 97.5th percentile of the resampled differences (numpy's linear rule).

A zero-width interval (every resample gave the same difference: one episode under one seed, say) says
nothing about the spread, so it never counts as excluding zero (``BootstrapResult.zero_width``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import FloatArray, IntArray

#: an interval narrower than this (relative to its magnitude, at least 1) is zero-width: float rounding of
#: resamples that are all the same difference, never evidence of a real effect
ZERO_WIDTH_RTOL = 1e-12


def episode_totals(values: FloatArray, episode_idx: IntArray, n_episodes: int) -> tuple[FloatArray, FloatArray]:
    """Sum per-sample values within episodes.

    Args:
        values: (S, N, K) per-sample values for S seeds.
        episode_idx: (N,) episode index of each sample, in [0, n_episodes).

    Returns:
        T: (S, E, K) per-episode sums; n: (E,) samples per episode.
    """
    S, N, K = values.shape
    idx = np.asarray(episode_idx, dtype=np.int64)
    # one bincount over (seed, metric, episode) bins: T[s, e, k] = sum of values[s, i, k] over i in e
    bins = (np.arange(S * K)[:, None] * n_episodes + idx[None, :]).ravel()
    flat = values.transpose(0, 2, 1).reshape(S * K, N).ravel()
    T = np.bincount(bins, weights=flat, minlength=S * K * n_episodes).reshape(S, K, n_episodes).transpose(0, 2, 1)
    return np.ascontiguousarray(T), np.bincount(idx, minlength=n_episodes).astype(np.float64)


def draw_resamples(n_resamples: int, n_seeds: int, n_episodes: int, seed: int) -> tuple[IntArray, IntArray]:
    """Seed indices (B, S) and episode indices (B, E), drawn with replacement from ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    seed_idx = rng.integers(0, n_seeds, size=(n_resamples, n_seeds), dtype=np.int32)
    ep_idx = rng.integers(0, n_episodes, size=(n_resamples, n_episodes), dtype=np.int32)
    return seed_idx, ep_idx


def resample_counts(idx: IntArray, n: int) -> FloatArray:
    """(B, n) how often each of ``n`` items is drawn in each resample of ``idx`` (B, k) item indices."""
    B = idx.shape[0]
    flat = (idx + (n * np.arange(B, dtype=idx.dtype))[:, None]).ravel()
    return np.bincount(flat, minlength=B * n).reshape(B, n).astype(np.float64)


def resampled_metrics(T: FloatArray, n: FloatArray, seed_idx: IntArray, ep_idx: IntArray) -> FloatArray:
    """(B, K) metric values on each resample, from per-episode sums T (S, E, K)."""
    S, E, K = T.shape
    C = resample_counts(seed_idx, S)
    M = resample_counts(ep_idx, E)
    MT = (M @ T.transpose(1, 0, 2).reshape(E, S * K)).reshape(-1, S, K)
    num = np.einsum("bs,bsk->bk", C, MT)
    den = S * (M @ n)
    return num / den[:, None]


@dataclass(frozen=True)
class BootstrapResult:
    """Point difference on the full data, the 95% percentile interval, and the resampled differences."""

    point: FloatArray  # (K,)
    lo: FloatArray  # (K,)
    hi: FloatArray  # (K,)
    samples: FloatArray  # (B, K)

    @property
    def zero_width(self) -> np.ndarray:
        """(K,) True where the interval has no width: every resample gave (up to rounding) the same difference."""
        scale = np.maximum(1.0, np.maximum(np.abs(self.lo), np.abs(self.hi)))
        return np.asarray((self.hi - self.lo) <= ZERO_WIDTH_RTOL * scale, bool)

    @property
    def excludes_zero(self) -> np.ndarray:
        """(K,) True where the interval lies wholly above or below zero and is not ``zero_width``."""
        return np.asarray(((self.lo > 0) | (self.hi < 0)) & ~self.zero_width, bool)


def paired_bootstrap(
    values_a: FloatArray, values_b: FloatArray, episode_idx: IntArray, n_resamples: int = 10_000, seed: int = 0,
    level: float = 0.95,
) -> BootstrapResult:
    """Hierarchical paired bootstrap of A - B.

    Args:
        values_a: (S, N, K) per-sample metric values of A, seeds paired with B's by position.
        values_b: (S, N, K) the same for B, on the same samples.
        episode_idx: (N,) episode index per sample (0..E-1).
    """
    if values_a.shape != values_b.shape:
        raise ValueError(f"A and B differ in shape: {values_a.shape} vs {values_b.shape}")
    E = int(episode_idx.max()) + 1
    T, n = episode_totals(values_a - values_b, episode_idx, E)
    point = T.sum(axis=(0, 1)) / (T.shape[0] * n.sum())
    seed_idx, ep_idx = draw_resamples(n_resamples, T.shape[0], E, seed)
    samples = resampled_metrics(T, n, seed_idx, ep_idx)
    a = (1 - level) / 2 * 100
    lo, hi = np.percentile(samples, [a, 100 - a], axis=0)
    return BootstrapResult(point, lo, hi, samples)
