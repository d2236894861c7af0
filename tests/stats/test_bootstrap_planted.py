"""``stats.bootstrap.paired_bootstrap``: the percentile interval of the resampled differences, against a loop
over the same seeded resamples (the 2.5th and 97.5th percentiles at level 0.95, numpy's linear rule)."""

from __future__ import annotations

import numpy as np
import pytest

from spvtp_bench.stats.bootstrap import draw_resamples, paired_bootstrap


def _reference_samples(a: np.ndarray, b: np.ndarray, ep: np.ndarray, n_resamples: int, seed: int) -> np.ndarray:
    """(B, K): for each resample, the mean of A - B over every sample of every drawn episode under every drawn
    seed, with multiplicity (one list of rows per resample, built by loops)."""
    S = a.shape[0]
    E = int(ep.max()) + 1
    seed_idx, ep_idx = draw_resamples(n_resamples, S, E, seed)
    d = a - b
    out = []
    for sb, eb in zip(seed_idx, ep_idx):
        rows = [d[s, i] for s in sb for e in eb for i in np.flatnonzero(ep == e)]
        out.append(np.mean(rows, axis=0))
    return np.array(out)


@pytest.mark.parametrize("level", [0.95, 0.9, 0.5])
def test_interval_is_the_central_percentiles_of_the_resamples(level: float) -> None:
    rng = np.random.default_rng(11)
    S, n, K = 3, 40, 2
    ep = np.sort(rng.integers(0, 8, n))
    ep = np.unique(ep, return_inverse=True)[1]
    a = rng.normal(size=(S, n, K)) + ep[None, :, None] * 0.2
    b = a + rng.normal(0.3, 1.0, (S, n, K))
    B = 300
    r = paired_bootstrap(a, b, ep, n_resamples=B, seed=5, level=level)
    ref = _reference_samples(a, b, ep, B, 5)
    np.testing.assert_allclose(r.samples, ref, rtol=0, atol=1e-12)
    tail = (1 - level) / 2 * 100
    np.testing.assert_allclose(r.lo, np.percentile(ref, tail, axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.hi, np.percentile(ref, 100 - tail, axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.point, (a - b).mean(axis=(0, 1)), rtol=0, atol=1e-12)
    # the interval holds the stated share of the resamples (up to the interpolation at its ends)
    inside = ((ref >= r.lo) & (ref <= r.hi)).mean(axis=0)
    assert np.all(np.abs(inside - level) <= 2.0 / B + 1e-12)
