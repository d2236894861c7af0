"""One submission folder: its model card (``submission.json``), its predictions files grouped by prompt variant, the
identical duplicates among them, and the ranked variant; read as the leaderboard, ``submit-check`` and ``plot``
read a folder (nothing is scored here).

A submission is data: its card's text fields are one-line printable text, every message quotes at most
``values.QUOTE_LIMIT`` characters of a value, and symbolic links whose target lies outside the submission's
folder are refused, never followed.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..io import MAX_JSON_DEPTH, JSONShapeError, canonical_json, loads_json
from ..submission import (
    DEFAULT_CONDITION,
    META_MODEL,
    META_PREDICTOR_OPTIONS,
    META_PROTOCOL,
    META_VARIANT,
    Issue,
)
from ..values import QUOTE_LIMIT, control_characters, quote
from ..wording import fmt_cell

SUBMISSION_FILE = "submission.json"
#: a model card larger than this is refused unread
MAX_CARD_BYTES = 1 << 20
#: the card's free-text field, where line breaks and tabs are allowed (every other control character is refused)
MULTILINE_FIELDS = ("notes",)
#: the most characters of one message (a refusal line, a fix) kept from whatever produced it
MAX_MESSAGE = 600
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
    "linked_submission": "the submission folder is a symbolic link (never followed)",
}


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
            fde = fmt_cell(m.get("fde_cm"), 2) + (f" ± {fmt_cell(sd['fde_cm'], 2)}" if sd.get("fde_cm") is not None else "")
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
        card = loads_json(path.read_text(encoding="utf-8"))
    except JSONShapeError as exc:  # refused before the parser and the schema recurse into it
        return None, [_issue("invalid_card", f"{SUBMISSION_FILE}: {exc}",
                             "write the card's fields as protocols/submission.schema.json gives them, nested at most "
                             f"{MAX_JSON_DEPTH} levels deep", path)]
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
