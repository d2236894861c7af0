"""Trigonometry for the generator that gives the same bits on every CPU.

numpy picks a SIMD implementation of ``sin``, ``cos``, ``arctan2``, ``hypot``, ``power`` and the like by what the
CPU offers (AVX-512 machines take other code than AVX2 machines), and those implementations agree only to
about an ulp. The synthetic dataset promises the same bytes for the same seed on any machine, and the protocol
id hashes those bytes, so the generator computes its few transcendental functions here, from the operations
IEEE 754 rounds exactly (``+ - * /``, ``sqrt``, ``rint``) in a fixed order: no SIMD path or libm can change a bit.

Accuracy is a few ulp (tested against numpy), far below anything the dataset needs. Arguments are limited to
``|x| <= MAX_ARG`` (the generator's angles stay below a few thousand radians).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from ..types import Float64Array

#: largest |x| that ``sin`` and ``cos`` reduce exactly (the 3-part Cody-Waite split below needs |k| < 2**20)
MAX_ARG = 1.0e5

# pi/2 to 100 digits, split into three parts of 33 significant bits or fewer, so k * part is exact for |k| < 2**20
_PI_DIGITS = ("3.14159265358979323846264338327950288419716939937510"
              "58209749445923078164062862089986280348253421170679")
_PIO2 = Fraction(_PI_DIGITS) / 2


def _split(x: Fraction, bits: int) -> float:
    """``x`` rounded toward zero to ``bits`` significant bits, as a float."""
    e = math.floor(math.log2(abs(float(x)))) - bits + 1
    return float(Fraction(math.floor(x / Fraction(2) ** e)) * Fraction(2) ** e)


_P1 = _split(_PIO2, 33)
_P2 = _split(_PIO2 - Fraction(_P1), 33)
_P3 = float(_PIO2 - Fraction(_P1) - Fraction(_P2))
_TWO_OVER_PI = float(1 / _PIO2)

#: Taylor coefficients, highest power first: sin(r) = r + r^3 * S(r^2), cos(r) = 1 + r^2 * C(r^2) on |r| <= pi/4
_SIN = [(-1) ** k / math.factorial(2 * k + 1) for k in range(8, 0, -1)]
_COS = [(-1) ** k / math.factorial(2 * k) for k in range(9, 0, -1)]
#: arctan(u) = u + u^3 * A(u^2) on |u| <= 0.2: terms to u^25 (0.2^27 / 27 < 1e-20)
_ATAN = [(-1) ** k / (2 * k + 1) for k in range(12, 0, -1)]


def _horner(coeffs: list[float], z: Float64Array) -> Float64Array:
    """``((c0 * z + c1) * z + c2) ...``, updated in place (the same roundings as the plain expression)."""
    acc = coeffs[0] * z
    acc += coeffs[1]
    for c in coeffs[2:]:
        acc *= z
        acc += c
    return acc


def _reduce(x: Float64Array) -> tuple[Float64Array, np.ndarray]:
    """``r`` in [-pi/4, pi/4] and the quadrant ``q`` (0..3) with ``x = r + (k) * pi/2``, ``q = k mod 4``."""
    x = np.asarray(x, dtype=np.float64)
    if x.size and not np.abs(x).max() <= MAX_ARG:  # also refuses NaN
        raise ValueError(f"fmath: argument out of the exactly reduced range |x| <= {MAX_ARG:g}")
    k = np.rint(x * _TWO_OVER_PI)
    r = x - k * _P1  # ((x - k * P1) - k * P2) - k * P3, in place
    r -= k * _P2
    r -= k * _P3
    return r, k.astype(np.int64) & 3  # k mod 4 (two's complement: also for k < 0)


def _sin_kernel(r: Float64Array, z: Float64Array) -> Float64Array:
    """``r + (r * z) * S(z)`` with ``z = r * r`` (sums commute exactly, so in place is the same)."""
    s = r * z
    s *= _horner(_SIN, z)
    s += r
    return s


def _cos_kernel(z: Float64Array) -> Float64Array:
    """``1 + z * C(z)`` with ``z = r * r``."""
    c = _horner(_COS, z)
    c *= z
    c += 1.0
    return c


def _in_quadrant(s: Float64Array, c: Float64Array, q: np.ndarray) -> Float64Array:
    """``sin(r + q * pi/2)`` = ``(s, c, -s, -c)[q]`` from the kernels ``s = sin(r)``, ``c = cos(r)``
    (negation is exact); ``cos`` is the same with ``q + 1``."""
    out = np.where((q & 1).astype(bool), c, s)
    np.negative(out, out=out, where=(q & 2).astype(bool))
    return out[()]  # a number for a number


def sin_cos(x: Float64Array | float) -> tuple[Float64Array, Float64Array]:
    """``(sin(x), cos(x))`` elementwise, bit-identical on every CPU."""
    r, q = _reduce(np.asarray(x, dtype=np.float64))
    z = r * r
    s, c = _sin_kernel(r, z), _cos_kernel(z)
    return _in_quadrant(s, c, q), _in_quadrant(s, c, (q + 1) & 3)


def sin(x: Float64Array | float) -> Float64Array:
    """``sin(x)`` elementwise (see the module docstring); the same bits as ``sin_cos(x)[0]``."""
    r, q = _reduce(np.asarray(x, dtype=np.float64))
    z = r * r
    return _in_quadrant(_sin_kernel(r, z), _cos_kernel(z), q)


def cos(x: Float64Array | float) -> Float64Array:
    """``cos(x)`` elementwise (see the module docstring); the same bits as ``sin_cos(x)[1]``."""
    r, q = _reduce(np.asarray(x, dtype=np.float64))
    z = r * r
    return _in_quadrant(_sin_kernel(r, z), _cos_kernel(z), (q + 1) & 3)


def _atan_unit(t: Float64Array) -> Float64Array:
    """arctan(t) for 0 <= t <= 1: t -> (t - 1) / (t + 1) above tan(pi/8), then one half-angle step."""
    big = t > 0.41421356237309503
    u = np.where(big, (t - 1.0) / (t + 1.0), t)
    h = u / (1.0 + np.sqrt(1.0 + u * u))  # arctan(u) = 2 arctan(h), |h| <= 0.199
    z = h * h
    a = 2.0 * (h + (h * z) * _horner(_ATAN, z))
    return np.where(big, np.pi / 4 + a, a)


def arctan2(y: Float64Array | float, x: Float64Array | float) -> Float64Array:
    """``arctan2(y, x)`` elementwise in [-pi, pi]; 0 at the origin."""
    y, x = np.broadcast_arrays(np.asarray(y, dtype=np.float64), np.asarray(x, dtype=np.float64))
    ay, ax = np.abs(y), np.abs(x)
    lo, hi = np.minimum(ay, ax), np.maximum(ay, ax)
    t = np.where(hi > 0, lo / np.where(hi > 0, hi, 1.0), 0.0)
    a = _atan_unit(t)
    a = np.where(ay > ax, np.pi / 2 - a, a)
    a = np.where(x < 0, np.pi - a, a)
    return np.where(y < 0, -a, a)[()]


def hypot(x: Float64Array | float, y: Float64Array | float) -> Float64Array:
    """``sqrt(x^2 + y^2)`` elementwise (no overflow guard: the generator's lengths are small)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return np.sqrt(x * x + y * y)


def norm3(v: Float64Array) -> Float64Array:
    """Euclidean length of (..., 3) vectors, summed in a fixed order; shape (..., 1)."""
    return np.sqrt(v[..., 0:1] * v[..., 0:1] + v[..., 1:2] * v[..., 1:2] + v[..., 2:3] * v[..., 2:3])
