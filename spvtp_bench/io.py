"""Atomic writes, output folders, canonical JSON and content hashes.

Every file a user keeps is written to a temporary file in the same folder and renamed into place, so a
crash never leaves half a file behind. The file gets the mode a plain ``open(path, "w")`` would give it
(``0o666`` less the umask), not ``mkstemp``'s private ``0o600``. A folder that cannot be created or written
(read-only, or a path that runs through a file) raises ``OutputError`` with the path and the fix, so every
command that writes reports it as one line.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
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


def protected_root(path: str | os.PathLike[str]) -> Path | None:
    """The ground-truth bundle or EgoSPT data root that ``path`` lies in (or is), else None.

    No command writes there: a bundle is hashed as a whole and a data root is the user's recording.
    A ground-truth bundle is a folder holding ``protocol.json`` and ``samples.parquet``; a data root holds
    ``annotations_merged.json``.
    """
    p = Path(os.path.abspath(Path(path).expanduser()))
    for d in [p, *p.parents]:
        if d.is_dir() and (((d / "protocol.json").is_file() and (d / "samples.parquet").is_file())
                           or (d / "annotations_merged.json").is_file()):
            return d
    return None


def refuse_protected_output(path: str | os.PathLike[str], what: str = "output") -> None:
    """Raise ``OutputError`` when ``path`` would write into a ground-truth bundle or a data root."""
    root = protected_root(path)
    if root is not None:
        kind = "an EgoSPT data root" if (root / "annotations_merged.json").is_file() else "a ground-truth bundle"
        raise OutputError(f"refusing to write the {what} into {kind} ({root})", where=str(Path(path).expanduser()),
                          fix="choose an output path outside it")


def refuse_output_over_inputs(out: str | Path, inputs: Sequence[str | Path | None], what: str,
                              option: str = "--out") -> None:
    """Raise ``OutputError`` when ``out`` is one of ``inputs`` (the same file, through any link) or lies in (or
    is) an input folder: no command writes over what it reads.

    Inputs that do not exist (or are None) are skipped; the command reports them itself.
    """
    o = Path(out).expanduser().resolve()
    for raw in inputs:
        if raw is None:
            continue
        p = Path(raw).expanduser()
        if not p.exists():
            continue
        if p.is_dir():
            if o == p.resolve() or o.is_relative_to(p.resolve()):
                raise OutputError(f"refusing to write the {what} into the input folder {p}", where=str(out),
                                  fix=f"choose an {option} outside the folders the command reads")
        elif o.exists() and o.samefile(p):
            raise OutputError(f"refusing to write the {what} over its input {p}", where=str(out),
                              fix=f"choose an {option} that is not one of the files the command reads")
