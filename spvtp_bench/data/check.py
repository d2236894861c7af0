"""``spvtp-bench check``: every quality check of the paper's Appendix A, as a report.

Checks: each annotation key maps to an existing processed episode; each episode has camera_1.mp4 and the
three zarr arrays; at least K+H+1 strided steps; arrays share their length and valid_indices lies inside
the video; boxes are valid inside the image and image_size matches the stream; scene/task/episode names in
the annotations match the folders after path normalisation (an annotation's ``video`` field, when
present, must name the same episode as its key; two entries for one episode must agree).
``deep=True`` also decodes every video in full. Every rule but the deep decode lives in the loader
(``scan_data_root``), so ``split``, ``stats``, ``gt`` and the dataset skip exactly the episodes this report
names.
(The gripper calibration and ArUco detections of the raw pipeline are not part of the processed layout, so
they cannot be checked here.)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import DataError
from .config import SampleConfig
from .episodes import Problem, scan_data_root
from .video import count_decodable_frames


@dataclass
class CheckReport:
    """The result of checking a data root."""

    root: str
    n_found: int
    n_usable: int
    problems: list[Problem]

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {
            "data_root": self.root,
            "ok": self.ok,
            "n_episodes_found": self.n_found,
            "n_episodes_usable": self.n_usable,
            "n_problems": len(self.problems),
            "problems": [p.to_dict() for p in self.problems],
        }


def check_data_root(root: str | Path, cfg: SampleConfig | None = None, deep: bool = False) -> CheckReport:
    """Check a data root; raises ``DataError`` only when the root or its annotations file is unusable."""
    cfg = cfg or SampleConfig()
    root = Path(root)
    index = scan_data_root(root, cfg)
    problems = list(index.problems)
    if deep:
        for ep in index.episodes:
            try:
                n = count_decodable_frames(ep.video_path)
            except DataError as exc:
                problems.append(Problem(str(ep.key), "video_corrupt", exc.what, exc.fix or "re-copy the video"))
                continue
            if int(ep.valid_indices.max()) >= n:
                problems.append(Problem(str(ep.key), "valid_indices_range",
                                        f"valid_indices reaches frame {int(ep.valid_indices.max())} but only {n} "
                                        "frames decode", "re-synchronise the tracking stream with the video"))
    problems.sort(key=lambda p: (p.key, p.code, p.what))
    bad = {p.key for p in problems}
    usable = sum(1 for e in index.episodes if str(e.key) not in bad)
    return CheckReport(str(root), index.n_found, usable, problems)
