"""``scoring`` on the tiny protocol: episode-balanced summaries per scene, and a compare group over too few
episodes that is never called significant even when its interval has width and lies off zero."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spvtp_bench.metrics.core import VALUE_KEYS, per_sample_values
from spvtp_bench.scoring import MIN_EPISODES, compare, score
from spvtp_bench.submission import load_gt, write_predictions


def _noisy(gt: object, seed: int, scale: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = gt.actions.astype(np.float64).copy()  # type: ignore[attr-defined]
    a[..., :3] += rng.normal(0, scale, a[..., :3].shape)
    a[..., 9] = np.clip(a[..., 9] + rng.normal(0, 0.01, a[..., 9].shape), 0, 0.2)
    return a


def test_episode_balanced_scene_summaries_weigh_that_scenes_episodes(tiny_gt: Path, tmp_path: Path) -> None:
    """Under ``episode_balanced`` every scope's metric is the mean over its episodes of their per-sample means
    (pandas groupby as the reference), so each scene has its own value, not the overall one."""
    gt = load_gt(tiny_gt)
    pred = _noisy(gt, 0, 0.05)
    path = write_predictions(tmp_path / "p.parquet", gt.sample_ids, pred, gt.protocol_id, "noisy", seed=0)
    summaries = score([path], gt_dir=tiny_gt, episode_balanced=True)
    vals = per_sample_values(pred.astype(np.float32).astype(np.float64), gt.actions)
    df = pd.DataFrame(vals, columns=list(VALUE_KEYS))
    df["scene"], df["episode"] = np.asarray(gt.scenes).astype(str), np.asarray(gt.episode_keys).astype(str)
    scenes = [str(s) for s in gt.protocol["scenes"]]
    for scope in ["all", *scenes]:
        d = df if scope == "all" else df[df.scene == scope]
        want = d.groupby("episode")[list(VALUE_KEYS)].mean().mean()
        s = summaries[scope]
        assert s["aggregation"] == "episode-balanced"
        for k in VALUE_KEYS:
            assert s["metrics"][k] == pytest.approx(float(want[k]), rel=1e-9, abs=1e-9), (scope, k)
    fde = [summaries[s]["metrics"]["fde_cm"] for s in scenes]
    assert len(set(fde)) == len(scenes) and summaries["all"]["metrics"]["fde_cm"] not in fde  # the premise


def test_a_group_over_a_few_episodes_is_not_significant_however_clear(tiny_gt: Path, tmp_path: Path) -> None:
    """Two scenes (four episodes) where B is far worse on every sample: the group's interval has width and lies
    below zero, yet with fewer than MIN_EPISODES episodes it is flagged and never marked as excluding zero."""
    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, _noisy(gt, 0, 0.01), gt.protocol_id, "good", seed=0)
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids, _noisy(gt, 1, 0.3), gt.protocol_id, "bad", seed=0)
    scenes = np.asarray(gt.scenes).astype(str)
    two = [str(s) for s in gt.protocol["scenes"]][:2]

    def groups(g: object) -> dict[str, np.ndarray]:
        return {"two-scenes": np.isin(scenes, two)}

    res = compare(a, b, gt_dir=tiny_gt, resamples=1000, allow_few_episodes=True, groups=groups)
    grp = res["groups"]["two-scenes"]
    assert 1 < grp["n_episodes"] < MIN_EPISODES and grp["few_episodes"]
    for k in ("fde_cm", "pos_l2_cm"):
        m = grp["metrics"][k]
        assert not m["zero_width"] and m["ci_low"] < m["ci_high"] < 0  # a clear, wide, one-sided interval ...
        assert m["excludes_zero"] is False  # ... not called significant over so few episodes
