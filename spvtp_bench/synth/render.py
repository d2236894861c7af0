"""A small ray-cast renderer for the synthetic EgoSPT scenes.

The camera rides on the end effector (as on UMI) with an equidistant fisheye lens (r = f * theta,
150 degrees across the image width). The world is a table at height 0 (world Y up) with objects made of
horizontal primitives (discs and rectangles at given heights); stacking a few levels of a primitive gives
cylinders and boxes a visible side. The two gripper fingers are drawn last, at fixed places in the camera
frame, and open with the gripper width.

What does not depend on the pose is computed once per camera (the pixel rays as three contiguous planes, the
cones of ray directions of 16x16-pixel tiles) or once per value (a primitive's yaw trigonometry and colour, a
gripper width's finger masks). Each frame then shades only what can show: the wood grain on the table's pixels,
each primitive on the tiles whose cone meets its bounding sphere. Every pixel gets the operations, in the same
order, that a plain full-frame evaluation gives it, so the bytes are those of generator version 4
(``tests/synth/test_synth_speed_identity.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
import numpy.typing as npt

from ..types import BoolArray, Float64Array, UInt8Array
from . import fmath as fm

#: (H, W) frame buffer pixels, each an RGBx uint8 quadruple (see ``_pixels``)
UInt32Array = npt.NDArray[np.uint32]


def vecmat(x: Float64Array, M: Float64Array) -> Float64Array:
    """``x @ M`` for (..., 3) vectors and a (3, 3) matrix, as explicit elementwise sums.

    BLAS may round differently with another thread count or CPU; the generator promises the same bytes for
    the same seed, so its geometry avoids it.
    """
    return x[..., 0:1] * M[0] + x[..., 1:2] * M[1] + x[..., 2:3] * M[2]


def matmul3(A: Float64Array, B: Float64Array) -> Float64Array:
    """``A @ B`` for stacks of 3x3 matrices, without BLAS (see ``vecmat``)."""
    return (A[..., :, :, None] * B[..., None, :, :]).sum(axis=-2)


TABLE_HALF_X_M = 0.65
TABLE_NEAR_Z_M = -0.7
TABLE_FAR_Z_M = 0.75


@dataclass(frozen=True)
class Primitive:
    """A horizontal shape at world height ``height_m``: a disc or a yawed rectangle."""

    kind: str  # "disc" or "rect"
    cx: float
    cz: float
    height_m: float
    color: tuple[int, int, int]
    radius_m: float = 0.0
    half_len_m: float = 0.0
    half_wid_m: float = 0.0
    yaw_rad: float = 0.0

    @cached_property
    def outline12(self) -> Float64Array:
        """(12, 3) boundary points, memoised (used for culling every frame)."""
        return self.outline(12)

    @cached_property
    def cos_sin_yaw(self) -> tuple[np.float64, np.float64]:
        """``(cos(yaw), sin(yaw))`` from ``fmath``, memoised (a static primitive is drawn every frame)."""
        s, c = fm.sin_cos(self.yaw_rad)
        return np.float64(c), np.float64(s)

    @cached_property
    def bound_radius_m(self) -> float:
        """Radius of a sphere about (cx, height, cz) that holds the shape (for culling)."""
        if self.kind == "disc":
            return float(self.radius_m)
        return float(np.sqrt(self.half_len_m * self.half_len_m + self.half_wid_m * self.half_wid_m))

    @cached_property
    def pixel(self) -> np.uint32:
        """The colour as one pixel of the renderer's frame buffer (see ``_pixels``)."""
        return np.uint32(_pixels(np.asarray(self.color, dtype=np.float64)[:, None])[0])

    def outline(self, n: int = 12) -> Float64Array:
        """(n, 3) world points on the boundary of the shape."""
        if self.kind == "disc":
            cos_a, sin_a = _unit_circle(n)
            x = self.cx + self.radius_m * cos_a
            z = self.cz + self.radius_m * sin_a
        else:
            c, s = self.cos_sin_yaw
            # n points walked around the perimeter (corners included when n is a multiple of 4)
            q = np.arange(n) * 4.0 / n
            side, frac = np.floor(q).astype(int), q - np.floor(q)
            corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])
            uv = corners[side] + frac[:, None] * (corners[side + 1] - corners[side])
            u = uv[:, 0] * self.half_len_m
            v = uv[:, 1] * self.half_wid_m
            x = self.cx + c * u - s * v
            z = self.cz + s * u + c * v
        return np.stack([x, np.full_like(x, self.height_m), z], axis=-1)


@lru_cache(maxsize=8)
def _unit_circle(n: int) -> tuple[Float64Array, Float64Array]:
    """(n,) cosines and (n,) sines of ``n`` angles evenly around the circle (read-only, shared)."""
    s, c = fm.sin_cos(np.linspace(0, 2 * np.pi, n, endpoint=False))
    s.flags.writeable = c.flags.writeable = False
    return c, s


def _pixels(rgb: Float64Array) -> UInt32Array:
    """(3, ...) colour values, channels first -> (...) pixels of the frame buffer: an (H, W, 4) uint8 RGBx image
    viewed as (H, W) uint32, so that painting a pixel is one store. Values are clipped to [0, 255], then truncated
    (the float -> uint8 cast of ``astype``)."""
    out = np.zeros(rgb.shape[1:] + (4,), dtype=np.uint8)
    for k in range(3):
        out[..., k] = np.clip(rgb[k], 0, 255)
    return out.view(np.uint32)[..., 0]


class FisheyeCamera:
    """Pixel rays and projection for an equidistant fisheye of ``fov_deg`` across the width.

    Camera frame: x right, y down, z forward (OpenCV). ``R`` maps camera to world.
    """

    def __init__(self, width: int, height: int, fov_deg: float = 150.0) -> None:
        self.width = width
        self.height = height
        self.f = (width / 2.0) / np.radians(fov_deg / 2.0)
        u = (np.arange(width) + 0.5 - width / 2.0) / self.f
        v = (np.arange(height) + 0.5 - height / 2.0) / self.f
        uu, vv = np.meshgrid(u, v)
        theta = fm.hypot(uu, vv)
        phi = fm.arctan2(vv, uu)
        st = fm.sin(theta)
        self.rays_c = np.stack([st * fm.cos(phi), st * fm.sin(phi), fm.cos(theta)], axis=-1)

    @cached_property
    def ray_planes(self) -> tuple[Float64Array, Float64Array, Float64Array]:
        """The x, y and z components of ``rays_c``, each a contiguous (H, W) array."""
        return tuple(np.ascontiguousarray(self.rays_c[..., k]) for k in range(3))  # type: ignore[return-value]

    def world_rays(self, R: Float64Array) -> tuple[Float64Array, Float64Array, Float64Array]:
        """(H, W) x, y and z of the world ray directions ``vecmat(rays_c, R.T)``, component by component."""
        rx, ry, rz = self.ray_planes
        out = []
        for j in range(3):  # vecmat's sum, (x0 * M[0, j] + x1 * M[1, j]) + x2 * M[2, j] with M = R.T
            d = rx * R[j, 0]
            d += ry * R[j, 1]
            d += rz * R[j, 2]
            out.append(d)
        return out[0], out[1], out[2]

    def project_camera(self, pts_c: Float64Array) -> Float64Array:
        """(n, 3) camera-frame points -> (n, 2) pixel coordinates (u right, v down)."""
        x, y, z = pts_c[:, 0], pts_c[:, 1], pts_c[:, 2]
        rho = fm.hypot(x, y)
        theta = fm.arctan2(rho, z)
        scale = np.where(rho > 1e-12, self.f * theta / np.maximum(rho, 1e-12), 0.0)
        return np.stack([self.width / 2.0 + x * scale, self.height / 2.0 + y * scale], axis=-1)

    def project_world(self, pts_w: Float64Array, R: Float64Array, c: Float64Array) -> Float64Array:
        """(n, 3) world points -> (n, 2) pixels for a camera at ``c`` with rotation ``R``."""
        return self.project_camera(vecmat(pts_w - c, R))


#: culling slack: a bounding sphere grows by this share and this many meters, a tile's cone by this cosine, far
#: more than the rounding of the ray-plane test (about 1e-15 m), so a pixel the test would hit is never dropped
CULL_GROW = 1e-6
CULL_GROW_M = 1e-6
CULL_COS = 1e-9


@dataclass(frozen=True)
class RayTiles:
    """The camera's pixels in square tiles, each with a cone that holds its pixel rays (camera frame).

    Attributes:
        tile_px: tile side in pixels (the last row and column may be cut short by the image edge).
        axes: (T, 3) unit cone axes, tiles in row-major order.
        cos_half: (T,) and sin_half: (T,) cosine and sine of each cone's half angle (widened by ``CULL_COS``).
        n_rows, n_cols: tiles down and across (T = n_rows * n_cols).
    """

    tile_px: int
    axes: Float64Array
    cos_half: Float64Array
    sin_half: Float64Array
    n_rows: int
    n_cols: int

    @classmethod
    def of(cls, cam: FisheyeCamera, tile_px: int = 16) -> RayTiles:
        n_rows, n_cols = -(-cam.height // tile_px), -(-cam.width // tile_px)
        axes, cos_half = [], []
        for r in range(n_rows):
            for c in range(n_cols):
                rays = cam.rays_c[r * tile_px : (r + 1) * tile_px, c * tile_px : (c + 1) * tile_px].reshape(-1, 3)
                a = rays.sum(0)
                a = a / np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
                axes.append(a)
                cos_half.append((rays[:, 0] * a[0] + rays[:, 1] * a[1] + rays[:, 2] * a[2]).min() - CULL_COS)
        cos_h = np.clip(np.array(cos_half), -1.0, 1.0)
        return cls(tile_px, np.array(axes), cos_h, np.sqrt(1.0 - cos_h * cos_h), n_rows, n_cols)

    def pixel_boxes(self, centers_c: Float64Array, radii_m: Float64Array, width: int, height: int
                    ) -> tuple[BoolArray, np.ndarray]:
        """Which spheres some tile's rays can meet, and the pixel box of those tiles.

        Args:
            centers_c: (P, 3) sphere centres in the camera frame (m).
            radii_m: (P,) sphere radii (m).

        Returns:
            (P,) True where some tile can see the sphere, and (P, 4) int boxes ``u0, u1, v0, v1`` of those tiles.
        """
        x, y, z = centers_c[:, 0], centers_c[:, 1], centers_c[:, 2]
        dist = np.sqrt(x * x + y * y + z * z)
        with np.errstate(divide="ignore", invalid="ignore"):
            sin_b = np.minimum(radii_m / dist, 1.0)  # sphere's angular radius beta, as seen from the camera
            cos_b = np.sqrt(1.0 - sin_b * sin_b)
            a = self.axes
            cos_ang = (centers_c[:, 0:1] * a[:, 0] + centers_c[:, 1:2] * a[:, 1] + centers_c[:, 2:3] * a[:, 2]) / dist[:, None]
        # angle(axis, centre) <= half + beta  <=>  cos(angle) >= cos(half + beta) (both angles in [0, pi/2])
        seen = cos_ang >= self.cos_half * cos_b[:, None] - self.sin_half * sin_b[:, None] - CULL_COS
        seen |= (dist <= radii_m)[:, None]  # the camera inside the sphere: every tile
        seen = seen.reshape(-1, self.n_rows, self.n_cols)
        rows, cols = seen.any(2), seen.any(1)
        t = self.tile_px
        boxes = np.stack([np.argmax(cols, 1) * t, np.minimum((self.n_cols - np.argmax(cols[:, ::-1], 1)) * t, width),
                          np.argmax(rows, 1) * t, np.minimum((self.n_rows - np.argmax(rows[:, ::-1], 1)) * t, height)], 1)
        return rows.any(1), boxes


TABLE_FLOOR_RGB = np.array([80.0, 85.0, 95.0])
WOOD_BASE_RGB = np.array([150.0, 110.0, 70.0])[:, None]
WOOD_GRAIN_RGB = np.array([30.0, 22.0, 15.0])[:, None]


def _frac(a: Float64Array) -> Float64Array:
    """``a % 1.0`` bit for bit, several times faster: both give the exact fractional part, rounded once (the same
    rounding of the same value) where a < 0 is not an integer, and +0.0 where a is one."""
    return a - np.floor(a)


def _wood_pixels(x: Float64Array, z: Float64Array) -> UInt32Array:
    """(N,) table pixels at (N,) table points ``x``, ``z`` (m): wood grain darkened on a 10 cm grid.

    Colour (150, 110, 70) + (30, 22, 15) * grain, grain = (1 + sin(55 x + 2 sin(7 z))) / 2, times 0.88 on the grid
    lines. Written in place: ``temp + array`` on a temporary over 256 KiB takes numpy's temporary-elision path,
    measured here at about half a millisecond a call.
    """
    wave = fm.sin(z * 7.0)
    wave *= 2.0
    wave += x * 55.0
    grain = fm.sin(wave)
    grain *= 0.5
    grain += 0.5
    grid = (np.abs(_frac(x * 10.0) - 0.5) > 0.47) | (np.abs(_frac(z * 10.0) - 0.5) > 0.47)
    shade = np.where(grid, 1.0 - 0.12 * 1.0, 1.0 - 0.12 * 0.0)  # 1 - 0.12 * grid, grid 0 or 1
    wood = WOOD_GRAIN_RGB * grain  # (3, N)
    wood += WOOD_BASE_RGB
    wood *= shade
    return _pixels(wood)


def _wall_pixels(dy: Float64Array) -> UInt32Array:
    """(N,) pixels of the rays that do not go down, by their (N,) world-up component."""
    wall = np.clip(200 + 40 * dy, 0, 255)
    return _pixels(np.stack([wall, wall - 8, wall - 20]))


class Renderer:
    """Render RGB frames of a scene from an end-effector-mounted fisheye camera."""

    #: finger masks kept per gripper width (a width repeats while the gripper holds still)
    FINGER_CACHE = 256

    def __init__(self, width: int, height: int, fov_deg: float = 150.0) -> None:
        self.cam = FisheyeCamera(width, height, fov_deg)
        self.tiles = RayTiles.of(self.cam)
        self._fingers: dict[float, list[tuple[int, int, int, int, BoolArray, UInt32Array]]] = {}

    def render(
        self, R: Float64Array, c: Float64Array, primitives: list[Primitive], gripper_width_m: float
    ) -> UInt8Array:
        """One (H, W, 3) uint8 frame."""
        dx, dy, dz = self.cam.world_rays(R)
        img = np.empty((self.cam.height, self.cam.width), dtype=np.uint32)  # one RGBx pixel each (see ``_pixels``)
        depth = self._draw_table(img, c, dx, dy, dz)
        self._draw_primitives(img, depth, c, dx, dy, dz, R, primitives)
        self._draw_fingers(img, gripper_width_m)
        return np.ascontiguousarray(img.view(np.uint8).reshape(*img.shape, 4)[..., :3])

    def _draw_table(self, img: UInt32Array, c: Float64Array, dx: Float64Array, dy: Float64Array,
                    dz: Float64Array) -> Float64Array:
        """Fill ``img`` with the table, the floor around it and the wall; returns the (H, W) ray depth."""
        down = dy < -1e-9
        s_hit = -c[1] / np.where(down, dy, -1.0)
        x = s_hit * dx
        x += c[0]
        z = s_hit * dz
        z += c[2]
        on_table = (np.abs(x) < TABLE_HALF_X_M) & (z > TABLE_NEAR_Z_M) & (z < TABLE_FAR_Z_M) & down
        flat = img.reshape(-1)
        flat[...] = _pixels(TABLE_FLOOR_RGB[:, None])[0]
        up = np.flatnonzero(~down)
        if up.size:
            flat[up] = _wall_pixels(dy.reshape(-1).take(up))
        on = np.flatnonzero(on_table)
        if on.size:
            flat[on] = _wood_pixels(x.reshape(-1).take(on), z.reshape(-1).take(on))
        return np.where(down, s_hit, np.inf)

    def _draw_primitives(self, img: UInt32Array, depth: Float64Array, c: Float64Array, dx: Float64Array,
                         dy: Float64Array, dz: Float64Array, R: Float64Array, prims: list[Primitive]) -> None:
        """Ray-cast each primitive in order over its pixel box: a hit nearer than ``depth`` paints it."""
        with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to a primitive's plane
            for p, box in zip(prims, self._pixel_bboxes(prims, R, c)):
                if box is not None:
                    self._draw_primitive(img, depth, c, dx, dy, dz, p, box)

    @staticmethod
    def _draw_primitive(img: UInt32Array, depth: Float64Array, c: Float64Array, dx: Float64Array,
                        dy: Float64Array, dz: Float64Array, p: Primitive, box: tuple[int, int, int, int]) -> None:
        """Paint the pixels of ``box`` whose ray meets ``p`` in front of the camera and nearer than ``depth``."""
        u0, u1, v0, v1 = box
        t = (p.height_m - c[1]) / dy[v0:v1, u0:u1]
        px = t * dx[v0:v1, u0:u1]  # c[0] + t * dx - cx, in place
        px += c[0]
        px -= p.cx
        pz = t * dz[v0:v1, u0:u1]
        pz += c[2]
        pz -= p.cz
        if p.kind == "disc":
            px *= px
            pz *= pz
            px += pz
            inside = px <= p.radius_m * p.radius_m
        else:
            co, si = p.cos_sin_yaw
            lu = co * px  # co * px + si * pz and -si * px + co * pz
            lu += si * pz
            lv = -si * px
            lv += co * pz
            inside = np.abs(lu) <= p.half_len_m
            inside &= np.abs(lv) <= p.half_wid_m
        sub_depth = depth[v0:v1, u0:u1]
        inside &= t > 0
        inside &= t < sub_depth
        if inside.any():
            sub_depth[inside] = t[inside]
            img[v0:v1, u0:u1][inside] = p.pixel

    def _pixel_bboxes(
        self, prims: list[Primitive], R: Float64Array, c: Float64Array
    ) -> list[tuple[int, int, int, int] | None]:
        """Pixel box of each primitive (None when out of view), all projected at once.

        The box of the outline's projection (the whole image for a primitive reaching behind the camera), cut to
        the tiles whose ray cones can meet the primitive: the pixels cut away are ones no ray of it hits.
        """
        if not prims:
            return []
        cam = self.cam
        pts_c = vecmat(np.stack([p.outline12 for p in prims]) - c, R)  # (P, 12, 3)
        uv = cam.project_camera(pts_c.reshape(-1, 3)).reshape(len(prims), -1, 2)
        m = 3
        lo = np.floor(uv.min(1)) - m
        hi = np.ceil(uv.max(1)) + m
        behind = np.all(pts_c[..., 2] < -0.05, axis=1)
        near = np.any(pts_c[..., 2] < 0.02, axis=1)
        W, H = cam.width, cam.height
        box = np.stack([np.maximum(lo[:, 0], 0), np.minimum(hi[:, 0], W), np.maximum(lo[:, 1], 0),
                        np.minimum(hi[:, 1], H)], 1).astype(int)  # u0, u1, v0, v1
        box[near] = (0, W, 0, H)
        centers = vecmat(np.array([[p.cx, p.height_m, p.cz] for p in prims]) - c, R)
        radii = np.array([p.bound_radius_m for p in prims]) * (1.0 + CULL_GROW) + CULL_GROW_M
        seen, tile_box = self.tiles.pixel_boxes(centers, radii, W, H)
        box[:, 0::2] = np.maximum(box[:, 0::2], tile_box[:, 0::2])
        box[:, 1::2] = np.minimum(box[:, 1::2], tile_box[:, 1::2])
        keep = ~behind & seen & (box[:, 1] > box[:, 0]) & (box[:, 3] > box[:, 2])
        return [tuple(b) if k else None for b, k in zip(box.tolist(), keep.tolist())]

    def _draw_fingers(self, img: UInt32Array, gripper_width_m: float) -> None:
        key = float(gripper_width_m)
        if key not in self._fingers:
            if len(self._fingers) >= self.FINGER_CACHE:
                self._fingers.clear()
            self._fingers[key] = self._finger_masks(key)
        for u0, u1, v0, v1, inside, rgb in self._fingers[key]:
            img[v0:v1, u0:u1][inside] = rgb

    def _finger_masks(self, gripper_width_m: float) -> list[tuple[int, int, int, int, BoolArray, UInt32Array]]:
        """Per finger: its pixel box ``u0, u1, v0, v1``, the (h, w) pixels it covers and their (n,) colours."""
        cam = self.cam
        half = max(gripper_width_m, 0.0) / 2.0
        out = []
        for side in (-1.0, 1.0):
            inner = side * half
            outer = side * (half + 0.018)
            quad_c = np.array(
                [[inner, 0.050, 0.14], [outer, 0.050, 0.14], [outer + side * 0.01, 0.075, 0.03], [inner, 0.075, 0.03]]
            )
            uv = cam.project_camera(quad_c)
            u0, v0 = np.floor(uv.min(0)).astype(int)
            u1, v1 = np.ceil(uv.max(0)).astype(int) + 1
            u0, v0 = max(u0, 0), max(v0, 0)
            u1, v1 = min(u1, cam.width), min(v1, cam.height)
            if u1 <= u0 or v1 <= v0:
                continue
            uu, vv = np.meshgrid(np.arange(u0, u1) + 0.5, np.arange(v0, v1) + 0.5)
            signs = []
            for i in range(4):
                a, b = uv[i], uv[(i + 1) % 4]
                signs.append((b[0] - a[0]) * (vv - a[1]) - (b[1] - a[1]) * (uu - a[0]))
            sg = np.stack(signs)
            inside = np.all(sg >= 0, axis=0) | np.all(sg <= 0, axis=0)
            shade = np.array([55.0, 55.0, 60.0]) + 25.0 * (vv - v0)[..., None] / max(v1 - v0, 1)
            out.append((int(u0), int(u1), int(v0), int(v1), inside, _pixels(shade[inside].T)))
        return out
