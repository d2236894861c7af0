"""``metrics.core.episode_balanced_weights`` with a scope mask, against the mean of per-episode means by hand."""

from __future__ import annotations

import numpy as np
import pytest

from spvtp_bench.metrics.core import aggregate, episode_balanced_weights


def _reference(values: np.ndarray, ep: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean over the episodes with samples in scope of the mean of their in-scope samples, with loops."""
    means = [values[(ep == e) & mask].mean(axis=0) for e in sorted(set(ep[mask].tolist()))]
    return np.mean(means, axis=0)


def test_masked_out_samples_do_not_count_in_their_episodes_size() -> None:
    """Episode 0 has 4 samples, 1 in scope; episode 1 has 2, both in scope: each in-scope sample weighs one over
    its episode's in-scope count."""
    ep = np.array([0, 0, 0, 0, 1, 1])
    mask = np.array([True, False, False, False, True, True])
    w = episode_balanced_weights(ep, mask)
    np.testing.assert_array_equal(w, [1.0, 0.0, 0.0, 0.0, 0.5, 0.5])
    values = np.array([[10.0], [99.0], [99.0], [99.0], [2.0], [4.0]])
    np.testing.assert_allclose(aggregate(values, w), [(10.0 + 3.0) / 2])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_the_reference_on_random_episodes_and_masks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 300
    ep = rng.integers(0, 25, n)
    mask = rng.random(n) < 0.4
    values = rng.normal(size=(n, 3)) + ep[:, None] * 0.3  # episodes differ, so the weighting matters
    w = episode_balanced_weights(ep, mask)
    assert (w[~mask] == 0).all()
    np.testing.assert_allclose(aggregate(values, w), _reference(values, ep, mask), rtol=1e-12)
    # per episode the in-scope weights sum to one
    for e in set(ep[mask].tolist()):
        assert w[ep == e].sum() == pytest.approx(1.0)
