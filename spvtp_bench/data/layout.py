"""The EgoSPT processed layout: paths, episode keys, and annotations_merged.json.

See ``protocols/egospt-format.md`` for the written format.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path, PurePosixPath
from typing import Any

from ..errors import DataError
from ..io import JSONShapeError, loads_json
from ..values import QUOTE_LIMIT, quote

ANNOTATIONS_FILE = "annotations_merged.json"
PROCESSED_DIR = "recording_output_processed"
VIDEO_FILE = "camera_1.mp4"
ARRAY_NAMES = ("valid_indices", "pose_interp", "gripper_widths")


@dataclass(frozen=True, order=True)
class EpisodeKey:
    """``<scene>/<task>/<episode>``, the name of one recording."""

    scene: str
    task: str
    episode: str

    def __str__(self) -> str:
        return f"{self.scene}/{self.task}/{self.episode}"

    @property
    def rel_dir(self) -> str:
        """Episode folder relative to the data root."""
        return f"{self.scene}/{self.task}/{PROCESSED_DIR}/{self.episode}"

    @property
    def rel_video(self) -> str:
        return f"{self.rel_dir}/{VIDEO_FILE}"

    def directory(self, root: str | Path) -> Path:
        return Path(root) / self.scene / self.task / PROCESSED_DIR / self.episode

    @classmethod
    def parse(cls, key: str) -> EpisodeKey:
        """Parse a normalised key ``scene/task/episode``."""
        parts = key.split("/")
        if len(parts) != 3 or not all(parts):
            raise DataError(
                f"episode key {quote(key, 80)} is not '<scene>/<task>/<episode>'",
                fix="use keys like 'scene1/put_fork1_to_plate1/episode_000'",
            )
        return cls(*parts)


def normalise_episode_key(raw: str) -> EpisodeKey:
    """Map an annotation key to its episode key.

    Accepts ``scene/task/episode``, the relative episode folder or video path
    (``scene/task/recording_output_processed/episode[/camera_1.mp4]``), with backslashes, a leading
    ``./`` or any leading folders (for example ``umi_day/output_data/...``).
    """
    text = raw.strip().replace("\\", "/")
    parts = [p for p in PurePosixPath(text).parts if p not in ("", ".", "/")]
    if parts and parts[-1].lower().endswith(".mp4"):
        parts = parts[:-1]
    if PROCESSED_DIR in parts:
        i = len(parts) - 1 - parts[::-1].index(PROCESSED_DIR)
        if i >= 2 and i + 1 < len(parts):
            return EpisodeKey(parts[i - 2], parts[i - 1], parts[i + 1])
        raise DataError(
            f"annotation key {quote(raw, 80)} has '{PROCESSED_DIR}' but not '<scene>/<task>/{PROCESSED_DIR}/<episode>'",
            where=ANNOTATIONS_FILE,
            fix="key entries by '<scene>/<task>/<episode>'",
        )
    if len(parts) >= 3:
        return EpisodeKey(parts[-3], parts[-2], parts[-1])
    raise DataError(
        f"annotation key {quote(raw, 80)} does not name '<scene>/<task>/<episode>'",
        where=ANNOTATIONS_FILE,
        fix="key entries by '<scene>/<task>/<episode>' or by the relative camera_1.mp4 path",
    )


@cache
def load_schema(name: str) -> dict[str, Any]:
    """Load a packaged JSON Schema by file name (``spvtp_bench/schemas/<name>``)."""
    text = resources.files("spvtp_bench").joinpath("schemas", name).read_text(encoding="utf-8")
    return json.loads(text)


@dataclass(frozen=True)
class Annotation:
    """First-frame prompts of one episode, in source pixel coordinates ``[x1, y1, x2, y2]``."""

    key: EpisodeKey
    raw_key: str
    object_box_px: tuple[float, float, float, float]
    target_box_px: tuple[float, float, float, float]
    image_width: int
    image_height: int

    def normalised(self) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float]]:
        """Object and target boxes divided by the source image width/height, in [0, 1] if valid."""
        w, h = float(self.image_width), float(self.image_height)

        def norm(b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
            return (b[0] / w, b[1] / h, b[2] / w, b[3] / h)

        return norm(self.object_box_px), norm(self.target_box_px)


def box_problem(box: tuple[float, ...] | list[float], width: int, height: int) -> str | None:
    """Why a pixel box is invalid inside a ``width`` x ``height`` image, or None."""
    x1, y1, x2, y2 = (float(v) for v in box)
    if not all(v == v and abs(v) != float("inf") for v in (x1, y1, x2, y2)):
        return f"box {list(box)} has a non-finite coordinate"
    if not (x2 > x1 and y2 > y1):
        return f"box {list(box)} is empty or inverted (need x2 > x1 and y2 > y1)"
    if x1 < 0 or y1 < 0 or x2 > width or y2 > height:
        return f"box {list(box)} lies outside the {width}x{height} image"
    return None


@dataclass
class AnnotationSet:
    """All annotations of a data root, keyed by normalised episode key.

    Attributes:
        entries: the usable annotation of each episode.
        problems: ``(raw key, what, fix)`` of entries whose key names no episode (they belong to no episode).
        rejected: episode -> ``(code, what, fix)`` of each rule its entries break (schema, ``boxes`` order,
            a ``video`` field naming another episode, conflicting duplicates); such an episode has no entry
            in ``entries`` and is unusable everywhere (``check``, ``split``, ``stats``, ``gt``, the dataset).
    """

    entries: dict[EpisodeKey, Annotation]
    problems: list[tuple[str, str, str]]  # (raw key, what is wrong, fix)
    rejected: dict[EpisodeKey, list[tuple[str, str, str]]] = field(default_factory=dict)


def _cut(text: str, limit: int = QUOTE_LIMIT) -> str:
    """``text`` cut to ``limit`` characters (a schema message repeats the offending value in full)."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit:,} more characters)"


def _entry_problem(raw_key: str, key: EpisodeKey, entry: Any, validator: Any) -> tuple[str, str, str] | None:
    """The first rule one entry breaks on its own, as ``(code, what, fix)``, or None."""
    errors = sorted(validator.iter_errors(entry), key=lambda e: list(e.path))
    if errors:
        err = errors[0]
        loc = "/".join(str(p) for p in err.path) or "entry"
        return ("annotation_invalid", f"entry {quote(raw_key)}: annotation {loc}: {_cut(err.message)}",
                "follow annotations.schema.json")
    obj = [float(v) for v in entry["object"]]
    tgt = [float(v) for v in entry["target"]]
    if [[float(v) for v in b] for b in entry["boxes"]] != [obj, tgt]:
        return ("annotation_invalid", f"entry {quote(raw_key)}: ordered 'boxes' list disagrees with 'object'/'target'",
                "make boxes[0] the object box and boxes[1] the target box")
    video = entry.get("video")
    if isinstance(video, str):
        try:
            named = normalise_episode_key(video)
        except DataError:
            named = None  # a bare file name or an unusual path: informational, names no episode
        if named is not None and named != key:
            return ("name_mismatch", f"annotation key names {key} but its video field names {named}",
                    "make the key and the video path name the same scene/task/episode")
    return None


def read_annotations(root: str | Path) -> AnnotationSet:
    """Read and validate ``<root>/annotations_merged.json`` against the packaged schema and the format's rules.

    Raises ``DataError`` when the file is missing or not JSON. An entry whose key names no episode goes to
    ``problems``; an entry that breaks a rule (schema, ``boxes`` order, ``video`` naming another episode)
    makes its episode unusable (``rejected``), and so do two entries for one episode that disagree (identical
    duplicates, e.g. the same entry under the episode key and the video path, count once).
    """
    import jsonschema

    path = Path(root) / ANNOTATIONS_FILE
    if not path.is_file():
        raise DataError(
            "annotations file not found",
            where=str(path),
            fix=f"put {ANNOTATIONS_FILE} at the data root (see protocols/egospt-format.md)",
        )
    try:  # a repeated key is refused (JSON would keep its last value silently), as is a deep nesting
        data = loads_json(path.read_text(encoding="utf-8"), unique_keys=True)
    except JSONShapeError as exc:
        fix = ("keep one entry per key: delete or merge the other" if exc.key is not None
               else "write the annotations as protocols/annotations.schema.json gives them")
        raise DataError(str(exc), where=str(path), fix=fix) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"not valid JSON ({exc})", where=str(path), fix="repair or regenerate the file") from None
    if not isinstance(data, dict):
        raise DataError("top level must be an object keyed by episode", where=str(path))

    schema = load_schema("annotations.schema.json")
    entry_validator = jsonschema.Draft202012Validator(
        {**schema["$defs"]["entry"], "$defs": schema["$defs"]}
    )
    found: dict[EpisodeKey, list[Annotation]] = {}
    problems: list[tuple[str, str, str]] = []
    rejected: dict[EpisodeKey, list[tuple[str, str, str]]] = {}
    for raw_key, entry in data.items():
        try:
            key = normalise_episode_key(raw_key)
        except DataError as exc:
            problems.append((raw_key, exc.what, exc.fix or ""))
            continue
        why = _entry_problem(raw_key, key, entry, entry_validator)
        if why is not None:
            rejected.setdefault(key, []).append(why)
            continue
        obj = tuple(float(v) for v in entry["object"])
        tgt = tuple(float(v) for v in entry["target"])
        found.setdefault(key, []).append(Annotation(
            key=key,
            raw_key=raw_key,
            object_box_px=obj,  # type: ignore[arg-type]
            target_box_px=tgt,  # type: ignore[arg-type]
            image_width=int(entry["image_size"]["width"]),
            image_height=int(entry["image_size"]["height"]),
        ))
    entries: dict[EpisodeKey, Annotation] = {}
    for key, anns in found.items():
        if key in rejected:  # another entry for this episode is broken: which one is right is unknown
            continue
        first = anns[0]
        differing = [a for a in anns[1:] if (a.object_box_px, a.target_box_px, a.image_width, a.image_height)
                     != (first.object_box_px, first.target_box_px, first.image_width, first.image_height)]
        if differing:
            rejected[key] = [("annotation_conflict",
                              f"{len(anns)} entries name episode {key} with different prompts "
                              f"({quote(first.raw_key)} and {quote(differing[0].raw_key)})",
                              "keep one entry per episode")]
            continue
        entries[key] = first
    return AnnotationSet(entries=entries, problems=problems, rejected=rejected)


def discover_episode_dirs(root: str | Path) -> list[EpisodeKey]:
    """Every ``<scene>/<task>/recording_output_processed/<episode>/`` folder under ``root``, sorted."""
    root = Path(root)
    keys = []
    for proc in sorted(root.glob(f"*/*/{PROCESSED_DIR}")):
        if not proc.is_dir():
            continue
        task_dir = proc.parent
        scene_dir = task_dir.parent
        for ep in sorted(p for p in proc.iterdir() if p.is_dir() and not p.name.startswith(".")):
            keys.append(EpisodeKey(scene_dir.name, task_dir.name, ep.name))
    return keys
