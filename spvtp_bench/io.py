"""Atomic writes, output folders, canonical JSON, JSON a user hands us, and content hashes.

Every file a user keeps is written to a temporary file in the same folder and renamed into place, so a
crash never leaves half a file behind. The file gets the mode a plain ``open(path, "w")`` would give it
(``0o666`` less the umask), not ``mkstemp``'s private ``0o600``. A folder that cannot be created or written
(read-only, or a path that runs through a file) raises ``OutputError`` with the path and the fix, so every
command that writes reports it as one line.

JSON a user hands us (a model card, predictor options, annotations) is read with ``loads_json``: lists and objects
nested deeper than ``MAX_JSON_DEPTH`` levels are refused before anything recursive (the parser, a schema check)
sees them, and an object that repeats a key can be refused instead of keeping the last value.

Paths are judged as written and as resolved (``os.path.realpath``): a link never carries an output or a cache
into a ground-truth bundle, a data root or an input folder.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from .errors import OutputError

_UMASK_LOCK = threading.Lock()


def current_umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux ``/proc``)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    with _UMASK_LOCK:  # elsewhere the only way to read it is to set it and put it back
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def default_file_mode() -> int:
    """The mode a newly created regular file gets: ``0o666 & ~umask``."""
    return 0o666 & ~current_umask()


def _blocking_file(path: Path) -> Path | None:
    """The first existing ancestor of ``path`` (or ``path`` itself) that is not a folder."""
    for p in [path, *path.parents]:
        if p.exists():
            return None if p.is_dir() else p
    return None


def output_error(exc: OSError, path: Path) -> OutputError:
    """One clear ``OutputError`` for an ``OSError`` met while creating or writing ``path``."""
    blocker = _blocking_file(path)
    if blocker is not None or isinstance(exc, (FileExistsError, NotADirectoryError)):
        what = f"{blocker} is a file, so no folder can be created under it" if blocker else "a folder on the path is a file"
        return OutputError(f"cannot write here: {what}", where=str(path),
                           fix="choose an output path whose folders are not files (or move that file away)")
    if isinstance(exc, PermissionError) or exc.errno in (errno.EACCES, errno.EPERM):
        return OutputError("cannot write here: permission denied", where=str(path),
                           fix="choose a folder you can write to, or fix its permissions")
    if exc.errno == errno.EROFS:
        return OutputError("cannot write here: read-only file system", where=str(path), fix="choose another output folder")
    if exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
        return OutputError("cannot write here: no space left on the device", where=str(path),
                           fix="free some space or choose another output folder")
    return OutputError(f"cannot write here ({exc.strerror or type(exc).__name__})", where=str(path),
                       fix="choose another output folder")


def ensure_dir(path: str | os.PathLike[str]) -> Path:
    """Create folder ``path`` (and its parents) if needed and check that it can be written.

    Raises:
        OutputError: the path runs through a file, or the folder is not writable.
    """
    d = Path(path).expanduser()
    if d.exists() and not d.is_dir():
        raise OutputError("cannot write here: this is a file, not a folder", where=str(d),
                          fix="choose a folder path for the output (or move that file away)")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(exc, d) from None
    if not os.access(d, os.W_OK | os.X_OK):
        raise OutputError("cannot write here: permission denied", where=str(d),
                          fix="choose a folder you can write to, or fix its permissions")
    return d


def check_output_path(path: str | os.PathLike[str], folder: bool) -> Path:
    """Check, without creating anything, that ``path`` (a file, or a folder when ``folder``) can be written.

    For outputs that are created later (a dataset folder, a manifest file), so a long job fails before it
    starts rather than at its end.
    """
    p = Path(path).expanduser()
    if p.exists() and p.is_dir() != folder:
        kind = "a folder" if p.is_dir() else "a file"
        raise OutputError(f"cannot write here: this is {kind}, expected {'a folder' if folder else 'a file'}",
                          where=str(p), fix="choose another output path")
    parent = next((q for q in p.parents if q.exists()), Path("."))
    if not parent.is_dir():
        raise OutputError(f"cannot write here: {parent} is a file, so no folder can be created under it",
                          where=str(p), fix="choose an output path whose folders are not files (or move that file away)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write here: permission denied in {parent}", where=str(p),
                          fix="choose a folder you can write to, or fix its permissions")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds.

    Raises:
        OutputError: the folder of ``path`` cannot be created or written, or ``path`` is a folder.
    """
    target = Path(path).expanduser()
    ensure_dir(target.parent)
    if target.is_dir():
        raise OutputError("cannot write here: this is a folder, expected a file", where=str(target),
                          fix="choose a file path for the output")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=target.parent)
    except OSError as exc:
        raise output_error(exc, target) from None
    tmp_path = Path(tmp)
    try:
        os.chmod(tmp_path, default_file_mode())
    finally:
        os.close(fd)
    try:
        yield tmp_path
        try:
            os.replace(tmp_path, target)
        except OSError as exc:
            raise output_error(exc, target) from None
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write `data` to `path` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def dumps_pretty(obj: Any) -> str:
    """Stable, human-readable JSON: sorted keys, two-space indent, trailing newline."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write `obj` as stable pretty JSON, atomically."""
    atomic_write_text(path, dumps_pretty(obj))


def canonical_json(obj: Any) -> bytes:
    """The canonical byte form hashed for manifests and protocol ids: sorted keys, no whitespace."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")


#: the deepest nesting of lists and objects accepted in JSON a user hands us (every file spvtp-bench writes
#: nests fewer than 10 levels)
MAX_JSON_DEPTH = 32

_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")


class JSONShapeError(ValueError):
    """JSON text that is refused: nested deeper than allowed, or an object that repeats a key (``key``)."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


def json_depth(text: str | bytes, stop_above: int | None = None) -> int:
    """How deeply lists and objects nest in JSON ``text`` (0 for a scalar), counted without recursion or parsing.

    Brackets inside strings do not count. ``stop_above``: return as soon as the depth exceeds it.
    """
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text).decode("utf-8", errors="replace")
    brackets = _NOT_BRACKET.sub("", _JSON_STRING.sub("", text))
    depth = deepest = 0
    for c in brackets:
        if c in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if stop_above is not None and deepest > stop_above:
                    break
        else:
            depth -= 1
    return deepest


def _unique_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            name = repr(k) if len(repr(k)) <= 80 else f"{repr(k)[:80]}... ({len(k):,} characters)"
            raise JSONShapeError(f"the key {name} appears twice in one object (JSON would keep only the last value)",
                                 key=k)
        out[k] = v
    return out


def loads_json(text: str | bytes, max_depth: int = MAX_JSON_DEPTH, unique_keys: bool = False) -> Any:
    """Parse JSON a user handed us; refuse lists and objects nested deeper than ``max_depth`` before parsing.

    Args:
        unique_keys: also refuse an object that repeats a key (``json`` would keep the last value silently).

    Raises:
        JSONShapeError: nested too deeply, or (``unique_keys``) a repeated key; a ``ValueError``, like the
            ``json.JSONDecodeError`` of text that is not JSON.
    """
    depth = json_depth(text, stop_above=max_depth)
    if depth > max_depth:
        raise JSONShapeError(f"lists and objects nested more than {max_depth} levels deep")
    return json.loads(text, object_pairs_hook=_unique_pairs if unique_keys else None)


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of `data`."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike[str], chunk_bytes: int = 1 << 20) -> str:
    """Hex sha256 of a file's content, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            block = fh.read(chunk_bytes)
            if not block:
                break
            h.update(block)
    return h.hexdigest()


def stable_int(*parts: object) -> int:
    """A 64-bit integer derived from `parts` by sha256: seeds that never depend on call order."""
    digest = hashlib.sha256("\x1f".join(str(p) for p in parts).encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "little")


def path_forms(path: str | os.PathLike[str]) -> list[Path]:
    """``path`` as written (absolute, ``~`` expanded) and resolved through every link (``os.path.realpath``).

    A check of where a path lies runs on both: the written form catches a link inside a protected folder that
    points out of it (writing replaces the link, in the folder), the resolved form a link that points into one.
    """
    p = Path(os.path.abspath(Path(path).expanduser()))
    return list(dict.fromkeys([p, Path(os.path.realpath(p))]))


def _is_protected(d: Path) -> bool:
    return d.is_dir() and (((d / "protocol.json").is_file() and (d / "samples.parquet").is_file())
                           or (d / "annotations_merged.json").is_file())


def protected_root(path: str | os.PathLike[str]) -> Path | None:
    """The ground-truth bundle or EgoSPT data root that ``path`` lies in (or is), else None.

    No command writes there: a bundle is hashed as a whole and a data root is the user's recording.
    A ground-truth bundle is a folder holding ``protocol.json`` and ``samples.parquet``; a data root holds
    ``annotations_merged.json``. ``path`` is judged as written and with every link resolved (``path_forms``).
    """
    for p in path_forms(path):
        for d in [p, *p.parents]:
            if _is_protected(d):
                return d
    return None


def _protected_kind(root: Path) -> str:
    return "an EgoSPT data root" if (root / "annotations_merged.json").is_file() else "a ground-truth bundle"


def refuse_protected_output(path: str | os.PathLike[str], what: str = "output") -> None:
    """Raise ``OutputError`` when ``path`` would write into a ground-truth bundle or a data root (through a link
    too)."""
    root = protected_root(path)
    if root is not None:
        raise OutputError(f"refusing to write the {what} into {_protected_kind(root)} ({root})",
                          where=str(Path(path).expanduser()), fix="choose an output path outside it")


def refuse_cache_location(path: str | os.PathLike[str] | None, what: str, option: str = "--cache-dir",
                          inside_of: Sequence[tuple[str | os.PathLike[str], str]] = ()) -> None:
    """Raise ``OutputError`` when a cache folder ``path`` lies in (or is) a ground-truth bundle, a data root or one
    of ``inside_of``: (folder, what it is) pairs such as the submissions a leaderboard reads.

    A cache is written to as an output is (``refuse_protected_output``), so it may go only where an ``--out`` may
    go; links are resolved before every check. ``path`` None (a default location the caller does not name) is
    not checked.

    Raises:
        OutputError: naming the folder and the option to change.
    """
    if path is None:
        return
    shown_path = str(Path(path).expanduser())
    fix = f"choose a {option} outside it"
    root = protected_root(path)
    if root is not None:
        raise OutputError(f"refusing to put the {what} into {_protected_kind(root)} ({root})", where=shown_path,
                          fix=fix)
    forms = path_forms(path)
    for folder, kind in inside_of:
        for f in path_forms(folder):
            if any(c == f or c.is_relative_to(f) for c in forms):
                raise OutputError(f"refusing to put the {what} into {kind} ({folder})", where=shown_path, fix=fix)


def refuse_output_over_inputs(out: str | Path, inputs: Sequence[str | Path | None], what: str,
                              option: str = "--out", replaces_folder: bool = False) -> None:
    """Raise ``OutputError`` when ``out`` is one of ``inputs`` (the same file, through any link) or lies in (or
    is) an input folder: no command writes over what it reads.

    ``replaces_folder``: the command replaces the folder ``out`` as a whole (``export --overwrite``), so an input
    that lies inside ``out`` is refused too. Both sides are judged as written and resolved (``path_forms``).
    Inputs that do not exist (or are None) are skipped; the command reports them itself.
    """
    outs = path_forms(out)
    o = outs[-1]
    for raw in inputs:
        if raw is None:
            continue
        p = Path(raw).expanduser()
        if not p.exists():
            continue
        ins = path_forms(p)
        if replaces_folder and any(i == f or i.is_relative_to(f) for i in ins for f in outs):
            raise OutputError(f"refusing to replace the folder {out}: the input {p} lies inside it", where=str(out),
                              fix=f"choose an {option} that does not hold the data the command reads")
        if p.is_dir():
            if any(f == i or f.is_relative_to(i) for f in outs for i in ins):
                raise OutputError(f"refusing to write the {what} into the input folder {p}", where=str(out),
                                  fix=f"choose an {option} outside the folders the command reads")
        elif o.exists() and o.samefile(p):
            raise OutputError(f"refusing to write the {what} over its input {p}", where=str(out),
                              fix=f"choose an {option} that is not one of the files the command reads")
