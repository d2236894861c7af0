"""Do the open-loop metrics rank models as closed-loop success does?

For N models, each with per-sample open-loop values (a ``score`` output's ``per_sample.parquet``) and closed-loop
rollouts (``rollouts.parquet``) on the same validation episodes:

- a model's open-loop metric is the mean over its samples (every seed's, equally weighted), its success rate the
  mean over episodes and seeds;
- ``pearson`` and ``spearman`` (average ranks for ties) between each metric, oriented so that higher is better,
  and the success rate across the models;
- ``mmrv``, SimplerEnv's Mean Maximum Rank Violation: for each model, the largest success gap to a model the
  metric orders the other way, averaged over models (0: the metric never misorders a pair; in success units);
- 95% percentile intervals of all three from a bootstrap over validation episodes (the same draw for every model
  and metric; a resample where a statistic is undefined, e.g. every model with the same success, is left out and
  counted).

Paired comparisons of success (a finding of the paper checked in the loop) use ``stats.paired_bootstrap`` with
each episode as one sample: seeds paired by position, episodes resampled.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..stats.bootstrap import draw_resamples, paired_bootstrap, resample_counts

#: the open-loop metrics compared: per-sample column, label, +1 when higher is better
OPEN_LOOP_METRICS: tuple[tuple[str, str, int], ...] = (
    ("fde_cm", "FDE (cm)", -1), ("pos_l2_cm", "Pos.L2 (cm)", -1), ("s10_pct", "S@10 (%)", 1),
    ("combined10_pct", "C@10 (%)", 1))


@dataclass(frozen=True)
class ModelRecord:
    """One model on E validation episodes.

    Attributes:
        name: its label.
        episodes: (E,) episode keys, in the order of the arrays.
        open_sums: metric column -> (E,) sum of the per-sample values of each episode, averaged over seeds.
        open_counts: (E,) samples per episode.
        success: (S, E) closed-loop success (0/1) of each seed and episode.
        seeds: (S,) the closed-loop seeds.
        grasp: (S, E) whether the task's fork was grasped (0/1), the loop's intermediate outcome.
    """

    name: str
    episodes: tuple[str, ...]
    open_sums: Mapping[str, np.ndarray]
    open_counts: np.ndarray
    success: np.ndarray
    seeds: tuple[int, ...]
    grasp: np.ndarray | None = None

    def outcome(self, name: str) -> np.ndarray:
        """(S, E) the closed-loop outcome ``success`` or ``grasp``."""
        out = self.success if name == "success" else self.grasp
        if out is None:
            raise ConfigError(f"{self.name}: no {name} outcome recorded", fix="rebuild the record from rollouts")
        return out

    def open_metric(self, column: str) -> float:
        return float(self.open_sums[column].sum() / self.open_counts.sum())

    @property
    def success_rate(self) -> float:
        return float(self.success.mean())


def model_record(name: str, per_sample: Any, rollouts: Sequence[Mapping[str, Any]], condition: str = "correct"
                 ) -> ModelRecord:
    """A model's record from its per-sample open-loop table (pandas, ``score``'s columns) and rollout rows.

    Raises:
        ConfigError: the two cover different episodes, or a seed's rollouts miss an episode.
    """
    df = per_sample[per_sample["condition"] == condition] if "condition" in per_sample.columns else per_sample
    episodes = tuple(sorted({str(r["episode"]) for r in rollouts}))
    open_eps = sorted(set(df["episode_key"].astype(str)))
    if open_eps != list(episodes):
        only = sorted(set(open_eps) ^ set(episodes))
        raise ConfigError(f"{name}: the open-loop samples and the rollouts cover different episodes (e.g. {only[0]})",
                          fix="score and roll out the same model on the same manifest")
    seeds_ol = sorted(set(df["seed"])) if "seed" in df.columns else [0]
    index = {e: i for i, e in enumerate(episodes)}
    E = len(episodes)
    ep_i = df["episode_key"].astype(str).map(index).to_numpy()
    counts = np.bincount(ep_i, minlength=E).astype(np.float64) / len(seeds_ol)
    sums = {c: np.bincount(ep_i, weights=df[c].to_numpy(np.float64), minlength=E) / len(seeds_ol)
            for c, _, _ in OPEN_LOOP_METRICS}
    seeds = tuple(sorted({int(r["seed"]) for r in rollouts}))
    success = np.full((len(seeds), E), np.nan)
    grasp = np.full((len(seeds), E), np.nan)
    for r in rollouts:
        at = seeds.index(int(r["seed"])), index[str(r["episode"])]
        success[at] = float(bool(r["success"]))
        grasp[at] = float(bool(r.get("grasped_task_fork", False)))
    if np.isnan(success).any():
        raise ConfigError(f"{name}: a seed's rollouts miss an episode", fix="finish the closed-loop run")
    return ModelRecord(name, episodes, sums, counts, success, seeds, grasp)


def pearson(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Pearson's r along the last axis of (..., N) arrays; NaN where either side is constant."""
    x = x - x.mean(-1, keepdims=True)
    y = y - y.mean(-1, keepdims=True)
    den = np.sqrt((x * x).sum(-1) * (y * y).sum(-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 1e-12, (x * y).sum(-1) / np.where(den > 1e-12, den, 1.0), np.nan)


def spearman(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho (Pearson's r of average ranks) along the last axis."""
    from scipy.stats import rankdata

    return pearson(rankdata(x, axis=-1), rankdata(y, axis=-1))


def mmrv(metric: np.ndarray, success: np.ndarray) -> np.ndarray:
    """Mean Maximum Rank Violation along the last axis: ``1/N sum_i max_j |s_i - s_j| [(m_i < m_j) != (s_i < s_j)]``
    with ``metric`` oriented so that higher is better."""
    m, s = metric[..., :, None], success[..., :, None]
    mt, st = metric[..., None, :], success[..., None, :]
    violated = (m < mt) != (s < st)
    return np.where(violated, np.abs(s - st), 0.0).max(-1).mean(-1)


def _interval(samples: np.ndarray) -> dict[str, Any]:
    ok = samples[np.isfinite(samples)]
    if not len(ok):
        return {"lo": None, "hi": None, "undefined_resamples": int(samples.size)}
    lo, hi = np.percentile(ok, [2.5, 97.5])
    return {"lo": float(lo), "hi": float(hi), "undefined_resamples": int(samples.size - ok.size)}


def agreement(models: Sequence[ModelRecord], n_resamples: int = 10_000, seed: int = 0,
              outcome: str = "success") -> dict[str, Any]:
    """Each open-loop metric against the closed-loop ``outcome`` (``success``, or ``grasp``: the task's fork
    grasped) across ``models``: Pearson, Spearman, MMRV with intervals, and which metric ranks models most like it.

    Raises:
        ConfigError: fewer than three models, or models on different episodes.
    """
    if len(models) < 3:
        raise ConfigError(f"{len(models)} model(s): a ranking needs at least three", fix="add models")
    episodes = models[0].episodes
    for m in models[1:]:
        if m.episodes != episodes:
            raise ConfigError(f"{m.name} and {models[0].name} were rolled out on different episodes",
                              fix="roll every model out on the same manifest")
    E = len(episodes)
    M = resample_counts(draw_resamples(n_resamples, 1, E, seed)[1], E)  # (B, E) draws of each episode
    succ_e = np.stack([m.outcome(outcome).mean(0) for m in models])  # (N, E) over seeds
    success = succ_e.mean(1)
    success_b = (M @ succ_e.T) / E  # (B, N)
    counts = np.stack([m.open_counts for m in models])  # (N, E)
    rows = []
    for column, label, sign in OPEN_LOOP_METRICS:
        sums = np.stack([m.open_sums[column] for m in models])
        value = sums.sum(1) / counts.sum(1)
        value_b = (M @ sums.T) / (M @ counts.T)
        row: dict[str, Any] = {"metric": column, "label": label, "higher_is_better": sign > 0,
                               "values": {m.name: float(v) for m, v in zip(models, value)}}
        for name, fn in (("pearson", pearson), ("spearman", spearman), ("mmrv", mmrv)):
            row[name] = {"point": _float(fn(sign * value, success)), **_interval(fn(sign * value_b, success_b))}
        rows.append(row)
    best = max(rows, key=lambda r: (-np.inf if r["spearman"]["point"] is None else r["spearman"]["point"],
                                    -(r["mmrv"]["point"] or 0.0)))
    return {"outcome": outcome, "n_models": len(models), "n_episodes": E, "n_resamples": n_resamples,
            "bootstrap_seed": seed, "rates": {m.name: float(s) for m, s in zip(models, success)}, "metrics": rows,
            "ranks_most_like": best["metric"]}


def _float(x: Any) -> float | None:
    v = float(np.asarray(x))
    return v if np.isfinite(v) else None


def paired_success(a: ModelRecord, b: ModelRecord, n_resamples: int = 10_000, seed: int = 0) -> dict[str, Any]:
    """Success of A minus success of B (percentage points), paired over the seeds both rolled out (seed values:
    ``stats.pairing``'s rule, never one model's seed 42 against another's seed 0) and over episodes.

    Raises:
        ConfigError: different episodes, or no seed in common.
    """
    if a.episodes != b.episodes:
        raise ConfigError(f"{a.name} and {b.name} were rolled out on different episodes",
                          fix="roll both out on the same manifest")
    common = [s for s in a.seeds if s in b.seeds]
    if not common:
        raise ConfigError(f"{a.name} (seeds {list(a.seeds)}) and {b.name} (seeds {list(b.seeds)}) share no seed",
                          fix="roll both out at a common seed")
    va = 100.0 * a.success[[a.seeds.index(s) for s in common], :, None]
    vb = 100.0 * b.success[[b.seeds.index(s) for s in common], :, None]
    r = paired_bootstrap(va, vb, np.arange(len(a.episodes)), n_resamples=n_resamples, seed=seed)
    return {"a": a.name, "b": b.name, "seeds": [common, common],
            "difference_pp": float(r.point[0]), "lo": float(r.lo[0]), "hi": float(r.hi[0]),
            "excludes_zero": bool(r.excludes_zero[0])}


def model_intervals(m: ModelRecord, n_resamples: int = 2_000, seed: int = 0) -> dict[str, tuple[float, float]]:
    """95% episode-bootstrap intervals of one model's success rate and of each open-loop metric (the bars of the
    agreement figure), by column name and ``success``."""
    E = len(m.episodes)
    M = resample_counts(draw_resamples(n_resamples, 1, E, seed)[1], E)
    out = {"success": tuple(np.percentile(M @ m.success.mean(0) / E, [2.5, 97.5]))}
    for column, _, _ in OPEN_LOOP_METRICS:
        v = (M @ m.open_sums[column]) / (M @ m.open_counts)
        out[column] = tuple(np.percentile(v, [2.5, 97.5]))
    return {k: (float(a), float(b)) for k, (a, b) in out.items()}
