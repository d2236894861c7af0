"""The vectorized hierarchical paired bootstrap against a naive loop over resamples."""

from __future__ import annotations

import numpy as np
import pytest

from spvtp_bench.stats.bootstrap import draw_resamples, episode_totals, paired_bootstrap, resampled_metrics
from spvtp_bench.stats.seeds import mean_std_over_seeds


def fake_values(rng: np.random.Generator, S: int, E: int, K: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A and B share an episode effect and each has one of its own, so A - B keeps an episode effect (the
    part of the variance that only an episode-level resampling sees)."""
    sizes = rng.integers(2, 9, size=E)
    ep = np.repeat(np.arange(E), sizes)
    shared = rng.normal(0, 1, (E, K))[ep]
    a = shared + rng.normal(0, 0.4, (E, K))[ep] + rng.normal(0, 0.5, (S, len(ep), K)) + 0.3
    b = shared + rng.normal(0, 0.2, (E, K))[ep] + rng.normal(0, 0.5, (S, len(ep), K))
    return a, b, ep


def naive_metric(values: np.ndarray, ep: np.ndarray, seeds: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Materialise the resampled data set and average it, the obvious way."""
    rows = []
    for s in seeds:
        for e in eps:
            rows.append(values[s][ep == e])
    return np.concatenate(rows).mean(axis=0)


def test_matches_naive_on_the_same_draws() -> None:
    rng = np.random.default_rng(0)
    a, b, ep = fake_values(rng, 3, 12)
    seed_idx, ep_idx = draw_resamples(50, 3, 12, seed=4)
    T, n = episode_totals(a - b, ep, 12)
    fast = resampled_metrics(T, n, seed_idx, ep_idx)
    for i in range(50):
        slow = naive_metric(a, ep, seed_idx[i], ep_idx[i]) - naive_metric(b, ep, seed_idx[i], ep_idx[i])
        np.testing.assert_allclose(fast[i], slow, rtol=1e-10, atol=1e-12)


def test_interval_matches_independent_naive_bootstrap_within_mc_tolerance() -> None:
    rng = np.random.default_rng(1)
    a, b, ep = fake_values(rng, 3, 30)
    res = paired_bootstrap(a, b, ep, n_resamples=4000, seed=0)
    r2 = np.random.default_rng(123)
    diffs = []
    for _ in range(1500):
        s = r2.integers(0, 3, 3)
        e = r2.integers(0, 30, 30)
        diffs.append(naive_metric(a, ep, s, e) - naive_metric(b, ep, s, e))
    lo, hi = np.percentile(np.array(diffs), [2.5, 97.5], axis=0)
    width = res.hi - res.lo
    assert np.all(np.abs(res.lo - lo) <= 0.15 * width), (res.lo, lo)
    assert np.all(np.abs(res.hi - hi) <= 0.15 * width), (res.hi, hi)
    np.testing.assert_allclose(res.point, a.mean(axis=(0, 1)) - b.mean(axis=(0, 1)), rtol=1e-12)
    assert res.samples.shape == (4000, 3)


def test_identical_models_give_zero_and_determinism() -> None:
    rng = np.random.default_rng(2)
    a, _, ep = fake_values(rng, 2, 10)
    res = paired_bootstrap(a, a.copy(), ep, n_resamples=500, seed=0)
    assert np.all(res.point == 0) and np.all(res.lo == 0) and np.all(res.hi == 0)
    assert not res.excludes_zero.any()
    b = a + 0.1 * rng.normal(size=a.shape)
    r1 = paired_bootstrap(a, b, ep, 500, seed=7)
    r2 = paired_bootstrap(a.copy(), b.copy(), ep, 500, seed=7)
    r3 = paired_bootstrap(a, b, ep, 500, seed=8)
    assert r1.samples.tobytes() == r2.samples.tobytes()
    assert r1.samples.tobytes() != r3.samples.tobytes()


def test_clear_difference_excludes_zero() -> None:
    rng = np.random.default_rng(3)
    a, b, ep = fake_values(rng, 3, 40)
    res = paired_bootstrap(a, b, ep, n_resamples=2000, seed=0)
    assert res.excludes_zero.all() and (res.lo > 0).all()


def test_seed_mean_and_sample_std() -> None:
    mean, std = mean_std_over_seeds([{"x": 1.0, "n_samples": 5}, {"x": 2.0, "n_samples": 5}, {"x": 6.0, "n_samples": 5}])
    assert mean["x"] == pytest.approx(3.0)
    assert std["x"] == pytest.approx(np.std([1, 2, 6], ddof=1))
    assert mean["n_samples"] == 5 and std["n_samples"] is None
    assert mean_std_over_seeds([{"x": 1.0}])[1]["x"] is None


def test_resamples_validation_episodes_not_samples() -> None:
    """With A - B driven by per-episode effects, the interval has the spread of a mean over resampled episodes;
    resampling samples (ignoring the episodes) would give a far narrower one."""
    rng = np.random.default_rng(5)
    E, S = 40, 2
    sizes = rng.integers(3, 12, size=E)
    ep = np.repeat(np.arange(E), sizes)
    d_e = rng.normal(0, 1.0, E)
    a = (d_e[ep] + rng.normal(0, 0.05, (S, len(ep))))[..., None]
    b = np.zeros_like(a)
    res = paired_bootstrap(a, b, ep, n_resamples=4000, seed=0)
    # independent reference: episodes drawn with replacement, sample-weighted mean of their effects
    r = np.random.default_rng(99)
    draws = r.integers(0, E, (4000, E))
    ref = (d_e[draws] * sizes[draws]).sum(1) / sizes[draws].sum(1)
    lo, hi = np.percentile(ref, [2.5, 97.5])
    width = hi - lo
    assert abs(res.lo[0] - lo) < 0.15 * width and abs(res.hi[0] - hi) < 0.15 * width, (res.lo, res.hi, lo, hi)
    # what a sample-level bootstrap would give: much narrower, so the test above tells the two apart
    flat = a[0, :, 0]
    boot = flat[r.integers(0, len(flat), (2000, len(flat)))].mean(1)
    sample_width = np.subtract(*np.percentile(boot, [97.5, 2.5]))
    assert res.hi[0] - res.lo[0] > 1.5 * sample_width


@pytest.mark.parametrize("S, E", [(1, 1), (2, 1)], ids=["one-seed-one-episode", "equal-seeds-one-episode"])
def test_a_zero_width_interval_never_excludes_zero(S: int, E: int) -> None:
    """Every resample is the same difference (one episode; seeds equal): [d, d] with d != 0 is no evidence."""
    rng = np.random.default_rng(6)
    a = np.repeat(rng.normal(1.0, 0.1, (1, 7, 3)), S, axis=0)
    b = np.zeros_like(a)
    res = paired_bootstrap(a, b, np.zeros(7, np.int64), n_resamples=1000, seed=0)
    assert np.all(res.lo == res.hi) and np.all(res.lo > 0)
    assert res.zero_width.all() and not res.excludes_zero.any()


def test_a_narrow_but_real_interval_still_excludes_zero() -> None:
    """The zero-width rule is for no width at all, not for a tight interval far from zero."""
    rng = np.random.default_rng(7)
    a, b, ep = fake_values(rng, 2, 20)
    res = paired_bootstrap(a * 1e-3 + 5.0, b * 1e-3, ep, n_resamples=1000, seed=0)
    assert not res.zero_width.any() and res.excludes_zero.all()
