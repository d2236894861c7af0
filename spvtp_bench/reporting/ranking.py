"""Paired differences, significance tiers and prompt-condition effects: the statistics the leaderboard ranks by and
the figures draw, computed as ``spvtp-bench compare`` computes one pair (``stats.bootstrap.paired_bootstrap``).

Seeds and samples are paired by ``stats.pairing`` (``seed_key`` and ``condition_key`` are re-exported from
``stats.pairing`` and ``wording``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..stats.bootstrap import paired_bootstrap
from ..stats.pairing import UnpairedSeeds, at_seeds, episode_index, paired_seeds
from ..stats.pairing import seed_key as seed_key
from ..submission import DEFAULT_CONDITION
from ..wording import condition_key as condition_key
from ..wording import higher_is_better


@dataclass(frozen=True)
class PairResult:
    """A - B of one metric: point difference, 95% interval, and what the pairing used."""

    delta: float
    ci_low: float
    ci_high: float
    paired_on: str

    @property
    def excludes_zero(self) -> bool:
        """Significant: the interval lies on one side of zero and has a width (a zero-width interval, every
        resample equal, says nothing; the rule of ``stats.bootstrap``)."""
        return (self.ci_low > 0 or self.ci_high < 0) and self.ci_high > self.ci_low

    def to_dict(self) -> dict[str, Any]:
        return {"delta": self.delta, "ci_low": self.ci_low, "ci_high": self.ci_high,
                "excludes_zero": self.excludes_zero, "paired_on": self.paired_on}


#: (seeds (S,), (S, n) per-sample values of one metric under each seed)
SeedValues = tuple[tuple[int | None, ...], np.ndarray]


def paired_differences(pairs: Sequence[tuple[SeedValues, SeedValues]], episode_idx: np.ndarray, resamples: int,
                       seed: int) -> list[PairResult]:
    """The hierarchical paired bootstrap of A - B for many pairs, each paired by ``stats.pairing``'s rule under
    ``UnpairedSeeds.COMMON_OR_MEANS``: at the seeds both have, else over each side's per-sample mean over its seeds.

    Args:
        pairs: per pair, A's and B's (seeds, (S, n) per-sample values of one metric on the same n samples).
        episode_idx: (n,) episode index (0..E-1) of each sample.

    Pairs paired on the same seeds are stacked as the metric axis of one ``paired_bootstrap`` call (its draws
    depend only on the seed count, the episode count and ``seed``, so each pair gets what ``compare`` gives it).
    """
    out: list[PairResult | None] = [None] * len(pairs)
    groups: dict[Any, list[int]] = {}
    for i, ((sa, _), (sb, _)) in enumerate(pairs):
        groups.setdefault(paired_seeds(sa, sb, UnpairedSeeds.COMMON_OR_MEANS), []).append(i)
    for on, idx in groups.items():
        A = np.stack([at_seeds(*pairs[i][0], on) for i in idx], axis=-1)
        B = np.stack([at_seeds(*pairs[i][1], on) for i in idx], axis=-1)
        res = paired_bootstrap(A, B, episode_idx, n_resamples=resamples, seed=seed)
        text = "per-sample seed means (no common seed)" if on is None else \
            "seeds " + ", ".join("none" if s is None else str(s) for s in on)
        for j, i in enumerate(idx):
            out[i] = PairResult(float(res.point[j]), float(res.lo[j]), float(res.hi[j]), text)
    return [r for r in out if r is not None]


def tiers(indistinct: np.ndarray) -> list[int]:
    """Tier of each position of a ranked order, from the (n, n) symmetric "interval contains zero" matrix.

    A cut between positions k and k + 1 is made exactly when no pair (i <= k < j) is indistinct, so every
    indistinct pair shares a tier. Returns the 0-based tier of each position.
    """
    n = len(indistinct)
    reach = [max([j for j in range(i, n) if j == i or indistinct[i, j]]) for i in range(n)]
    out, tier, furthest = [], 0, -1
    for k in range(n):
        furthest = max(furthest, reach[k])
        out.append(tier)
        if furthest == k:
            tier += 1
    return out


def tier_ranks(tier_of: Sequence[int]) -> list[int]:
    """Competition ranks from tiers: 1 + the number of positions in earlier tiers."""
    first: dict[int, int] = {}
    for pos, t in enumerate(tier_of):
        first.setdefault(t, pos)
    return [first[t] + 1 for t in tier_of]


def rank_view(ids: Sequence[str], means: Sequence[float], values: Sequence[SeedValues], episode_keys: np.ndarray,
              metric: str, resamples: int, seed: int) -> dict[str, Any]:
    """Order, tiers, ranks and every pairwise interval of one view (a scope and a condition).

    Args:
        ids: submission ids; means: their mean over seeds of ``metric`` on the view's samples.
        values: per submission (seeds, (S, n) per-sample values of ``metric`` on the view's n samples).
        episode_keys: (n,) episode key of each of the view's samples.
    """
    from ..scoring import MIN_EPISODES

    sign = -1.0 if higher_is_better(metric) else 1.0
    order = sorted(range(len(ids)), key=lambda i: (sign * means[i], ids[i]))
    ep_idx = episode_index(episode_keys)
    n_ep = int(ep_idx.max()) + 1 if len(ep_idx) else 0
    pos_pairs = [(p, q) for p in range(len(order)) for q in range(p + 1, len(order))]
    results = paired_differences([(values[order[p]], values[order[q]]) for p, q in pos_pairs], ep_idx, resamples,
                                 seed) if pos_pairs else []
    indistinct = np.eye(len(order), dtype=bool)
    pairs = []
    for (p, q), r in zip(pos_pairs, results):
        indistinct[p, q] = indistinct[q, p] = not r.excludes_zero
        pairs.append({"a": ids[order[p]], "b": ids[order[q]], **r.to_dict()})
    tier_of = tiers(indistinct)
    ranks = tier_ranks(tier_of)
    return {"order": [ids[i] for i in order], "rank": {ids[i]: ranks[p] for p, i in enumerate(order)},
            "tier": {ids[i]: tier_of[p] for p, i in enumerate(order)}, "pairs": pairs, "n_episodes": n_ep,
            "few_episodes": n_ep < MIN_EPISODES}


def condition_effects(values: dict[str, SeedValues], episode_keys: np.ndarray, resamples: int, seed: int,
                      baseline: str = DEFAULT_CONDITION) -> dict[str, dict[str, Any]]:
    """Every condition's change of one metric against ``baseline``, with its paired bootstrap interval.

    Args:
        values: condition -> (seeds, (S, N) per-sample values of the metric on the N GT rows).
        episode_keys: (N,) episode key of each row.

    The same numbers as ``spvtp-bench compare P P --condition C --condition-b correct``.
    """
    if baseline not in values:
        return {}
    conds = sorted((c for c in values if c != baseline), key=condition_key)
    if not conds:
        return {}
    ep_idx = episode_index(episode_keys)
    res = paired_differences([(values[c], values[baseline]) for c in conds], ep_idx, resamples, seed)
    base = float(np.nanmean(values[baseline][1]))
    out = {}
    for c, r in zip(conds, res):
        out[c] = {**r.to_dict(), "value": float(np.nanmean(values[c][1])), "baseline": base,
                  "delta_pct": 100.0 * r.delta / base if base else None}
    return out
