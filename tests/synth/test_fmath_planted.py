"""`synth.fmath`, the cases a mutation round showed the other tests let through: the bits of each function on a
fixed grid, the documented summation order of ``norm3``, and the argument limit on the negative side."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from spvtp_bench.synth import fmath


def _grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4096,) angles in [-1000, 1000] rad and two (4096,) coordinates over six decades, from a fixed seed: every
    quadrant, every ratio |y / x| (both sides of tan(pi/8), where ``arctan2`` switches its reduction)."""
    rng = np.random.default_rng(20250)
    x = rng.uniform(-1000.0, 1000.0, 4096)
    y = rng.normal(size=4096) * rng.choice([1e-3, 1.0, 1e3], 4096)
    z = rng.normal(size=4096) * rng.choice([1e-3, 1.0, 1e3], 4096)
    return x, y, z


def _sha(arr: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(arr, dtype="<f8").tobytes()).hexdigest()


#: sha256 of the little-endian float64 bytes each function gives on ``_grid()``. These pin the generator's
#: output bytes (the synthetic data, and so the protocol ids, are made of them): a change that moves one bit of
#: one value fails here, on every CPU alike. Update them only together with a generator version bump (a
#: deliberate change of the synthetic data, noted in CHANGELOG.md), by printing ``_sha`` of the new outputs.
PINNED = {
    "sin_cos": "d26631f64dcb63547c3d2f7efc0fdbc5614e9c5267c4a3d023825b6188d9f155",
    "arctan2": "0ad17c4ea53a53598fcb150c9a52f3b11202edbf16b833f36e9407f0f7512c19",
    "hypot": "b0a431f7317469a68d380d35e48b12f2d8d797a1ee972eeebc22d622a02d00f7",
    "norm3": "0cbdf204d0da2edebd912c22baff4354198bfeab34f98c126a75d76c8088397c",
}


def _outputs() -> dict[str, np.ndarray]:
    x, y, z = _grid()
    s, c = fmath.sin_cos(x)
    return {"sin_cos": np.concatenate([s, c]), "arctan2": fmath.arctan2(y, z), "hypot": fmath.hypot(y, z),
            "norm3": fmath.norm3(np.stack([x, y, z], axis=-1))}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_output_bytes_on_a_fixed_grid_are_pinned(name: str) -> None:
    assert _sha(_outputs()[name]) == PINNED[name], f"fmath.{name} changed its output bits (see PINNED)"


def test_arctan2_grid_covers_both_sides_of_the_reduction_threshold() -> None:
    """The pin means something for the reduction only if ratios fall between tan(pi/8) and 1/2 and beyond."""
    _, y, z = _grid()
    t = np.minimum(np.abs(y), np.abs(z)) / np.maximum(np.abs(y), np.abs(z))
    tan_pi_8 = np.sqrt(2.0) - 1.0
    assert ((t > tan_pi_8) & (t <= 0.5)).sum() >= 100 and (t <= tan_pi_8).sum() >= 100 and (t > 0.5).sum() >= 100


def test_norm3_sums_x_then_y_then_z() -> None:
    """The documented fixed order, ``sqrt((x*x + y*y) + z*z)``, bit for bit (another order rounds differently)."""
    v = np.random.default_rng(3).normal(size=(2000, 3)) * np.array([1e3, 1.0, 1e-3])
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    want = np.sqrt((x * x + y * y) + z * z)
    np.testing.assert_array_equal(fmath.norm3(v)[:, 0], want)


@pytest.mark.parametrize("bad", [-2 * fmath.MAX_ARG, -np.nextafter(fmath.MAX_ARG, np.inf), 2 * fmath.MAX_ARG])
def test_arguments_beyond_the_limit_are_refused_on_both_sides(bad: float) -> None:
    for fn in (fmath.sin, fmath.cos, fmath.sin_cos):
        with pytest.raises(ValueError, match="exactly reduced range"):
            fn(np.array([0.0, bad]))


def test_arguments_on_the_limit_are_accepted() -> None:
    x = np.array([-fmath.MAX_ARG, fmath.MAX_ARG])
    s, c = fmath.sin_cos(x)
    assert np.max(np.abs(s - np.sin(x))) <= 2.3e-16 and np.max(np.abs(c - np.cos(x))) <= 2.3e-16
