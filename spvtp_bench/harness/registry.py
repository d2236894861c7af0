"""Predictors by name, ``package.module:Class`` or ``path/to/file.py:Class``, with "did you mean" hints."""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import json
from pathlib import Path
from typing import Any

from ..errors import ConfigError

PREDICTORS: dict[str, str] = {
    "zero-motion": "spvtp_baselines.zero_motion:ZeroMotion",
    "constant-velocity": "spvtp_baselines.constant_velocity:ConstantVelocity",
    "mean-chunk": "spvtp_baselines.mean_chunk:MeanChunk",
    "nearest-neighbour": "spvtp_baselines.nearest_neighbour:NearestNeighbour",
    "prompt-retrieval": "spvtp_baselines.prompt_retrieval:PromptRetrieval",
    "spot": "spvtp_baselines.spot.predictor:SpotPredictor",  # needs the [spot] extra
}


def register_predictor(name: str, target: str) -> None:
    """Make ``target`` (``module:Class``) loadable as ``name``."""
    PREDICTORS[name] = target


def parse_value(text: str) -> Any:
    """``--predictor-arg`` values: JSON when it parses (numbers, true/false, lists), else the string."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def parse_args(pairs: list[str] | tuple[str, ...]) -> dict[str, Any]:
    out = {}
    for p in pairs:
        key, sep, value = p.partition("=")
        if not sep or not key:
            raise ConfigError(f"predictor argument {p!r} is not key=value", fix="write --predictor-arg name=value")
        out[key.replace("-", "_")] = parse_value(value)
    return out


def _resolve(spec: str) -> Any:
    if spec in PREDICTORS:
        spec = PREDICTORS[spec]
    if ":" not in spec:
        close = difflib.get_close_matches(spec, list(PREDICTORS), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"unknown predictor {spec!r}",
                          fix=f"{hint}use a registered name ({', '.join(PREDICTORS)}), package.module:Class or file.py:Class")
    target, _, attr = spec.rpartition(":")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_file():
            raise ConfigError("predictor file not found", where=str(path), fix="check the path before ':Class'")
        mod_spec = importlib.util.spec_from_file_location(f"spvtp_user_{path.stem}", path)
        assert mod_spec and mod_spec.loader
        module = importlib.util.module_from_spec(mod_spec)
        mod_spec.loader.exec_module(module)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise ConfigError(f"cannot import {target!r} ({exc})", fix="install the package or use file.py:Class") from None
    try:
        return getattr(module, attr)
    except AttributeError:
        names = [n for n in dir(module) if not n.startswith("_")]
        close = difflib.get_close_matches(attr, names, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"{target} has no attribute {attr!r}", fix=f"{hint}name the predictor class after ':'") from None


def load_predictor(spec: str, args: dict[str, Any] | None = None) -> Any:
    """Instantiate a predictor from its spec and constructor options."""
    cls = _resolve(spec)
    try:
        obj = cls(**(args or {}))
    except TypeError as exc:
        raise ConfigError(f"cannot construct {spec} with {args or {}} ({exc})", fix="check --predictor-arg names") from None
    if not callable(getattr(obj, "predict", None)):
        raise ConfigError(f"{spec} has no predict(batch) method", fix="implement the Predictor protocol (see README)")
    return obj


def model_name(predictor: Any, spec: str) -> str:
    return str(getattr(predictor, "name", None) or spec)
