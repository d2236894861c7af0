"""Predictors by name, ``package.module:Class`` or ``path/to/file.py:Class``, with "did you mean" hints."""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import inspect
from pathlib import Path
from typing import Any

from ..errors import ConfigError, PredictorError, SpvtpError
from ..values import check_text, quote
from .api import exception_line, predictor_attr

PREDICTORS: dict[str, str] = {
    "zero-motion": "spvtp_baselines.zero_motion:ZeroMotion",
    "constant-velocity": "spvtp_baselines.constant_velocity:ConstantVelocity",
    "mean-chunk": "spvtp_baselines.mean_chunk:MeanChunk",
    "nearest-neighbour": "spvtp_baselines.nearest_neighbour:NearestNeighbour",
    "prompt-retrieval": "spvtp_baselines.prompt_retrieval:PromptRetrieval",
    "spot": "spvtp_baselines.spot.predictor:SpotPredictor",  # needs the [spot] extra
    "lerobot": "spvtp_baselines.lerobot_policy:LeRobotPolicy",  # needs the [lerobot] extra (Python >= 3.12)
}


def register_predictor(name: str, target: str) -> None:
    """Make ``target`` (``module:Class``) loadable as ``name``."""
    PREDICTORS[name] = target


def parse_value(text: str) -> Any:
    """``--predictor-arg`` values: JSON when it parses (numbers, true/false, lists), else the string.

    Raises:
        ConfigError: the value nests lists and objects deeper than ``io.MAX_JSON_DEPTH`` levels.
    """
    from ..io import MAX_JSON_DEPTH, JSONShapeError, loads_json

    try:
        return loads_json(text)
    except JSONShapeError:
        raise ConfigError(f"a --predictor-arg value nests lists and objects more than {MAX_JSON_DEPTH} levels deep",
                          fix=f"pass options nested at most {MAX_JSON_DEPTH} levels deep") from None
    except ValueError:
        return text


def parse_args(pairs: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``--predictor-arg key=value`` pairs as constructor options (``-`` in a key becomes ``_``).

    Values are JSON when they parse, else strings (``parse_value``); each predictor validates its own values.

    Raises:
        ConfigError: a pair without ``=``, a key that is not an identifier, or a key given twice.
    """
    out: dict[str, Any] = {}
    for p in pairs:
        key, sep, value = p.partition("=")
        if not sep or not key:
            raise ConfigError(f"predictor argument {quote(p)} is not key=value", fix="write --predictor-arg name=value")
        name = key.strip().replace("-", "_")
        if not name.isidentifier():
            raise ConfigError(f"predictor argument name {quote(key)} is not a Python identifier",
                              fix="write --predictor-arg name=value with a name such as batch_size")
        if name in out:
            raise ConfigError(f"predictor argument {quote(name, 80)} is given twice", fix="pass each --predictor-arg once")
        out[name] = parse_value(value)
    return out


def _load_failed(what: str, where: str, exc: BaseException) -> PredictorError:
    """One line for a predictor that cannot be imported or built (its traceback kept as the cause, for --debug)."""
    return PredictorError(f"{what} raised {type(exc).__name__}: {exception_line(exc)}", where=where,
                          fix="fix the predictor (spvtp-bench --debug shows the full traceback)")


def _resolve(spec: str) -> Any:
    if spec in PREDICTORS:
        spec = PREDICTORS[spec]
    if ":" not in spec:
        close = difflib.get_close_matches(spec, list(PREDICTORS), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"unknown predictor {quote(spec)}",
                          fix=f"{hint}use a registered name ({', '.join(PREDICTORS)}), package.module:Class or file.py:Class")
    target, _, attr = spec.rpartition(":")
    if target.endswith(".py"):
        path = Path(target).expanduser()
        if not path.is_file():
            raise ConfigError("predictor file not found", where=str(path), fix="check the path before ':Class'")
        mod_spec = importlib.util.spec_from_file_location(f"spvtp_user_{path.stem}", path)
        if mod_spec is None or mod_spec.loader is None:
            raise ConfigError("cannot load this file as a Python module", where=str(path), fix="name a .py file")
        module = importlib.util.module_from_spec(mod_spec)
        try:
            mod_spec.loader.exec_module(module)
        except SpvtpError:
            raise  # the file's own one-line refusal (wrapping it would repeat its fix)
        except (Exception, SystemExit) as exc:  # a syntax error, an exception or exit() at import: one line
            raise _load_failed("importing the predictor file", str(path), exc) from exc
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise ConfigError(f"cannot import {quote(target)} ({exception_line(exc)})",
                              fix="install the package or use file.py:Class") from exc
        except SpvtpError:
            raise
        except (Exception, SystemExit) as exc:
            raise _load_failed(f"importing {target}", target, exc) from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        names = [n for n in dir(module) if not n.startswith("_")]
        close = difflib.get_close_matches(attr, names, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"{target} has no attribute {quote(attr)}", fix=f"{hint}name the predictor class after ':'") from None


def load_predictor(spec: str, args: dict[str, Any] | None = None) -> Any:
    """Instantiate a predictor from its spec and constructor options.

    Raises:
        ConfigError: an unknown name, a missing file or class, options the constructor does not take.
        PredictorError: the file or module raised (or exited) at import, or the constructor raised (or exited):
            one line naming the file and the exception (``--debug`` shows the traceback).
    """
    cls = _resolve(spec)
    args = dict(args or {})
    try:
        signature = inspect.signature(cls)
    except (TypeError, ValueError):  # a builtin or C type: let the call tell
        signature = None
    if signature is not None:
        try:
            signature.bind(**args)
        except TypeError as exc:
            raise ConfigError(f"cannot construct {quote(spec)} with {quote(args)} ({exc})",
                              fix="check --predictor-arg names") from None
    try:
        obj = cls(**args)
    except (Exception, SystemExit) as exc:  # MemoryError, a missing checkpoint, exit() in __init__ ...
        if isinstance(exc, SpvtpError):
            raise  # the predictor's own one-line refusal of its options
        raise _load_failed(f"constructing {quote(spec)}", _where(spec), exc) from exc
    if not callable(predictor_attr(obj, "predict", None)):
        raise ConfigError(f"{quote(spec)} has no predict(batch) method", fix="implement the Predictor protocol (see README)")
    return obj


def _where(spec: str) -> str:
    """The file (or module) a spec names, for messages."""
    target = PREDICTORS.get(spec, spec)
    return target.rpartition(":")[0] or target


def model_name(predictor: Any, spec: str) -> str:
    """The model name written into the predictions: the predictor's ``name``, else the spec.

    Raises:
        PredictorError: the ``name`` property raised.
        ConfigError: ``name`` is over 200 characters long or holds a control character (a newline, NUL ...).
    """
    name = predictor_attr(predictor, "name", None, where=_where(spec))
    if not name:
        return spec
    return check_text("the predictor's name", str(name), where=_where(spec))
