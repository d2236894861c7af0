"""``spvtp-bench stats``: the statistics files of the paper's Appendix A and its headline figures.

Writes, atomically, into the output folder:

- ``summary.json``: episodes and samples per split and per scene, mean strided length, samples per episode,
  mean relative-translation magnitude (cm, over every future waypoint of every sample), mean final
  displacement (cm, the H-th waypoint), mean gripper width (mm, over every future waypoint), and the
  scene-distribution total variation between splits (over samples and over episodes);
- ``episode_stats.csv``: per episode, lengths, sample count and video metadata; ``valid_span_s`` is the time from
  the first to the last valid frame (``(last - first + 1) / fps``), ``video_duration_s`` the whole video's;
- ``count_stats.csv``: scene / task / scene-task episode and sample counts per split;
- ``prompt_stats.csv``: per episode and role, box location and size (pixels and normalised);
- ``image_stats.csv``: RGB mean and std of the first frame and the middle strided frame per episode;
- ``outliers_train.csv`` / ``outliers_val.csv``: the samples with the largest final displacement.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import __version__
from ..io import atomic_path, atomic_write_json, refuse_protected_output
from .config import SampleConfig
from .episodes import Episode, scan_data_root
from .samples import episode_actions, sample_id
from .video import decode_frames

STATS_FILES = (
    "summary.json", "episode_stats.csv", "count_stats.csv", "prompt_stats.csv", "image_stats.csv",
    "outliers_train.csv", "outliers_val.csv",
)


def total_variation(a: Counter[str], b: Counter[str]) -> float:
    """Total variation distance between two categorical distributions given as counts."""
    na, nb = sum(a.values()), sum(b.values())
    if not na or not nb:
        return float("nan")
    return 0.5 * sum(abs(a[k] / na - b[k] / nb) for k in set(a) | set(b))


def _write_csv(df: pd.DataFrame, path: Path) -> None:
    with atomic_path(path, suffix=".csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")


def compute_stats(root: str | Path, manifest: Any, out: str | Path, cfg: SampleConfig | None = None,
                  n_outliers: int = 50, image_stats: bool = True) -> dict[str, Any]:
    """Compute every statistics file for the episodes of ``manifest`` and write them to ``out``.

    Raises:
        OutputError: ``out`` lies in a ground-truth bundle or an EgoSPT data root (``root`` included).
    """
    refuse_protected_output(out, "statistics")  # before the scan
    cfg = cfg or SampleConfig()
    out = Path(out)
    split_of = manifest.split_of()
    index = scan_data_root(root, cfg, keys=sorted(split_of))
    if not index.episodes:
        from ..errors import DataError

        raise DataError("none of the manifest's episodes is usable in this data root", where=str(root),
                        fix="use the data root the manifest was made from, or run `spvtp-bench check`")
    ep_rows, prompt_rows, image_rows, sample_rows = [], [], [], []
    trans_sum = {"train": 0.0, "val": 0.0}
    trans_n = {"train": 0, "val": 0}
    grip_sum = {"train": 0.0, "val": 0.0}
    for ep in index.episodes:
        key = str(ep.key)
        split = split_of[key]
        t, fut, _ = episode_actions(ep, cfg)
        dist = np.linalg.norm(fut[..., :3], axis=-1)  # (S, H) meters
        trans_sum[split] += float(dist.sum())
        trans_n[split] += int(dist.size)
        grip_sum[split] += float(fut[..., 9].sum())
        for ti, fd in zip(t.tolist(), dist[:, -1].tolist()):
            sample_rows.append((sample_id(key, ti), split, ep.key.scene, ep.key.task, ep.key.episode, ti, fd * 100.0))
        ep_rows.append({
            "episode_key": key, "split": split, "scene": ep.key.scene, "task": ep.key.task,
            "episode": ep.key.episode, "n_valid_frames": len(ep.valid_indices), "n_strided_steps": ep.n_strided,
            "n_samples": len(t), "first_valid_frame": ep.first_frame_index,
            "last_valid_frame": int(ep.valid_indices[-1]), "video_frames": ep.video.n_frames,
            "width": ep.video.width, "height": ep.video.height, "fps": ep.video.fps,
            # the span from the first to the last valid frame (what the samples cover), not the video's length
            "valid_span_s": (int(ep.valid_indices[-1]) - ep.first_frame_index + 1) / ep.video.fps if ep.video.fps else np.nan,
            "video_duration_s": ep.video.n_frames / ep.video.fps if ep.video.fps and ep.video.n_frames else np.nan,
            "path": ep.key.rel_dir,
        })
        prompt_rows += _prompt_rows(ep, split)
        if image_stats:
            image_rows += _image_rows(ep, split)

    eps = pd.DataFrame(ep_rows)
    samples = pd.DataFrame(sample_rows, columns=["sample_id", "split", "scene", "task", "episode", "t", "final_displacement_cm"])
    summary = _summary(root, manifest, cfg, eps, samples, trans_sum, trans_n, grip_sum, len(index.problems))
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "summary.json", summary)
    _write_csv(eps, out / "episode_stats.csv")
    _write_csv(_counts(eps), out / "count_stats.csv")
    _write_csv(pd.DataFrame(prompt_rows), out / "prompt_stats.csv")
    _write_csv(pd.DataFrame(image_rows, columns=["episode_key", "split", "frame", "frame_index", "mean_r", "mean_g",
                                                 "mean_b", "std_r", "std_g", "std_b"]), out / "image_stats.csv")
    for split in ("train", "val"):
        top = samples[samples.split == split].sort_values(["final_displacement_cm", "sample_id"], ascending=[False, True])
        top = top.head(n_outliers).reset_index(drop=True)
        top.insert(0, "rank", np.arange(1, len(top) + 1))
        _write_csv(top, out / f"outliers_{split}.csv")
    return summary


def _prompt_rows(ep: Episode, split: str) -> list[dict[str, Any]]:
    a = ep.annotation
    W, H = a.image_width, a.image_height
    rows = []
    for role, (x1, y1, x2, y2) in (("object", a.object_box_px), ("target", a.target_box_px)):
        rows.append({
            "episode_key": str(ep.key), "split": split, "scene": ep.key.scene, "role": role,
            "x1_px": x1, "y1_px": y1, "x2_px": x2, "y2_px": y2, "width_px": x2 - x1, "height_px": y2 - y1,
            "center_x": (x1 + x2) / 2 / W, "center_y": (y1 + y2) / 2 / H, "width": (x2 - x1) / W,
            "height": (y2 - y1) / H, "area_frac": (x2 - x1) * (y2 - y1) / (W * H),
        })
    return rows


def _image_rows(ep: Episode, split: str) -> list[tuple[Any, ...]]:
    idx = np.array([ep.first_frame_index, int(ep.strided_frames[ep.n_strided // 2])])
    frames = decode_frames(ep.video_path, idx, None).reshape(2, -1, 3).astype(np.float64)
    rows = []
    for name, fi, f in zip(("first", "middle"), idx.tolist(), frames):
        m, s = f.mean(0), f.std(0)
        rows.append((str(ep.key), split, name, fi, *m.round(3).tolist(), *s.round(3).tolist()))
    return rows


def _counts(eps: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for level, cols in (("scene", ["scene"]), ("task", ["task"]), ("scene_task", ["scene", "task"])):
        g = eps.groupby(cols + ["split"], sort=True).agg(episodes=("episode_key", "size"), samples=("n_samples", "sum"))
        for idx, r in g.iterrows():
            idx = idx if isinstance(idx, tuple) else (idx,)
            d = dict(zip(cols + ["split"], idx))
            rows.append({"level": level, "scene": d.get("scene", ""), "task": d.get("task", ""), "split": d["split"],
                         "episodes": int(r.episodes), "samples": int(r.samples)})
    return pd.DataFrame(rows)


def _summary(root: Any, manifest: Any, cfg: SampleConfig, eps: pd.DataFrame, samples: pd.DataFrame,
             trans_sum: dict[str, float], trans_n: dict[str, int], grip_sum: dict[str, float], n_problems: int) -> dict[str, Any]:
    def per(df: pd.DataFrame, col: str) -> dict[str, int]:
        return {s: int((df.split == s).sum()) if col == "n" else int(df[df.split == s][col].sum()) for s in ("train", "val")}

    n_trans = sum(trans_n.values())
    per_scene = {}
    for scene in sorted(eps.scene.unique()):
        e = eps[eps.scene == scene]
        per_scene[scene] = {
            "episodes": {**per(e, "n"), "total": int(len(e))},
            "samples": {**per(e, "n_samples"), "total": int(e.n_samples.sum())},
        }
    tv_s = total_variation(Counter(samples[samples.split == "train"].scene), Counter(samples[samples.split == "val"].scene))
    tv_e = total_variation(Counter(eps[eps.split == "train"].scene), Counter(eps[eps.split == "val"].scene))
    return {
        "tool_version": __version__,
        "data_root": str(root),
        "manifest_sha256": manifest.sha256,
        "config": cfg.to_dict(),
        "episodes": {**per(eps, "n"), "total": int(len(eps)), "skipped_or_problems": n_problems},
        "samples": {**per(eps, "n_samples"), "total": int(eps.n_samples.sum())},
        "per_scene": per_scene,
        "mean_strided_length": float(eps.n_strided_steps.mean()),
        "mean_samples_per_episode": float(eps.n_samples.mean()),
        "mean_relative_translation_cm": 100.0 * sum(trans_sum.values()) / n_trans if n_trans else float("nan"),
        "mean_final_displacement_cm": float(samples.final_displacement_cm.mean()),
        "mean_gripper_width_mm": 1000.0 * sum(grip_sum.values()) / n_trans if n_trans else float("nan"),
        "scene_tv_samples": tv_s,
        "scene_tv_episodes": tv_e,
    }
