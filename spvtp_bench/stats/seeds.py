"""Seeds: report per-seed values, their mean and the sample standard deviation (ddof = 1)."""

from __future__ import annotations

import math

import numpy as np


def mean_std_over_seeds(
    per_seed: list[dict[str, float | None]],
) -> tuple[dict[str, float | None], dict[str, float | None]]:
    """Arithmetic mean and sample std (ddof=1) of each metric across seeds; std is None for one seed.

    A metric that is None (no samples in scope) stays None.
    """
    keys = list(per_seed[0])
    mean: dict[str, float | None] = {}
    std: dict[str, float | None] = {}
    for k in keys:
        if any(m[k] is None for m in per_seed):
            mean[k], std[k] = None, None
            continue
        v = np.array([m[k] for m in per_seed], dtype=np.float64)
        mean[k] = int(v[0]) if k == "n_samples" else float(v.mean())
        std[k] = None if len(v) < 2 or k == "n_samples" else float(v.std(ddof=1))
        if std[k] is not None and math.isnan(std[k]):  # type: ignore[arg-type]
            std[k] = None
    return mean, std
