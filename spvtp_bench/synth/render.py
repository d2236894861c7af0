"""A small ray-cast renderer for the synthetic EgoSPT scenes.

The camera rides on the end effector (as on UMI) with an equidistant fisheye lens (r = f * theta,
150 degrees across the image width). The world is a table at height 0 (world Y up) with objects made of
horizontal primitives (discs and rectangles at given heights); stacking a few levels of a primitive gives
cylinders and boxes a visible side. The two gripper fingers are drawn last, at fixed places in the camera
frame, and open with the gripper width.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..types import Float64Array, UInt8Array
from . import fmath as fm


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

    def outline(self, n: int = 12) -> Float64Array:
        """(n, 3) world points on the boundary of the shape."""
        if self.kind == "disc":
            a = np.linspace(0, 2 * np.pi, n, endpoint=False)
            x = self.cx + self.radius_m * fm.cos(a)
            z = self.cz + self.radius_m * fm.sin(a)
        else:
            c, s = fm.cos(self.yaw_rad), fm.sin(self.yaw_rad)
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


def _table_colors(x: Float64Array, z: Float64Array) -> Float64Array:
    on_table = (np.abs(x) < TABLE_HALF_X_M) & (z > TABLE_NEAR_Z_M) & (z < TABLE_FAR_Z_M)
    xt, zt = np.where(on_table, x, 0.0), np.where(on_table, z, 0.0)  # off the table the floor shows, and far rays
    grain = 0.5 + 0.5 * fm.sin(xt * 55.0 + fm.sin(zt * 7.0) * 2.0)  # would leave fmath's argument range
    grid = ((np.abs((x * 10.0) % 1.0 - 0.5) > 0.47) | (np.abs((z * 10.0) % 1.0 - 0.5) > 0.47)).astype(float)
    wood = np.stack([150 + 30 * grain, 110 + 22 * grain, 70 + 15 * grain], axis=-1) * (1.0 - 0.12 * grid[..., None])
    floor = np.array([80.0, 85.0, 95.0])
    return np.where(on_table[..., None], wood, floor)


class Renderer:
    """Render RGB frames of a scene from an end-effector-mounted fisheye camera."""

    def __init__(self, width: int, height: int, fov_deg: float = 150.0) -> None:
        self.cam = FisheyeCamera(width, height, fov_deg)

    def render(
        self, R: Float64Array, c: Float64Array, primitives: list[Primitive], gripper_width_m: float
    ) -> UInt8Array:
        """One (H, W, 3) uint8 frame."""
        cam = self.cam
        d = vecmat(cam.rays_c, R.T)  # world ray directions, (H, W, 3)
        dy = d[..., 1]
        down = dy < -1e-9
        s_hit = -c[1] / np.where(down, dy, -1.0)
        x = c[0] + s_hit * d[..., 0]
        z = c[2] + s_hit * d[..., 2]
        img = _table_colors(x, z)
        s = np.where(down, s_hit, np.inf)
        wall = np.clip(200 + 40 * dy, 0, 255)
        img = np.where(down[..., None], img, np.stack([wall, wall - 8, wall - 20], axis=-1))
        depth = s
        boxes = self._pixel_bboxes(primitives, R, c)
        for p, box in zip(primitives, boxes):
            if box is None:
                continue
            u0, u1, v0, v1 = box
            ds = d[v0:v1, u0:u1]
            dys = ds[..., 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (p.height_m - c[1]) / dys
            px = c[0] + t * ds[..., 0] - p.cx
            pz = c[2] + t * ds[..., 2] - p.cz
            if p.kind == "disc":
                inside = px * px + pz * pz <= p.radius_m * p.radius_m
            else:
                co, si = fm.cos(p.yaw_rad), fm.sin(p.yaw_rad)
                lu = co * px + si * pz
                lv = -si * px + co * pz
                inside = (np.abs(lu) <= p.half_len_m) & (np.abs(lv) <= p.half_wid_m)
            hit = inside & (t > 0) & (t < depth[v0:v1, u0:u1])
            if hit.any():
                depth[v0:v1, u0:u1] = np.where(hit, t, depth[v0:v1, u0:u1])
                img[v0:v1, u0:u1] = np.where(hit[..., None], np.asarray(p.color, float), img[v0:v1, u0:u1])
        self._draw_fingers(img, gripper_width_m)
        return np.clip(img, 0, 255).astype(np.uint8)

    def _pixel_bboxes(
        self, prims: list[Primitive], R: Float64Array, c: Float64Array
    ) -> list[tuple[int, int, int, int] | None]:
        """Pixel bounding box of each primitive (None when out of view), all projected at once."""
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
        out: list[tuple[int, int, int, int] | None] = []
        for i in range(len(prims)):
            if behind[i]:
                out.append(None)
                continue
            if near[i]:
                out.append((0, cam.width, 0, cam.height))
                continue
            u0, v0 = int(max(lo[i, 0], 0)), int(max(lo[i, 1], 0))
            u1, v1 = int(min(hi[i, 0], cam.width)), int(min(hi[i, 1], cam.height))
            out.append((u0, u1, v0, v1) if u1 > u0 and v1 > v0 else None)
        return out

    def _draw_fingers(self, img: Float64Array, gripper_width_m: float) -> None:
        cam = self.cam
        half = max(gripper_width_m, 0.0) / 2.0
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
            img[v0:v1, u0:u1] = np.where(inside[..., None], shade, img[v0:v1, u0:u1])
