"""Episodes of an EgoSPT data root: discovery, loading, and the loader's skip rules.

``scan_data_root`` runs every structural quality check of the paper's Appendix A on every episode and
returns the usable episodes plus one ``Problem`` per defect. The loader skips unusable episodes, logs each
reason and the count, and never drops one silently.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..geometry import is_rigid_transform, orthonormality_error
from ..types import Float64Array, IntArray
from ..values import quote
from .config import SampleConfig
from .layout import (
    ANNOTATIONS_FILE,
    ARRAY_NAMES,
    VIDEO_FILE,
    Annotation,
    EpisodeKey,
    box_problem,
    discover_episode_dirs,
    read_annotations,
)
from .video import VideoInfo, probe_video

log = logging.getLogger("spvtp_bench.data")

ROTATION_TOL = 1e-3


@dataclass(frozen=True)
class Problem:
    """One quality-check finding: which episode, a stable code, what is wrong, and the fix."""

    key: str
    code: str
    what: str
    fix: str

    def line(self) -> str:
        return f"{self.key}: [{self.code}] {self.what} (fix: {self.fix})"

    def to_dict(self) -> dict[str, str]:
        return {"episode": self.key, "code": self.code, "what": self.what, "fix": self.fix}


@dataclass(frozen=True)
class Episode:
    """One processed episode with its trajectory arrays and prompts.

    Attributes:
        key: episode key.
        directory: the episode folder.
        annotation: first-frame prompts.
        valid_indices: (N,) int64 raw video frame index of each pose.
        poses: (N, 4, 4) float64 world-frame EE poses, meters, world Y up.
        gripper_widths_m: (N,) float64 gripper widths, meters.
        video: stream metadata of camera_1.mp4.
        stride: stride used for the strided views below.
    """

    key: EpisodeKey
    directory: Path
    annotation: Annotation
    valid_indices: IntArray
    poses: Float64Array
    gripper_widths_m: Float64Array
    video: VideoInfo
    stride: int = 3

    @property
    def video_path(self) -> Path:
        return self.directory / VIDEO_FILE

    @cached_property
    def strided_rows(self) -> IntArray:
        """(M,) row indices into the arrays: strided step j is row ``stride * j``."""
        return np.arange(0, len(self.valid_indices), self.stride, dtype=np.int64)

    @property
    def n_strided(self) -> int:
        """M, the number of strided steps."""
        return int(len(self.strided_rows))

    @cached_property
    def strided_frames(self) -> IntArray:
        """(M,) raw video frame index of each strided step, ``valid_indices[stride * j]``."""
        return self.valid_indices[self.strided_rows]

    @cached_property
    def strided_poses(self) -> Float64Array:
        """(M, 4, 4) poses at the strided steps."""
        return self.poses[self.strided_rows]

    @cached_property
    def strided_gripper_m(self) -> Float64Array:
        """(M,) gripper widths at the strided steps, meters."""
        return self.gripper_widths_m[self.strided_rows]

    @property
    def first_frame_index(self) -> int:
        """Raw frame index of the first frame: valid frame 0."""
        return int(self.valid_indices[0])


def _read_array(path: Path) -> np.ndarray:
    import zarr

    return np.asarray(zarr.open_array(str(path), mode="r")[...])


@dataclass
class EpisodeIndex:
    """The usable episodes of a data root and everything that was skipped, with reasons."""

    root: Path
    config: SampleConfig
    episodes: list[Episode]
    problems: list[Problem] = field(default_factory=list)
    n_found: int = 0

    def by_key(self) -> dict[str, Episode]:
        return {str(e.key): e for e in self.episodes}

    @property
    def skipped_keys(self) -> list[str]:
        usable = {str(e.key) for e in self.episodes}
        return sorted({p.key for p in self.problems if p.key not in usable and p.key != ANNOTATIONS_FILE})


def _check_arrays(key: str, vi: np.ndarray, poses: np.ndarray, grip: np.ndarray, cfg: SampleConfig) -> list[Problem]:
    out: list[Problem] = []
    fix_regen = "re-run trajectory processing for this episode"
    if vi.ndim != 1 or poses.ndim != 3 or poses.shape[1:] != (4, 4) or grip.ndim != 1:
        out.append(Problem(key, "array_shape",
                           f"arrays have shapes valid_indices{vi.shape}, pose_interp{poses.shape}, "
                           f"gripper_widths{grip.shape}; expected (N,), (N, 4, 4), (N,)", fix_regen))
        return out
    if not (len(vi) == len(poses) == len(grip)):
        out.append(Problem(key, "length_mismatch",
                           f"arrays differ in length: valid_indices {len(vi)}, pose_interp {len(poses)}, "
                           f"gripper_widths {len(grip)}", "re-interpolate pose and gripper onto valid_indices"))
        return out
    if not np.issubdtype(vi.dtype, np.integer):
        out.append(Problem(key, "valid_indices_dtype", f"valid_indices has dtype {vi.dtype}, expected integer",
                           "store valid_indices as int64"))
    elif len(vi) and (vi.min() < 0 or np.any(np.diff(vi) <= 0)):
        out.append(Problem(key, "valid_indices_order", "valid_indices must be non-negative and strictly increasing",
                           fix_regen))
    if not np.all(np.isfinite(poses)) or not np.all(np.isfinite(grip)):
        out.append(Problem(key, "non_finite", "pose_interp or gripper_widths contains NaN or Inf", fix_regen))
        return out
    rigid = is_rigid_transform(poses, rotation_tol=ROTATION_TOL)
    if not rigid.all():
        row = int(np.flatnonzero(~rigid)[0])
        ortho = float(orthonormality_error(poses[row, :3, :3]))
        out.append(Problem(key, "pose_not_rigid",
                           f"pose_interp is not a rigid transform at row {row} (orthonormality error {ortho:.2g}, "
                           f"det(R) {np.linalg.det(poses[row, :3, :3]):.3g}, bottom row {poses[row, 3].tolist()})",
                           fix_regen))
    if len(grip) and grip.min() < 0:
        out.append(Problem(key, "gripper_negative", f"gripper width {grip.min():.4f} m is negative",
                           "recalibrate the gripper width"))
    m = len(range(0, len(vi), cfg.stride))
    if m < cfg.min_strided_steps:
        out.append(Problem(key, "too_short",
                           f"{m} strided steps (stride {cfg.stride}) but at least K+H+1 = "
                           f"{cfg.min_strided_steps} are needed", "drop the episode or lower --horizon/--history"))
    return out


def load_episode(root: str | Path, key: EpisodeKey, annotation: Annotation, cfg: SampleConfig) -> Episode:
    """Load one episode, raising ``DataError`` on its first problem (see ``inspect_episode``)."""
    episode, problems = inspect_episode(root, key, annotation, cfg)
    if episode is None:
        p = problems[0]
        raise DataError(p.what, where=p.key, fix=p.fix)
    return episode


def inspect_episode(
    root: str | Path, key: EpisodeKey, annotation: Annotation | None, cfg: SampleConfig,
    annotation_problems: Sequence[tuple[str, str, str]] = (),
) -> tuple[Episode | None, list[Problem]]:
    """Run the per-episode checks; return the episode (None if unusable) and every problem found.

    ``annotation_problems`` are the ``(code, what, fix)`` of the rules the episode's annotation entries break
    (``AnnotationSet.rejected``): they are reported instead of ``prompt_missing``.
    """
    k = str(key)
    d = key.directory(root)
    problems: list[Problem] = [Problem(k, code, what, fix) for code, what, fix in annotation_problems]
    if not d.is_dir():
        return None, problems + [Problem(k, "episode_missing", f"annotation has no episode folder {key.rel_dir}",
                                         "remove the annotation or restore the episode folder")]
    video_path = d / VIDEO_FILE
    info: VideoInfo | None = None
    if not video_path.is_file():
        problems.append(Problem(k, "video_missing", f"{VIDEO_FILE} is missing in {key.rel_dir}",
                                "copy the RGB video into the processed episode folder"))
    else:
        try:
            info = probe_video(video_path)
        except DataError as exc:
            problems.append(Problem(k, "video_unreadable", exc.what, exc.fix or "re-copy the video"))
    arrays: dict[str, np.ndarray] = {}
    for name in ARRAY_NAMES:
        p = d / name
        if not p.exists():
            problems.append(Problem(k, "array_missing", f"zarr array {name} is missing in {key.rel_dir}",
                                    "re-run trajectory processing to write valid_indices, pose_interp, gripper_widths"))
            continue
        try:
            arrays[name] = _read_array(p)
        except Exception as exc:  # zarr raises several types for damaged stores
            problems.append(Problem(k, "array_unreadable", f"zarr array {name} cannot be read ({type(exc).__name__})",
                                    "re-run trajectory processing for this episode"))
    if annotation is None and not annotation_problems:
        problems.append(Problem(k, "prompt_missing", f"no entry in {ANNOTATIONS_FILE}",
                                "annotate the first-frame object and target boxes"))
    return episode_from_parts(key, d, annotation, info, arrays, cfg, problems)


def episode_from_parts(
    key: EpisodeKey, directory: Path, annotation: Annotation | None, info: VideoInfo | None,
    arrays: dict[str, np.ndarray], cfg: SampleConfig, problems: list[Problem] | None = None,
) -> tuple[Episode | None, list[Problem]]:
    """The content checks of one episode read from anywhere (arrays, annotation, stream facts), then the episode.

    ``inspect_episode`` calls it after reading a folder; the synthetic generator calls it on its own arrays
    (``spvtp-bench gt --synthetic``), so both meet the same rules. ``problems`` found earlier are kept.
    """
    k = str(key)
    problems = list(problems or [])
    if len(arrays) == len(ARRAY_NAMES):
        vi = arrays["valid_indices"]
        problems += _check_arrays(k, vi, arrays["pose_interp"], arrays["gripper_widths"], cfg)
        if info is not None and info.n_frames and vi.ndim == 1 and len(vi) and int(vi.max()) >= info.n_frames:
            problems.append(Problem(k, "valid_indices_range",
                                    f"valid_indices reaches frame {int(vi.max())} but the video has {info.n_frames} frames",
                                    "re-synchronise the tracking stream with the video"))
    if annotation is not None and info is not None:
        if (annotation.image_width, annotation.image_height) != (info.width, info.height):
            problems.append(Problem(k, "image_size_mismatch",
                                    f"annotation image_size {annotation.image_width}x{annotation.image_height} "
                                    f"differs from the video stream {info.width}x{info.height}",
                                    "fix image_size in the annotation (boxes are in source pixels)"))
        for role, box in (("object", annotation.object_box_px), ("target", annotation.target_box_px)):
            why = box_problem(box, info.width, info.height)
            if why:
                problems.append(Problem(k, "box_invalid", f"{role} {why}",
                                        "redraw the box on frame 0 with the annotation modification tool"))
    if problems or annotation is None or info is None or len(arrays) != len(ARRAY_NAMES):
        return None, problems
    ep = Episode(
        key=key,
        directory=directory,
        annotation=annotation,
        valid_indices=arrays["valid_indices"].astype(np.int64),
        poses=arrays["pose_interp"].astype(np.float64),
        gripper_widths_m=arrays["gripper_widths"].astype(np.float64),
        video=info,
        stride=cfg.stride,
    )
    return ep, []


def scan_data_root(root: str | Path, cfg: SampleConfig | None = None, keys: list[str] | None = None) -> EpisodeIndex:
    """Find, check and load every episode of a data root (or only ``keys``).

    Unusable episodes are skipped with a logged reason and counted; annotation-file problems and
    episode folders without annotations are reported as well.
    """
    cfg = cfg or SampleConfig()
    root = Path(root)
    if not root.is_dir():
        raise DataError("data root does not exist or is not a folder", where=str(root),
                        fix="pass the folder that holds annotations_merged.json")
    ann = read_annotations(root)
    problems = [Problem(ANNOTATIONS_FILE, "annotation_invalid", f"entry {quote(raw)}: {what}", fix)
                for raw, what, fix in ann.problems]
    dirs = set(discover_episode_dirs(root))
    wanted: set[EpisodeKey] | None = None
    if keys is not None:
        wanted = {EpisodeKey.parse(k) for k in keys}
    all_keys = sorted(set(ann.entries) | set(ann.rejected) | dirs)
    if wanted is not None:
        missing = sorted(wanted - set(all_keys))
        for key in missing:
            problems.append(Problem(str(key), "episode_missing", "episode named by the manifest is not in the data root",
                                    "use the data root the manifest was made from"))
        all_keys = sorted(wanted & set(all_keys))
    episodes: list[Episode] = []
    for key in all_keys:
        ep, probs = inspect_episode(root, key, ann.entries.get(key), cfg, ann.rejected.get(key, ()))
        problems += probs
        if ep is not None:
            episodes.append(ep)
    index = EpisodeIndex(root=root, config=cfg, episodes=episodes, problems=problems, n_found=len(all_keys))
    skipped = index.skipped_keys
    if skipped:
        for p in problems:
            if p.key in skipped:
                log.warning("skipping %s", p.line())
        log.warning("skipped %d of %d episodes under %s", len(skipped), len(all_keys), root)
    return index
