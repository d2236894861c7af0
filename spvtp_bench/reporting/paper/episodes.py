"""How many validation episodes a phase or pick/place cell of a claim rests on (``EpisodeCounter``).

A pick/place stage records its episodes (``n_episodes`` of its block in ``pick_place/summary.json``); a phase
records them where its ``phases/summary.json`` does, else they are counted here on the ground truth's own
segmentation (``--gt``, or the bundle registered for the results' protocol, segmented with the parameters the
phase summary records), else a phase with fewer samples than the minimum is known to have fewer episodes too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .results import Results

#: how a group's size is known
RECORDED, COUNTED, SAMPLES = "recorded", "counted on the ground truth", "samples only"


class GroupCell(Protocol):
    """What the counter reads of a located cell (``claims.Located``)."""

    @property
    def results(self) -> Results: ...
    @property
    def inputs(self) -> str | None: ...  # the table's inputs: summary, phases, pick_place (None: a figure role)
    @property
    def condition(self) -> str: ...
    @property
    def metric(self) -> str: ...
    @property
    def where(self) -> Mapping[str, str]: ...
    @property
    def group(self) -> str | None: ...
    @property
    def n_samples(self) -> int | None: ...
    @property
    def n_episodes(self) -> int | None: ...


@dataclass(frozen=True)
class GroupSize:
    """The validation episodes (or, where they are unknown, the samples) of one phase or stage group."""

    group: str
    n_episodes: int | None
    n_samples: int | None
    how: str

    def too_few(self, minimum: int) -> bool:
        """Fewer than ``minimum`` episodes (known, or implied by fewer samples than that)."""
        if self.n_episodes is not None:
            return self.n_episodes < minimum
        return self.n_samples is not None and self.n_samples < minimum

    def text(self) -> str:
        if self.n_episodes is not None:
            return f"{self.group}: {self.n_episodes} episode{'s' if self.n_episodes != 1 else ''}"
        if not self.n_samples:
            return f"{self.group}: no samples"
        return f"{self.group}: {self.n_samples} samples (so at most {self.n_samples} episodes)"


@lru_cache(maxsize=8)
def _scored_samples(path: str, condition: str) -> frozenset[str]:
    """The sample ids a ``per_sample.parquet`` holds for one condition."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    t = pq.read_table(path, columns=["condition", "sample_id"])
    t = t.filter(pc.equal(t["condition"], condition))
    return frozenset(str(x) for x in t["sample_id"].to_pylist())


@dataclass
class EpisodeCounter:
    """The size of each phase or stage group a claim reads (``size``), and notes on what could not be counted.

    ``gt_dir``: the ground-truth bundle to count phase episodes on (None: the bundle registered for the results'
    protocol, where there is one)."""

    gt_dir: str | Path | None = None
    #: the results (by path) whose phase episodes could be neither read nor counted
    uncounted: dict[str, None] = field(default_factory=dict)
    _truth: dict[str, Any] = field(default_factory=dict, init=False, repr=False)

    @property
    def notes(self) -> list[str]:
        """One note naming the results whose phase claims could not be held to the minimum of episodes."""
        from ...scoring import MIN_EPISODES

        if not self.uncounted:
            return []
        return [f"no episodes per phase for {', '.join(self.uncounted)}: their phases/summary.json records none "
                "and no ground truth of their protocol was found to count them on (pass --gt GT_DIR), so a phase "
                f"claim is held to the minimum of {MIN_EPISODES} episodes only where a phase has fewer samples "
                "than that"]

    def size(self, loc: GroupCell) -> GroupSize | None:
        """The group of ``loc`` (None: not a phase or stage cell, or a phase whose episodes cannot be told)."""
        if loc.group is None:
            return None
        if loc.n_episodes is not None:
            return GroupSize(loc.group, loc.n_episodes, loc.n_samples, RECORDED)
        if loc.inputs != "phases":
            return None
        counted = self._count_phase(loc)
        if counted is not None:
            return GroupSize(loc.group, counted, loc.n_samples, COUNTED)
        from ...analysis.phase_scoring import STEP_METRICS

        self.uncounted.setdefault(loc.results.path, None)
        if loc.metric not in STEP_METRICS and loc.n_samples is not None:
            return GroupSize(loc.group, None, loc.n_samples, SAMPLES)
        return None

    def _labels(self, protocol_id: str | None) -> tuple[Any, Any, Any] | None:
        """(ground truth, segmentation, sample labels) of the protocol's bundle, or None where there is none."""
        from ...errors import SubmissionError
        from ...submission.bundle import load_gt, lookup_gt

        if protocol_id is None:
            return None
        if protocol_id not in self._truth:
            try:
                gt = load_gt(self.gt_dir if self.gt_dir is not None else lookup_gt(protocol_id))
            except SubmissionError:
                if self.gt_dir is not None:
                    raise
                gt = None
            if gt is None or gt.protocol_id != protocol_id:
                self._truth[protocol_id] = None
            else:
                from ...analysis.segmentation import segment_bundle

                seg = segment_bundle(gt)
                self._truth[protocol_id] = (gt, seg, seg.sample_labels(gt.episode_keys, np.asarray(gt.t), gt.horizon))
        found: tuple[Any, Any, Any] | None = self._truth[protocol_id]
        return found

    def _count_phase(self, loc: GroupCell) -> int | None:
        """The episodes of the samples (endpoint metrics) or steps (per-step metrics) ``loc``'s phase cell
        averages over, on the ground truth's segmentation; None where that cannot be done faithfully (no bundle,
        other segmentation parameters than the phase summary's, another sample count than it records)."""
        from ...analysis.five_phase import PHASES
        from ...analysis.phase_scoring import STEP_METRICS

        found = self._labels(loc.results.protocol_id)
        phase = loc.where.get("phase")
        if found is None or phase not in PHASES:
            return None
        gt, seg, labels = found
        recorded = (loc.results.phases or {}).get("segmentation", {}).get("five_phase")
        if recorded is not None and recorded != seg.stamp()["five_phase"]:
            return None
        keep = np.ones(len(gt.sample_ids), bool)
        if loc.results.per_sample is not None:
            scored = _scored_samples(str(loc.results.per_sample), loc.condition)
            keep = np.isin(gt.sample_ids.astype(str), list(scored))
        scope = loc.where.get("scope", "all")
        if scope != "all":
            keep &= gt.scenes.astype(str) == scope
        k = PHASES.index(phase)
        if loc.metric in STEP_METRICS:
            in_group = keep & (labels.step_phase == k).any(axis=1)
        else:
            in_group = keep & (labels.endpoint_phase == k)
            if loc.n_samples is not None and int(in_group.sum()) != int(loc.n_samples):
                return None
        return int(len(np.unique(labels.episode_idx[in_group])))
