"""SE(3) and rotation helpers: inverse, composition, rot6d, Gram-Schmidt decoding, geodesic angle.

Conventions (fixed by the protocol, see ``protocols/egospt-format.md``):

- Poses are 4x4 homogeneous matrices ``T = [[R, p], [0, 1]]`` in meters; ``R`` maps the end-effector
  (EE) frame to the world frame.
- ``rot6d(R)`` is the first two *rows* of ``R`` flattened, ``[R00, R01, R02, R10, R11, R12]``: the
  convention of UMI and of pytorch3d's ``matrix_to_rotation_6d``.
- Decoding is Gram-Schmidt exactly as the paper writes it: split ``r`` into ``(a, b)``,
  ``u = a/|a|``, ``v = (b - (u.b) u) / |b - (u.b) u|``, and ``R`` has rows ``u, v, u x v``.
  (The geodesic angle between two decoded matrices is the same whether ``u, v, u x v`` are taken as rows
  or columns, since ``tr(A^T B) = tr(A B^T)`` for ``A, B`` in SO(3).)
- The geodesic angle is ``acos(clip((tr(R1^T R2) - 1) / 2, -1, 1))``.

Every function is vectorized over leading dimensions.
"""

from __future__ import annotations

import numpy as np

from .types import BoolArray, FloatArray

#: Below this norm a 6D half (or the orthogonalised second half) counts as degenerate.
DEGENERATE_NORM_EPS = 1e-6


#: Largest ``|R^T R - I|`` entry a rotation may have and still count as orthonormal (pose data in float64).
RIGID_ROTATION_TOL = 1e-3
#: Largest deviation of a pose's bottom row from ``[0, 0, 0, 1]``.
RIGID_BOTTOM_TOL = 1e-6


def orthonormality_error(R: FloatArray) -> FloatArray:
    """Largest entry of ``|R^T R - I|``.

    Args:
        R: (..., 3, 3) matrices.

    Returns:
        (...,) errors (0 for an exact rotation or reflection).
    """
    R = np.asarray(R, dtype=np.float64)
    return np.abs(np.einsum("...ji,...jk->...ik", R, R) - np.eye(3)).max(axis=(-2, -1))


def is_rigid_transform(T: FloatArray, rotation_tol: float = RIGID_ROTATION_TOL,
                       bottom_tol: float = RIGID_BOTTOM_TOL) -> BoolArray:
    """Whether 4x4 matrices are rigid poses ``[[R, p], [0, 1]]``: ``R`` orthonormal within ``rotation_tol``,
    ``det(R) > 0`` (a reflection is not a pose), bottom row ``[0, 0, 0, 1]`` within ``bottom_tol``, all finite.

    Args:
        T: (..., 4, 4) matrices.

    Returns:
        (...,) bool.
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    finite = np.isfinite(T).all(axis=(-2, -1))
    with np.errstate(invalid="ignore"):
        ortho = orthonormality_error(R) <= rotation_tol
        proper = np.linalg.det(R) > 0
        bottom = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1) <= bottom_tol
    return np.asarray(finite & ortho & proper & bottom, dtype=bool)


def se3_inverse(T: FloatArray) -> FloatArray:
    """Invert rigid transforms.

    Args:
        T: (..., 4, 4) homogeneous transforms.

    Returns:
        (..., 4, 4) inverses, computed as ``[[R^T, -R^T p], [0, 1]]`` (exact for rigid motions).
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, p)
    out[..., 3, 3] = 1.0
    return out


def se3_compose(A: FloatArray, B: FloatArray) -> FloatArray:
    """Compose rigid transforms, ``A @ B``.

    Args:
        A: (..., 4, 4) transforms.
        B: (..., 4, 4) transforms (broadcast against ``A``).
    """
    return np.matmul(np.asarray(A, dtype=np.float64), np.asarray(B, dtype=np.float64))


def relative_pose(T_ref: FloatArray, T: FloatArray) -> FloatArray:
    """The pose of ``T`` in the frame of ``T_ref``: ``T_ref^{-1} T``.

    Args:
        T_ref: (..., 4, 4) reference poses (world frame).
        T: (..., 4, 4) poses (world frame), broadcast against ``T_ref``.
    """
    return se3_compose(se3_inverse(T_ref), T)


def rot6d_from_matrix(R: FloatArray) -> FloatArray:
    """Encode rotations as the first two rows of ``R``.

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 6) ``[R00, R01, R02, R10, R11, R12]``.
    """
    R = np.asarray(R)
    return R[..., :2, :].reshape(R.shape[:-2] + (6,))


def _unit_or_fallback(x: FloatArray, fallback: FloatArray) -> FloatArray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    ok = n > DEGENERATE_NORM_EPS
    safe = np.where(ok, n, 1.0)
    return np.where(ok, x / safe, fallback)


def matrix_from_rot6d(r6: FloatArray) -> FloatArray:
    """Decode 6D rotations by Gram-Schmidt into rotation matrices (rows ``u, v, u x v``).

    Degenerate input never produces NaN: when ``|a|`` is below ``DEGENERATE_NORM_EPS`` the first row
    falls back to the x axis, and when ``b`` is (nearly) zero or collinear with ``a`` the second row falls
    back to a unit vector orthogonal to ``u`` (``u`` crossed with the world axis it is least aligned
    with). The result is always orthonormal with determinant +1. Use ``rot6d_is_degenerate`` to detect
    such input; ``spvtp-bench validate`` refuses it.

    Args:
        r6: (..., 6) 6D rotations ``[a; b]``.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    r6 = np.asarray(r6, dtype=np.float64)
    a = r6[..., 0:3]
    b = r6[..., 3:6]
    ex = np.broadcast_to(np.array([1.0, 0.0, 0.0]), a.shape)
    u = _unit_or_fallback(a, ex)
    b_perp = b - np.sum(u * b, axis=-1, keepdims=True) * u
    # Fallback second row: u x (axis least aligned with u), normalised.
    least = np.argmin(np.abs(u), axis=-1)
    axis = np.eye(3)[least]
    alt = np.cross(u, axis)
    alt = alt / np.linalg.norm(alt, axis=-1, keepdims=True)
    v = _unit_or_fallback(b_perp, alt)
    w = np.cross(u, v)
    return np.stack([u, v, w], axis=-2)


def rot6d_is_degenerate(r6: FloatArray, eps: float = DEGENERATE_NORM_EPS) -> BoolArray:
    """Flag 6D rotations whose Gram-Schmidt decoding is ill-defined.

    Args:
        r6: (..., 6) 6D rotations.
        eps: threshold on ``|a|`` and on ``|b - (u.b) u|`` (near-zero or near-collinear halves).

    Returns:
        (...,) bool, True where degenerate.
    """
    r6 = np.asarray(r6, dtype=np.float64)
    a = r6[..., 0:3]
    b = r6[..., 3:6]
    na = np.linalg.norm(a, axis=-1)
    u = a / np.where(na > 0, na, 1.0)[..., None]
    b_perp = b - np.sum(u * b, axis=-1, keepdims=True) * u
    return (na <= eps) | (np.linalg.norm(b_perp, axis=-1) <= eps)


def geodesic_angle_rad(R1: FloatArray, R2: FloatArray) -> FloatArray:
    """Geodesic angle between rotations, ``acos(clip((tr(R1^T R2) - 1)/2, -1, 1))``.

    Args:
        R1: (..., 3, 3) rotations.
        R2: (..., 3, 3) rotations, broadcast against ``R1``.

    Returns:
        (...,) angles in radians, in [0, pi].
    """
    trace = np.sum(np.asarray(R1) * np.asarray(R2), axis=(-2, -1))  # tr(R1^T R2)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def geodesic_angle_deg(R1: FloatArray, R2: FloatArray) -> FloatArray:
    """Geodesic angle in degrees; see ``geodesic_angle_rad``."""
    return np.degrees(geodesic_angle_rad(R1, R2))


def actions_from_relative(T_rel: FloatArray, gripper_width_m: FloatArray) -> FloatArray:
    """Pack relative poses and gripper widths into 10D actions ``[dp(3), rot6d(dR)(6), g]``.

    Args:
        T_rel: (..., 4, 4) relative poses ``T_t^{-1} T_{t+h}``.
        gripper_width_m: (...,) gripper widths in meters.

    Returns:
        (..., 10) float64 actions.
    """
    T_rel = np.asarray(T_rel, dtype=np.float64)
    g = np.asarray(gripper_width_m, dtype=np.float64)
    return np.concatenate([T_rel[..., :3, 3], rot6d_from_matrix(T_rel[..., :3, :3]), g[..., None]], axis=-1)


def pose_from_action(x: FloatArray) -> FloatArray:
    """The inverse of ``actions_from_relative``: (..., 4, 4) poses of (..., 10) vectors ``[p, rot6d, g]``, the
    rotation decoded by Gram-Schmidt (``matrix_from_rot6d``, as the metrics decode a prediction); ``g`` is dropped."""
    x = np.asarray(x, dtype=np.float64)
    T = np.zeros(x.shape[:-1] + (4, 4))
    T[..., :3, :3] = matrix_from_rot6d(x[..., 3:9])
    T[..., :3, 3] = x[..., :3]
    T[..., 3, 3] = 1.0
    return T


def rotation_about_axis(axis: FloatArray, angle_rad: FloatArray) -> FloatArray:
    """Rodrigues' formula.

    Args:
        axis: (..., 3) rotation axes (normalised here).
        angle_rad: (...,) angles in radians.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.asarray(angle_rad, dtype=np.float64)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    K = np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)
