"""``values.parse_int`` / ``parse_float``: fractions, infinities and the closed range ends."""

from __future__ import annotations

import math

import pytest

from spvtp_bench.errors import ConfigError
from spvtp_bench.values import parse_float, parse_int


@pytest.mark.parametrize("value", [2.5, -0.5, 1e-9 + 3, "2.5", math.inf, -math.inf, math.nan, True, "x"],
                         ids=["2.5", "-0.5", "3+eps", "str-2.5", "inf", "-inf", "nan", "bool", "text"])
def test_parse_int_refuses_what_is_not_an_integer(value: object) -> None:
    with pytest.raises(ConfigError, match="must be an integer"):
        parse_int("n", value)


@pytest.mark.parametrize(("value", "want"), [(2.0, 2), (-3.0, -3), (7, 7), (" 4 ", 4), (0.0, 0)])
def test_parse_int_takes_whole_numbers(value: object, want: int) -> None:
    got = parse_int("n", value)
    assert got == want and type(got) is int


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, "inf", "-inf", "nan", "Infinity", "1e999"],
                         ids=["inf", "-inf", "nan", "str-inf", "str--inf", "str-nan", "str-Infinity", "overflow"])
def test_parse_float_refuses_non_finite_numbers(value: object) -> None:
    with pytest.raises(ConfigError, match="must be a finite number"):
        parse_float("x", value)


def test_range_ends_are_inside_the_range() -> None:
    """``[lo, hi]`` is closed: values exactly on either limit pass, the next representable ones outside do not."""
    assert parse_int("n", 0, lo=0, hi=5) == 0 and parse_int("n", 5, lo=0, hi=5) == 5
    assert parse_int("n", "1", lo=1) == 1 and parse_int("n", 9, hi=9) == 9
    assert parse_float("x", 0.5, lo=0.5, hi=2.0) == 0.5 and parse_float("x", 2.0, lo=0.5, hi=2.0) == 2.0
    assert parse_float("x", "0.1", lo=0.1) == 0.1
    with pytest.raises(ConfigError, match=r"out of range \[0, 5\]"):
        parse_int("n", -1, lo=0, hi=5)
    with pytest.raises(ConfigError, match=r"out of range \[0, 5\]"):
        parse_int("n", 6, lo=0, hi=5)
    with pytest.raises(ConfigError, match="out of range"):
        parse_float("x", math.nextafter(0.5, 0.0), lo=0.5)
    with pytest.raises(ConfigError, match="out of range"):
        parse_float("x", math.nextafter(2.0, 3.0), hi=2.0)
