"""A static leaderboard: a folder of submissions in, one self-contained ``index.html`` and ``leaderboard.json`` out.

A submission is a folder: ``submission.json`` (the model card, ``submission.schema.json``) and the predictions
files of one model (``*.parquet``, any depth; per seed, per condition, per prompt variant). Every submission is
checked and scored by the code a user runs locally (``submission.validate_predictions``, ``scoring``), and
significance tiers come from the hierarchical paired bootstrap (``stats.bootstrap.paired_bootstrap``) paired as
``spvtp-bench compare`` pairs two models. The rules are in ``protocols/leaderboard.md`` and ``RANKING_RULE``.

Scoring results are cached per submission variant (``OUT`` of ``scoring.write_outputs`` plus a verdict), keyed
by the predictions files' names and bytes, the protocol id, the ground-truth bundle's hash and the tool version,
so an unchanged submission is never scored twice. Every entry carries the sha256 of each of its files and is
checked on every read: a damaged or edited entry is a miss (rescored, said once), never trusted.

A submission is data: its card's text fields are one-line printable text, every message quotes at most
``values.QUOTE_LIMIT`` characters of a value, paths are shown relative to the submissions folder, and symbolic
links whose target lies outside the submission's folder are refused, never followed.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import os
import re
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import ConfigError, SpvtpError, SubmissionError
from ..io import atomic_write_json, atomic_write_text, canonical_json, ensure_dir, sha256_bytes, sha256_file
from ..metrics.core import VALUE_KEYS
from ..stats.bootstrap import paired_bootstrap
from ..submission import (
    DEFAULT_CONDITION,
    META_MODEL,
    META_PREDICTOR_OPTIONS,
    META_PROTOCOL,
    META_VARIANT,
    GroundTruth,
    Issue,
)
from ..values import QUOTE_LIMIT, control_characters, parse_int, quote

SUBMISSION_FILE = "submission.json"
LEADERBOARD_SCHEMA = "spvtp-leaderboard"
#: 2: ``reliance`` per scope (each scene's prompt-reliance columns from that scene's samples), ``duplicates``
LEADERBOARD_VERSION = 2
#: bump when what a cache entry holds changes (2: self-verifying entries, paths relative to the submission)
CACHE_VERSION = 2
#: a model card larger than this is refused unread
MAX_CARD_BYTES = 1 << 20
#: the card's free-text field, where line breaks and tabs are allowed (every other control character is refused)
MULTILINE_FIELDS = ("notes",)
#: the most characters of one message (a refusal line, a fix) kept from whatever produced it
MAX_MESSAGE = 600
DEFAULT_METRIC = "fde_cm"
#: the prompt-reliance columns: FDE change under these conditions against the correct prompt
RELIANCE_CONDITIONS = ("shuffle-target", "swap", "missing-target")
#: (key, label, unit, decimals) of every metric of the paper, in table order: the main table's metrics first
METRICS = (
    ("pos_l2_cm", "Pos.L2", "cm", 2), ("fde_cm", "FDE", "cm", 2), ("rot_geo_deg", "Rot.geo", "deg", 2),
    ("grip_l1_mm", "Grip.L1", "mm", 2), ("s2_pct", "S@2", "%", 1), ("s5_pct", "S@5", "%", 1),
    ("s10_pct", "S@10", "%", 1), ("g_end_pct", "G-end", "%", 1), ("combined10_pct", "C@10", "%", 1),
    ("rot_geo_end_deg", "Rot.geo end", "deg", 2), ("rot6d_l2", "Rot6D L2", "", 4), ("r10_pct", "R@10", "%", 1),
    ("r20_pct", "R@20", "%", 1), ("combined5_pct", "C@5", "%", 1),
)
#: how many of ``METRICS`` the table shows before the prompt-reliance columns
N_MAIN_METRICS = 9
#: submission-level refusal codes (the validation codes of ``validate`` come on top); see protocols/leaderboard.md
CODES = {
    "missing_card": "the folder has no submission.json",
    "invalid_card": "submission.json is not valid JSON or breaks submission.schema.json",
    "no_predictions": "the folder holds no predictions (.parquet) files",
    "ambiguous_variant": "predictions of several prompt variants and no primary_variant in the card",
    "unknown_variant": "the card's primary_variant has no predictions files",
    "no_correct_condition": "the ranked variant has no rows under the correct prompt",
    "seed_mismatch": "the predictions' seeds differ from the card's training_seeds",
    "score_failed": "scoring refused the predictions",
    "outside_link": "a symbolic link whose target lies outside the submission folder",
}

RANKING_RULE = (
    "Submissions are ordered by the mean over seeds of the primary metric ({metric}, {direction} is better; equal "
    "means by folder name). For every pair of submissions the hierarchical paired bootstrap ({resamples} "
    "resamples over seeds and validation episodes, bootstrap seed {seed}, as `spvtp-bench compare`) gives a 95% "
    "interval of the difference of the primary metric. The order is cut into tiers exactly where every submission "
    "above the cut differs from every submission below it by an interval that excludes zero, so two submissions "
    "whose interval contains zero always share a tier (a tier can therefore chain: A ~ B and B ~ C put A, B and C "
    "in one tier even when A and C differ). A tier's rank is 1 + the number of submissions in the tiers above it, "
    "so tied submissions show the same rank. Pairs are bootstrapped over the seeds both submissions have (paired "
    "by seed value); with no seed in common, over each submission's per-sample mean over its seeds (episodes "
    "only). Tiers are computed per scene and per prompt condition on that view's samples; phase views are "
    "ordered by value only."
)


def higher_is_better(metric: str) -> bool:
    """Success rates (``*_pct``) rank high first; errors rank low first."""
    return metric.endswith("_pct")


def metric_label(metric: str) -> str:
    for k, label, unit, _ in METRICS:
        if k == metric:
            return f"{label} ({unit})" if unit else label
    return metric


def check_metric(metric: str) -> str:
    """Refuse a primary metric that is not one of the paper's (``VALUE_KEYS``), with a close name."""
    if metric not in VALUE_KEYS:
        import difflib

        close = difflib.get_close_matches(metric, VALUE_KEYS, 1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise SubmissionError(f"unknown primary metric {metric!r}", fix=f"{hint}use one of {', '.join(VALUE_KEYS)}")
    return metric


# ----------------------------------------------------------------------------------------------------------
# one submission folder


@dataclass
class VariantScore:
    """One variant of a submission, scored: the cache entry it was read from and what the page needs.

    Attributes:
        files: the files scored, relative to the submission folder (identical duplicates left out).
        duplicates: each file left out as an identical duplicate -> the file it repeats (both relative).
        summaries: ``summary.json`` per scope (``"all"`` and each scene), as ``score`` writes it.
        values: per condition, (sorted seeds, (S, N, len(keys)) per-sample values on every GT row) of ``keys``.
        horizon: per condition, (H, 3) Pos.L2 cm, Rot.geo deg and Grip.L1 mm at each future step (mean over seeds).
    """

    variant: str | None
    entry: Path
    files: list[str]
    summaries: dict[str, dict[str, Any]]
    keys: tuple[str, ...]
    values: dict[str, tuple[tuple[int | None, ...], np.ndarray]]
    horizon: dict[str, np.ndarray]
    duplicates: dict[str, str] = field(default_factory=dict)


@dataclass
class SubmissionCheck:
    """Everything the leaderboard decided about one submission folder (``ok`` when it is ranked).

    ``notes`` are what happened without refusing anything (a damaged cache entry rescored, an identical duplicate
    file counted once), one line each.
    """

    name: str
    directory: Path
    card: dict[str, Any] | None
    issues: list[Issue] = field(default_factory=list)
    variants: dict[str | None, list[Path]] = field(default_factory=dict)
    primary: str | None = None
    chosen: bool = False
    scores: dict[str | None, VariantScore] = field(default_factory=dict)
    variant_issues: dict[str | None, list[Issue]] = field(default_factory=dict)
    cached: int = 0
    notes: list[str] = field(default_factory=list)
    duplicates: dict[str | None, dict[str, str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.issues and self.primary_score is not None

    @property
    def primary_score(self) -> VariantScore | None:
        """The ranked variant's score (None until a variant is chosen and scored)."""
        return self.scores.get(self.primary) if self.chosen else None

    @property
    def model(self) -> str:
        """The card's model name when it is one line of at most 120 characters, else the folder name."""
        m = self.card.get("model") if self.card else None
        if isinstance(m, str) and m and len(m) <= 120 and not control_characters(m):
            return m
        return self.name

    def lines(self) -> list[str]:
        """One line per refusal, as ``submit-check`` prints them."""
        return [i.line() for i in self.issues]

    def summary_lines(self) -> list[str]:
        """What was found: each variant's files and verdict, and the ranked numbers when accepted."""
        out = [f"submission {self.name}: model {quote(self.model)}"]
        out += [f"  note: {n}" for n in self.notes]
        for v, files in self.variants.items():
            verdict = "scored" if v in self.scores else f"{len(self.variant_issues.get(v, []))} problem(s)"
            ranked = " (ranked)" if self.chosen and v == self.primary else ""
            out.append(f"  variant {_variant_text(v)}{ranked}: {len(files)} file(s), {verdict}")
        score = self.primary_score
        if self.ok and score is not None:
            s = score.summaries["all"]
            m, sd = s["metrics"], s["metrics_std"]
            fde = _fmt(m.get("fde_cm"), 2) + (f" ± {_fmt(sd['fde_cm'], 2)}" if sd.get("fde_cm") is not None else "")
            out.append(f"  seeds {s['seeds']}, conditions {', '.join(score.values)}; FDE {fde} cm "
                       f"(all scenes, correct prompt)")
        return out

    def to_dict(self) -> dict[str, Any]:
        """The verdict as ``submit-check --json`` prints it."""
        score = self.primary_score
        return {"ok": self.ok, "folder": str(self.directory), "model": self.model,
                "variants": [_variant_text(v) for v in self.variants],
                "ranked_variant": _variant_text(self.primary) if self.chosen else None,
                "issues": [i.to_dict() for i in self.issues], "notes": list(self.notes),
                "metrics": score.summaries["all"]["metrics"] if self.ok and score is not None else None}


def _clip(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` cut to ``limit`` characters, saying how much was left out (the last guard on any message)."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit:,} more characters)"


def _issue(code: str, message: str, fix: str, where: Path | str) -> Issue:
    return Issue(code, _clip(message), _clip(fix), str(where))


def _schema_message(e: Any) -> str:
    """A jsonschema error's message with the offending value quoted (at most ``QUOTE_LIMIT`` characters)."""
    msg = str(e.message)
    try:
        whole = repr(e.instance)
    except Exception:  # pragma: no cover - a JSON value always has a repr
        whole = ""
    if whole and len(whole) > QUOTE_LIMIT and whole in msg:
        msg = msg.replace(whole, quote(e.instance))
    return _clip(msg, 2 * QUOTE_LIMIT)


def _text_problem(key: str, value: Any) -> str | None:
    """What is wrong with a card string (a control character), or None; line breaks and tabs only in notes."""
    if not isinstance(value, str):
        return None  # the schema says what type it must be
    allowed = {"\n", "\t"} if key in MULTILINE_FIELDS else set()
    bad = sorted({c for c in control_characters(value) if c not in allowed})
    if not bad:
        return None
    return f"holds control character(s) {', '.join(f'U+{ord(c):04X}' for c in bad)}"


def _inside(path: Path, root_real: Path) -> bool:
    """Whether ``path`` (a symbolic link is followed, fully) lies inside the resolved folder ``root_real``."""
    try:
        target = path.resolve()
    except (OSError, RuntimeError):  # a link loop
        return False
    return target == root_real or root_real in target.parents


def read_card(directory: Path) -> tuple[dict[str, Any] | None, list[Issue]]:
    """The model card of a submission folder and what is wrong with it (every schema error, in path order).

    Besides the schema: a card larger than ``MAX_CARD_BYTES`` or linked from outside the folder is not read, and
    a text field holding a control character (line breaks and tabs are allowed in ``notes`` only) is refused.
    """
    import jsonschema

    from ..data.layout import load_schema

    path = directory / SUBMISSION_FILE
    if path.is_symlink() and not _inside(path, Path(directory).resolve()):
        return None, [_issue("outside_link", f"{SUBMISSION_FILE} is a symbolic link to a file outside the submission "
                             "folder", "put the card itself into the folder (a submission is self-contained)", path)]
    if not path.is_file():
        return None, [_issue("missing_card", f"no {SUBMISSION_FILE}",
                             "write the model card (model, authors, inputs; see protocols/submission.schema.json)",
                             directory)]
    try:
        size = path.stat().st_size
        if size > MAX_CARD_BYTES:
            return None, [_issue("invalid_card", f"{SUBMISSION_FILE} is {size:,} bytes (at most {MAX_CARD_BYTES:,})",
                                 "keep the card to its fields (see protocols/submission.schema.json)", path)]
        card = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return None, [_issue("invalid_card", f"not valid JSON ({type(exc).__name__}: {exc})",
                             "write the card as a JSON object (see protocols/submission.schema.json)", path)]
    validator = jsonschema.Draft202012Validator(load_schema("submission.schema.json"))
    errors = sorted(validator.iter_errors(card), key=lambda e: [str(p) for p in e.absolute_path])
    issues = []
    for e in errors:
        where = "/".join(_clip(str(p), 60) for p in e.absolute_path) or "(top level)"
        issues.append(_issue("invalid_card", f"{where}: {_schema_message(e)}",
                             "fix the card to match protocols/submission.schema.json", path))
    if isinstance(card, dict):
        for key in sorted(k for k in card if isinstance(k, str)):
            problem = _text_problem(key, card[key])
            if problem is not None:
                issues.append(_issue("invalid_card", f"{_clip(key, 60)}: {problem}",
                                     "write one line of printable text" + (" (line breaks and tabs are allowed in "
                                     "notes)" if key not in MULTILINE_FIELDS else ""), path))
    return (card if isinstance(card, dict) else None), issues


def scan_folder(directory: str | Path) -> tuple[list[Path], list[Issue]]:
    """The ``*.parquet`` files under a submission folder (any depth, hidden folders skipped), sorted, and the
    symbolic links in it whose target lies outside the folder (refused, never read).

    A link inside the folder is followed for a file; a linked folder is not descended (its files are found where
    they are). ``submission.json`` is checked by ``read_card``.
    """
    d = Path(directory)
    root_real = d.resolve()
    files: list[Path] = []
    issues: list[Issue] = []
    for dirpath, dirnames, filenames in os.walk(d):
        here = Path(dirpath)
        dirnames[:] = sorted(n for n in dirnames if not n.startswith("."))
        for n in dirnames:
            p = here / n
            if p.is_symlink() and not _inside(p, root_real):
                issues.append(_issue("outside_link", "symbolic link to a folder outside the submission folder",
                                     "copy the files into the folder (a submission is self-contained)", p))
        for n in sorted(filenames):
            p = here / n
            if p.is_symlink() and not _inside(p, root_real):
                if p != d / SUBMISSION_FILE:
                    issues.append(_issue("outside_link", "symbolic link to a file outside the submission folder",
                                         "copy the file into the folder (a submission is self-contained)", p))
                continue
            if n.endswith(".parquet") and not n.startswith(".") and p.is_file():
                files.append(p)
    return sorted(files), issues


def predictions_files(directory: Path) -> list[Path]:
    """The ``*.parquet`` files under a submission folder (any depth, hidden folders and outside links skipped)."""
    return scan_folder(directory)[0]


def group_by_variant(files: Sequence[Path]) -> tuple[dict[str | None, list[Path]], list[Issue]]:
    """Files grouped by their ``spvtp.variant`` metadata (None: not recorded); unreadable files are refused."""
    import pyarrow.parquet as pq

    groups: dict[str | None, list[Path]] = {}
    issues = []
    for f in files:
        try:
            meta = pq.read_schema(f).metadata or {}
        except Exception as exc:
            issues.append(_issue("not_parquet", f"cannot be read as parquet ({type(exc).__name__}: {exc})",
                                 "write the file with spvtp_bench.submission.write_predictions", f))
            continue
        v = meta.get(META_VARIANT.encode())
        groups.setdefault(v.decode(errors="replace") if v else None, []).append(f)
    return dict(sorted(groups.items(), key=lambda kv: (kv[0] is None, kv[0] or ""))), issues


def _variant_text(v: str | None) -> str:
    if v is None:
        return "(not recorded)"
    return v if len(v) <= 60 and not control_characters(v) else quote(v, 60)


def _file_keys(path: Path) -> tuple[frozenset[tuple[str, int | None]], int] | None:
    """The (condition, seed) pairs a predictions file holds and its row count (None: not readable as such)."""
    import pyarrow.parquet as pq

    try:
        names = set(pq.read_schema(path).names)
        cols = [c for c in ("condition", "seed") if c in names]
        table = pq.read_table(path, columns=cols) if cols else None
        n = pq.ParquetFile(path).metadata.num_rows
    except Exception:
        return None
    conds = table.column("condition").to_pylist() if table is not None and "condition" in names else [DEFAULT_CONDITION] * n
    seeds = table.column("seed").to_pylist() if table is not None and "seed" in names else [None] * n
    try:
        return frozenset((str(c), None if s is None else int(s)) for c, s in zip(conds, seeds)), n
    except (TypeError, ValueError):
        return None


def rows_digest(path: Path) -> str | None:
    """sha256 of what a predictions file says, independent of its row order and file layout: the model, protocol,
    variant and options metadata and the sorted (condition, seed, sample_id, actions) rows (None: unreadable)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
        meta = {k.decode(errors="replace"): v.decode(errors="replace") for k, v in (table.schema.metadata or {}).items()}
        n = table.num_rows
        sid = np.asarray(table.column("sample_id").to_pylist(), dtype=object).astype(str)
        cond = (np.asarray(table.column("condition").to_pylist(), dtype=object).astype(str)
                if "condition" in table.column_names else np.full(n, DEFAULT_CONDITION))
        has_seed = "seed" in table.column_names
        seed = table.column("seed").to_numpy(zero_copy_only=False).astype(np.int64) if has_seed else np.zeros(n, np.int64)
        acts = np.asarray(table.column("actions").combine_chunks().flatten().to_numpy(zero_copy_only=False),
                          dtype=np.float32)
        if n == 0 or acts.size % n:
            return None
        acts = acts.reshape(n, -1)
    except Exception:
        return None
    order = np.lexsort((sid, seed, cond))
    h = hashlib.sha256(canonical_json({k: meta.get(k) for k in (META_MODEL, META_PROTOCOL, META_VARIANT,
                                                                META_PREDICTOR_OPTIONS)} | {"seed": has_seed}))
    h.update("\x1f".join(cond[order].tolist()).encode() + b"\x1e")
    h.update(seed[order].tobytes() + b"\x1e")
    h.update("\x1f".join(sid[order].tolist()).encode() + b"\x1e")
    h.update(np.ascontiguousarray(acts[order]).tobytes())
    return h.hexdigest()


def drop_identical_duplicates(files: Sequence[Path]) -> tuple[list[Path], dict[Path, Path]]:
    """``files`` without the ones that repeat another file's rows exactly (same model, seeds, conditions, samples
    and actions: ``interventions``' ``correct.parquet`` beside ``predict``'s ``seed0.parquet``).

    Returns the files kept (in order) and each dropped file -> the earlier file it repeats. Only files with the
    same (condition, seed) pairs and row count are read whole, so distinct files cost a column read.
    """
    by_keys: dict[Any, list[Path]] = {}
    for f in files:
        k = _file_keys(f)
        if k is not None:
            by_keys.setdefault(k, []).append(f)
    dropped: dict[Path, Path] = {}
    for same in by_keys.values():
        if len(same) < 2:
            continue
        seen: dict[str, Path] = {}
        for f in same:
            d = rows_digest(f)
            if d is None:
                continue
            if d in seen:
                dropped[f] = seen[d]
            else:
                seen[d] = f
    return [f for f in files if f not in dropped], dropped


def inspect_submission(directory: str | Path) -> SubmissionCheck:
    """Read a submission folder's card and files and decide which variant is ranked (nothing scored yet)."""
    d = Path(directory).expanduser()
    card, issues = read_card(d)
    chk = SubmissionCheck(_display_name(d.name or d.resolve().name), d, card, issues)
    files, outside = scan_folder(d)
    chk.issues += outside
    if not files:
        chk.issues.append(_issue("no_predictions", "no predictions (.parquet) files",
                                 "put the model's predictions files (spvtp-bench predict) into the folder", d))
        return chk
    chk.variants, unreadable = group_by_variant(files)
    chk.issues += unreadable
    wanted = card.get("primary_variant") if card else None
    if wanted is not None and not isinstance(wanted, str):
        wanted = None  # the schema error already says so
    if wanted is not None:
        if wanted in chk.variants:
            chk.primary, chk.chosen = wanted, True
        else:
            chk.issues.append(_issue(
                "unknown_variant", f"primary_variant {quote(wanted, 60)} has no predictions files (the files hold "
                f"{', '.join(_variant_text(v) for v in chk.variants) or 'none'})",
                "set primary_variant to a variant the files were predicted with", d / SUBMISSION_FILE))
    elif len(chk.variants) == 1:
        chk.primary, chk.chosen = next(iter(chk.variants)), True
    elif len(chk.variants) > 1:
        chk.issues.append(_issue(
            "ambiguous_variant", f"predictions of {len(chk.variants)} prompt variants "
            f"({', '.join(_variant_text(v) for v in chk.variants)}) and no primary_variant",
            "name the ranked one in submission.json as primary_variant", d / SUBMISSION_FILE))
    return chk


def _display_name(name: str) -> str:
    """A folder name as shown: control characters replaced by U+FFFD, at most 120 characters."""
    clean = "".join("\ufffd" if c in set(control_characters(name)) else c for c in name)
    return clean if len(clean) <= 120 else clean[:120] + "..."


def _relative(issue: Issue, base: Path, prefix: str = "") -> Issue:
    """``issue`` with the folder ``base`` cut from its file and message (``prefix`` put in its place), clipped."""
    bases = [b for b in dict.fromkeys([str(base), str(base.resolve())]) if b not in ("", ".", os.sep)]

    def cut(text: str) -> str:
        for b in bases:
            text = text.replace(b + os.sep, prefix)
        return text

    file = issue.file
    for b in bases:
        try:
            rel = Path(issue.file).relative_to(b).as_posix()
        except ValueError:
            continue
        file = prefix + rel if rel != "." else (prefix.rstrip("/") or ".")
        break
    return Issue(issue.code, _clip(cut(issue.message)), _clip(cut(issue.fix)), _clip(file, 300), issue.count,
                 [_clip(cut(str(x)), 120) for x in issue.examples[:10]])


# ----------------------------------------------------------------------------------------------------------
# scoring, cached


def default_cache_dir() -> Path:
    """``$SPVTP_CACHE_DIR/leaderboard`` (or ``~/.cache/spvtp-bench/leaderboard``)."""
    from ..data.frames import default_cache_dir as root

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
    from ..scoring import score_predictions, write_outputs
    from ..submission import validate_predictions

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
        from ..analysis.report import phase_report, write_phase_outputs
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


def _seed_key(s: Any) -> tuple[bool, int]:
    return (s is None, 0 if s is None else int(s))


def read_entry(entry: Path, gt: GroundTruth, keys: Sequence[str], variant: str | None,
               files: Sequence[Path]) -> VariantScore:
    """Summaries, per-sample values of ``keys`` and horizon curves of a scored cache entry."""
    import pyarrow.parquet as pq

    from ..analysis.phase_scoring import horizon_curves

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
    seed_arr = np.asarray([_seed_key(s) for s in seed], dtype=np.int64).reshape(-1, 2) if seed else np.zeros((0, 2))
    for c in sorted(set(cond.tolist())):
        in_c = cond == c
        seeds = sorted({None if s is None else int(s) for s, m in zip(seed, in_c) if m}, key=_seed_key)
        arr = np.full((len(seeds), N, len(keys)), np.nan)
        curves = []
        for j, s in enumerate(seeds):
            k = _seed_key(s)
            m = in_c & (seed_arr[:, 0] == k[0]) & (seed_arr[:, 1] == k[1])
            arr[j, rows[m]] = cols[m]
            errors = {"pos_err_m": steps["pos_err_cm_steps"][m] / 100.0, "rot_err_deg": steps["rot_err_deg_steps"][m],
                      "grip_err_m": steps["grip_err_mm_steps"][m] / 1000.0}
            curves.append(horizon_curves(errors, np.zeros((int(m.sum()), H), np.int64), 1)[0][0])
        values[c] = (tuple(seeds), arr)
        horizon[c] = np.mean(curves, axis=0)
    return VariantScore(variant, entry, [str(f) for f in files], summaries, tuple(keys), values, horizon)


def check_submission(directory: str | Path, gt: GroundTruth, cache_dir: Path,
                     keys: Sequence[str] = (DEFAULT_METRIC,), inspected: SubmissionCheck | None = None) -> SubmissionCheck:
    """Everything the leaderboard runs on one submission: card, files, validation and scoring of every variant.

    Refusals are collected, never raised: ``SubmissionCheck.ok`` says whether the submission is ranked. Their
    paths are relative to the submissions folder (the submission folder's parent). A damaged cache entry is
    rescored and said once in ``notes``; a file that repeats another file's rows exactly is counted once.
    """
    chk = inspected if inspected is not None else inspect_submission(directory)
    keys = tuple(dict.fromkeys([*keys, DEFAULT_METRIC]))
    d = chk.directory
    for variant, files in chk.variants.items():
        kept, dropped = drop_identical_duplicates(files)
        dup = {_rel(f, d): _rel(k, d) for f, k in dropped.items()}
        chk.duplicates[variant] = dup
        chk.notes += [f"{f} holds exactly the rows of {k} (same model, seeds, conditions and actions): counted once"
                      for f, k in dup.items()]
        entry, issues, hit, note = score_cached(kept, gt, cache_dir, base=d)
        if note:
            chk.notes.append(f"variant {_variant_text(variant)}: {note}")
        if not issues:
            try:
                score = read_entry(entry, gt, keys, variant, kept)
            except Exception as exc:  # noqa: BLE001 - a cache entry that cannot be read never stops the build
                why = _clip(f"{type(exc).__name__}: {exc}", 200)
                score = None
                if hit:
                    chk.notes.append(f"variant {_variant_text(variant)}: cache entry {entry.name[:12]} could not be "
                                     f"read ({why}): rescored")
                    entry, issues, hit, _ = score_cached(kept, gt, cache_dir, base=d, force=True)
                    if not issues:
                        try:
                            score = read_entry(entry, gt, keys, variant, kept)
                        except Exception as exc2:  # noqa: BLE001
                            why = _clip(f"{type(exc2).__name__}: {exc2}", 200)
                if score is None and not issues:
                    issues = [_issue("score_failed", f"the scored outputs could not be read ({why})",
                                     "run `spvtp-bench score` on the files and report the problem", kept[0])]
            if score is not None:
                score.duplicates = dup
                chk.scores[variant] = score
        chk.cached += int(hit)
        chk.variant_issues[variant] = [_duplicate_fix(i, kept, d) for i in issues]
    if chk.chosen:
        chk.issues += chk.variant_issues.get(chk.primary, [])
        score = chk.scores.get(chk.primary)
        where = chk.directory / SUBMISSION_FILE
        if score is not None and DEFAULT_CONDITION not in score.values:
            chk.issues.append(_issue("no_correct_condition", f"variant {_variant_text(chk.primary)} has no rows "
                                     f"under the {DEFAULT_CONDITION!r} condition (it has {', '.join(score.values)})",
                                     "add predictions under the correct prompt; they are what is ranked",
                                     chk.directory))
        wanted = chk.card.get("training_seeds") if chk.card else None
        if (score is not None and isinstance(wanted, list) and DEFAULT_CONDITION in score.values
                and all(isinstance(s, int) and not isinstance(s, bool) for s in wanted)):
            have = [s for s in score.values[DEFAULT_CONDITION][0] if s is not None]
            if have and sorted(have) != sorted(wanted):
                chk.issues.append(_issue("seed_mismatch", f"the predictions hold seeds {sorted(have)}, the card's "
                                         f"training_seeds are {quote(sorted(wanted), 120)}",
                                         "list exactly the seeds of the predictions in training_seeds", where))
    for variant, issues in chk.variant_issues.items():
        if (variant != chk.primary or not chk.chosen) and issues:
            chk.issues.append(_issue(issues[0].code, f"variant {_variant_text(variant)}: {issues[0].message}"
                                     + (f" (+{len(issues) - 1} more)" if len(issues) > 1 else ""), issues[0].fix,
                                     issues[0].file))
    return _finish(chk)


def _rel(f: Path | str, base: Path) -> str:
    try:
        return Path(f).relative_to(base).as_posix()
    except ValueError:
        return Path(f).name


def _finish(chk: SubmissionCheck) -> SubmissionCheck:
    """Paths in every refusal made relative to the submissions folder (the build machine's paths never show)."""
    root = chk.directory.parent
    chk.issues = [_relative(i, root) for i in chk.issues]
    chk.variant_issues = {v: [_relative(i, root) for i in issues] for v, issues in chk.variant_issues.items()}
    return chk


_DUP_LABEL = re.compile(r"within condition=(.*), seed=(None|-?\d+)$")


def _duplicate_fix(issue: Issue, files: Sequence[Path], base: Path) -> Issue:
    """A ``duplicate_ids`` finding whose fix names the files that hold the same condition and seed."""
    if issue.code != "duplicate_ids":
        return issue
    m = _DUP_LABEL.search(issue.message)
    if m is None:
        return issue
    key = (m.group(1), None if m.group(2) == "None" else int(m.group(2)))
    holding = [_rel(f, base) for f in files if (k := _file_keys(f)) is not None and key in k[0]]
    if len(holding) < 2:
        return issue
    fix = (f"{' and '.join(holding[:4])}{' ...' if len(holding) > 4 else ''} all hold condition {key[0]}, seed "
           f"{key[1]} with different rows: drop all but one (a file with exactly the rows of another is counted once)")
    return Issue(issue.code, issue.message, _clip(fix), issue.file, issue.count, issue.examples)


def check_folder(directory: str | Path, gt_dir: str | Path | None = None,
                 cache_dir: str | Path | None = None) -> SubmissionCheck:
    """``submit-check``: everything the leaderboard runs on one submission folder, with the same cache.

    The folder is checked first: when it has problems of its own (no card, no readable predictions file) and no
    file names a protocol, those problems are the verdict (no ground truth is needed to see them).
    """
    d = Path(directory).expanduser()
    if not d.is_dir():
        raise SubmissionError("submission folder not found", where=str(d),
                              fix="point at a folder holding submission.json and the predictions files")
    inspected = inspect_submission(d)
    try:
        gt = find_gt([d], gt_dir)
    except SubmissionError:
        if gt_dir is not None or not inspected.issues:
            raise
        inspected.notes.append("not validated against a ground truth: no readable predictions file names a "
                               "protocol (fix the problems above, or pass --gt GT_DIR)")
        return _finish(inspected)
    cache = ensure_dir(Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir())
    return check_submission(d, gt, cache, inspected=inspected)


# ----------------------------------------------------------------------------------------------------------
# paired differences and tiers


@dataclass(frozen=True)
class PairResult:
    """A - B of one metric: point difference, 95% interval, and what the pairing used."""

    delta: float
    ci_low: float
    ci_high: float
    paired_on: str

    @property
    def excludes_zero(self) -> bool:
        """Significant: the interval lies on one side of zero and has a width (a zero-width interval, every
        resample equal, says nothing; the rule of ``stats.bootstrap``)."""
        return (self.ci_low > 0 or self.ci_high < 0) and self.ci_high > self.ci_low

    def to_dict(self) -> dict[str, Any]:
        return {"delta": self.delta, "ci_low": self.ci_low, "ci_high": self.ci_high,
                "excludes_zero": self.excludes_zero, "paired_on": self.paired_on}


SeedValues = tuple[tuple[int | None, ...], np.ndarray]


def _pairing(a: tuple[int | None, ...], b: tuple[int | None, ...]) -> tuple[int | None, ...] | None:
    """The seeds two sets are paired on (sorted, None last), or None when they share no seed."""
    common = sorted(set(a) & set(b), key=_seed_key)
    return tuple(common) if common else None


def _on_seeds(sv: SeedValues, on: tuple[int | None, ...] | None) -> np.ndarray:
    """(S', n) values of the seeds ``on`` in that order, or (1, n) per-sample means over seeds when None."""
    seeds, vals = sv
    if on is None:
        return vals.mean(axis=0, keepdims=True)
    pos = {s: j for j, s in enumerate(seeds)}
    return vals[[pos[s] for s in on]]


def paired_differences(pairs: Sequence[tuple[SeedValues, SeedValues]], episode_idx: np.ndarray, resamples: int,
                       seed: int) -> list[PairResult]:
    """The hierarchical paired bootstrap of A - B for many pairs, as ``scoring.compare`` pairs two models.

    Args:
        pairs: per pair, A's and B's (seeds, (S, n) per-sample values of one metric on the same n samples).
        episode_idx: (n,) episode index (0..E-1) of each sample.

    Pairs that share the same seeds are stacked as the metric axis of one ``paired_bootstrap`` call (its draws
    depend only on the seed count, the episode count and ``seed``, so each pair gets what ``compare`` gives it);
    a pair with no common seed is bootstrapped over each side's per-sample mean over its seeds.
    """
    out: list[PairResult | None] = [None] * len(pairs)
    groups: dict[Any, list[int]] = {}
    for i, ((sa, _), (sb, _)) in enumerate(pairs):
        groups.setdefault(_pairing(sa, sb), []).append(i)
    for on, idx in groups.items():
        A = np.stack([_on_seeds(pairs[i][0], on) for i in idx], axis=-1)
        B = np.stack([_on_seeds(pairs[i][1], on) for i in idx], axis=-1)
        res = paired_bootstrap(A, B, episode_idx, n_resamples=resamples, seed=seed)
        text = "per-sample seed means (no common seed)" if on is None else \
            "seeds " + ", ".join("none" if s is None else str(s) for s in on)
        for j, i in enumerate(idx):
            out[i] = PairResult(float(res.point[j]), float(res.lo[j]), float(res.hi[j]), text)
    return [r for r in out if r is not None]


def tiers(indistinct: np.ndarray) -> list[int]:
    """Tier of each position of a ranked order, from the (n, n) symmetric "interval contains zero" matrix.

    A cut between positions k and k + 1 is made exactly when no pair (i <= k < j) is indistinct, so every
    indistinct pair shares a tier. Returns the 0-based tier of each position.
    """
    n = len(indistinct)
    reach = [max([j for j in range(i, n) if j == i or indistinct[i, j]]) for i in range(n)]
    out, tier, furthest = [], 0, -1
    for k in range(n):
        furthest = max(furthest, reach[k])
        out.append(tier)
        if furthest == k:
            tier += 1
    return out


def tier_ranks(tier_of: Sequence[int]) -> list[int]:
    """Competition ranks from tiers: 1 + the number of positions in earlier tiers."""
    first: dict[int, int] = {}
    for pos, t in enumerate(tier_of):
        first.setdefault(t, pos)
    return [first[t] + 1 for t in tier_of]


def rank_view(ids: Sequence[str], means: Sequence[float], values: Sequence[SeedValues], episode_keys: np.ndarray,
              metric: str, resamples: int, seed: int) -> dict[str, Any]:
    """Order, tiers, ranks and every pairwise interval of one view (a scope and a condition).

    Args:
        ids: submission ids; means: their mean over seeds of ``metric`` on the view's samples.
        values: per submission (seeds, (S, n) per-sample values of ``metric`` on the view's n samples).
        episode_keys: (n,) episode key of each of the view's samples.
    """
    from ..scoring import MIN_EPISODES

    sign = -1.0 if higher_is_better(metric) else 1.0
    order = sorted(range(len(ids)), key=lambda i: (sign * means[i], ids[i]))
    _, ep_idx = np.unique(np.asarray(episode_keys).astype(str), return_inverse=True)
    n_ep = int(ep_idx.max()) + 1 if len(ep_idx) else 0
    pos_pairs = [(p, q) for p in range(len(order)) for q in range(p + 1, len(order))]
    results = paired_differences([(values[order[p]], values[order[q]]) for p, q in pos_pairs], ep_idx, resamples,
                                 seed) if pos_pairs else []
    indistinct = np.eye(len(order), dtype=bool)
    pairs = []
    for (p, q), r in zip(pos_pairs, results):
        indistinct[p, q] = indistinct[q, p] = not r.excludes_zero
        pairs.append({"a": ids[order[p]], "b": ids[order[q]], **r.to_dict()})
    tier_of = tiers(indistinct)
    ranks = tier_ranks(tier_of)
    return {"order": [ids[i] for i in order], "rank": {ids[i]: ranks[p] for p, i in enumerate(order)},
            "tier": {ids[i]: tier_of[p] for p, i in enumerate(order)}, "pairs": pairs, "n_episodes": n_ep,
            "few_episodes": n_ep < MIN_EPISODES}


def condition_effects(values: dict[str, SeedValues], episode_keys: np.ndarray, resamples: int, seed: int,
                      baseline: str = DEFAULT_CONDITION) -> dict[str, dict[str, Any]]:
    """Every condition's change of one metric against ``baseline``, with its paired bootstrap interval.

    Args:
        values: condition -> (seeds, (S, N) per-sample values of the metric on the N GT rows).
        episode_keys: (N,) episode key of each row.

    The same numbers as ``spvtp-bench compare P P --condition C --condition-b correct``.
    """
    if baseline not in values:
        return {}
    conds = sorted((c for c in values if c != baseline), key=_condition_order)
    if not conds:
        return {}
    _, ep_idx = np.unique(np.asarray(episode_keys).astype(str), return_inverse=True)
    res = paired_differences([(values[c], values[baseline]) for c in conds], ep_idx, resamples, seed)
    base = float(np.nanmean(values[baseline][1]))
    out = {}
    for c, r in zip(conds, res):
        out[c] = {**r.to_dict(), "value": float(np.nanmean(values[c][1])), "baseline": base,
                  "delta_pct": 100.0 * r.delta / base if base else None}
    return out


# ----------------------------------------------------------------------------------------------------------
# the build


@dataclass
class Leaderboard:
    """The built leaderboard: the data of ``leaderboard.json`` and the submissions behind it."""

    data: dict[str, Any]
    checks: list[SubmissionCheck]

    @property
    def n_cached(self) -> int:
        return sum(c.cached for c in self.checks)


def list_submissions(submissions_dir: str | Path) -> list[Path]:
    """The submission folders (every non-hidden sub-folder), sorted by name."""
    d = Path(submissions_dir).expanduser()
    if not d.is_dir():
        raise SubmissionError("submissions folder not found", where=str(d),
                              fix="point at a folder holding one sub-folder per submission")
    subs = sorted(p for p in d.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not subs:
        raise SubmissionError("the folder holds no submission folders", where=str(d),
                              fix="put each submission (submission.json and its predictions files) in its own sub-folder")
    return subs


def find_gt(submissions: Sequence[Path], gt_dir: str | Path | None) -> GroundTruth:
    """``gt_dir``, or the registered bundle of the protocol most submissions name (one file per submission is read).

    A submission on another protocol is then refused with ``protocol_mismatch``; it never picks the bundle.
    """
    from collections import Counter

    from ..submission import load_gt, lookup_gt, read_protocol_id, registered_gt

    if gt_dir is not None:
        return load_gt(gt_dir)
    votes: Counter[str] = Counter()
    for sub in submissions:
        pid = next((p for p in map(read_protocol_id, predictions_files(sub)) if p is not None), None)
        if pid is not None:
            votes[pid] += 1
    if not votes:
        raise SubmissionError("no predictions file names a protocol, so the ground truth cannot be found",
                              where=str(Path(submissions[0]).parent), fix="pass --gt GT_DIR")
    ranked = sorted(votes.items(), key=lambda kv: (-kv[1], kv[0]))
    for pid, _ in ranked:
        if registered_gt(pid) is not None:
            return load_gt(lookup_gt(pid))
    return load_gt(lookup_gt(ranked[0][0]))  # raises with the fix


def _metrics_view(summary: dict[str, Any], condition: str) -> dict[str, Any] | None:
    pc = summary["per_condition"].get(condition)
    if pc is None:
        return None
    return {"metrics": pc["metrics"], "std": pc["metrics_std"], "seeds": pc["seeds"],
            "per_seed": pc["per_seed"], "coverage": pc["coverage"]}


def _entry_id(i: int, name: str) -> str:
    """An HTML-safe id that sorts like the folder order (``s007-my-model``)."""
    return f"s{i:03d}-" + (re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-")[:40] or "submission")


def build_leaderboard(submissions_dir: str | Path, gt_dir: str | Path | None = None, metric: str = DEFAULT_METRIC,
                      resamples: int = 10_000, seed: int = 0, cache_dir: str | Path | None = None,
                      figures: bool = True, build_time: str | None = None,
                      progress: Callable[[str], None] | None = None) -> Leaderboard:
    """Check, score and rank every submission; nothing is written (see ``write_site``).

    Args:
        submissions_dir: one sub-folder per submission.
        gt_dir: the ground-truth bundle (default: the one registered for the files' protocol id).
        metric: the primary metric (a ``VALUE_KEYS`` name).
        resamples, seed: of the paired bootstrap (at least ``scoring.MIN_RESAMPLES``).
        cache_dir: where scored submissions are kept (default ``default_cache_dir()``).
        figures: embed each submission's figures (needs matplotlib, the ``[plots]`` extra).
        build_time: shown in the footer; None leaves it out (the page bytes then depend only on the inputs).
    """
    from ..scoring import check_bootstrap_options

    check_metric(metric)
    check_bootstrap_options(resamples, seed)
    subs = list_submissions(submissions_dir)
    gt = find_gt(subs, gt_dir)
    cache = ensure_dir(Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir())
    if figures and not _plots_available():
        figures = False
        if progress is not None:
            progress("figures left out: matplotlib is not installed (pip install \"spvtp-bench[plots]\")")
    checks = []
    for sub in subs:
        chk = check_submission(sub, gt, cache, keys=(metric,))
        checks.append(chk)
        if progress is not None:
            progress(f"{chk.name}: {'ranked' if chk.ok else f'{len(chk.issues)} problem(s)'}"
                     + (" (cached)" if chk.cached else ""))
            for n in chk.notes:
                progress(f"  {n}")
    valid = [(i, c) for i, c in enumerate(checks) if c.ok]
    scored: list[tuple[int, VariantScore]] = [(i, c.primary_score) for i, c in valid if c.primary_score is not None]
    ids = {i: _entry_id(i, c.name) for i, c in enumerate(checks)}
    scopes = ["all", *[str(s) for s in gt.protocol["scenes"]]]
    conditions = sorted({cond for _, sc in scored for cond in sc.values}, key=_condition_order)
    masks: dict[str, np.ndarray] = {"all": np.ones(len(gt.sample_ids), bool),
                                    **{s: np.asarray(gt.scenes == s, bool) for s in scopes[1:]}}
    rankings: dict[str, Any] = {}
    for cond in conditions:
        having = [(i, sc) for i, sc in scored if cond in sc.values]
        for scope in scopes:
            m = masks[scope]
            vals: list[SeedValues] = []
            means = []
            for _, sc in having:
                seeds, arr = sc.values[cond]
                vals.append((seeds, arr[:, m][..., sc.keys.index(metric)]))
                means.append(sc.summaries[scope]["per_condition"][cond]["metrics"][metric])
            rankings[f"{scope}|{cond}"] = rank_view([ids[i] for i, _ in having], means, vals, gt.episode_keys[m],
                                                    metric, resamples, seed)
    entries = [_entry(ids[i], c, gt, masks, resamples, seed, figures) for i, c in valid]
    invalid = [{"id": ids[i], "folder": c.name, "model": c.model, "issues": [x.to_dict() for x in c.issues]}
               for i, c in enumerate(checks) if not c.ok]
    data = {
        "schema": LEADERBOARD_SCHEMA, "version": LEADERBOARD_VERSION, "tool_version": __version__,
        "protocol_id": gt.protocol_id,
        "protocol": {"n_samples": int(gt.protocol["n_samples"]), "n_episodes": int(gt.protocol["n_episodes"]),
                     "scenes": scopes[1:], "horizon": gt.horizon},
        "built_at": build_time, "primary_metric": metric, "primary_label": metric_label(metric),
        "higher_is_better": higher_is_better(metric),
        "bootstrap": {"resamples": resamples, "seed": seed, "level": 0.95},
        "ranking_rule": RANKING_RULE.format(metric=metric_label(metric), resamples=resamples, seed=seed,
                                            direction="higher" if higher_is_better(metric) else "lower"),
        "metrics": [{"key": k, "label": label, "unit": unit, "decimals": d, "higher_is_better": higher_is_better(k),
                     "main": j < N_MAIN_METRICS} for j, (k, label, unit, d) in enumerate(METRICS)],
        "reliance_conditions": list(RELIANCE_CONDITIONS), "scopes": scopes, "conditions": conditions,
        "phases": _phase_names(entries), "entries": entries, "rankings": rankings, "invalid": invalid,
    }
    return Leaderboard(data, checks)


#: the latest time a footer can show (9999-12-31 23:59:59 UTC)
MAX_EPOCH = 253_402_300_799


def default_build_time() -> str:
    """The footer's build time: ``$SOURCE_DATE_EPOCH`` when set (reproducible builds), else now, in UTC.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is not an integer number of seconds in [0, ``MAX_EPOCH``].
    """
    import datetime

    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not epoch:
        return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    try:
        seconds = parse_int("SOURCE_DATE_EPOCH", epoch, lo=0, hi=MAX_EPOCH)
    except ConfigError as exc:
        raise ConfigError(f"{exc.what} (seconds since 1970-01-01 UTC)", where="environment",
                          fix="set SOURCE_DATE_EPOCH to a Unix time such as $(git log -1 --format=%ct), or unset it") from None
    when = datetime.datetime.fromtimestamp(seconds, datetime.timezone.utc)
    return when.strftime("%Y-%m-%d %H:%M UTC")


def _plots_available() -> bool:
    from . import plots

    return plots.available()


def _condition_order(c: str) -> tuple[int, str]:
    from ..submission import KNOWN_CONDITIONS

    return (KNOWN_CONDITIONS.index(c) if c in KNOWN_CONDITIONS else len(KNOWN_CONDITIONS), c)


def _phase_names(entries: list[dict[str, Any]]) -> list[dict[str, str]]:
    """The phase switch's options that some entry has, in ``PHASE_GROUPS`` order."""
    have = {n for e in entries for n in (e.get("phases") or {})}
    return [{"key": k, "label": label} for k, label in PHASE_GROUPS if k in have]


#: the phase switch's groups: (key, label, file, path into the file's JSON below the condition level)
PHASE_GROUPS: tuple[tuple[str, str], ...] = (
    ("phase/approach", "Approach"), ("phase/pre_grasp", "Pre-grasp"), ("phase/grasp", "Grasp/occl."),
    ("phase/transport", "Transport"), ("phase/placement", "Placement"),
    ("task_half/pick", "Pick (task half)"), ("task_half/place", "Place (task half)"),
    ("contact_window/pick", "Pick (contact ±15)"), ("contact_window/place", "Place (contact ±15)"),
    ("high_confidence/task_half/pick", "Pick (task half, high-conf.)"),
    ("high_confidence/task_half/place", "Place (task half, high-conf.)"),
    ("high_confidence/contact_window/pick", "Pick (contact ±15, high-conf.)"),
    ("high_confidence/contact_window/place", "Place (contact ±15, high-conf.)"),
)


def read_phase_views(entry: Path) -> dict[str, dict[str, Any]] | None:
    """Per-phase and pick/place metrics of a scored entry (``OUT/phases/``, ``OUT/pick_place/``), else None.

    Returns group key (``PHASE_GROUPS``) -> ``"<scope>|<condition>"`` -> ``{"metrics", "std"}``; pick/place
    groups exist for the ``all`` scope only (the paper's tables are over all scenes).
    """
    out: dict[str, dict[str, Any]] = {}
    try:
        five = strict_json(entry / "phases" / "summary.json")
        for scope, per_cond in five["scopes"].items():
            for cond, per_phase in per_cond.items():
                for phase, block in per_phase.items():
                    out.setdefault(f"phase/{phase}", {})[f"{scope}|{cond}"] = {
                        "metrics": block["metrics"], "std": block["metrics_std"]}
        pp = strict_json(entry / "pick_place" / "summary.json")
        for sub, per_split in pp["subsets"].items():
            for split, per_cond in per_split.items():
                for cond, per_stage in per_cond.items():
                    for stage, block in per_stage.items():
                        key = f"{split}/{stage}" if sub == "all" else f"{sub}/{split}/{stage}"
                        out.setdefault(key, {})[f"all|{cond}"] = {"metrics": block["metrics"],
                                                                  "std": block["metrics_std"]}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return out or None


def _entry(eid: str, chk: SubmissionCheck, gt: GroundTruth, masks: dict[str, np.ndarray], resamples: int, seed: int,
           figures: bool) -> dict[str, Any]:
    """One ranked submission's data; every column of a scope's view comes from that scope's samples (``masks``)."""
    score = chk.primary_score
    assert score is not None and chk.card is not None
    views = {}
    for scope, summary in score.summaries.items():
        for cond in score.values:
            view = _metrics_view(summary, cond)
            if view is not None:
                views[f"{scope}|{cond}"] = view
    fde = {c: (seeds, arr[..., score.keys.index(DEFAULT_METRIC)]) for c, (seeds, arr) in score.values.items()}
    effects = condition_effects(fde, gt.episode_keys, resamples, seed)
    reliance: dict[str, dict[str, Any]] = {}
    for scope, m in masks.items():
        if not any(c in fde for c in RELIANCE_CONDITIONS):
            reliance[scope] = {}
            continue
        per = effects if scope == "all" else condition_effects(
            {c: (seeds, arr[:, m]) for c, (seeds, arr) in fde.items() if c in RELIANCE_CONDITIONS or c == DEFAULT_CONDITION},
            gt.episode_keys[m], resamples, seed)
        reliance[scope] = {c: per[c] for c in RELIANCE_CONDITIONS if c in per}
    others = {}
    for v, other in chk.scores.items():
        if v != chk.primary:  # the primary is chosen: only ranked submissions get an entry
            others[_variant_text(v)] = {c: _metrics_view(other.summaries["all"], c) for c in other.values}
    card = {k: chk.card.get(k) for k in ("model", "authors", "inputs", "parameters", "training_seeds", "link", "notes")}
    first = score.summaries["all"]
    e: dict[str, Any] = {
        "id": eid, "folder": chk.name, "model": chk.model, "card": card, "variant": score.variant,
        "files_model": first["model"], "predictor_options": first.get("predictor_options"),
        "seeds": first["seeds"], "conditions": list(score.values), "views": views,
        "effects": effects, "reliance": reliance,
        "horizon": {c: [[round(float(x), 6) if np.isfinite(x) else None for x in row] for row in h]
                    for c, h in score.horizon.items()},
        "other_variants": others, "phases": read_phase_views(score.entry),
        "files": [_rel(f, chk.directory) for f in score.files], "duplicates": dict(score.duplicates),
    }
    e["figures"] = _figures(e, score, (resamples, seed)) if figures else {}
    return e


def _figures(e: dict[str, Any], score: VariantScore, bootstrap: tuple[int, int]) -> dict[str, str]:
    """Base64 PNGs of the submission's figures, cached in its entry folder (empty without matplotlib)."""
    try:
        from . import plots
    except ImportError:  # pragma: no cover - plots itself imports nothing heavy
        return {}
    if not plots.available():
        return {}
    made: dict[str, Any] = {}
    cond = DEFAULT_CONDITION
    made["horizon"] = lambda: plots.horizon_figure({e["model"]: score.horizon[cond]})
    if e["effects"]:
        made["interventions"] = lambda: plots.interventions_figure({e["model"]: e["effects"]})
    out = {}
    for name, make in made.items():
        tag = sha256_bytes(canonical_json({"name": name, "model": e["model"], "v": plots.PLOTS_VERSION,
                                           "mpl": plots.matplotlib_version(), "bootstrap": list(bootstrap)}))[:16]
        path = score.entry / FIGURES_DIR / f"{name}-{tag}.png"
        stamp = path.with_suffix(".sha256")
        png = None
        try:  # a cached figure is used only when its bytes are the ones drawn
            if not path.is_symlink() and not stamp.is_symlink():
                data = path.read_bytes()
                if hashlib.sha256(data).hexdigest() == stamp.read_text(encoding="ascii").strip():
                    png = data
        except OSError:
            png = None
        if png is None:
            fig = make()
            try:
                for p in (path, stamp):
                    if p.is_symlink():
                        p.unlink()
                plots.save_png(fig, ensure_dir(path.parent) / path.name)
            finally:
                plots.close(fig)
            png = path.read_bytes()
            atomic_write_text(stamp, hashlib.sha256(png).hexdigest() + "\n")
        out[name] = base64.b64encode(png).decode("ascii")
    return out


# ----------------------------------------------------------------------------------------------------------
# the page


def _asset(name: str) -> str:
    from importlib import resources

    return resources.files("spvtp_bench").joinpath("reporting", "site", name).read_text(encoding="utf-8")


def embed_json(obj: Any) -> str:
    """JSON that is safe inside a ``<script>`` element: ``<``, ``>`` and ``&`` written as ``\\u`` escapes."""
    text = json.dumps(obj, sort_keys=True, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    return (text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
            .replace("\u2028", "\\u2028").replace("\u2029", "\\u2029"))


def _e(x: Any) -> str:
    return html.escape("" if x is None else str(x), quote=True)


def _fmt(v: Any, d: int) -> str:
    return "–" if v is None else f"{v:.{d}f}"


def _params(n: Any) -> str:
    if not isinstance(n, int):
        return "not stated"
    for div, unit in ((1e9, "B"), (1e6, "M"), (1e3, "k")):
        if n >= div:
            return f"{n / div:.1f}{unit} ({n:,})"
    return str(n)


def _files_text(e: dict[str, Any]) -> str:
    text = ", ".join(e["files"])
    dup = e.get("duplicates") or {}
    if dup:
        text += "; counted once: " + ", ".join(f"{f} (the rows of {k})" for f, k in dup.items())
    return text


def _detail(e: dict[str, Any], data: dict[str, Any]) -> str:
    card = e["card"]
    link = card.get("link")
    rows = [("Authors / lab", _e(card.get("authors"))),
            ("Inputs", _e(", ".join(card.get("inputs") or [])) or "none stated"),
            ("Parameters", _e(_params(card.get("parameters")))),
            ("Training seeds", _e(", ".join(str(s) for s in card.get("training_seeds") or []) or "not stated")),
            ("Prompt variant", _e(e["variant"] or "(not recorded)")),
            ("Model name in the files", _e(e["files_model"])),
            ("Link", f'<a href="{_e(link)}" rel="noopener noreferrer nofollow">{_e(link)}</a>' if link else "none"),
            ("Files", _e(_files_text(e)))]
    parts = [f'<section class="detail" id="{_e(e["id"])}">', f"<h3>{_e(e['model'])}</h3>",
             '<table class="card">' + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"]
    if card.get("notes"):
        parts.append(f'<p class="notes">{_e(card["notes"])}</p>')
    keys = [(m["key"], m["label"], m["decimals"]) for m in data["metrics"]]
    view = e["views"].get(f"all|{DEFAULT_CONDITION}")
    if view is not None:
        head = "".join(f"<th>{_e(label)}</th>" for _, label, _ in keys)
        body = ""
        for ps in view["per_seed"]:
            seed = "none" if ps["seed"] is None else ps["seed"]
            body += f"<tr><td>{_e(seed)}</td>" + "".join(f"<td>{_fmt(ps['metrics'][k], d)}</td>" for k, _, d in keys) + "</tr>"
        parts.append(f"<h4>Per seed (all scenes, correct prompt)</h4><div class=\"scroll\"><table class=\"seeds\">"
                     f"<tr><th>seed</th>{head}</tr>{body}</table></div>")
    if e["effects"]:
        body = ""
        for c, r in e["effects"].items():
            mark = " excl" if r["excludes_zero"] else ""
            pct = "–" if r["delta_pct"] is None else f"{r['delta_pct']:+.1f}%"
            body += (f"<tr><td>{_e(c)}</td><td>{r['value']:.2f}</td><td class=\"delta{mark}\">{r['delta']:+.2f}</td>"
                     f"<td>[{r['ci_low']:+.2f}, {r['ci_high']:+.2f}]</td><td>{pct}</td></tr>")
        parts.append("<h4>Prompt conditions (FDE cm, change against the correct prompt, 95% paired bootstrap)</h4>"
                     "<table class=\"effects\"><tr><th>condition</th><th>FDE</th><th>ΔFDE</th><th>95% CI</th>"
                     f"<th>Δ%</th></tr>{body}</table>")
    for v, per in e["other_variants"].items():
        main = per.get(DEFAULT_CONDITION) or next(iter(per.values()))
        if main is None:
            continue
        cells = "".join(f"<td>{_fmt(main['metrics'][k], d)}</td>" for k, _, d in keys)
        parts.append(f"<h4>Other variant: {_e(v)} (not ranked)</h4><div class=\"scroll\"><table class=\"seeds\">"
                     f"<tr>{''.join(f'<th>{_e(label)}</th>' for _, label, _ in keys)}</tr><tr>{cells}</tr></table></div>")
    figs = e.get("figures") or {}
    if figs:
        parts.append('<div class="figures">' + "".join(
            f'<figure><img alt="{_e(name)} figure of {_e(e["model"])}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{_e(name)}</figcaption></figure>" for name, b64 in figs.items()) + "</div>")
    else:
        parts.append('<p class="muted">Figures not available (build with matplotlib, the [plots] extra).</p>')
    parts.append('<p><a href="#top">back to the table</a></p></section>')
    return "\n".join(parts)


def _invalid(data: dict[str, Any]) -> str:
    if not data["invalid"]:
        return ""
    items = []
    for s in data["invalid"]:
        lis = "".join(f"<li><code>[{_e(i['code'])}]</code> {_e(i['file'])}: {_e(i['message'])} "
                      f"<span class=\"fix\">(fix: {_e(i['fix'])})</span></li>" for i in s["issues"])
        items.append(f'<li class="invalid-sub" id="{_e(s["id"])}"><strong>{_e(s["model"])}</strong> '
                     f"(folder {_e(s['folder'])})<ul>{lis}</ul></li>")
    return (f"<section id=\"invalid\"><h2>Not ranked ({len(data['invalid'])})</h2>"
            "<p>These submissions were refused; each line is what <code>spvtp-bench submit-check</code> prints.</p>"
            f"<ul>{''.join(items)}</ul></section>")


def public_data(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` as ``leaderboard.json`` and the page embed it: each entry's figures by name only (the PNGs are
    in the page's detail sections)."""
    return {**data, "entries": [{**e, "figures": sorted(e.get("figures") or {})} for e in data["entries"]]}


#: the template's slots: ``/*CSS*/``, ``/*JS*/`` and ``@@NAME@@``
_SLOT = re.compile(r"/\*(CSS|JS)\*/|@@([A-Z]+)@@")


def fill_template(template: str, slots: dict[str, str]) -> str:
    """Every slot of ``template`` replaced in one pass over the template only: text put into a slot (a model
    name ``@@DETAILS@@``, CSS or JavaScript holding a slot's spelling) is never searched again.

    Raises:
        KeyError: the template names a slot ``slots`` lacks.
    """
    return _SLOT.sub(lambda m: slots[m.group(1) or m.group(2)], template)


def render_page(data: dict[str, Any]) -> str:
    """The self-contained HTML page: inline CSS and JavaScript, the data embedded, nothing fetched."""
    built = f" · built {_e(data['built_at'])}" if data.get("built_at") else ""
    main = data["rankings"].get(f"all|{DEFAULT_CONDITION}", {}).get("order", [])
    ranked = sorted(data["entries"], key=lambda e: (main.index(e["id"]) if e["id"] in main else len(main), e["id"]))
    details = "\n".join(_detail(e, data) for e in ranked)
    return fill_template(_asset("leaderboard.html"), {
        "CSS": _asset("leaderboard.css"), "JS": _asset("leaderboard.js"),
        "DATA": embed_json(public_data(data)), "RULE": _e(data["ranking_rule"]), "DETAILS": details,
        "INVALID": _invalid(data),
        "FOOTER": f"protocol {_e(data['protocol_id'])} · spvtp-bench {_e(data['tool_version'])}{built}",
        "SUMMARY": _e(f"{len(data['entries'])} ranked, {len(data['invalid'])} not ranked; "
                      f"{data['protocol']['n_samples']} validation samples in {data['protocol']['n_episodes']} episodes"),
    })


def write_site(board: Leaderboard, out: str | Path) -> tuple[Path, Path]:
    """Write ``OUT/index.html`` and ``OUT/leaderboard.json`` atomically; returns both paths."""
    d = ensure_dir(out)
    page, js = d / "index.html", d / "leaderboard.json"
    atomic_write_json(js, public_data(board.data))
    atomic_write_text(page, render_page(board.data))
    return page, js
