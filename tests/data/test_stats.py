"""Statistics files against an independent recomputation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.data.stats import STATS_FILES
from spvtp_bench.protocol import load_manifest


def test_stats_cli_and_headline_figures(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "stats"
    r = CliRunner().invoke(main, ["stats", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == sorted(STATS_FILES)
    s = json.loads((out / "summary.json").read_text())

    m = load_manifest(tiny_manifest_path)
    fut, scenes = {"train": [], "val": []}, {"train": [], "val": []}
    lengths = []
    for split in ("train", "val"):
        ds = EgoSPTDataset(tiny_root, manifest=m, split=split, frames=False)
        lengths += [e.n_strided for e in ds.episodes]
        for sample in ds:
            fut[split].append(sample.future.astype(np.float64))
            scenes[split].append(sample.scene)
        assert s["episodes"][split] == len(ds.episodes)
        assert s["samples"][split] == len(ds)
    allf = np.concatenate([np.stack(fut["train"]), np.stack(fut["val"])])
    np.testing.assert_allclose(s["mean_relative_translation_cm"], 100 * np.linalg.norm(allf[..., :3], axis=-1).mean(), rtol=1e-5)
    np.testing.assert_allclose(s["mean_final_displacement_cm"], 100 * np.linalg.norm(allf[:, -1, :3], axis=-1).mean(), rtol=1e-5)
    np.testing.assert_allclose(s["mean_gripper_width_mm"], 1000 * allf[..., 9].mean(), rtol=1e-5)
    np.testing.assert_allclose(s["mean_strided_length"], np.mean(lengths))
    names = sorted(set(scenes["train"]) | set(scenes["val"]))
    pt = np.array([scenes["train"].count(n) / len(scenes["train"]) for n in names])
    pv = np.array([scenes["val"].count(n) / len(scenes["val"]) for n in names])
    np.testing.assert_allclose(s["scene_tv_samples"], 0.5 * np.abs(pt - pv).sum())
    ep_scene = {split: [e.key.scene for e in EgoSPTDataset(tiny_root, manifest=m, split=split, frames=False).episodes]
                for split in ("train", "val")}
    et = np.array([ep_scene["train"].count(n) / len(ep_scene["train"]) for n in names])
    ev = np.array([ep_scene["val"].count(n) / len(ep_scene["val"]) for n in names])
    np.testing.assert_allclose(s["scene_tv_episodes"], 0.5 * np.abs(et - ev).sum())
    assert set(s["per_scene"]) == {"scene1", "scene2", "scene3"}
    assert f"{s['scene_tv_episodes']:.4f} over episodes" in r.output and "over samples" in r.output

    eps = pd.read_csv(out / "episode_stats.csv")
    assert len(eps) == 18 and (eps.n_samples == eps.n_strided_steps - 20).all()
    outl = pd.read_csv(out / "outliers_val.csv")
    assert outl.final_displacement_cm.is_monotonic_decreasing
    np.testing.assert_allclose(outl.final_displacement_cm.iloc[0], 100 * np.linalg.norm(np.stack(fut["val"])[:, -1, :3], axis=-1).max(), rtol=1e-5)
    prompts = pd.read_csv(out / "prompt_stats.csv")
    assert len(prompts) == 36 and set(prompts.role) == {"object", "target"}
    img = pd.read_csv(out / "image_stats.csv")
    rgb = img[["mean_r", "mean_g", "mean_b"]].to_numpy()
    assert len(img) == 36 and ((rgb >= 0) & (rgb <= 255)).all()
    counts = pd.read_csv(out / "count_stats.csv")
    assert counts[counts.level == "scene"].episodes.sum() == 18


def test_episode_durations_say_what_they_count(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    """`valid_span_s` covers the valid frames only; the video (frames before and after them) is longer."""
    from spvtp_bench.data.stats import compute_stats

    compute_stats(tiny_root, load_manifest(tiny_manifest_path), tmp_path, image_stats=False)
    eps = pd.read_csv(tmp_path / "episode_stats.csv")
    assert "duration_s" not in eps.columns
    np.testing.assert_allclose(eps.valid_span_s, (eps.last_valid_frame - eps.first_valid_frame + 1) / eps.fps, rtol=1e-5)
    np.testing.assert_allclose(eps.video_duration_s, eps.video_frames / eps.fps, rtol=1e-5)  # CSV keeps 6 digits
    assert (eps.video_duration_s > eps.valid_span_s).all()  # valid_indices start at frame 1-4 and end early
