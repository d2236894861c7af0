"""``compare``: is model A really better than model B? A hierarchical paired bootstrap of A - B."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import SubmissionError
from ..metrics.core import VALUE_KEYS
from .bootstrap import paired_bootstrap


def compare(a: str | Path, b: str | Path, gt_dir: str | Path | None = None, resamples: int = 10_000, seed: int = 0,
            condition: str | None = None, allow_partial: bool = False) -> dict[str, Any]:
    """Bootstrap every metric's A - B difference; A and B are files or folders of per-seed files."""
    from ..scoring import condition_values, expand_paths, primary_condition, resolve_gt, validated

    if resamples < 100:
        raise SubmissionError(f"--resamples {resamples} is too few for a 95% interval", fix="use at least 1000")
    files_a, files_b = expand_paths([a]), expand_paths([b])
    gt = resolve_gt(list(files_a), gt_dir)
    pa_, pb_ = validated(files_a, gt, allow_partial), validated(files_b, gt, allow_partial)
    cond = condition or primary_condition(pa_.conditions)
    for name, p in (("A", pa_), ("B", pb_)):
        if cond not in p.conditions:
            raise SubmissionError(f"{name} has no rows for condition {cond!r} (it has {p.conditions})",
                                  where=str(a if name == "A" else b), fix="pass --condition with a shared condition")
    cva, cvb = condition_values(pa_, gt, cond), condition_values(pb_, gt, cond)
    if set(cva.seeds) != set(cvb.seeds):
        raise SubmissionError(
            f"seeds are unpaired: A has {cva.seeds}, B has {cvb.seeds}",
            fix="give both models predictions for the same seed values (the seed column or one file per seed)",
        )
    common = np.intersect1d(cva.rows, cvb.rows)
    if len(common) == 0:
        raise SubmissionError("A and B share no scored samples", fix="score both on the same protocol")

    def aligned(cv: Any) -> np.ndarray:
        pos = np.searchsorted(cv.rows, common)
        order = sorted(range(len(cv.seeds)), key=lambda i: (cv.seeds[i] is None, cv.seeds[i]))
        return cv.values[order][:, pos]

    va, vb = aligned(cva), aligned(cvb)
    _, ep_idx = np.unique(gt.episode_keys[common].astype(str), return_inverse=True)
    res = paired_bootstrap(va, vb, ep_idx, n_resamples=resamples, seed=seed)
    metrics = {
        k: {"delta": float(res.point[j]), "ci_low": float(res.lo[j]), "ci_high": float(res.hi[j]),
            "excludes_zero": bool(res.excludes_zero[j])}
        for j, k in enumerate(VALUE_KEYS)
    }
    return {
        "tool_version": __version__, "protocol_id": gt.protocol_id, "model_a": pa_.model, "model_b": pb_.model,
        "condition": cond, "seeds": sorted(cva.seeds, key=lambda s: (s is None, s)), "n_samples": int(len(common)),
        "n_episodes": int(ep_idx.max() + 1), "resamples": resamples, "seed": seed, "level": 0.95,
        "difference": "A - B", "metrics": metrics,
    }
