"""The fast renderer (issue 24: culling by tile cones, per-camera rays, in-place trigonometry) keeps every byte that
generator version 4 computed before it.

``PINNED`` holds the sha256 of everything the generator computes for an episode (the raw frames before encoding, the
three recorded arrays, the annotation and truth JSON), taken with the generator before the speed-up (commit
0d3921fad9c1). They leave out the video encoder and the zarr compressor, whose bytes depend on their builds; the
encoded files themselves are compared byte for byte with the old generator by ``benchmarks/bench_synth.py``.
Change a pin only together with a ``GENERATOR_VERSION`` bump (a deliberate change of the synthetic data, noted in
CHANGELOG.md), printing ``_digest`` of the new output.
"""

from __future__ import annotations

import hashlib
from types import ModuleType

import numpy as np
import pytest

from spvtp_bench.io import dumps_pretty
from spvtp_bench.synth import fmath
from spvtp_bench.synth import generator as gen
from spvtp_bench.synth.render import Primitive, RayTiles, Renderer, _frac
from spvtp_bench.synth.trajectory import rotation_ypr

#: case -> (scale, episode indices into ``plan_episodes(scale, 0)`` or None for all, sha256 of ``_digest``)
PINNED = {
    "tiny-all": ("tiny", None, "0dea81b4ff4b0b0ba108b1c38e40779b7d80f184abde812f5612c311c12fd201"),
    # one episode per scene, 256x144
    "small-3-episodes": ("small", (5, 130, 260), "1370b720d9f75d354862a6f6335b42d9cc4aee4564873ce928448e40c5f70919"),
}


def _digest(generator: ModuleType, scale: str, indices: tuple[int, ...] | None) -> str:
    """sha256 over the episodes' keys, raw (F, H, W, 3) frames, little-endian arrays and pretty JSON, in order.

    ``generator`` is a ``synth.generator`` module (this one, or an older one loaded for comparison).
    """
    sc = generator.resolve_scale(scale)
    renderer = generator.Renderer(sc.width, sc.height)
    plans = generator.plan_episodes(scale, 0)
    h = hashlib.sha256()
    for plan in plans if indices is None else [plans[i] for i in indices]:
        ep = generator.render_episode(plan, 0, sc, renderer)
        h.update(plan.key.encode())
        h.update(np.ascontiguousarray(ep["frames"], dtype=np.uint8).tobytes())
        for name in ("valid_indices", "pose_interp", "gripper_widths"):
            a = np.asarray(ep[name])
            h.update(a.astype(a.dtype.newbyteorder("<")).tobytes())
        h.update(dumps_pretty({"annotation": ep["annotation"], "truth": ep["truth"]}).encode())
    return h.hexdigest()


@pytest.mark.parametrize("case", sorted(PINNED))
def test_generator_output_is_pinned(case: str) -> None:
    scale, indices, want = PINNED[case]
    assert _digest(gen, scale, indices) == want, f"{case}: the generator's output changed (see the module docstring)"


def _random_scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, list[Primitive], float]:
    """A camera anywhere around the table (among the objects, under their tops, looking up or back) and 30 discs
    and rectangles, some above the camera, some around or behind it."""
    c = np.array([rng.uniform(-0.5, 0.5), rng.uniform(0.01, 0.45), rng.uniform(-0.5, 0.6)])
    R = rotation_ypr(np.array(rng.uniform(-np.pi, np.pi)), np.array(rng.uniform(-0.6, 2.2)),
                     np.array(rng.uniform(-0.5, 0.5)))
    prims = []
    for _ in range(30):
        cx, cz = c[0] + rng.normal(0, 0.2), c[2] + rng.normal(0, 0.2)
        h = float(rng.uniform(0.0, 0.2))
        color = tuple(int(v) for v in rng.integers(0, 256, 3))
        if rng.random() < 0.5:
            prims.append(Primitive("disc", cx, cz, h, color, radius_m=float(rng.uniform(0.005, 0.15))))  # type: ignore[arg-type]
        else:
            prims.append(Primitive("rect", cx, cz, h, color, half_len_m=float(rng.uniform(0.005, 0.15)),  # type: ignore[arg-type]
                                   half_wid_m=float(rng.uniform(0.003, 0.05)), yaw_rad=float(rng.uniform(-4, 4))))
    return R, c, prims, float(rng.uniform(0.0, 0.09))


def test_culling_drops_no_pixel_a_primitive_hits(monkeypatch: pytest.MonkeyPatch) -> None:
    """Frames with the tile-cone culling equal frames without it (the original boxes: the outline's projection,
    the whole image for a primitive reaching behind the camera), on random cameras and primitives."""
    rng = np.random.default_rng(24)
    scenes = [_random_scene(rng) for _ in range(60)]
    culled = Renderer(128, 72)
    fast = [culled.render(*s) for s in scenes]
    shrunk = sum(box is not None and (box[1] - box[0]) * (box[3] - box[2]) < 128 * 72
                 for R, c, prims, _ in scenes for box in culled._pixel_bboxes(prims, R, c))

    def every_tile(self: RayTiles, centers_c: np.ndarray, radii_m: np.ndarray, width: int, height: int
                   ) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(len(centers_c), bool), np.tile([0, width, 0, height], (len(centers_c), 1))

    monkeypatch.setattr(RayTiles, "pixel_boxes", every_tile)
    plain = Renderer(128, 72)
    for i, (s, img) in enumerate(zip(scenes, fast)):
        np.testing.assert_array_equal(img, plain.render(*s), err_msg=f"scene {i}")
    painted = sum(len(np.unique(img.reshape(-1, 3), axis=0)) > 40 for img in fast)
    assert shrunk > 300 and painted > 20  # the culling did cut boxes, and the scenes show primitives


def test_fast_paths_give_the_same_bits() -> None:
    """``sin`` and ``cos`` alone equal ``sin_cos`` (signed zeros too); ``_frac`` equals numpy's ``% 1.0``."""
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-1e5, 1e5, 20000), rng.normal(size=20000) * 10.0 ** rng.integers(-300, 3, 20000),
                        [0.0, -0.0, 5e-324, -5e-324], np.arange(-40, 40) * np.pi / 4])
    s, c = fmath.sin_cos(x)
    assert fmath.sin(x).tobytes() == s.tobytes() and fmath.cos(x).tobytes() == c.tobytes()
    a = np.concatenate([rng.uniform(-30, 30, 100000), np.arange(-20.0, 20.0), -np.arange(-20.0, 20.0), [0.0, -0.0],
                        rng.normal(size=1000) * 10.0 ** rng.integers(-320, 16, 1000),
                        np.nextafter(np.arange(-20.0, 20.0), np.inf), np.nextafter(np.arange(-20.0, 20.0), -np.inf)])
    assert _frac(a).tobytes() == (a % 1.0).tobytes()
