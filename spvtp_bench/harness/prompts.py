"""Prompt variants (Appendix B "Prompt forms") and prompt interventions (Section 5, Appendix E).

Variants decide what a predictor receives: coordinate prompts (boxes, or box centres as points) and/or the
boxes rendered on the first frame. Interventions change only the prompts, before the variant is applied, so
the rendered boxes and the coordinates always agree; observation, history and ground truth stay fixed.

Rendering style (fixed by the protocol, version ``RENDERING`` = 3): rectangle outlines drawn on the
source-resolution first frame, object in red (255, 48, 48), target in green (48, 220, 48), line width
``ceil(2 max(H, W) / 224)`` pixels, so that the lines are at least 2 px wide along both axes once the frame is
resized to the paper's 224 px encoder input (3 px at the synthetic 256 x 144, 18 px at 1920 x 1080), then the
frame is resized to the model size like every other frame. The paper gives no width; this is the protocol's
choice.

The outline lies outside its box: a box covers the pixel columns ``floor(x1 W) .. ceil(x2 W) - 1`` and rows
``floor(y1 H) .. ceil(y2 H) - 1`` (at least one of each), and the outline is the ring of ``lw`` pixels around
them, its inner edge on the box edge. So no pixel inside a box changes and a small object stays visible
inside its outline. Where the ring leaves the image it is clipped at the border (a box touching the border has
no line on that side). The target is drawn first and its ring never covers a pixel of the object's box; the
object's ring is drawn over everything else, the target's interior included.

Interventions (randomness from ``stable_int(protocol_id, sample_id, condition, seed, role)``, never call order):

- ``shuffle-object`` / ``shuffle-target``: that role's box is taken from another validation episode. The
  episodes (sorted by key) are permuted by a derangement drawn from ``(protocol_id, condition, seed)`` by
  rejection sampling, so no episode keeps its own prompt;
- ``swap``: object and target exchanged;
- ``jitter-F`` (F in 0.02, 0.05, 0.10, 0.20): each box centre moves by exactly F in normalised image
  coordinates (F of the image width/height) in a uniformly random direction, size kept, then the box is
  clipped to the image;
- ``scale-F`` (F in 0.8, 0.9, 1.1, 1.2): width and height multiplied by F about the centre, then clipped;
- ``missing-object`` / ``missing-target``: that role is absent (not rendered, no coordinates).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import ConfigError
from ..io import stable_int


@dataclass(frozen=True)
class Variant:
    """What one prompt variant gives a predictor: the roles whose box is drawn on the first frame, the roles whose
    coordinates it receives, and as what (``coordinate_kind``: ``box`` xyxy, ``point`` the box centre, or ``none``).

    Also a 5-tuple ``(render_object, render_target, object_coordinates, target_coordinates, coordinate_kind)``:
    indexing and unpacking give the fields in that order.
    """

    render_object: bool
    render_target: bool
    object_coordinates: bool
    target_coordinates: bool
    coordinate_kind: Literal["box", "point", "none"]

    def __post_init__(self) -> None:
        if self.coordinate_kind not in ("box", "point", "none"):
            raise ValueError(f"Variant.coordinate_kind must be 'box', 'point' or 'none', not {self.coordinate_kind!r}")

    @property
    def renders(self) -> bool:
        """Whether any box is drawn on the first frame."""
        return self.render_object or self.render_target

    def _fields(self) -> tuple[bool, bool, bool, bool, str]:
        return (self.render_object, self.render_target, self.object_coordinates, self.target_coordinates,
                self.coordinate_kind)

    def __iter__(self) -> Iterator[bool | str]:
        return iter(self._fields())

    def __getitem__(self, index: int) -> bool | str:
        return self._fields()[index]

    def __len__(self) -> int:
        return 5


VARIANTS: dict[str, Variant] = {
    "bbox": Variant(render_object=False, render_target=False, object_coordinates=True, target_coordinates=True,
                    coordinate_kind="box"),
    "point": Variant(render_object=False, render_target=False, object_coordinates=True, target_coordinates=True,
                     coordinate_kind="point"),
    "none": Variant(render_object=False, render_target=False, object_coordinates=False, target_coordinates=False,
                    coordinate_kind="none"),
    "vision_bbox": Variant(render_object=True, render_target=True, object_coordinates=False,
                           target_coordinates=False, coordinate_kind="none"),
    "vision_bbox_and_bbox": Variant(render_object=True, render_target=True, object_coordinates=True,
                                    target_coordinates=True, coordinate_kind="box"),
    "object_only": Variant(render_object=True, render_target=False, object_coordinates=True,
                           target_coordinates=False, coordinate_kind="box"),
    "target_only": Variant(render_object=False, render_target=True, object_coordinates=False,
                           target_coordinates=True, coordinate_kind="box"),
}
JITTERS = ("0.02", "0.05", "0.10", "0.20")
SCALES = ("0.8", "0.9", "1.1", "1.2")
CONDITIONS = (
    "correct", "shuffle-object", "shuffle-target", "swap",
    *(f"jitter-{j}" for j in JITTERS), *(f"scale-{s}" for s in SCALES), "missing-object", "missing-target",
)
OBJECT_COLOR = (255, 48, 48)
TARGET_COLOR = (48, 220, 48)

Box = tuple[float, float, float, float]


def _did_you_mean(name: str, options: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(name, list(options), n=1)
    return f"did you mean {close[0]!r}? " if close else ""


def check_variant(name: str) -> str:
    if name not in VARIANTS:
        raise ConfigError(f"unknown prompt variant {name!r}", fix=f"{_did_you_mean(name, list(VARIANTS))}use one of {', '.join(VARIANTS)}")
    return name


def check_condition(name: str) -> str:
    if name not in CONDITIONS:
        raise ConfigError(f"unknown prompt condition {name!r}", fix=f"{_did_you_mean(name, CONDITIONS)}use one of {', '.join(CONDITIONS)}")
    return name


def derangement(n: int, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random permutation of range(n) with no fixed point (n >= 2), by rejection."""
    if n < 2:
        raise ConfigError("shuffling prompts needs at least two validation episodes", fix="use a larger validation split")
    while True:
        p = rng.permutation(n)
        if not np.any(p == np.arange(n)):
            return p


def clip_box(b: np.ndarray) -> Box:
    x1, y1, x2, y2 = np.clip(b, 0.0, 1.0)
    return (float(x1), float(y1), float(x2), float(y2))


@dataclass(frozen=True)
class Prompts:
    """Normalised object and target boxes after a condition; None means the role is absent."""

    object_box: Box | None
    target_box: Box | None


class PromptConditioner:
    """Applies prompt conditions to the validation episodes' boxes.

    Args:
        episode_boxes: episode key -> (object box, target box), normalised xyxy.
        protocol_id: the protocol's id (seeds the randomness).
        seed: the run seed.
    """

    def __init__(self, episode_boxes: dict[str, tuple[Box, Box]], protocol_id: str, seed: int) -> None:
        self.boxes = episode_boxes
        self.keys = sorted(episode_boxes)
        self.protocol_id = protocol_id
        self.seed = seed
        self._perm: dict[str, dict[str, str]] = {}

    def shuffle_source(self, condition: str) -> dict[str, str]:
        """Episode key -> the episode whose prompt it receives under ``condition``."""
        if condition not in self._perm:
            rng = np.random.default_rng(stable_int(self.protocol_id, condition, self.seed))
            p = derangement(len(self.keys), rng)
            self._perm[condition] = {k: self.keys[int(j)] for k, j in zip(self.keys, p)}
        return self._perm[condition]

    def _rng(self, sample_id: str, condition: str, role: str) -> np.random.Generator:
        return np.random.default_rng(stable_int(self.protocol_id, sample_id, condition, self.seed, role))

    def prompts(self, condition: str, sample_id: str, episode_key: str) -> Prompts:
        obj, tgt = self.boxes[episode_key]
        if condition == "correct":
            return Prompts(obj, tgt)
        if condition == "swap":
            return Prompts(tgt, obj)
        if condition == "shuffle-object":
            return Prompts(self.boxes[self.shuffle_source(condition)[episode_key]][0], tgt)
        if condition == "shuffle-target":
            return Prompts(obj, self.boxes[self.shuffle_source(condition)[episode_key]][1])
        if condition == "missing-object":
            return Prompts(None, tgt)
        if condition == "missing-target":
            return Prompts(obj, None)
        kind, _, amount = condition.partition("-")
        f = float(amount)
        out = []
        for role, box in (("object", obj), ("target", tgt)):
            b = np.asarray(box, dtype=np.float64)
            c = (b[:2] + b[2:]) / 2
            half = (b[2:] - b[:2]) / 2
            if kind == "jitter":
                theta = self._rng(sample_id, condition, role).uniform(0.0, 2 * np.pi)
                c = c + f * np.array([np.cos(theta), np.sin(theta)])
            elif kind == "scale":
                half = half * f
            else:  # pragma: no cover - check_condition guards
                raise ConfigError(f"unknown condition {condition!r}")
            out.append(clip_box(np.concatenate([c - half, c + half])))
        return Prompts(out[0], out[1])


#: the encoder input side the outline is sized for (the paper's DINOv2 input)
OUTLINE_INPUT_PX = 224
#: the version of the rendering rule of the module docstring (colours, outline width, the outline outside the box);
#: results of a visual variant made under another version are not comparable (SPOT's reference runs and the
#: predictions' ``spvtp.notes`` record it; CHANGELOG.md lists the versions)
RENDERING = 3


def outline_width(height: int, width: int) -> int:
    """The outline's width in pixels on an (height, width) source frame (the protocol's rendering rule): at
    least 2 px along both axes after a resize to 224 x 224."""
    return max(1, -(-2 * max(height, width) // OUTLINE_INPUT_PX))


def box_pixels(box: Box, height: int, width: int) -> tuple[int, int, int, int]:
    """The pixel rectangle ``[c1, c2) x [r1, r2)`` a normalised xyxy box covers on an (height, width) frame:
    every pixel the box overlaps, at least one column and one row, clipped to the frame."""
    c1 = min(max(int(np.floor(box[0] * width)), 0), width - 1)
    r1 = min(max(int(np.floor(box[1] * height)), 0), height - 1)
    c2 = min(max(int(np.ceil(box[2] * width)), c1 + 1), width)
    r2 = min(max(int(np.ceil(box[3] * height)), r1 + 1), height)
    return c1, r1, c2, r2


def render_boxes(frame: np.ndarray, object_box: Box | None, target_box: Box | None) -> np.ndarray:
    """Draw the boxes (normalised xyxy) as outlines outside them on a copy of an (H, W, 3) uint8 frame (the
    module docstring has the rule: no pixel inside a box changes, the target's ring spares the object's box)."""
    img = frame.copy()
    H, W = img.shape[:2]
    lw = outline_width(H, W)
    spared = box_pixels(object_box, H, W) if object_box is not None else None
    for box, color, spare in ((target_box, TARGET_COLOR, spared), (object_box, OBJECT_COLOR, None)):
        if box is None:
            continue
        c1, r1, c2, r2 = box_pixels(box, H, W)
        ring = np.zeros((H, W), bool)
        ring[max(r1 - lw, 0) : r2 + lw, max(c1 - lw, 0) : c2 + lw] = True
        ring[r1:r2, c1:c2] = False
        if spare is not None:
            ring[spare[1] : spare[3], spare[0] : spare[2]] = False
        img[ring] = np.asarray(color, dtype=np.uint8)
    return img


def coordinate_prompts(variant: str, prompts: list[Prompts]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(prompt_object, prompt_target, prompt_mask) arrays of a batch under ``variant``."""
    v = VARIANTS[variant]
    use_obj, use_tgt, kind = v.object_coordinates, v.target_coordinates, v.coordinate_kind
    B = len(prompts)
    width = {"box": 4, "point": 2, "none": 0}[kind]
    po = np.zeros((B, width), np.float32)
    pt = np.zeros((B, width), np.float32)
    mask = np.zeros((B, 2), bool)
    if kind == "none":
        return po, pt, mask
    for i, p in enumerate(prompts):
        for j, (use, box, arr) in enumerate(((use_obj, p.object_box, po), (use_tgt, p.target_box, pt))):
            if not use or box is None:
                continue
            mask[i, j] = True
            b = np.asarray(box, np.float32)
            arr[i] = b if kind == "box" else (b[:2] + b[2:]) / 2
    return po, pt, mask


def rendered_roles(variant: str, p: Prompts) -> tuple[Box | None, Box | None] | None:
    """The boxes to draw on the first frame under ``variant``, or None when nothing is rendered."""
    v = VARIANTS[variant]
    if not v.renders:
        return None
    return (p.object_box if v.render_object else None, p.target_box if v.render_target else None)
