"""Geometry: hand-computed cases plus hypothesis property tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from spvtp_bench.geometry import (
    DEGENERATE_NORM_EPS,
    actions_from_relative,
    geodesic_angle_deg,
    is_rigid_transform,
    matrix_from_rot6d,
    relative_pose,
    rot6d_from_matrix,
    rot6d_is_degenerate,
    rotation_about_axis,
    se3_compose,
    se3_inverse,
)

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)


def random_rotation(seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def test_rot6d_is_first_two_rows() -> None:
    R = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(rot6d_from_matrix(R), [0, 1, 2, 3, 4, 5])


def test_gram_schmidt_matches_paper_formula_by_hand() -> None:
    a, b = np.array([2.0, 0.0, 0.0]), np.array([1.0, 3.0, 0.0])
    R = matrix_from_rot6d(np.concatenate([a, b]))
    # u = a/|a| = x; v = (b - (u.b)u)/|.| = y; w = u x v = z
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("angle_deg", [0.0, 10.0, 20.0, 90.0, 180.0], ids=lambda a: f"{a:g}deg")
def test_geodesic_about_z(angle_deg: float) -> None:
    R = rotation_about_axis(np.array([0.0, 0.0, 1.0]), np.radians(angle_deg))
    assert geodesic_angle_deg(np.eye(3), R) == pytest.approx(angle_deg, abs=1e-6)


def test_se3_inverse_hand_case() -> None:
    R = rotation_about_axis(np.array([0.0, 0.0, 1.0]), np.pi / 2)
    T = pose(R, np.array([1.0, 0.0, 0.0]))
    Ti = se3_inverse(T)
    np.testing.assert_allclose(Ti[:3, 3], [0.0, 1.0, 0.0], atol=1e-12)  # -R^T p with R^T = rot(-90)
    np.testing.assert_allclose(se3_compose(T, Ti), np.eye(4), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), vec3, st.integers(0, 2**31), vec3)
def test_relative_pose_round_trip(s1: int, p1: np.ndarray, s2: int, p2: np.ndarray) -> None:
    A, B = pose(random_rotation(s1), p1), pose(random_rotation(s2), p2)
    rel = relative_pose(A, B)
    np.testing.assert_allclose(se3_compose(A, rel), B, atol=1e-9)
    np.testing.assert_allclose(se3_compose(se3_inverse(A), A), np.eye(4), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31))
def test_rot6d_round_trip(seed: int) -> None:
    R = random_rotation(seed)
    np.testing.assert_allclose(matrix_from_rot6d(rot6d_from_matrix(R)), R, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, 6, elements=st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)))
def test_decoded_is_rotation_even_when_degenerate(r6: np.ndarray) -> None:
    R = matrix_from_rot6d(r6)
    assert np.all(np.isfinite(R))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize(
    "r6, degenerate",
    [
        ([0, 0, 0, 0, 1, 0], True),  # zero first half
        ([1, 0, 0, 2, 0, 0], True),  # collinear halves
        ([1, 0, 0, 0, 0, 0], True),  # zero second half
        ([1, 0, 0, 0, 1, 0], False),
    ],
    ids=["zero-a", "collinear", "zero-b", "identity"],
)
def test_degenerate_detection(r6: list[float], degenerate: bool) -> None:
    assert bool(rot6d_is_degenerate(np.array(r6, float))) is degenerate
    R = matrix_from_rot6d(np.array(r6, float))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)


def test_vectorized_over_leading_dims() -> None:
    Rs = np.stack([random_rotation(i) for i in range(6)]).reshape(2, 3, 3, 3)
    r6 = rot6d_from_matrix(Rs)
    assert r6.shape == (2, 3, 6)
    assert matrix_from_rot6d(r6).shape == (2, 3, 3, 3)
    assert geodesic_angle_deg(Rs, Rs).shape == (2, 3)
    np.testing.assert_allclose(geodesic_angle_deg(Rs, Rs), 0.0, atol=1e-5)


def test_actions_layout() -> None:
    T = pose(rotation_about_axis(np.array([0.0, 1.0, 0.0]), 0.3), np.array([0.1, 0.2, 0.3]))
    a = actions_from_relative(T, np.array(0.05))
    np.testing.assert_allclose(a[:3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(a[3:9], T[:2, :3].ravel())
    assert a[9] == 0.05


@pytest.mark.parametrize("r6, degenerate", [
    ([DEGENERATE_NORM_EPS, 0, 0, 0, 1, 0], True),  # |a| exactly on the threshold counts as degenerate
    ([1.01 * DEGENERATE_NORM_EPS, 0, 0, 0, 1, 0], False),
    ([0.99 * DEGENERATE_NORM_EPS, 0, 0, 0, 1, 0], True),
    ([1, 0, 0, 5, DEGENERATE_NORM_EPS, 0], True),  # b - (u.b) u = (0, 1e-6, 0): on the threshold
    ([1, 0, 0, 5, 1.01 * DEGENERATE_NORM_EPS, 0], False),
    ([1, 0, 0, 5, 0.99 * DEGENERATE_NORM_EPS, 0], True),
], ids=["a-on", "a-above", "a-below", "b-on", "b-above", "b-below"])
def test_degenerate_threshold_edges(r6: list[float], degenerate: bool) -> None:
    assert DEGENERATE_NORM_EPS == 1e-6
    assert bool(rot6d_is_degenerate(np.array(r6, float))) is degenerate


def _reflect(T: np.ndarray) -> np.ndarray:
    T = T.copy()
    T[:3, 2] *= -1  # one axis flipped: orthonormal, det -1
    return T


def _bottom(T: np.ndarray, row: list[float]) -> np.ndarray:
    T = T.copy()
    T[3] = row
    return T


RIGID = pose(random_rotation(3), np.array([0.1, -0.2, 0.3]))


@pytest.mark.parametrize("T, rigid", [
    (RIGID, True),
    (_reflect(RIGID), False),
    (_bottom(RIGID, [0, 0, 0, 2]), False),
    (_bottom(RIGID, [0.01, 0, 0, 1]), False),
    (_bottom(RIGID, [0, 0, 0, 1 + 5e-7]), True),  # within the bottom-row tolerance 1e-6
    (_bottom(RIGID, [0, 0, 0, 1 + 2e-6]), False),
    (pose(random_rotation(3) * 1.0004, np.zeros(3)), True),  # |R^T R - I| about 8e-4 <= 1e-3
    (pose(random_rotation(3) * 1.0006, np.zeros(3)), False),  # about 1.2e-3 > 1e-3
    (pose(np.full((3, 3), np.nan), np.zeros(3)), False),
], ids=["rigid", "reflection", "bottom-scale", "bottom-shear", "bottom-within-tol", "bottom-beyond-tol",
        "ortho-within-tol", "ortho-beyond-tol", "nan"])
def test_rigid_pose_check(T: np.ndarray, rigid: bool) -> None:
    assert bool(is_rigid_transform(T)) is rigid
    batch = np.stack([RIGID, T, RIGID])
    np.testing.assert_array_equal(is_rigid_transform(batch), [True, rigid, True])


def test_loader_refuses_a_reflection_and_a_wrong_bottom_row(tiny_copy: Path) -> None:
    """The quality check uses the same rule: a reflected or non-homogeneous pose is ``pose_not_rigid``."""
    import json
    import shutil

    from spvtp_bench.data.check import check_data_root
    from spvtp_bench.data.writer import write_zarr_array

    keys = sorted(json.loads((tiny_copy / "annotations_merged.json").read_text()))[:2]
    for key, fn in zip(keys, (_reflect, lambda T: _bottom(T, [0, 0, 0, 2]))):
        d = tiny_copy / Path(key).parent
        import zarr

        poses = np.asarray(zarr.open_array(str(d / "pose_interp"), mode="r")[...]).copy()
        poses[7] = fn(poses[7])
        shutil.rmtree(d / "pose_interp")
        write_zarr_array(d / "pose_interp", poses)
    report = check_data_root(tiny_copy)
    assert sum(p.code == "pose_not_rigid" for p in report.problems) == 2, [p.line() for p in report.problems]
