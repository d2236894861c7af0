"""The leaderboard's scoring cache: one self-verifying entry per submission variant.

An entry is ``OUT`` of ``scoring.write_outputs`` plus a verdict (``entry.json``), keyed by the predictions files'
names and bytes, the protocol id, the ground-truth bundle's hash and the tool version (``cache_key``), so an
unchanged submission is never scored twice. Every entry carries the sha256 of each of its files and is checked on
every read (``verify_entry``): a damaged or stale entry is a miss (rescored, said once), never trusted.

The hashes sit beside the files they cover, so they detect damage and stale entries, not tampering: an edit
that also rewrites the sha256 in ``entry.json`` is served. The cache lives on the build machine, out of a
submitter's reach (a submission is only a folder of files the build reads); whoever can write the build
machine's cache folder can change the page, so keep it writable only by the user who builds it.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ... import __version__
from ...errors import SpvtpError
from ...io import atomic_write_json, canonical_json, ensure_dir, sha256_bytes, sha256_file
from ...stats.pairing import seed_key
from ...submission import GroundTruth, Issue
from ..submissions import VariantScore, _clip, _issue, _relative

#: bump when what a cache entry holds changes (2: self-verifying entries, paths relative to the submission)
CACHE_VERSION = 2


def default_cache_dir() -> Path:
    """``$SPVTP_CACHE_DIR/leaderboard`` (or ``~/.cache/spvtp-bench/leaderboard``)."""
    from ...data.frames import default_cache_dir as root

    return root() / "leaderboard"


def cache_key(files: Sequence[Path], gt: GroundTruth, base: Path | None = None) -> str:
    """sha256 over the files' paths (relative to ``base``, the submission folder; else their names) and bytes, the
    protocol id, the bundle's content hash, the tool and cache versions."""
    def name(f: Path) -> str:
        if base is not None:
            try:
                return Path(f).relative_to(base).as_posix()
            except ValueError:
                pass
        return Path(f).name

    parts = [[name(Path(f)), sha256_file(f)] for f in files]
    return sha256_bytes(canonical_json({"cache": CACHE_VERSION, "tool": __version__, "protocol_id": gt.protocol_id,
                                        "gt_sha256": str(gt.protocol.get("gt_sha256", "")), "files": parts}))


ENTRY_FILE = "entry.json"
#: cached figures live here, each beside its own sha256 (they are not part of an entry's content hash)
FIGURES_DIR = "figures"


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def strict_json(path: Path) -> Any:
    """A cached JSON file, refusing ``NaN`` and ``Infinity`` (which ``json`` accepts by default)."""
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=_refuse_constant)


def _entry_content(entry: Path) -> dict[str, str]:
    """sha256 of every file of an entry (relative posix path -> hex), the verdict and the figures left out.

    Raises:
        ValueError: the entry holds a symbolic link or something that is not a plain file.
    """
    out: dict[str, str] = {}
    for dirpath, dirnames, filenames in os.walk(entry):
        here = Path(dirpath)
        if here == entry:
            dirnames[:] = [d for d in dirnames if d != FIGURES_DIR]
        for n in dirnames:
            if (here / n).is_symlink():
                raise ValueError(f"{(here / n).relative_to(entry).as_posix()} is a symbolic link")
        for n in filenames:
            p = here / n
            rel = p.relative_to(entry).as_posix()
            if rel == ENTRY_FILE:
                continue
            if p.is_symlink() or not p.is_file():
                raise ValueError(f"{rel} is not a plain file")
            out[rel] = sha256_file(p)
    return out


def verify_entry(entry: Path) -> tuple[dict[str, Any] | None, str | None]:
    """The verdict of a cache entry when every file is exactly as scored; else None and what is wrong.

    An entry with no verdict is an interrupted build (None, None): a plain miss.
    """
    verdict = entry / ENTRY_FILE
    if not verdict.exists() and not verdict.is_symlink():
        return None, None
    try:
        if verdict.is_symlink():
            raise ValueError(f"{ENTRY_FILE} is a symbolic link")
        v = strict_json(verdict)
        if not isinstance(v, dict) or v.get("cache") != CACHE_VERSION or not isinstance(v.get("content"), dict):
            raise ValueError(f"{ENTRY_FILE} is not a verdict of cache version {CACHE_VERSION}")
        if not isinstance(v.get("issues"), list) or v.get("ok") is not (not v["issues"]):
            raise ValueError(f"{ENTRY_FILE} contradicts itself")
        have = _entry_content(entry)
        want = v["content"]
        for rel in sorted(set(have) | set(want)):
            if rel not in have:
                raise ValueError(f"{rel} is missing")
            if rel not in want:
                raise ValueError(f"{rel} was added")
            if have[rel] != want[rel]:
                raise ValueError(f"{rel} changed")
        if v["ok"] and "all/summary.json" not in want:
            raise ValueError("all/summary.json is missing")
    except (OSError, ValueError, TypeError, AttributeError) as exc:
        return None, _clip(str(exc), 200)
    return v, None


def _remove_entry(entry: Path) -> None:
    """Delete one cache entry folder (a link is unlinked, never followed)."""
    if entry.is_symlink() or entry.is_file():
        entry.unlink()
    elif entry.exists():
        shutil.rmtree(entry)


def score_cached(files: Sequence[Path], gt: GroundTruth, cache_dir: Path, base: Path | None = None,
                 force: bool = False) -> tuple[Path, list[Issue], bool, str | None]:
    """Validate and score one variant's files into ``cache_dir/<key>`` unless a sound entry is already there.

    Args:
        base: the submission folder; issues are cached with paths relative to it (and returned absolute again).
        force: rescore even when the entry verifies (it could not be read).

    Returns the entry folder, the refusals (empty when scored), whether the entry was reused and, when an entry
    was damaged (a file changed, missing or added; see ``verify_entry``), one line saying so. The verdict
    (``entry.json``, with the sha256 of every file of the entry) is written last, so an interrupted build leaves
    no entry that looks complete.
    """
    from ...scoring import score_predictions, write_outputs
    from ...submission import validate_predictions

    key = cache_key(files, gt, base)
    entry = cache_dir / key
    verdict, problem = verify_entry(entry)
    note = f"cache entry {key[:12]} was damaged ({problem}): rescored" if problem else None
    if verdict is not None and not force:
        try:
            issues = [Issue(str(i["code"]), str(i["message"]), str(i["fix"]),
                            str(base / i["file"]) if base is not None and not Path(i["file"]).is_absolute()
                            else str(i["file"]), int(i.get("count", 0)), [str(x) for x in i.get("examples", [])])
                      for i in verdict["issues"]]
            return entry, issues, True, None
        except (KeyError, TypeError, ValueError) as exc:
            note = f"cache entry {key[:12]} was damaged ({type(exc).__name__} in {ENTRY_FILE}): rescored"
    _remove_entry(entry)
    report = validate_predictions(list(files), gt, allow_partial=False)
    issues = [_leaderboard_fix(i) for i in report.issues]
    phases = None
    if report.ok:
        assert report.predictions is not None
        try:
            result = score_predictions(report.predictions, gt)
            write_outputs(ensure_dir(entry), result)
        except SpvtpError as exc:
            issues = [_issue("score_failed", exc.what, exc.fix or "run `spvtp-bench score` on the files",
                             exc.where or str(files[0]))]
        else:
            phases = _write_phases(entry, result)
    ensure_dir(entry)
    stored = [_relative(i, base) if base is not None else i for i in issues]
    atomic_write_json(entry / ENTRY_FILE, {
        "cache": CACHE_VERSION, "ok": not issues, "issues": [i.to_dict() for i in stored],
        "files": [Path(f).relative_to(base).as_posix() if base is not None and Path(f).is_relative_to(base)
                  else Path(f).name for f in files],
        "tool_version": __version__, "protocol_id": gt.protocol_id, "phases": phases,
        "content": _entry_content(entry)})
    return entry, issues, False, note


def _write_phases(entry: Path, result: Any) -> str:
    """The per-phase and pick/place outputs of ``score`` (``analysis.report``); what happened, in words."""
    try:
        from ...analysis.report import phase_report, write_phase_outputs
    except ImportError:  # pragma: no cover - the analysis package ships with the tool
        return "not available: phase analysis is not installed"
    try:
        write_phase_outputs(entry, phase_report(result))
    except SpvtpError as exc:  # a bundle the segmenters cannot read: the page says "not available"
        return f"not available: {exc.one_line()}"
    return "written"


def _leaderboard_fix(issue: Issue) -> Issue:
    """A validation finding with a fix that holds on the leaderboard (which ranks complete predictions only)."""
    if issue.code == "missing_ids":
        return Issue(issue.code, issue.message, "predict every sample of the bundle; the leaderboard ranks complete "
                     "predictions only", issue.file, issue.count, issue.examples)
    return issue


def read_entry(entry: Path, gt: GroundTruth, keys: Sequence[str], variant: str | None,
               files: Sequence[Path]) -> VariantScore:
    """Summaries, per-sample values of ``keys`` and horizon curves of a scored cache entry."""
    import pyarrow.parquet as pq

    from ...analysis.phase_scoring import horizon_curves

    scopes = ["all", *[str(s) for s in gt.protocol["scenes"]]]
    summaries = {s: strict_json(entry / s / "summary.json") for s in scopes}
    step_cols = ["pos_err_cm_steps", "rot_err_deg_steps", "grip_err_mm_steps"]
    table = pq.read_table(entry / "per_sample.parquet", columns=["condition", "seed", "sample_id", *keys, *step_cols])
    cond = np.asarray(table.column("condition").to_pylist(), dtype=object)
    seed = table.column("seed").to_pylist()
    sid = np.asarray(table.column("sample_id").to_pylist(), dtype=object)
    cols = np.stack([table.column(k).to_numpy() for k in keys], axis=-1) if keys else np.zeros((len(sid), 0))
    H = gt.horizon
    steps = {c: np.asarray(table.column(c).combine_chunks().flatten().to_numpy()).reshape(-1, H) for c in step_cols}
    index = gt.index_of()
    rows = np.array([index[s] for s in sid.tolist()], dtype=np.int64)
    N = len(gt.sample_ids)
    values: dict[str, tuple[tuple[int | None, ...], np.ndarray]] = {}
    horizon: dict[str, np.ndarray] = {}
    seed_arr = np.asarray([seed_key(s) for s in seed], dtype=np.int64).reshape(-1, 2) if seed else np.zeros((0, 2))
    for c in sorted(set(cond.tolist())):
        in_c = cond == c
        seeds = sorted({None if s is None else int(s) for s, m in zip(seed, in_c) if m}, key=seed_key)
        arr = np.full((len(seeds), N, len(keys)), np.nan)
        curves = []
        for j, s in enumerate(seeds):
            k = seed_key(s)
            m = in_c & (seed_arr[:, 0] == k[0]) & (seed_arr[:, 1] == k[1])
            arr[j, rows[m]] = cols[m]
            errors = {"pos_err_m": steps["pos_err_cm_steps"][m] / 100.0, "rot_err_deg": steps["rot_err_deg_steps"][m],
                      "grip_err_m": steps["grip_err_mm_steps"][m] / 1000.0}
            curves.append(horizon_curves(errors, np.zeros((int(m.sum()), H), np.int64), 1)[0][0])
        values[c] = (tuple(seeds), arr)
        horizon[c] = np.mean(curves, axis=0)
    return VariantScore(variant, entry, [str(f) for f in files], summaries, tuple(keys), values, horizon)
