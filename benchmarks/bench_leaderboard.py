"""Leaderboard build time: 20 synthetic-small submissions (3 seeds each), cold against a warm (cached) build.

Usage:
    python benchmarks/bench_leaderboard.py --gt <synthetic-small ground-truth bundle>
    python benchmarks/bench_leaderboard.py --root <synthetic small data root>   # builds the bundle first

Writes the submissions into a temporary folder (noisy copies of the ground truth, a few near-ties and one set
under three prompt interventions), then builds the leaderboard twice with the same cache folder: cold (every
submission validated and scored, figures drawn) and warm (every submission read back from the cache). Goal: the
cold build under 60 s on the 2-core development machine; the warm build reuses every scored submission and
writes the same bytes.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

N_SUBMISSIONS = 20
SEEDS = (42, 0, 1)
INTERVENTIONS = ("shuffle-target", "swap", "missing-target")


def make_submissions(root: Path, gt: object) -> None:
    from spvtp_bench.submission import write_predictions

    for k in range(N_SUBMISSIONS):
        d = root / f"model-{k:02d}"
        d.mkdir(parents=True)
        (d / "submission.json").write_text(json.dumps({
            "model": f"model {k:02d}", "authors": f"lab {k % 4}", "inputs": ["first_frame", "prompts", "history"],
            "parameters": 1_000_000 * (k + 1), "training_seeds": list(SEEDS)}))
        scale = 0.01 + 0.004 * (k // 2)  # pairs of similar models: some ties
        conds = INTERVENTIONS if k == 0 else ()
        for j, s in enumerate(SEEDS):
            rng = np.random.default_rng(1000 * k + j)
            parts, names = [], []
            for c, extra in (("correct", 1.0), *((c, 2.0 + i) for i, c in enumerate(conds))):
                a = gt.actions.astype(np.float64).copy()  # type: ignore[attr-defined]
                a[..., :3] += rng.normal(0, scale * extra, a[..., :3].shape)
                a[..., 9] = np.clip(a[..., 9] + rng.normal(0, 0.005, a[..., 9].shape), 0, 0.2)
                parts.append(a)
                names += [c] * len(a)
            write_predictions(d / f"seed{s}.parquet", np.concatenate([gt.sample_ids] * len(parts)),  # type: ignore[attr-defined]
                              np.concatenate(parts), gt.protocol_id, f"model-{k:02d}", seed=s,  # type: ignore[attr-defined]
                              condition=names, variant="vision_bbox_and_bbox")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gt", type=Path, help="ground-truth bundle of the synthetic-small protocol")
    ap.add_argument("--root", type=Path, help="synthetic-small data root (the bundle is built from it)")
    ap.add_argument("--manifest", type=Path,
                    default=Path(__file__).resolve().parents[1] / "protocols" / "synthetic-small" / "split_manifest.json")
    ap.add_argument("--resamples", type=int, default=10_000)
    args = ap.parse_args()
    from spvtp_bench.protocol import load_manifest
    from spvtp_bench.reporting.leaderboard import build_leaderboard, write_site
    from spvtp_bench.submission import build_gt, load_gt

    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        if args.gt is None:
            if args.root is None:
                ap.error("pass --gt GT_DIR or --root DATA_ROOT")
            build_gt(args.root, load_manifest(args.manifest), tmp / "gt", register=False)
            args.gt = tmp / "gt"
        gt = load_gt(args.gt)
        t0 = time.perf_counter()
        make_submissions(tmp / "subs", gt)
        print(f"made {N_SUBMISSIONS} submissions x {len(SEEDS)} seeds on {len(gt.sample_ids)} samples "
              f"({gt.protocol['n_episodes']} episodes) in {time.perf_counter() - t0:.1f} s")
        times, pages = {}, {}
        for name in ("cold", "warm"):
            t = time.perf_counter()
            board = build_leaderboard(tmp / "subs", gt_dir=args.gt, resamples=args.resamples, cache_dir=tmp / "cache")
            page, _ = write_site(board, tmp / name)
            times[name] = time.perf_counter() - t
            pages[name] = page.read_bytes()
            print(f"{name}: {times[name]:.2f} s ({board.n_cached} of {N_SUBMISSIONS} submissions from the cache, "
                  f"{len(board.data['rankings'])} ranked views, page {len(pages[name]) / 1e6:.1f} MB)")
        assert pages["cold"] == pages["warm"], "a warm build must write the same page"
        print(f"cold build {times['cold']:.1f} s (goal < 60 s: {'ok' if times['cold'] < 60 else 'MISSED'}); "
              f"warm {times['warm']:.2f} s, {times['cold'] / times['warm']:.0f}x faster; same bytes")


if __name__ == "__main__":
    main()
