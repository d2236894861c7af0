"""The open-loop/closed-loop agreement statistics against obvious loops and hand-computed cases."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from spvtp_bench.closed_loop.agreement import (
    OPEN_LOOP_METRICS,
    ModelRecord,
    agreement,
    mmrv,
    model_record,
    paired_success,
    pearson,
    spearman,
)
from spvtp_bench.errors import ConfigError
from spvtp_bench.stats.bootstrap import draw_resamples


def mmrv_loop(m: np.ndarray, s: np.ndarray) -> float:
    n = len(m)
    total = 0.0
    for i in range(n):
        worst = 0.0
        for j in range(n):
            if (m[i] < m[j]) != (s[i] < s[j]):
                worst = max(worst, abs(s[i] - s[j]))
        total += worst
    return total / n


def test_mmrv_by_hand() -> None:
    # metric order a > b > c; success a 0.2, b 0.6, c 0.1: a-b violated (gap 0.4), others agree
    assert mmrv(np.array([3.0, 2.0, 1.0]), np.array([0.2, 0.6, 0.1])) == pytest.approx((0.4 + 0.4 + 0.0) / 3)
    assert mmrv(np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3])) == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_the_statistics_match_the_reference_on_random_data(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, y = rng.normal(size=9), rng.normal(size=9)
    y[3] = y[5]  # a tie
    assert pearson(x, y) == pytest.approx(stats.pearsonr(x, y)[0])
    assert spearman(x, y) == pytest.approx(stats.spearmanr(x, y)[0])
    assert mmrv(x, y) == pytest.approx(mmrv_loop(x, y))
    X, Y = rng.normal(size=(4, 7)), rng.normal(size=(4, 7))
    np.testing.assert_allclose(spearman(X, Y), [stats.spearmanr(a, b)[0] for a, b in zip(X, Y)])
    assert np.isnan(pearson(x, np.ones(9)))


def record(name: str, open_per_episode: dict[str, np.ndarray], counts: np.ndarray, success: np.ndarray) -> ModelRecord:
    return ModelRecord(name, tuple(f"e{i}" for i in range(len(counts))),
                       {c: open_per_episode[c] * counts for c in open_per_episode}, counts.astype(float),
                       np.atleast_2d(success).astype(float), tuple(range(np.atleast_2d(success).shape[0])))


def random_models(rng: np.random.Generator, n: int = 6, E: int = 10) -> list[ModelRecord]:
    counts = rng.integers(3, 30, size=E)
    return [record(f"m{k}", {c: rng.uniform(0, 50, size=E) for c, _, _ in OPEN_LOOP_METRICS}, counts,
                   rng.random((2, E)) < rng.uniform(0.1, 0.9)) for k in range(n)]


def test_agreement_and_its_intervals_match_a_loop_over_resamples() -> None:
    rng = np.random.default_rng(3)
    models = random_models(rng)
    B = 200
    out = agreement(models, n_resamples=B, seed=11)
    _, ep_idx = draw_resamples(B, 1, 10, 11)
    for row, (column, _, sign) in zip(out["metrics"], OPEN_LOOP_METRICS):
        value = np.array([m.open_sums[column].sum() / m.open_counts.sum() for m in models])
        succ = np.array([m.success.mean() for m in models])
        assert row["spearman"]["point"] == pytest.approx(stats.spearmanr(sign * value, succ)[0])
        rhos = []
        for b in range(B):
            idx = ep_idx[b]
            v = np.array([m.open_sums[column][idx].sum() / m.open_counts[idx].sum() for m in models])
            s = np.array([m.success.mean(0)[idx].mean() for m in models])
            rhos.append(stats.spearmanr(sign * v, s)[0] if len(set(s)) > 1 else np.nan)
        rhos = np.array(rhos)
        ok = rhos[np.isfinite(rhos)]
        assert row["spearman"]["lo"] == pytest.approx(np.percentile(ok, 2.5))
        assert row["spearman"]["hi"] == pytest.approx(np.percentile(ok, 97.5))
        assert row["spearman"]["undefined_resamples"] == B - len(ok)


def test_a_metric_that_orders_models_as_success_does_ranks_best() -> None:
    E = 8
    counts = np.full(E, 10)
    succ = [np.r_[np.ones(k), np.zeros(E - k)] for k in (1, 3, 5, 7)]
    models = [record(f"m{k}", {"fde_cm": np.full(E, 40.0 - 5 * k), "pos_l2_cm": np.full(E, 10.0 + k),
                               "s10_pct": np.full(E, 10.0 * k), "combined10_pct": np.full(E, [5, 1, 9, 2][k])},
                     counts, s) for k, s in enumerate(succ)]
    out = agreement(models, n_resamples=100)
    by = {r["metric"]: r for r in out["metrics"]}
    assert by["fde_cm"]["spearman"]["point"] == pytest.approx(1.0) and by["fde_cm"]["mmrv"]["point"] == 0.0
    assert by["pos_l2_cm"]["spearman"]["point"] == pytest.approx(-1.0)  # larger error, more success: reversed
    assert out["ranks_most_like"] in ("fde_cm", "s10_pct")


def test_paired_success_by_hand() -> None:
    counts = np.full(4, 1)
    o = {c: np.zeros(4) for c, _, _ in OPEN_LOOP_METRICS}
    a = record("a", o, counts, np.array([[1, 1, 0, 1]]))
    b = record("b", o, counts, np.array([[0, 1, 0, 0]]))
    r = paired_success(a, b, n_resamples=500)
    assert r["difference_pp"] == pytest.approx(50.0)
    assert -1e-9 <= r["lo"] <= r["difference_pp"] <= r["hi"] <= 100.0


def test_paired_success_pairs_seed_values_not_positions() -> None:
    from dataclasses import replace

    counts = np.full(4, 1)
    o = {c: np.zeros(4) for c, _, _ in OPEN_LOOP_METRICS}
    a = replace(record("a", o, counts, np.array([[1, 1, 1, 1], [0, 0, 0, 0]])), seeds=(42, 0))
    b = replace(record("b", o, counts, np.array([[0, 0, 0, 0]])), seeds=(0,))
    r = paired_success(a, b, n_resamples=500)
    assert r["seeds"] == [[0], [0]] and r["difference_pp"] == pytest.approx(0.0)  # a's seed 0, not its seed 42
    with pytest.raises(ConfigError, match="share no seed"):
        paired_success(a, replace(b, seeds=(1,)), n_resamples=500)


def test_model_record_from_files_and_its_refusals() -> None:
    df = pd.DataFrame({"condition": "correct", "seed": [0, 0, 0, 1, 1, 1], "episode_key": ["e1", "e1", "e2"] * 2,
                       **{c: [1.0, 3.0, 5.0, 3.0, 5.0, 7.0] for c, _, _ in OPEN_LOOP_METRICS}})
    rows = [{"episode": "e1", "seed": 0, "success": True, "grasped_task_fork": True},
            {"episode": "e2", "seed": 0, "success": False, "grasped_task_fork": True}]
    m = model_record("x", df, rows)
    assert m.outcome("grasp").tolist() == [[1.0, 1.0]] and m.outcome("success").tolist() == [[1.0, 0.0]]
    assert m.episodes == ("e1", "e2") and m.open_metric("fde_cm") == pytest.approx(24.0 / 6)
    np.testing.assert_allclose(m.open_counts, [2, 1])
    assert m.success.tolist() == [[1.0, 0.0]] and m.success_rate == 0.5
    with pytest.raises(ConfigError, match="different episodes"):
        model_record("x", df, rows[:1])
    with pytest.raises(ConfigError, match="at least three"):
        agreement([m, m])
