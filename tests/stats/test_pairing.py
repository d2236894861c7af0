"""The pairing rule of ``stats.pairing`` against an obvious reference (dicts and sets, one value at a time) on
seeded random sets, and hand-computed cases for each policy for unpaired seeds."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from spvtp_bench.errors import SubmissionError
from spvtp_bench.stats.pairing import (
    PairedValues,
    SeedSet,
    UnpairedSeeds,
    UnpairedSeedsError,
    at_seeds,
    common_rows,
    pair,
    paired_seeds,
    row_positions,
    seed_key,
)

POLICIES = list(UnpairedSeeds)


def reference_pair(a: dict[Any, dict[int, np.ndarray]], b: dict[Any, dict[int, np.ndarray]],
                   policy: UnpairedSeeds) -> tuple[tuple[Any, ...] | None, list[int], np.ndarray, np.ndarray] | str:
    """The rule spelled out: ``a`` and ``b`` map seed -> row -> value (rows a seed does not cover are absent).
    Returns (seeds, rows, A, B), or "refused"."""

    def order(seeds: set[Any]) -> list[Any]:
        ints = sorted(s for s in seeds if s is not None)
        return ints + ([None] if None in seeds else [])

    sa, sb = set(a), set(b)
    if sa != sb and (policy is UnpairedSeeds.REFUSE or (policy is UnpairedSeeds.COMMON and not sa & sb)):
        return "refused"
    rows = None
    for side in (a, b):
        for per_row in side.values():
            rows = set(per_row) if rows is None else rows & set(per_row)
    rows_list = sorted(rows or ())
    common = order(sa & sb)
    if common:
        A = np.array([[a[s][r] for r in rows_list] for s in common])
        B = np.array([[b[s][r] for r in rows_list] for s in common])
        return tuple(common), rows_list, A, B
    means = []
    for side in (a, b):
        means.append(np.array([[sum(side[s][r] for s in side) / len(side) for r in rows_list]]))
    return None, rows_list, means[0], means[1]


def random_side(rng: np.random.Generator, seed_pool: list[Any], n_rows: int) -> dict[Any, dict[int, np.ndarray]]:
    """A set of 1-3 seeds drawn from ``seed_pool``, each covering a random ~80% of ``n_rows`` rows."""
    seeds = rng.choice(len(seed_pool), size=int(rng.integers(1, 4)), replace=False)
    out = {}
    for k in seeds:
        rows = np.flatnonzero(rng.random(n_rows) < 0.8)
        out[seed_pool[int(k)]] = {int(r): rng.normal(0, 1, 2) for r in rng.permutation(rows)}
    return out


def as_seed_set(side: dict[Any, dict[int, np.ndarray]]) -> SeedSet:
    return SeedSet.of({s: (np.array(list(per_row), np.int64), np.array(list(per_row.values())).reshape(-1, 2))
                       for s, per_row in side.items()})


@pytest.mark.parametrize("policy", POLICIES, ids=[p.value for p in POLICIES])
def test_pair_matches_the_reference_on_random_sets(policy: UnpairedSeeds) -> None:
    rng = np.random.default_rng(26)
    pool: list[Any] = [0, 1, 2, 7, 42, None]
    outcomes = set()
    for _ in range(200):
        a, b = random_side(rng, pool, 12), random_side(rng, pool, 12)
        want = reference_pair(a, b, policy)
        if want == "refused":
            outcomes.add("refused")
            with pytest.raises(UnpairedSeedsError):
                pair(as_seed_set(a), as_seed_set(b), policy)
            continue
        seeds, rows, A, B = want  # type: ignore[misc]
        got = pair(as_seed_set(a), as_seed_set(b), policy)
        outcomes.add("means" if seeds is None else "seeds")
        assert got.seeds == seeds
        assert got.rows.tolist() == rows
        if seeds is None:  # a mean: the same up to rounding
            np.testing.assert_allclose(got.a.reshape(1, len(rows), -1), A.reshape(1, len(rows), -1), rtol=1e-12)
            np.testing.assert_allclose(got.b.reshape(1, len(rows), -1), B.reshape(1, len(rows), -1), rtol=1e-12)
        else:  # only selected and reordered: exactly the values given
            assert np.array_equal(got.a.reshape(A.shape[0], len(rows), -1), A.reshape(A.shape[0], len(rows), -1))
            assert np.array_equal(got.b.reshape(B.shape[0], len(rows), -1), B.reshape(B.shape[0], len(rows), -1))
    expected = {UnpairedSeeds.REFUSE: {"refused", "seeds"}, UnpairedSeeds.COMMON: {"refused", "seeds"},
                UnpairedSeeds.COMMON_OR_MEANS: {"seeds", "means"}}[policy]
    assert outcomes == expected  # every branch of the policy was exercised


def test_seed_order_is_integers_then_none() -> None:
    assert sorted([None, 42, 0, 7], key=seed_key) == [0, 7, 42, None]
    assert paired_seeds((None, 42, 0), (0, None, 42), UnpairedSeeds.REFUSE) == (0, 42, None)


def _set(seeds: tuple[Any, ...], rows: list[int], values: list[list[float]]) -> SeedSet:
    return SeedSet(seeds, np.array(rows, np.int64), np.array(values, np.float64))


@pytest.mark.parametrize("policy", POLICIES, ids=[p.value for p in POLICIES])
def test_the_same_seeds_in_another_order_pair_under_every_policy(policy: UnpairedSeeds) -> None:
    """A at seeds (1, 0) on rows 0, 2, 3; B at seeds (0, 1) on rows 2, 3, 5: paired at (0, 1) on rows 2, 3."""
    a = _set((1, 0), [0, 2, 3], [[10, 12, 13], [0, 2, 3]])
    b = _set((0, 1), [2, 3, 5], [[20, 30, 50], [21, 31, 51]])
    got = pair(a, b, policy)
    assert got.seeds == (0, 1) and got.rows.tolist() == [2, 3]
    assert got.a.tolist() == [[2, 3], [12, 13]] and got.b.tolist() == [[20, 30], [21, 31]]


def test_refuse_names_both_sets_of_seeds() -> None:
    a, b = _set((0, 1), [0], [[1], [2]]), _set((2, 0), [0], [[3], [4]])
    with pytest.raises(UnpairedSeedsError) as err:
        pair(a, b, UnpairedSeeds.REFUSE)
    assert err.value.what == "seeds are unpaired: A has 0, 1, B has 0, 2"
    assert err.value.common == (0,) and err.value.seeds_a == (0, 1) and err.value.seeds_b == (0, 2)
    assert isinstance(err.value, SubmissionError)  # a user error: the CLI prints it as one line


def test_common_keeps_the_shared_seeds_none_last() -> None:
    """A at (0, 1, None), B at (None, 1, 7): paired at (1, None)."""
    a = _set((0, 1, None), [4, 5], [[0, 0], [1, 11], [9, 99]])
    b = _set((None, 1, 7), [4, 5], [[-9, -99], [-1, -11], [7, 77]])
    got = pair(a, b, UnpairedSeeds.COMMON)
    assert got.seeds == (1, None)
    assert got.a.tolist() == [[1, 11], [9, 99]] and got.b.tolist() == [[-1, -11], [-9, -99]]


def test_common_refuses_sets_that_share_no_seed() -> None:
    with pytest.raises(UnpairedSeedsError, match="A has 0, B has 5 and they share none"):
        pair(_set((0,), [0], [[1]]), _set((5,), [0], [[2]]), UnpairedSeeds.COMMON)


def test_common_or_means_takes_each_sides_mean_when_no_seed_is_shared() -> None:
    """A at seeds 0, 1 with values (1, 2) and (3, 6) on rows 0, 1: its mean is (2, 4); B at seed 5 keeps its own."""
    got = pair(_set((0, 1), [0, 1], [[1, 2], [3, 6]]), _set((5,), [0, 1, 2], [[10, 20, 30]]),
               UnpairedSeeds.COMMON_OR_MEANS)
    assert isinstance(got, PairedValues)
    assert got.seeds is None and got.rows.tolist() == [0, 1]
    assert got.a.tolist() == [[2.0, 4.0]] and got.b.tolist() == [[10.0, 20.0]]


def test_common_or_means_pairs_on_shared_seeds_when_there_are_some() -> None:
    got = pair(_set((0, 1), [0], [[1], [3]]), _set((1, 2), [0], [[10], [20]]), UnpairedSeeds.COMMON_OR_MEANS)
    assert got.seeds == (1,) and got.a.tolist() == [[3]] and got.b.tolist() == [[10]]


def test_a_set_covers_the_rows_all_its_seeds_cover() -> None:
    """Seed 0 covers rows 3, 1, 2 (in that order), seed 1 covers rows 2, 3, 4: the set is on rows 2, 3."""
    s = SeedSet.of({1: (np.array([2, 3, 4]), np.array([20.0, 30.0, 40.0])),
                    0: (np.array([3, 1, 2]), np.array([3.0, 1.0, 2.0]))})
    assert s.seeds == (0, 1) and s.rows.tolist() == [2, 3]
    assert s.values.tolist() == [[2.0, 3.0], [20.0, 30.0]]


def test_an_empty_set_pairs_only_with_an_empty_set() -> None:
    empty = SeedSet.of({})
    assert empty.seeds == () and len(empty.rows) == 0
    got = pair(empty, SeedSet.of({}), UnpairedSeeds.REFUSE)
    assert got.seeds == () and len(got.rows) == 0
    with pytest.raises(UnpairedSeedsError):
        pair(empty, _set((0,), [1], [[2.0]]), UnpairedSeeds.REFUSE)


def test_the_small_pieces() -> None:
    assert common_rows(np.array([5, 1, 3, 3]), np.array([3, 5, 9])).tolist() == [3, 5]
    assert common_rows(np.array([2, 0])).tolist() == [0, 2]
    assert common_rows(np.array([2, 0], np.int32)).dtype == np.int64
    assert common_rows(np.array(["b@1", "a@3"]), np.array(["a@3", "c@0", "b@1"])).tolist() == ["a@3", "b@1"]
    rows = np.array([7, 3, 5])
    assert rows[row_positions(rows, np.array([5, 7]))].tolist() == [5, 7]
    v = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert at_seeds((4, 2), v, (2, 4)).tolist() == [[3.0, 4.0], [1.0, 2.0]]
    assert at_seeds((4, 2), v, None).tolist() == [[2.0, 3.0]]


def test_a_set_refuses_values_that_do_not_fit_it() -> None:
    with pytest.raises(ValueError, match="do not start with"):
        SeedSet((0, 1), np.array([0, 1, 2]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="given twice"):
        SeedSet((0, 0), np.array([0]), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="sorted"):
        SeedSet((0,), np.array([2, 1]), np.zeros((1, 2)))


def test_episode_index_numbers_the_episodes_in_sorted_key_order() -> None:
    from spvtp_bench.stats.pairing import episode_index

    keys = ["scene2/t/episode_001", "scene1/t/episode_000", "scene2/t/episode_001", "scene1/t/episode_002"]
    idx = episode_index(keys)
    assert idx.dtype == np.int64 and idx.tolist() == [2, 0, 2, 1]
    assert episode_index(np.asarray(keys, dtype=object)).tolist() == [2, 0, 2, 1]
    assert episode_index([]).tolist() == []
