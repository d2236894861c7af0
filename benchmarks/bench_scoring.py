"""Scoring and bootstrap benchmark against naive baselines measured in the same run.

Usage: python benchmarks/bench_scoring.py [--gt GT_DIR]

With ``--gt`` the targets, episodes and scenes are those of a real ground-truth bundle (for example the
paper-size synthetic protocol, built in seconds without rendering video: ``spvtp-bench gt --synthetic full
--width 128 --height 72 --manifest protocols/synthetic-full/split_manifest.json --out /tmp/gt-full``), and the
predictions are the targets plus seeded noise; without it, a simulated protocol of the paper's size.

- scoring 10,024 chunks (the paper's validation size), all metrics overall and per scene, against a
  straightforward per-sample Python loop (goal: >= 50x);
- the hierarchical paired bootstrap, 10,000 resamples over 3 seeds x 257 episodes for all metrics
  (goal: < 1 s and >= 100x a naive loop over resamples; the naive loop runs fewer resamples and is scaled).
"""

from __future__ import annotations

import math
import time

import numpy as np


def make_data(n: int = 10_024, n_eps: int = 257, seed: int = 0):  # type: ignore[no-untyped-def]
    from spvtp_bench.geometry import rot6d_from_matrix, rotation_about_axis

    rng = np.random.default_rng(seed)
    gt = np.empty((n, 16, 10))
    gt[..., :3] = rng.normal(0, 0.15, (n, 16, 3))
    gt[..., 3:9] = rot6d_from_matrix(rotation_about_axis(rng.normal(size=(n, 16, 3)), rng.uniform(0, 0.5, (n, 16))))
    gt[..., 9] = rng.uniform(0, 0.08, (n, 16))
    pred = gt + rng.normal(0, 0.03, gt.shape)
    episode = np.sort(rng.integers(0, n_eps, n))
    scene = episode % 3
    return pred, gt, episode, scene


def data_from_gt(gt_dir: str, seed: int = 0):  # type: ignore[no-untyped-def]
    """Targets, episode and scene indices of a real bundle; predictions = targets + seeded noise."""
    from spvtp_bench.submission import load_gt

    gt = load_gt(gt_dir)
    target = gt.actions.astype(np.float64)
    rng = np.random.default_rng(seed)
    pred = target + rng.normal(0, 0.03, target.shape)
    pred[..., 9] = np.clip(pred[..., 9], 0, 0.2)
    _, episode = np.unique(gt.episode_keys.astype(str), return_inverse=True)
    scenes, scene = np.unique(gt.scenes.astype(str), return_inverse=True)
    return pred, target, episode, scene, list(range(len(scenes)))


def naive_score(pred: np.ndarray, gt: np.ndarray, scene: np.ndarray, scenes: list[int] | None = None) -> dict:
    """Per-sample Python loop, the obvious way."""
    out = {}
    for name in ["all", *(scenes if scenes is not None else [0, 1, 2])]:
        sums = [0.0] * 14
        cnt = 0
        for i in range(len(pred)):
            if name != "all" and scene[i] != name:
                continue
            cnt += 1
            ep, er, eg, e6 = [], [], [], []
            for h in range(16):
                p, g = pred[i, h], gt[i, h]
                ep.append(math.dist(p[:3], g[:3]))
                Rs = []
                for r in (p[3:9], g[3:9]):
                    a, b = r[:3], r[3:]
                    u = a / np.linalg.norm(a)
                    v = b - (u @ b) * u
                    v = v / np.linalg.norm(v)
                    Rs.append(np.stack([u, v, np.cross(u, v)]))
                c = (np.trace(Rs[0].T @ Rs[1]) - 1) / 2
                er.append(math.degrees(math.acos(min(1, max(-1, c)))))
                eg.append(abs(p[9] - g[9]))
                e6.append(math.dist(p[3:9], g[3:9]))
            fde = ep[-1] * 100
            gok = (pred[i, -1, 9] > 0.03) == (gt[i, -1, 9] > 0.03)
            vals = [np.mean(ep) * 100, fde, np.mean(er), er[-1], np.mean(eg) * 1000, np.mean(e6),
                    fde <= 2, fde <= 5, fde <= 10, er[-1] <= 10, er[-1] <= 20, gok,
                    fde <= 5 and er[-1] <= 20 and gok, fde <= 10 and er[-1] <= 20 and gok]
            sums = [s + float(v) for s, v in zip(sums, vals)]
        out[name] = [s / cnt for s in sums]
    return out


def naive_bootstrap(va: np.ndarray, vb: np.ndarray, episode: np.ndarray, n_resamples: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    S = va.shape[0]
    E = int(episode.max()) + 1
    members = [np.flatnonzero(episode == e) for e in range(E)]
    out = []
    for _ in range(n_resamples):
        seeds = rng.integers(0, S, S)
        eps = rng.integers(0, E, E)
        rows = np.concatenate([members[e] for e in eps])
        a = np.concatenate([va[s][rows] for s in seeds]).mean(0)
        b = np.concatenate([vb[s][rows] for s in seeds]).mean(0)
        out.append(a - b)
    return np.array(out)


def main() -> None:
    import argparse

    from spvtp_bench.metrics.core import per_sample_values, summarize
    from spvtp_bench.stats.bootstrap import paired_bootstrap

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gt", default=None, help="a ground-truth bundle to take targets, episodes and scenes from")
    args = ap.parse_args()
    if args.gt:
        pred, gt, episode, scene, scenes = data_from_gt(args.gt)
        source = f"bundle {args.gt}"
    else:
        pred, gt, episode, scene = make_data()
        scenes = [0, 1, 2]
        source = "simulated protocol"
    n = len(pred)
    n_eps = int(episode.max()) + 1
    t0 = time.perf_counter()
    v = per_sample_values(pred, gt)
    fast = {"all": summarize(v)}
    for s in scenes:
        fast[s] = summarize(v, (scene == s).astype(float))
    t_fast = time.perf_counter() - t0
    sub = min(1000, n)  # the naive loop is slow: time it on a slice and scale to the full size
    t0 = time.perf_counter()
    naive_score(pred[:sub], gt[:sub], scene[:sub], [s for s in scenes if (scene[:sub] == s).any()])
    t_naive = (time.perf_counter() - t0) * n / sub
    print(f"{source}: scoring {n:,} chunks, overall + {len(scenes)} scenes: vectorized {t_fast * 1e3:.1f} ms, "
          f"naive loop ~{t_naive:.1f} s (from {sub:,} chunks); speed-up {t_naive / t_fast:,.0f}x (goal >= 50x)")

    rng = np.random.default_rng(1)
    va = np.stack([v + rng.normal(0, 0.1, v.shape) for _ in range(3)])
    vb = np.stack([v + rng.normal(0, 0.1, v.shape) for _ in range(3)])
    t0 = time.perf_counter()
    paired_bootstrap(va, vb, episode, n_resamples=10_000, seed=0)
    t_boot = time.perf_counter() - t0
    nb = 200
    t0 = time.perf_counter()
    naive_bootstrap(va, vb, episode, nb, 0)
    t_nb = (time.perf_counter() - t0) * 10_000 / nb
    print(f"bootstrap 10,000 resamples x 3 seeds x {n_eps} episodes x 14 metrics: {t_boot:.3f} s (goal < 1 s); "
          f"naive loop ~{t_nb:.1f} s (from {nb} resamples); speed-up {t_nb / t_boot:,.0f}x (goal >= 100x)")


if __name__ == "__main__":
    main()
