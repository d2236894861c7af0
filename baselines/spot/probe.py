"""Can a frozen encoder read the prompt boxes? A linear (ridge) probe from its tokens to the box centres.

For every episode of the training split, the first frame is rendered exactly as the harness renders it for a
variant (boxes drawn for the visual variants, at source resolution, then resized to the harness size S and by
the backbone to its own input size), encoded by the frozen backbone, and a ridge regression is fitted from the
tokens to the object and target box centres (4 numbers). R^2 on the validation episodes says how much of the
box position the tokens carry. Two feature sets: the pooled token (token 0: CLS, or the mean of a CNN's map) and
every token (the whole (N + 1) x C grid, what SPOT's cross-attention can look at).

The control is the same encoder on the first frame without boxes (the ``bbox`` variant renders none): the
objects move between episodes, so the clean frame carries some of the position too (the object and the target
region are visible); the gap between the two rows is what the drawn boxes add.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from spvtp_bench.data.config import SampleConfig
from spvtp_bench.harness.prompts import VARIANTS

#: ridge penalties tried (on standardised features), chosen by 5-fold cross-validation on the training split
ALPHAS = tuple(10.0**k for k in range(-2, 6))


@dataclass(frozen=True)
class ProbeRow:
    """One encoder x rendering: validation R^2 of the object and target centres from pooled and all tokens."""

    variant: str
    boxes_drawn: bool
    pooled_r2_object: float
    pooled_r2_target: float
    tokens_r2_object: float
    tokens_r2_target: float
    n_train: int
    n_val: int

    def to_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


def _first_frames(data_root: str, manifest: Any, split: str, variant: str, sc: SampleConfig,
                  frame_cache_dir: str | None) -> tuple[np.ndarray, np.ndarray]:
    """(E, S, S, 3) uint8 first frames of a split's episodes as the harness renders them, and (E, 4) centres."""
    from spvtp_bench.harness.prompts import Prompts

    from .data import HarnessSamples

    src = HarnessSamples(data_root, manifest, split, variant, sc, frame_cache_dir)
    first: dict[int, int] = {}
    for i, ref in enumerate(src.ds.samples):
        first.setdefault(ref.episode, i)
    idx = [first[k] for k in sorted(first)]
    frames = np.concatenate([src.batch(idx[j:j + 32]).first_frame for j in range(0, len(idx), 32)])
    centres = []
    for key in sorted(first):
        p = Prompts(*src.ds.episodes[key].annotation.normalised())
        assert p.object_box is not None and p.target_box is not None
        centres.append([(p.object_box[0] + p.object_box[2]) / 2, (p.object_box[1] + p.object_box[3]) / 2,
                        (p.target_box[0] + p.target_box[2]) / 2, (p.target_box[1] + p.target_box[3]) / 2])
    return frames, np.asarray(centres, np.float64)


def ridge_fit_predict(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, alpha: float) -> np.ndarray:
    """Ridge regression on standardised features (dual form, so n << d is cheap); predictions for ``x_test``."""
    mu, sd = x_train.mean(0), x_train.std(0) + 1e-8
    a, b = (x_train - mu) / sd, (x_test - mu) / sd
    y_mu = y_train.mean(0)
    gram = a @ a.T
    coef = np.linalg.solve(gram + alpha * np.eye(len(a)), y_train - y_mu)
    return b @ (a.T @ coef) + y_mu


def r2(y: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Coefficient of determination per output column."""
    ss_res = ((y - pred) ** 2).sum(0)
    ss_tot = ((y - y.mean(0)) ** 2).sum(0)
    return 1.0 - ss_res / np.maximum(ss_tot, 1e-12)


def choose_alpha(x: np.ndarray, y: np.ndarray, folds: int = 5) -> float:
    """The penalty of ``ALPHAS`` with the best mean 5-fold R^2 on the training split (folds by position)."""
    parts = np.array_split(np.arange(len(x)), folds)
    best, best_score = ALPHAS[0], -np.inf
    for alpha in ALPHAS:
        scores = []
        for p in parts:
            train = np.setdiff1d(np.arange(len(x)), p)
            scores.append(r2(y[p], ridge_fit_predict(x[train], y[train], x[p], alpha)).mean())
        if np.mean(scores) > best_score:
            best, best_score = alpha, float(np.mean(scores))
    return best


def _probe(train_x: np.ndarray, train_y: np.ndarray, val_x: np.ndarray, val_y: np.ndarray) -> np.ndarray:
    alpha = choose_alpha(train_x, train_y)
    return r2(val_y, ridge_fit_predict(train_x, train_y, val_x, alpha))


def line_width_px(source_hw: tuple[int, int], sc: SampleConfig, backbone_size: int) -> tuple[float, float]:
    """(vertical lines, horizontal lines) width in pixels at the backbone's input: the outline drawn at source
    resolution (``prompts.outline_width``) scaled by the two resizes."""
    from spvtp_bench.harness.prompts import outline_width

    h, w = source_hw
    lw = outline_width(h, w)
    if sc.resize == "squash":
        fx, fy = sc.image_size / w, sc.image_size / h
    else:  # center_crop keeps the aspect ratio
        fx = fy = sc.image_size / min(h, w)
    g = backbone_size / sc.image_size
    return lw * fx * g, lw * fy * g


def run_probe(data_root: str, manifest: Any, cfg: Any, weights: str | None, sc: SampleConfig | None = None,
              frame_cache_dir: str | None = None, variants: tuple[str, ...] = ("vision_bbox", "bbox"),
              device: str = "cpu") -> dict[str, Any]:
    """Fit the probe for each variant's rendering; returns ``{"rows": [...], "line_width_px": ..., ...}``."""
    import torch

    from .backbone import Backbone, state_sha256

    sc = sc or SampleConfig()
    backbone = Backbone(cfg, weights).to(device).eval()
    rows = []
    for variant in variants:
        drawn = VARIANTS[variant].renders
        feats = {}
        for split in ("train", "val"):
            frames, centres = _first_frames(data_root, manifest, split, variant, sc, frame_cache_dir)
            with torch.no_grad():
                tokens = torch.cat([backbone(torch.from_numpy(frames[j:j + 32]).to(device)).cpu()
                                    for j in range(0, len(frames), 32)]).double().numpy()
            feats[split] = (tokens[:, 0], tokens.reshape(len(tokens), -1), centres)
        pooled = _probe(feats["train"][0], feats["train"][2], feats["val"][0], feats["val"][2])
        every = _probe(feats["train"][1], feats["train"][2], feats["val"][1], feats["val"][2])
        rows.append(ProbeRow(variant, bool(drawn), float(pooled[:2].mean()), float(pooled[2:].mean()),
                             float(every[:2].mean()), float(every[2:].mean()), len(feats["train"][2]),
                             len(feats["val"][2])))
    from spvtp_bench.data.dataset import EgoSPTDataset

    ds = EgoSPTDataset(data_root, manifest=manifest, split="val", config=sc, cache_dir=frame_cache_dir)
    ann = ds.episodes[0].annotation
    source_hw = (int(ann.image_height), int(ann.image_width))
    return {"backbone": cfg.backbone, "backbone_image_size": cfg.backbone_image_size,
            "backbone_stage": cfg.backbone_stage, "weights": weights or "random init",
            "weights_sha256": state_sha256(backbone.model), "token_shape": list(backbone.token_shape),
            "line_width_px": dict(zip(("vertical", "horizontal"), line_width_px(source_hw, sc, cfg.backbone_image_size))),
            "source_resolution": list(source_hw), "rows": [r.to_dict() for r in rows]}
