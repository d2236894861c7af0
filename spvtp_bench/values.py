"""Strict parsing of option values a user types, and safe quoting of values in messages.

One low module, so every command and predictor refuses the same bad values the same way: a boolean is
``true/false/1/0/yes/no`` and nothing else, a number is finite and in its range, a name holds no control
character, and no message ever repeats more than ``QUOTE_LIMIT`` characters of what a user handed us.
"""

from __future__ import annotations

import math
import os
import unicodedata
from pathlib import Path
from typing import Any

from .errors import ConfigError

QUOTE_LIMIT = 200
_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no"}


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` cut to ``limit`` characters, saying how much was left out."""
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text) - limit:,} more characters)"


def shown(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``value`` as message text: as it is when short and printable, else ``quote`` (repr, cut to ``limit``
    characters), so no message repeats a long or multi-line value."""
    text = str(value)
    if len(text) <= limit and not control_characters(text):
        return text
    return quote(text, limit)


def control_characters(text: str) -> list[str]:
    """The control and format characters of ``text`` (NUL, newline, U+2028, bidi overrides ...), in order."""
    return [c for c in text if unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp")]


def check_text(name: str, value: Any, max_len: int = 200, where: str | None = None) -> str:
    """``value`` as a one-line name: a string of at most ``max_len`` characters without control characters.

    Raises:
        ConfigError: not a string, too long, or holding a control character.
    """
    if not isinstance(value, str):
        raise ConfigError(f"{name} must be a string, got {quote(value)}", where=where)
    if len(value) > max_len:
        raise ConfigError(f"{name} is {len(value):,} characters long (at most {max_len})", where=where,
                          fix=f"shorten it: {quote(value, 60)}")
    bad = control_characters(value)
    if bad:
        raise ConfigError(f"{name} holds a control character ({', '.join(sorted({f'U+{ord(c):04X}' for c in bad}))})",
                          where=where, fix="use a single line of printable text")
    return value


def parse_bool(name: str, value: Any) -> bool:
    """A strict boolean: ``True/False``, ``1/0`` or the strings ``true/false/1/0/yes/no`` (any case)."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    if isinstance(value, str):
        low = value.strip().lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
    raise ConfigError(f"{name} must be true or false, got {quote(value)}", fix=f"write {name}=true or {name}=false")


def parse_int(name: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """A strict integer in ``[lo, hi]`` (a bool or a float with a fraction is refused)."""
    out: int | None = None
    if isinstance(value, bool):
        out = None
    elif isinstance(value, int):
        out = value
    elif isinstance(value, float) and math.isfinite(value) and value.is_integer():
        out = int(value)
    elif isinstance(value, str):
        try:
            out = int(value.strip())
        except ValueError:
            out = None
    if out is None:
        raise ConfigError(f"{name} must be an integer, got {quote(value)}", fix=f"write {name}=<integer>")
    _check_range(name, out, lo, hi)
    return out


def parse_float(name: str, value: Any, lo: float | None = None, hi: float | None = None) -> float:
    """A strict finite number in ``[lo, hi]``."""
    out: float | None = None
    if isinstance(value, bool):
        out = None
    elif isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        try:
            out = float(value.strip())
        except ValueError:
            out = None
    if out is None or not math.isfinite(out):
        raise ConfigError(f"{name} must be a finite number, got {quote(value)}", fix=f"write {name}=<number>")
    _check_range(name, out, lo, hi)
    return out


def _check_range(name: str, value: float, lo: float | None, hi: float | None) -> None:
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        bounds = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
        raise ConfigError(f"{name} = {quote(value, 40)} is out of range {bounds}", fix=f"choose {name} in {bounds}")


def parse_path(name: str, value: Any) -> Path:
    """A path option: a non-empty string, ``~`` expanded."""
    if not isinstance(value, (str, os.PathLike)) or not os.fspath(value):
        raise ConfigError(f"{name} must be a path, got {quote(value)}", fix=f"write {name}=path/to/file")
    return Path(os.fspath(value)).expanduser()


def parse_device(value: Any) -> str:
    """A predictor's ``device`` option: ``auto`` (this rank's GPU under ``LOCAL_RANK``, the first one, or the CPU),
    ``cpu``, ``cuda`` or ``cuda:N`` of a GPU this process has; anything else is one clear line. Imports torch."""
    import re

    import torch

    text = str(value).strip().lower() if isinstance(value, str) else None
    if text is None or not re.fullmatch(r"auto|cpu|cuda(:\d{1,3})?", text):
        raise ConfigError(f"device must be auto, cpu, cuda or cuda:N, got {quote(value, 60)}",
                          fix="pass --predictor-arg device=cpu (or auto)")
    if text == "auto":
        return f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}" if torch.cuda.is_available() else "cpu"
    if text.startswith("cuda"):
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if int(text.partition(":")[2] or 0) >= n:
            raise ConfigError(f"device {text} is not available ({n} CUDA device(s) visible)",
                              fix="pass --predictor-arg device=cpu, or device=auto")
    return text
