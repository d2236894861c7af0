"""The leaderboard's build: check and score every submission (``check_submission``), rank each view with tiers
(``reporting.ranking``), and collect the data of ``leaderboard.json`` (``build_leaderboard``). The rules are in
``protocols/leaderboard.md`` and ``RANKING_RULE``; the page is ``leaderboard.site``.
"""

from __future__ import annotations

import base64
import hashlib
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ... import __version__
from ...errors import ConfigError, SubmissionError
from ...io import atomic_write_text, canonical_json, ensure_dir, refuse_cache_location, sha256_bytes
from ...metrics.core import VALUE_KEYS
from ...submission import DEFAULT_CONDITION, GroundTruth, Issue
from ...values import parse_int, quote
from ...wording import METRIC_COLUMNS, N_MAIN_COLUMNS, condition_key, higher_is_better, metric_label
from ..ranking import SeedValues, condition_effects, rank_view
from ..submissions import (
    SUBMISSION_FILE,
    SubmissionCheck,
    VariantScore,
    _clip,
    _display_name,
    _file_keys,
    _issue,
    _relative,
    _variant_text,
    drop_identical_duplicates,
    inspect_submission,
    predictions_files,
)
from .cache import FIGURES_DIR, default_cache_dir, read_entry, score_cached, strict_json

LEADERBOARD_SCHEMA = "spvtp-leaderboard"
#: 2: ``reliance`` per scope (each scene's prompt-reliance columns from that scene's samples), ``duplicates``
LEADERBOARD_VERSION = 2
DEFAULT_METRIC = "fde_cm"
#: the prompt-reliance columns: FDE change under these conditions against the correct prompt
RELIANCE_CONDITIONS = ("shuffle-target", "swap", "missing-target")
#: how many of ``wording.METRIC_COLUMNS`` the table shows before the prompt-reliance columns
N_MAIN_METRICS = N_MAIN_COLUMNS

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


def check_metric(metric: str) -> str:
    """Refuse a primary metric that is not one of the paper's (``VALUE_KEYS``), with a close name."""
    if metric not in VALUE_KEYS:
        import difflib

        close = difflib.get_close_matches(metric, VALUE_KEYS, 1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise SubmissionError(f"unknown primary metric {quote(metric, 80)}", fix=f"{hint}use one of {', '.join(VALUE_KEYS)}")
    return metric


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
    check_cache_dir(cache_dir, d, "the submission folder")
    inspected = inspect_submission(d)
    if gt_dir is None and inspected.issues and not named_protocols([d]):
        inspected.notes.append("not validated against a ground truth: no readable predictions file names a "
                               "protocol (fix the problems above, or pass --gt GT_DIR)")
        return _finish(inspected)
    gt = find_gt([d], gt_dir)  # several protocol ids named in the folder: refused, as by the leaderboard
    cache = ensure_dir(Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir())
    return check_submission(d, gt, cache, inspected=inspected)


def check_cache_dir(cache_dir: str | Path | None, submissions: str | Path,
                    kind: str = "the submissions folder") -> None:
    """Refuse a scoring cache inside a ground-truth bundle, a data root, or the submissions (or the one submission)
    the build reads (cache files there would become part of a submission), or one that holds them.

    Raises:
        OutputError: naming the folder and ``--cache-dir``.
    """
    refuse_cache_location(cache_dir if cache_dir is not None else default_cache_dir(), "scoring cache",
                          inside_of=[(Path(submissions).expanduser(), kind)])


@dataclass
class Leaderboard:
    """The built leaderboard: the data of ``leaderboard.json`` and the submissions behind it."""

    data: dict[str, Any]
    checks: list[SubmissionCheck]
    #: the submissions folder it was built from (``write_site`` refuses to write into it)
    submissions_dir: Path | None = None

    @property
    def n_cached(self) -> int:
        return sum(c.cached for c in self.checks)


@dataclass
class SubmissionEntries:
    """What a submissions folder holds: submission folders, symbolic links (refused, never followed) and other
    entries that are no submission (plain files: skipped, said). Hidden entries are left out. Each sorted."""

    folders: list[Path]
    links: list[Path]
    others: list[Path]


def submission_entries(submissions_dir: str | Path) -> SubmissionEntries:
    """The entries of a submissions folder, sorted by name (see ``SubmissionEntries``).

    Raises:
        SubmissionError: the folder does not exist, or holds neither a submission folder nor a link.
    """
    d = Path(submissions_dir).expanduser()
    if not d.is_dir():
        raise SubmissionError("submissions folder not found", where=str(d),
                              fix="point at a folder holding one sub-folder per submission")
    entries = sorted(p for p in d.iterdir() if not p.name.startswith("."))
    out = SubmissionEntries([p for p in entries if p.is_dir() and not p.is_symlink()],
                            [p for p in entries if p.is_symlink()],
                            [p for p in entries if not p.is_symlink() and not p.is_dir()])
    if not out.folders and not out.links:
        raise SubmissionError("the folder holds no submission folders", where=str(d),
                              fix="put each submission (submission.json and its predictions files) in its own sub-folder")
    return out


def list_submissions(submissions_dir: str | Path) -> list[Path]:
    """The submission folders (every non-hidden sub-folder that is not a symbolic link), sorted by name."""
    return submission_entries(submissions_dir).folders


def linked_submission(link: Path) -> SubmissionCheck:
    """The refusal of an entry of the submissions folder that is a symbolic link: it is never followed (a link to
    ``/`` would have the build walk the file system), so nothing of it is read."""
    chk = SubmissionCheck(_display_name(link.name), link, None, [_issue(
        "linked_submission", "the submission is a symbolic link, which the leaderboard does not follow",
        "put the submission folder itself into the submissions folder (copy it, do not link it)", link)])
    return _finish(chk)


#: how many protocol ids the "several protocols" refusal quotes
SHOWN_PROTOCOLS = 3


def named_protocols(submissions: Sequence[Path]) -> list[str]:
    """Every ``spvtp.protocol_id`` the submissions' predictions files name (all files are read), sorted."""
    from ...submission import read_protocol_id

    return sorted({p for sub in submissions for p in map(read_protocol_id, predictions_files(sub)) if p is not None})


def find_gt(submissions: Sequence[Path], gt_dir: str | Path | None) -> GroundTruth:
    """``gt_dir``, or the registered bundle of the one protocol the submissions' files name.

    Submissions never choose the protocol against each other: when their files name more than one protocol id,
    nothing is guessed (no vote, no order) and the build is refused with "pass --gt GT_DIR". A submission on
    another protocol than ``gt_dir``'s is refused with ``protocol_mismatch``.

    Raises:
        SubmissionError: no file names a protocol, or the files name several.
    """
    from ...submission import load_gt, lookup_gt

    if gt_dir is not None:
        return load_gt(gt_dir)
    where = str(Path(submissions[0]).parent)
    pids = named_protocols(submissions)
    if not pids:
        raise SubmissionError("no predictions file names a protocol, so the ground truth cannot be found",
                              where=where, fix="pass --gt GT_DIR")
    if len(pids) > 1:
        shown = ", ".join(quote(p, 70) for p in pids[:SHOWN_PROTOCOLS])
        more = f" and {len(pids) - SHOWN_PROTOCOLS:,} more" if len(pids) > SHOWN_PROTOCOLS else ""
        raise SubmissionError(f"the predictions files name {len(pids):,} protocol ids ({shown}{more}), so the "
                              "ground truth is not chosen from them", where=where,
                              fix="pass --gt GT_DIR (the bundle of the protocol the leaderboard ranks)")
    return load_gt(lookup_gt(pids[0]))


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
    from ...scoring import check_bootstrap_options

    check_metric(metric)
    check_bootstrap_options(resamples, seed)
    found = submission_entries(submissions_dir)
    subs = found.folders
    check_cache_dir(cache_dir, submissions_dir)
    if not subs:
        raise SubmissionError("the folder holds no submission folders (only symbolic links, which are not followed)",
                              where=str(Path(submissions_dir).expanduser()),
                              fix="put each submission folder itself into the submissions folder")
    gt = find_gt(subs, gt_dir)
    cache = ensure_dir(Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir())
    if figures and not _plots_available():
        figures = False
        if progress is not None:
            progress("figures left out: matplotlib is not installed (pip install \"spvtp-bench[plots]\")")
    if progress is not None:
        for other in found.others:
            progress(f"skipped {_display_name(other.name)}: not a folder (each submission is a sub-folder)")
    checks = []
    for sub in sorted([*subs, *found.links], key=lambda p: p.name):
        chk = check_submission(sub, gt, cache, keys=(metric,)) if sub in subs else linked_submission(sub)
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
    conditions = sorted({cond for _, sc in scored for cond in sc.values}, key=condition_key)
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
        "metrics": [{"key": c.key, "label": c.label, "unit": c.unit, "decimals": c.decimals,
                     "higher_is_better": higher_is_better(c.key), "main": j < N_MAIN_METRICS}
                    for j, c in enumerate(METRIC_COLUMNS)],
        "reliance_conditions": list(RELIANCE_CONDITIONS), "scopes": scopes, "conditions": conditions,
        "phases": _phase_names(entries), "entries": entries, "rankings": rankings, "invalid": invalid,
    }
    return Leaderboard(data, checks, Path(submissions_dir).expanduser())


#: the latest time a footer can show (9999-12-31 23:59:59 UTC)
MAX_EPOCH = 253_402_300_799


def default_build_time() -> str:
    """The footer's build time: ``$SOURCE_DATE_EPOCH`` when set (reproducible builds), else now, in UTC.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is not an integer number of seconds in [0, ``MAX_EPOCH``] written in
            ASCII digits only (``^[0-9]+$``: no sign, no space, no other script's digits); empty counts as unset.
    """
    import datetime

    epoch = os.environ.get("SOURCE_DATE_EPOCH", "")
    if not epoch:
        return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    try:
        if not re.fullmatch(r"[0-9]+", epoch):  # ASCII digits only: no sign, space or other scripts' digits
            raise ConfigError(f"SOURCE_DATE_EPOCH must be an integer written in ASCII digits, got {quote(epoch)}")
        seconds = parse_int("SOURCE_DATE_EPOCH", epoch, lo=0, hi=MAX_EPOCH)
    except ConfigError as exc:
        raise ConfigError(f"{exc.what} (seconds since 1970-01-01 UTC)", where="environment",
                          fix="set SOURCE_DATE_EPOCH to a Unix time such as $(git log -1 --format=%ct), or unset it") from None
    when = datetime.datetime.fromtimestamp(seconds, datetime.timezone.utc)
    return when.strftime("%Y-%m-%d %H:%M UTC")


def _plots_available() -> bool:
    from .. import figures

    return figures.available()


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
        from .. import figures as plots
    except ImportError:  # pragma: no cover - figures itself imports nothing heavy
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
