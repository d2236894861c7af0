"""`synth.fmath`: the generator's CPU-independent trigonometry, and a check that the generator uses nothing else.

numpy's ``sin``, ``cos``, ``arctan2``, ``hypot`` and ``power`` take another SIMD path on AVX-512 machines than
on AVX2 ones, and the last bits differ; the synthetic dataset's bytes (and so the protocol ids) must not.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.synth import fmath

SYNTH = Path(fmath.__file__).parent


def _ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 1e-300))


@pytest.mark.parametrize("limit", [1.0, 10.0, 1000.0, fmath.MAX_ARG])
def test_sin_cos_match_numpy_to_an_ulp_or_two(limit: float) -> None:
    x = np.random.default_rng(7).uniform(-limit, limit, 50_000)
    s, c = fmath.sin_cos(x)
    assert np.max(np.abs(s - np.sin(x))) <= 2.3e-16 and np.max(np.abs(c - np.cos(x))) <= 2.3e-16
    assert np.array_equal(fmath.sin(x), s) and np.array_equal(fmath.cos(x), c)


def test_sin_cos_hand_values() -> None:
    assert fmath.sin(0.0) == 0.0 and fmath.cos(0.0) == 1.0
    assert fmath.sin(np.pi / 2) == 1.0 and fmath.cos(np.pi) == -1.0 and fmath.sin(-np.pi / 2) == -1.0
    assert abs(fmath.sin(np.pi / 6) - 0.5) <= 1.2e-16 and abs(fmath.cos(np.pi / 3) - 0.5) <= 1.2e-16
    assert abs(fmath.sin(np.pi)) < 2e-16 and abs(fmath.cos(np.pi / 2)) < 2e-16
    for k in range(-8, 9):  # every quadrant
        x = k * np.pi / 4 + 0.1
        assert abs(fmath.sin(x) - math.sin(x)) < 3e-16 and abs(fmath.cos(x) - math.cos(x)) < 3e-16


def test_arctan2_matches_numpy_in_every_quadrant() -> None:
    rng = np.random.default_rng(8)
    y = rng.normal(size=50_000) * rng.choice([1e-6, 1.0, 1e6], 50_000)
    x = rng.normal(size=50_000) * rng.choice([1e-6, 1.0, 1e6], 50_000)
    assert np.max(_ulps(fmath.arctan2(y, x), np.arctan2(y, x))) <= 4


@pytest.mark.parametrize(("y", "x", "want"), [
    (0.0, 1.0, 0.0), (1.0, 1.0, np.pi / 4), (1.0, 0.0, np.pi / 2), (1.0, -1.0, 3 * np.pi / 4), (0.0, -1.0, np.pi),
    (-1.0, -1.0, -3 * np.pi / 4), (-1.0, 0.0, -np.pi / 2), (-1.0, 1.0, -np.pi / 4), (0.0, 0.0, 0.0),
    (1.0, np.sqrt(3.0), np.pi / 6), (np.sqrt(3.0), 1.0, np.pi / 3),
])
def test_arctan2_hand_values(y: float, x: float, want: float) -> None:
    assert abs(fmath.arctan2(y, x) - want) <= 4.5e-16


def test_hypot_and_norm3() -> None:
    assert fmath.hypot(3.0, 4.0) == 5.0
    v = np.random.default_rng(9).normal(size=(100, 3))
    assert np.allclose(fmath.norm3(v)[:, 0], np.linalg.norm(v, axis=-1), rtol=1e-15, atol=0)
    assert fmath.norm3(v).shape == (100, 1)


def test_a_number_gives_a_number_and_arrays_keep_their_shape() -> None:
    assert isinstance(fmath.sin(0.3), np.float64) and isinstance(fmath.arctan2(0.3, 0.2), np.float64)
    assert fmath.sin(np.zeros((2, 3))).shape == (2, 3) and fmath.arctan2(np.zeros((4, 1)), np.ones(5)).shape == (4, 5)


def test_arguments_beyond_the_exact_reduction_are_refused() -> None:
    with pytest.raises(ValueError, match="exactly reduced range"):
        fmath.sin(np.array([0.0, 2 * fmath.MAX_ARG]))
    with pytest.raises(ValueError):
        fmath.cos(float("nan"))


#: numpy and math functions whose results may differ by CPU (SIMD dispatch, libm variants) or by BLAS
CPU_DEPENDENT = {
    "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "hypot", "sinh", "cosh", "tanh", "exp", "exp2",
    "expm1", "log", "log2", "log10", "log1p", "power", "float_power", "matmul", "dot", "einsum", "inner", "tensordot",
    "linalg", "asin", "acos", "atan", "atan2", "pow", "cbrt", "erf", "gamma",
}


def test_the_generator_computes_no_cpu_dependent_function() -> None:
    """Every module of ``synth/`` (but ``fmath``, whose constants are set once from exact fractions) goes through
    ``fmath``: no ``np.sin`` or ``math.atan2``, no ``@`` (BLAS), no ``**`` (``power``) but on integer literals."""
    found = []
    for path in sorted(SYNTH.glob("*.py")):
        if path.name == "fmath.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            where = f"{path.name}:{getattr(node, 'lineno', '?')}"
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in ("np", "numpy", "math") and node.attr in CPU_DEPENDENT):
                found.append(f"{where} {node.value.id}.{node.attr}")
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult):
                found.append(f"{where} @")
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow) and not (
                    isinstance(node.left, ast.Constant) and isinstance(node.right, ast.Constant)
                    and isinstance(node.left.value, int) and isinstance(node.right.value, int)):
                found.append(f"{where} **")
    assert not found, f"CPU-dependent float math in synth/ (use synth.fmath): {found}"
