"""Segment every validation episode of a ground-truth bundle once, and label its samples by phase.

Phase labels come from the bundle's ground truth (``episodes.parquet``: strided EE positions, gripper widths and
raw frame indices), never from predictions. ``segment_bundle`` runs both detectors on every episode once, all
episodes together (``*_batch``: the results each episode gets alone), and memoises the result per bundle and
parameter set; ``BundleSegmentation.stamp()`` is what every output that uses the labels records (detector
versions and parameters, protocol id).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import __version__
from ..errors import SubmissionError
from ..io import canonical_json
from ..types import BoolArray, IntArray
from ..values import quote
from .five_phase import (
    DEFAULT_FIVE_PHASE,
    FIVE_PHASE_VERSION,
    PHASES,
    FivePhaseParams,
    FivePhaseResult,
    segment_five_phase_batch,
)
from .pick_place import (
    DEFAULT_PICK_PLACE,
    PICK_PLACE_VERSION,
    PickPlaceParams,
    PickPlaceResult,
    detect_pick_place_batch,
)

#: the contact-window definition: endpoints within this many raw frames of a detected contact
CONTACT_WINDOW_FRAMES = 15
#: stages of the pick/place analysis, in label order (0 = pick, 1 = place)
STAGES = ("pick", "place")
#: the oldest ground-truth bundle format whose ``episodes.parquet`` holds what the detectors need
MIN_GT_VERSION = 1


@dataclass(frozen=True)
class EpisodeSegmentation:
    """Both detectors' results for one validation episode; ``frame_index`` (M,) maps steps to raw frames."""

    key: str
    scene: str
    frame_index: IntArray
    five: FivePhaseResult
    contacts: PickPlaceResult

    def to_row(self) -> dict[str, Any]:
        """One flat row for ``episodes.csv``: boundaries and contacts in strided steps and raw frames."""
        f = self.frame_index
        row: dict[str, Any] = {"episode_key": self.key, "scene": self.scene, "n_steps": self.five.n_steps}
        for name, b in zip(PHASES[1:], self.five.boundaries):
            row[f"{name}_step"] = int(b)
            row[f"{name}_frame"] = int(f[min(b, len(f) - 1)])
        row.update({"five_phase_path": self.five.path, "five_phase_reason": self.five.reason,
                    "release_rule": self.five.release_rule, "order_adjusted": self.five.adjusted,
                    "gripper_motion_mm": None if not math.isfinite(self.five.motion_m) else round(1000 * self.five.motion_m, 3)})
        c = self.contacts
        for name, s in (("pick", c.pick_step), ("apex", c.apex_step), ("place", c.place_step)):
            row[f"{name}_step"] = int(s)
            row[f"{name}_frame"] = int(f[s])
        row.update({"contact_path": c.path, "contact_reason": c.reason, "confidence": round(c.confidence, 6),
                    "high_confidence": c.high_confidence})
        row.update({f"confidence_{k}": round(v, 6) for k, v in c.parts.items()})
        return row


@dataclass(frozen=True)
class SampleLabels:
    """Phase labels of n samples (GT rows), all from the ground truth.

    Attributes:
        episode_idx: (n,) index into the segmentation's sorted episode keys.
        endpoint_phase: (n,) five-phase index (see ``PHASES``) of the endpoint step t + H.
        step_phase: (n, H) five-phase index of every future step t + 1 .. t + H.
        half: (n,) task-half stage: 0 = pick (endpoint before the transport apex), 1 = place.
        window: (n,) contact-window stage: 0 = pick, 1 = place (endpoint within 15 raw frames of that contact,
            the nearer one; a tie goes to pick), -1 = neither.
        high_confidence: (n,) the episode's contacts are high-confidence.
    """

    episode_idx: IntArray
    endpoint_phase: IntArray
    step_phase: IntArray
    half: IntArray
    window: IntArray
    high_confidence: BoolArray


@dataclass(frozen=True)
class BundleSegmentation:
    """Every validation episode of one bundle, segmented once."""

    protocol_id: str
    episodes: dict[str, EpisodeSegmentation]
    five_params: FivePhaseParams
    pick_place_params: PickPlaceParams

    @property
    def keys(self) -> list[str]:
        return list(self.episodes)

    def stamp(self) -> dict[str, Any]:
        """What decided the labels: recorded in every output that uses them."""
        return {
            "labels_from": "ground-truth bundle (episodes.parquet)", "protocol_id": self.protocol_id,
            "tool_version": __version__,
            "five_phase": {"version": FIVE_PHASE_VERSION, "params": self.five_params.to_dict()},
            "pick_place": {"version": PICK_PLACE_VERSION, "params": self.pick_place_params.to_dict(),
                           "contact_window_frames": CONTACT_WINDOW_FRAMES},
        }

    def sample_labels(self, episode_keys: np.ndarray, t: IntArray, horizon: int) -> SampleLabels:
        """Labels of samples given their (n,) episode keys and (n,) current steps ``t``; vectorised."""
        keys = self.keys
        code = {k: i for i, k in enumerate(keys)}
        try:
            ep = np.array([code[str(k)] for k in episode_keys.tolist()], dtype=np.int64)
        except KeyError as exc:
            raise SubmissionError(f"sample of episode {exc.args[0]} is not in the segmented bundle",
                                  fix="segment the bundle the samples come from") from None
        lengths = np.array([self.episodes[k].five.n_steps for k in keys], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        phases = np.concatenate([self.episodes[k].five.phases() for k in keys])
        frames = np.concatenate([self.episodes[k].frame_index for k in keys]).astype(np.int64)
        t = np.asarray(t, dtype=np.int64)
        steps = t[:, None] + np.arange(1, horizon + 1)[None, :]
        if np.any(steps[:, -1] >= lengths[ep]) or np.any(t < 0):
            raise SubmissionError("a sample's future runs past its episode in the bundle",
                                  fix="rebuild the ground-truth bundle with `spvtp-bench gt`")
        step_phase = phases[offsets[ep][:, None] + steps]
        end = steps[:, -1]
        end_frame = frames[offsets[ep] + end]
        c = [self.episodes[k].contacts for k in keys]
        apex = np.array([x.apex_step for x in c], dtype=np.int64)
        pick_f = np.array([self.episodes[k].frame_index[x.pick_step] for k, x in zip(keys, c)], dtype=np.int64)
        place_f = np.array([self.episodes[k].frame_index[x.place_step] for k, x in zip(keys, c)], dtype=np.int64)
        high = np.array([x.high_confidence for x in c], dtype=bool)
        d_pick = np.abs(end_frame - pick_f[ep])
        d_place = np.abs(end_frame - place_f[ep])
        window = np.where(np.minimum(d_pick, d_place) <= CONTACT_WINDOW_FRAMES, (d_place < d_pick).astype(np.int64), -1)
        return SampleLabels(
            episode_idx=ep, endpoint_phase=step_phase[:, -1].astype(np.int64), step_phase=step_phase.astype(np.int64),
            half=(end >= apex[ep]).astype(np.int64), window=window.astype(np.int64), high_confidence=high[ep],
        )

    def diagnostics(self) -> dict[str, Any]:
        """Counts by path and reason, the confidence distribution and the boundary order checks."""
        eps = list(self.episodes.values())
        n = len(eps)
        five = [e.five for e in eps]
        cont = [e.contacts for e in eps]
        n_det = sum(r.path == "detector" for r in five)
        reasons = Counter(r.reason for r in five if r.path == "fallback")
        c_reasons = Counter(r.reason for r in cont if r.path == "position")
        conf = np.array([r.confidence for r in cont], dtype=np.float64)
        mp = self.five_params.min_phase_steps

        def ordered(r: FivePhaseResult) -> bool:
            b = (0, *r.boundaries, r.n_steps)
            return all(b[i + 1] - b[i] >= mp for i in range(5))

        bad_order = [e.key for e in eps if not ordered(e.five)]
        bad_contacts = [e.key for e in eps if not e.contacts.pick_step < e.contacts.apex_step < e.contacts.place_step]
        n_high = int(sum(r.high_confidence for r in cont))
        reason_text = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items()))
        quant = {} if n == 0 else {f"p{q}": round(float(np.percentile(conf, q)), 4) for q in (0, 10, 25, 50, 75, 90, 100)}
        hist, edges = np.histogram(conf, bins=10, range=(0.0, 1.0))
        return {
            "n_episodes": n,
            "five_phase": {
                "detector": n_det, "fallback": n - n_det, "fallback_reasons": dict(sorted(reasons.items())),
                "release_rule": dict(sorted(Counter(r.release_rule for r in five if r.path == "detector").items())),
                "order_adjusted": int(sum(r.adjusted for r in five)),
                "line": f"detector {n_det} of {n}, fallback {n - n_det}" + (f" ({reason_text})" if reason_text else ""),
            },
            "pick_place": {
                "gripper": n - sum(c_reasons.values()), "position": sum(c_reasons.values()),
                "fallback_reasons": dict(sorted(c_reasons.items())),
                "high_confidence": n_high, "threshold": self.pick_place_params.high_confidence,
                "confidence_quantiles": quant,
                "confidence_histogram": {"edges": [round(float(x), 2) for x in edges], "counts": hist.tolist()},
                "line": f"high confidence {n_high} of {n} (confidence >= {self.pick_place_params.high_confidence})",
            },
            "order_checks": {
                "five_phase_ok": n - len(bad_order), "five_phase_violations": bad_order,
                "contacts_ok": n - len(bad_contacts), "contact_violations": bad_contacts,
            },
        }


def _check_bundle(gt: Any) -> None:
    version = gt.protocol.get("version")
    if not isinstance(version, int) or version < MIN_GT_VERSION:
        raise SubmissionError(f"ground-truth bundle format version {quote(version, 80)} predates phase analysis",
                              where=str(gt.directory), fix="rebuild it with `spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR`")
    for key, e in gt.episodes.items():
        m = len(e.get("frame_index", ()))
        shapes_ok = (np.shape(e.get("positions")) == (m, 3) and np.shape(e.get("gripper_m")) == (m,))
        if not shapes_ok or m < 1:
            raise SubmissionError(f"episode {key} lacks per-step positions, gripper widths or frame indices "
                                  f"({m} steps)", where=str(gt.directory),
                                  fix="rebuild the bundle with `spvtp-bench gt` (phase labels need episodes.parquet)")


_CACHE: dict[tuple[str, str, bytes], BundleSegmentation] = {}


def segment_bundle(gt: Any, five_params: FivePhaseParams = DEFAULT_FIVE_PHASE,
                   pick_place_params: PickPlaceParams = DEFAULT_PICK_PLACE) -> BundleSegmentation:
    """Both detectors on every episode of a ``GroundTruth``; computed once per bundle and parameter set."""
    token = canonical_json({"five": five_params.to_dict(), "pp": pick_place_params.to_dict(),
                            "v": [FIVE_PHASE_VERSION, PICK_PLACE_VERSION]})
    cache_key = (gt.protocol_id, str(gt.protocol.get("gt_sha256", "")), token)
    hit = _CACHE.get(cache_key)
    if hit is not None:
        return hit
    _check_bundle(gt)
    keys = sorted(gt.episodes)
    signals = [(np.asarray(gt.episodes[k]["gripper_m"], np.float64), np.asarray(gt.episodes[k]["positions"], np.float64))
               for k in keys]
    # both detectors over every episode at once (each result is the one the episode gets alone)
    fives = segment_five_phase_batch(signals, five_params)
    contacts = detect_pick_place_batch(signals, pick_place_params)
    episodes: dict[str, EpisodeSegmentation] = {}
    for key, five, cont in zip(keys, fives, contacts):
        e = gt.episodes[key]
        f = np.asarray(e["frame_index"], np.int64)
        episodes[key] = EpisodeSegmentation(key, str(e.get("scene", key.split("/")[0])), f, five.with_frames(f),
                                            cont.with_frames(f))
    seg = BundleSegmentation(gt.protocol_id, episodes, five_params, pick_place_params)
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[cache_key] = seg
    return seg
