"""Pairing two sets of per-sample values before a paired bootstrap: one rule, its policy for unpaired seeds named.

The rule (``pair``): two sets are paired on the seed *values* both hold, in seed order (integers ascending, no
seed last: ``seed_key``), and on the samples that every seed of both sets covers (``common_rows``), in row order.
Where the two sets hold different seeds, ``UnpairedSeeds`` says what happens:

- ``REFUSE``: an error (``UnpairedSeedsError``); ``spvtp-bench compare`` without ``--common-seeds``;
- ``COMMON``: the seeds both hold, an error when they share none; ``compare --common-seeds``;
- ``COMMON_OR_MEANS``: the seeds both hold, and when they share none each set's per-sample mean over its own
  seeds (the bootstrap then resamples episodes only); the leaderboard's pairs and condition effects.

Within one set the same rule holds: its rows are those every one of its seeds covers (``SeedSet.of``). Values
are only selected and reordered here, never changed, except by the mean of ``COMMON_OR_MEANS``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from ..errors import SubmissionError
from ..types import FloatArray, IntArray

#: a seed value; None where the predictions carry no seed column
Seed = int | None


class UnpairedSeeds(Enum):
    """What ``pair`` does with two sets that hold different seeds."""

    REFUSE = "refuse"
    COMMON = "common"
    COMMON_OR_MEANS = "common-or-means"


class UnpairedSeedsError(SubmissionError):
    """Two sets cannot be paired on their seeds under the policy: ``seeds_a``, ``seeds_b`` and ``common`` (sorted)."""

    def __init__(self, seeds_a: Iterable[Seed], seeds_b: Iterable[Seed], unpaired: UnpairedSeeds) -> None:
        self.seeds_a = sorted_seeds(seeds_a)
        self.seeds_b = sorted_seeds(seeds_b)
        self.common = sorted_seeds(set(self.seeds_a) & set(self.seeds_b))
        self.unpaired = unpaired
        super().__init__(f"seeds are unpaired: A has {seed_list(self.seeds_a)}, B has {seed_list(self.seeds_b)}"
                         + (" and they share none" if unpaired is not UnpairedSeeds.REFUSE else ""),
                         fix="give both sets predictions for the same seed values")


def seed_key(s: Any) -> tuple[bool, int]:
    """Sort key of a seed: integers in order, None (no seed column) last."""
    return (s is None, 0 if s is None else int(s))


def sorted_seeds(seeds: Iterable[Seed]) -> tuple[Seed, ...]:
    """The distinct seeds in ``seed_key`` order."""
    return tuple(sorted(set(seeds), key=seed_key))


def seed_list(seeds: Iterable[Seed]) -> str:
    """``0, 1, 42``: the seeds in ``seed_key`` order, as error messages and warnings name them."""
    return ", ".join(str(s) for s in sorted(seeds, key=seed_key))


def paired_seeds(seeds_a: Sequence[Seed], seeds_b: Sequence[Seed],
                 unpaired: UnpairedSeeds) -> tuple[Seed, ...] | None:
    """The seeds two sets are paired on, in ``seed_key`` order; None for each set's mean over its own seeds.

    Args:
        seeds_a, seeds_b: (S_a,) and (S_b,) distinct seeds of the two sets, in any order.

    Raises:
        UnpairedSeedsError: the sets hold different seeds under ``REFUSE``, or share none under ``COMMON``.
    """
    if set(seeds_a) == set(seeds_b):
        return sorted_seeds(seeds_a)
    common = sorted_seeds(set(seeds_a) & set(seeds_b))
    if unpaired is UnpairedSeeds.REFUSE or (not common and unpaired is UnpairedSeeds.COMMON):
        raise UnpairedSeedsError(seeds_a, seeds_b, unpaired)
    return common or None


def at_seeds(seeds: Sequence[Seed], values: FloatArray, on: Sequence[Seed] | None) -> FloatArray:
    """(S', n, ...) the values of the seeds ``on``, in that order; (1, n, ...) per-sample means when ``on`` is None.

    Args:
        seeds: (S,) the seed of each row of ``values``.
        values: (S, n, ...) per-sample values under each seed.
    """
    if on is None:
        return values.mean(axis=0, keepdims=True)
    pos = {s: j for j, s in enumerate(seeds)}
    return values[[pos[s] for s in on]]


def episode_index(episode_keys: Sequence[str] | np.ndarray) -> IntArray:
    """(n,) each sample's episode as 0..E-1, the episodes in sorted key order: the clusters of a bootstrap over
    episodes (``paired_bootstrap``'s ``episode_idx``)."""
    return np.unique(np.asarray(episode_keys).astype(str), return_inverse=True)[1].astype(np.int64).reshape(-1)


def common_rows(*rows: IntArray) -> IntArray:
    """(n,) the sorted rows that every one of ``rows`` holds: GT row indices (returned as int64) or sample ids.

    Args:
        rows: one or more (n_i,) arrays of rows, in any order.
    """
    out = rows[0]
    for r in rows[1:]:
        out = np.intersect1d(out, r)
    out = np.unique(out)
    return out.astype(np.int64) if np.issubdtype(out.dtype, np.integer) else out


def row_positions(rows: IntArray, on: IntArray) -> IntArray:
    """(m,) the position in ``rows`` of each of ``on``: ``rows[row_positions(rows, on)] == on``.

    Args:
        rows: (n,) distinct rows, in any order.
        on: (m,) rows that ``rows`` holds.
    """
    order = np.argsort(rows, kind="stable")
    return order[np.searchsorted(rows, on, sorter=order)]


@dataclass(frozen=True)
class SeedSet:
    """One model's (and condition's) per-sample values under its seeds, on the rows every seed covers.

    Attributes:
        seeds: (S,) distinct seeds, in any order.
        rows: (n,) sorted sample rows (indices into the ground truth, or sample ids).
        values: (S, n, ...) per-sample values of each seed on ``rows``.
    """

    seeds: tuple[Seed, ...]
    rows: IntArray
    values: FloatArray

    def __post_init__(self) -> None:
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"SeedSet: a seed is given twice in {self.seeds}")
        rows = np.asarray(self.rows)
        if rows.ndim != 1 or not np.all(rows[1:] > rows[:-1]):
            raise ValueError("SeedSet: rows must be one sorted array of distinct rows")
        if self.values.shape[:2] != (len(self.seeds), len(self.rows)):
            raise ValueError(f"SeedSet: values {self.values.shape} do not start with (seeds, rows) = "
                             f"({len(self.seeds)}, {len(self.rows)})")

    @classmethod
    def of(cls, per_seed: Mapping[Seed, tuple[IntArray, FloatArray]]) -> SeedSet:
        """The set of the seeds of ``per_seed``, in ``seed_key`` order, on the rows all of them cover.

        Args:
            per_seed: seed -> ((n_s,) distinct rows in any order, (n_s, ...) values on them); empty for a set
                with no seed and no row (it pairs only with another empty set, on no row).
        """
        if not per_seed:
            return cls((), np.zeros(0, np.int64), np.zeros((0, 0)))
        seeds = sorted_seeds(per_seed)
        rows = common_rows(*(np.asarray(per_seed[s][0]) for s in seeds))
        values = np.stack([np.asarray(per_seed[s][1])[row_positions(np.asarray(per_seed[s][0]), rows)]
                           for s in seeds])
        return cls(seeds, rows, values)


@dataclass(frozen=True)
class PairedValues:
    """Two sets made comparable by ``pair``.

    Attributes:
        seeds: (S,) the seeds both are taken at, in ``seed_key`` order; None for each set's mean over its seeds.
        rows: (n,) the sorted rows both cover.
        a, b: (S, n, ...) the values of A and of B there (S = 1 for means), ready for ``paired_bootstrap``.
    """

    seeds: tuple[Seed, ...] | None
    rows: IntArray
    a: FloatArray
    b: FloatArray


def pair(a: SeedSet, b: SeedSet, unpaired: UnpairedSeeds) -> PairedValues:
    """Pair two sets on their seeds (``paired_seeds`` under ``unpaired``) and on the rows both cover.

    Raises:
        UnpairedSeedsError: see ``paired_seeds``.
    """
    on = paired_seeds(a.seeds, b.seeds, unpaired)
    rows = common_rows(a.rows, b.rows)
    va = at_seeds(a.seeds, a.values, on)[:, np.searchsorted(a.rows, rows)]
    vb = at_seeds(b.seeds, b.values, on)[:, np.searchsorted(b.rows, rows)]
    return PairedValues(on, rows, va, vb)
