"""The signal helpers against numpy / scipy on seeded random inputs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import median_filter as scipy_median

from spvtp_bench.analysis.signals import (
    extremum_in_window,
    first_run_start,
    median,
    median_filter,
    moving_average,
    percentile,
    runs,
)


def test_quantiles_equal_numpy() -> None:
    rng = np.random.default_rng(0)
    for n in range(1, 70):
        x = rng.normal(size=n)
        assert median(x) == np.median(x)
        for q in (5.0, 10.0, 12.5, 50.0, 90.0):
            assert percentile(x, q) == np.percentile(x, q)


@pytest.mark.parametrize("width", [1, 3, 5, 7])
def test_filters_equal_scipy(width: int) -> None:
    rng = np.random.default_rng(width)
    x = rng.normal(size=(41, 3))
    np.testing.assert_array_equal(median_filter(x[:, 0], width), scipy_median(x[:, 0], size=width, mode="nearest"))
    ref = np.stack([np.mean([x[min(max(t + d, 0), 40)] for d in range(-(width // 2), width // 2 + 1)], axis=0)
                    for t in range(41)])
    np.testing.assert_allclose(moving_average(x, width), ref)
    with pytest.raises(ValueError, match="odd"):
        median_filter(x[:, 0], 4)


def test_runs_and_extrema() -> None:
    c = np.array([0, 1, 1, 0, 1, 1, 1, 0, 1], bool)
    assert first_run_start(c, 3) == 4 and first_run_start(c, 2) == 1 and first_run_start(c, 4) == -1
    s, e = runs(c)
    assert s.tolist() == [1, 4, 8] and e.tolist() == [3, 7, 9]
    x = np.array([5.0, 4.0, 3.0, 4.0, 2.0, 1.0, 0.5])
    assert extremum_in_window(x, 1, 4) == 2  # the local minimum, not the window edge at 4 on a slope
    assert extremum_in_window(x, 3, 4) == 4  # no local minimum inside: the smallest value
    assert extremum_in_window(-x, 0, 3, largest=True) == 2 and extremum_in_window(x, 5, 2) == -1
