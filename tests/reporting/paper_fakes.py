"""Small fake score outputs for the paper-table and claims tests (no scoring involved).

``fake_score_folder`` writes what ``spvtp-bench score`` writes that ``tables`` and ``claims`` read: ``all/summary.json``,
one ``<scene>/summary.json`` per scene and ``per_sample.parquet``, from per-sample values it draws itself, so every
number a test expects is an obvious mean of those values (``expected_metric``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spvtp_bench.metrics.core import VALUE_KEYS

PROTOCOL = "f" * 64
SCENES = ("scene1", "scene2", "scene3")
#: the base value of every metric in a fake folder; each condition adds its offset times the sign (errors up)
BASE = {k: (60.0 if k.endswith("_pct") else 10.0) for k in VALUE_KEYS}


def _sign(metric: str) -> float:
    return -1.0 if metric.endswith("_pct") else 1.0


def fake_values(conditions: dict[str, float], seeds: tuple[int, ...], n_episodes: int, per_episode: int, noise: float,
                seed: int, own_seed: int) -> pd.DataFrame:
    """One row per (condition, seed, sample): every metric is BASE + sign * offset + a per-sample effect (from
    ``seed``: folders that share it share the samples' difficulty, as paired runs do) + noise (from ``own_seed``)."""
    rng = np.random.default_rng(seed)
    own = np.random.default_rng(own_seed)
    n = n_episodes * per_episode
    ep = np.repeat(np.arange(n_episodes), per_episode)
    scene = np.array(SCENES)[ep % len(SCENES)]
    sample_effect = rng.normal(0, noise, (n, len(VALUE_KEYS)))  # shared by conditions: paired samples
    frames = []
    for cond, offset in conditions.items():
        for s in seeds:
            vals = {k: BASE[k] + _sign(k) * offset + sample_effect[:, j] + own.normal(0, noise / 4, n)
                    for j, k in enumerate(VALUE_KEYS)}
            frames.append(pd.DataFrame({"condition": cond, "seed": s, "sample_id": [f"x{i:04d}" for i in range(n)],
                                        "episode_key": [f"scene/task/ep{e:03d}" for e in ep], "scene": scene, **vals}))
    return pd.concat(frames, ignore_index=True)


def expected_metric(df: pd.DataFrame, condition: str, metric: str, scene: str | None = None) -> tuple[float, float]:
    """Mean over seeds of the per-seed mean, and the sample std over seeds (the obvious reference)."""
    d = df[df.condition == condition]
    if scene is not None:
        d = d[d.scene == scene]
    per_seed = d.groupby("seed")[metric].mean().to_numpy()
    return float(per_seed.mean()), float(per_seed.std(ddof=1)) if len(per_seed) > 1 else float("nan")


def _summary(df: pd.DataFrame, scope: str, model: str, variant: str | None, protocol_id: str,
             seeds: tuple[int, ...]) -> dict[str, Any]:
    per_cond = {}
    for cond in dict.fromkeys(df.condition):
        d = df[df.condition == cond]
        if scope != "all":
            d = d[d.scene == scope]
        per_seed = []
        for s in seeds:
            m = {k: float(d[d.seed == s][k].mean()) for k in VALUE_KEYS}
            per_seed.append({"seed": s, "metrics": {**m, "n_samples": int((d.seed == s).sum())}})
        mean = {k: float(np.mean([p["metrics"][k] for p in per_seed])) for k in VALUE_KEYS}
        std = {k: (float(np.std([p["metrics"][k] for p in per_seed], ddof=1)) if len(seeds) > 1 else None)
               for k in VALUE_KEYS}
        n = per_seed[0]["metrics"]["n_samples"]
        cov = {"n_scored": n, "n_total": n, "fraction": 1.0}
        per_cond[cond] = {"seeds": list(seeds), "coverage": cov, "metrics": {**mean, "n_samples": n},
                          "metrics_std": {**std, "n_samples": None}, "per_seed": per_seed}
    main = per_cond.get("correct") or next(iter(per_cond.values()))
    return {"schema": "spvtp-summary", "version": 2, "tool_version": "test", "protocol_id": protocol_id,
            "model": model, "variant": variant, "predictor_options": None, "scope": scope,
            "condition": "correct" if "correct" in per_cond else next(iter(per_cond)), "conditions": list(per_cond),
            "seeds": list(seeds), "coverage": main["coverage"], "partial": False, "metrics": main["metrics"],
            "metrics_std": main["metrics_std"], "per_seed": main["per_seed"], "per_condition": per_cond}


def fake_score_folder(path: Path, variant: str | None, conditions: dict[str, float] | None = None,
                      seeds: tuple[int, ...] = (0, 1, 2), n_episodes: int = 24, per_episode: int = 5,
                      noise: float = 1.0, seed: int = 0, model: str = "fake", protocol_id: str = PROTOCOL,
                      per_sample: bool = True, own_seed: int | None = None) -> tuple[Path, pd.DataFrame]:
    """A fake score output folder; returns it and its per-sample values."""
    df = fake_values(conditions or {"correct": 0.0}, seeds, n_episodes, per_episode, noise, seed,
                     seed + 1000 if own_seed is None else own_seed)
    for scope in ("all", *SCENES):
        d = path / scope
        d.mkdir(parents=True, exist_ok=True)
        (d / "summary.json").write_text(json.dumps(_summary(df, scope, model, variant, protocol_id, seeds)))
    if per_sample:
        df.to_parquet(path / "per_sample.parquet")
    return path, df
