"""Procedural scenes: five near-identical forks, nine receptacles (three identical plates, bowls, cups) and
clutter, laid out as in EgoSPT's three scenes.

- ``scene1``: structured layout (forks in a row, receptacles in a 3x3 grid), small jitter per episode;
- ``scene2``: one cluttered layout shared by all episodes, with distractors, moderate jitter;
- ``scene3``: 22 randomly cluttered subscenes, each its own layout.

Identical-looking receptacles make the target ambiguous without the prompt: a model that ignores the
prompt cannot know which of the three plates is meant.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..io import stable_int
from . import fmath as fm
from .render import Primitive

FORKS = [f"fork{i}" for i in range(1, 6)]
RECEPTACLES = [f"{kind}{j}" for kind in ("plate", "bowl", "cup") for j in range(1, 4)]
TASKS = [f"put_{f}_to_{r}" for f in FORKS for r in RECEPTACLES]
SCENES = ("scene1", "scene2", "scene3")
N_SUBSCENES = 22

#: (radius m, top height m) per receptacle kind
RECEPTACLE_DIMS = {"plate": (0.085, 0.015), "bowl": (0.065, 0.05), "cup": (0.04, 0.09)}
FORK_HALF_LEN_M = 0.085
FORK_HALF_WID_M = 0.011
FORK_HEIGHT_M = 0.012


def parse_task(task: str) -> tuple[str, str]:
    """``put_fork2_to_bowl3`` -> (``fork2``, ``bowl3``)."""
    body = task.removeprefix("put_")
    obj, _, tgt = body.partition("_to_")
    return obj, tgt


@dataclass(frozen=True)
class Placed:
    """An object on the table: id, centre (x, z) in meters, yaw."""

    name: str
    x: float
    z: float
    yaw: float = 0.0

    @property
    def kind(self) -> str:
        return self.name.rstrip("0123456789")


@dataclass
class Layout:
    """Positions of every fork, receptacle and clutter item."""

    objects: dict[str, Placed]
    clutter: list[tuple[Placed, float, float, float, tuple[int, int, int]]] = field(default_factory=list)
    # clutter entries: (placement, half_len, half_wid, height, color)


def fork_primitives(p: Placed, height_m: float = FORK_HEIGHT_M, index: int = 0) -> list[Primitive]:
    """A fork: handle plus a slightly darker head; near-identical across forks (tiny tint by index)."""
    tint = (index - 2) * 3
    s, c = (float(v) for v in fm.sin_cos(p.yaw))
    head_off = FORK_HALF_LEN_M * 0.7
    return [
        Primitive("rect", p.x, p.z, height_m, (192 + tint, 192 + tint, 200 + tint),
                  half_len_m=FORK_HALF_LEN_M, half_wid_m=FORK_HALF_WID_M * 0.55, yaw_rad=p.yaw),
        Primitive("rect", p.x + c * head_off, p.z + s * head_off, height_m + 0.0005, (170 + tint, 170 + tint, 182),
                  half_len_m=FORK_HALF_LEN_M * 0.3, half_wid_m=FORK_HALF_WID_M, yaw_rad=p.yaw),
    ]


def receptacle_primitives(p: Placed, fill_height_m: float | None = None) -> list[Primitive]:
    """A plate, bowl or cup as stacked discs (sides darker, interior darker)."""
    r, h = RECEPTACLE_DIMS[p.kind]
    if p.kind == "plate":
        return [
            Primitive("disc", p.x, p.z, h, (236, 236, 230), radius_m=r),
            Primitive("disc", p.x, p.z, h + 0.0005, (222, 222, 215), radius_m=r * 0.7),
        ]
    base = (196, 112, 58) if p.kind == "bowl" else (64, 104, 200)
    dark = tuple(int(v * 0.62) for v in base)
    mid = tuple(int(v * 0.8) for v in base)
    return [
        Primitive("disc", p.x, p.z, h * 0.33, dark, radius_m=r * 0.9),  # type: ignore[arg-type]
        Primitive("disc", p.x, p.z, h * 0.66, mid, radius_m=r * 0.95),  # type: ignore[arg-type]
        Primitive("disc", p.x, p.z, h, base, radius_m=r),
        Primitive("disc", p.x, p.z, h + 0.0005, dark, radius_m=r * 0.8),  # type: ignore[arg-type]
    ]


def clutter_primitives(p: Placed, hl: float, hw: float, h: float, color: tuple[int, int, int]) -> list[Primitive]:
    side = tuple(int(v * 0.7) for v in color)
    return [
        Primitive("rect", p.x, p.z, h * 0.5, side, half_len_m=hl * 0.98, half_wid_m=hw * 0.98, yaw_rad=p.yaw),  # type: ignore[arg-type]
        Primitive("rect", p.x, p.z, h, color, half_len_m=hl, half_wid_m=hw, yaw_rad=p.yaw),
    ]


def _structured(rng: np.random.Generator, jitter_m: float) -> Layout:
    objs: dict[str, Placed] = {}
    for i, f in enumerate(FORKS):
        objs[f] = Placed(f, -0.24 + 0.12 * i + rng.normal(0, jitter_m), 0.02 + rng.normal(0, jitter_m),
                         np.pi / 2 + rng.normal(0, 0.05))
    xs = (-0.22, 0.0, 0.22)
    for row, kind in enumerate(("plate", "bowl", "cup")):
        for j in range(3):
            name = f"{kind}{j + 1}"
            objs[name] = Placed(name, xs[j] + rng.normal(0, jitter_m), 0.2 + 0.14 * row + rng.normal(0, jitter_m))
    return Layout(objs)


def _random_layout(rng: np.random.Generator, n_clutter: int) -> Layout:
    objs: dict[str, Placed] = {}
    taken: list[tuple[float, float, float]] = []

    def place(radius: float, zlo: float, zhi: float) -> tuple[float, float]:
        for _ in range(400):
            x, z = rng.uniform(-0.36, 0.36), rng.uniform(zlo, zhi)
            if all((x - a) * (x - a) + (z - b) * (z - b) > (radius + r + 0.015) * (radius + r + 0.015) for a, b, r in taken):
                taken.append((x, z, radius))
                return x, z
        taken.append((x, z, radius))
        return x, z

    for name in RECEPTACLES:
        r, _ = RECEPTACLE_DIMS[name.rstrip("0123456789")]
        x, z = place(r, 0.14, 0.5)
        objs[name] = Placed(name, x, z)
    for name in FORKS:
        x, z = place(0.05, -0.08, 0.22)
        objs[name] = Placed(name, x, z, rng.uniform(0.9, 2.2))
    clutter = []
    for _ in range(n_clutter):
        hl, hw = rng.uniform(0.02, 0.05), rng.uniform(0.015, 0.04)
        x, z = place(max(hl, hw), -0.05, 0.55)
        color = tuple(int(v) for v in rng.integers(40, 230, size=3))
        clutter.append((Placed("clutter", x, z, rng.uniform(0, np.pi)), hl, hw, rng.uniform(0.02, 0.11), color))
    return Layout(objs, clutter)  # type: ignore[arg-type]


def jittered(layout: Layout, rng: np.random.Generator, jitter_m: float) -> Layout:
    """The same layout with every object moved by N(0, jitter) per axis (a re-set table)."""
    objs = {
        k: Placed(p.name, p.x + rng.normal(0, jitter_m), p.z + rng.normal(0, jitter_m), p.yaw + rng.normal(0, 0.05))
        for k, p in layout.objects.items()
    }
    return Layout(objs, list(layout.clutter))


def scene_layout(scene: str, subscene: int, dataset_seed: int, episode_rng: np.random.Generator) -> Layout:
    """The layout of one episode."""
    if scene == "scene1":
        return _structured(episode_rng, 0.008)
    base_rng = np.random.default_rng(np.random.SeedSequence([dataset_seed, stable_int("layout", scene, subscene) % 2**63]))
    if scene == "scene2":
        return jittered(_random_layout(base_rng, 9), episode_rng, 0.012)
    return jittered(_random_layout(base_rng, int(base_rng.integers(6, 13))), episode_rng, 0.008)
