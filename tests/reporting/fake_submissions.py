"""Fake leaderboard submissions built from the tiny ground truth (the fixtures are in conftest.py).

The submissions (seeds 42, 0, 1 each):

- ``alpha``: noise 1 cm per axis, also under shuffle-target, swap and missing-target (one file per seed);
- ``beta``: noise 3 cm; ``gamma``: beta's exact predictions under an HTML-special model name, so the two tie;
- ``delta``: noise 8 cm, clearly last;
- ``broken``: a card without authors and an unknown input, predictions for 50 samples only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from spvtp_bench.submission import load_gt, write_predictions

SEEDS = (42, 0, 1)
SPECIAL_NAME = '<script>alert("x")</script> & "quotes" \'too\''
RELIANCE = ("shuffle-target", "swap", "missing-target")
RESAMPLES = 1000


def noisy(gt: Any, seed: int, scale_m: float) -> np.ndarray:
    """(N, H, 10) ground truth with Gaussian translation noise of ``scale_m`` and a little gripper noise."""
    rng = np.random.default_rng(seed)
    a = gt.actions.astype(np.float64).copy()
    a[..., :3] += rng.normal(0, scale_m, a[..., :3].shape)
    a[..., 9] = np.clip(a[..., 9] + rng.normal(0, 0.01, a[..., 9].shape), 0, 0.2)
    return a


def card(model: str, **extra: Any) -> dict[str, Any]:
    return {"model": model, "authors": f"Lab of {model}", "inputs": ["first_frame", "prompts", "history"],
            "parameters": 1_234_567, "training_seeds": list(SEEDS), "link": "https://example.org/m?a=1&b=2",
            "notes": "plain <b>notes</b>", **extra}


def write_submission(d: Path, gt: Any, model: str, scale_m: float, noise_seed: int, conditions: tuple[str, ...] = (),
                     variant: str = "bbox", card_extra: dict[str, Any] | None = None,
                     same_as: np.ndarray | None = None) -> dict[int, np.ndarray]:
    """One submission folder: its card and one file per seed (every condition's rows in it)."""
    d.mkdir(parents=True, exist_ok=True)
    (d / "submission.json").write_text(json.dumps(card(model, **(card_extra or {}))))
    made = {}
    n = len(gt.sample_ids)
    for k, s in enumerate(SEEDS):
        acts = [noisy(gt, noise_seed + k, scale_m) if same_as is None else same_as[k]]
        made[s] = acts[0]
        conds = ["correct"] * n
        for j, c in enumerate(conditions):
            acts.append(noisy(gt, noise_seed + 100 * (j + 1) + k, scale_m * (2 + j)))
            conds += [c] * n
        write_predictions(d / f"seed{s}.parquet", np.concatenate([gt.sample_ids] * (1 + len(conditions))),
                          np.concatenate(acts), gt.protocol_id, model, seed=s, condition=conds, variant=variant)
    return made


def build_submissions(root: Path, gt_dir: Path) -> Path:
    gt = load_gt(gt_dir)
    write_submission(root / "alpha", gt, "alpha", 0.01, 10, conditions=RELIANCE)
    beta = write_submission(root / "beta", gt, "beta", 0.03, 20)
    write_submission(root / "gamma", gt, SPECIAL_NAME, 0.03, 20, same_as=np.stack([beta[s] for s in SEEDS]))
    write_submission(root / "delta", gt, "delta", 0.08, 30)
    bad = root / "broken"
    bad.mkdir()
    (bad / "submission.json").write_text(json.dumps({"model": "broken", "inputs": ["vision"]}))
    write_predictions(bad / "p.parquet", gt.sample_ids[:50], noisy(gt, 5, 0.02)[:50], gt.protocol_id, "broken", seed=42)
    return root
