"""A static leaderboard: a folder of submissions in, one self-contained ``index.html`` and ``leaderboard.json`` out.

A submission is a folder: ``submission.json`` (the model card, ``submission.schema.json``) and the predictions
files of one model (``*.parquet``, any depth; per seed, per condition, per prompt variant). Every submission is
checked and scored by the code a user runs locally (``submission.validate_predictions``, ``scoring``), and
significance tiers come from the hierarchical paired bootstrap (``stats.bootstrap.paired_bootstrap``) paired as
``spvtp-bench compare`` pairs two models. The rules are in ``protocols/leaderboard.md`` and ``RANKING_RULE``.

Scoring results are cached per submission variant (``OUT`` of ``scoring.write_outputs`` plus a verdict), keyed
by the predictions files' names and bytes, the protocol id, the ground-truth bundle's hash and the tool version,
so an unchanged submission is never scored twice. Every entry carries the sha256 of each of its files and is
checked on every read: a damaged or stale entry is a miss (rescored, said once), never trusted. The hashes detect
damage, not tampering by someone who can write the build machine's cache folder (out of a submitter's reach).

A submission is data: its card's text fields are one-line printable text, every message quotes at most
``values.QUOTE_LIMIT`` characters of a value, paths are shown relative to the submissions folder, and symbolic
links whose target lies outside the submission's folder are refused, never followed.

- ``build``: check, score and rank every submission; the data of ``leaderboard.json``.
- ``cache``: the self-verifying scoring cache, one entry per submission variant.
- ``site``: the page (``site/``: its HTML template, CSS and JavaScript).

A submission folder is read by ``reporting.submissions``, the tiers come from ``reporting.ranking``; the names
below are the public ones, whatever module they live in.
"""

from ...wording import higher_is_better, metric_label
from ..ranking import PairResult, SeedValues, condition_effects, paired_differences, rank_view, tier_ranks, tiers
from ..submissions import (
    CODES,
    MAX_CARD_BYTES,
    MAX_MESSAGE,
    MULTILINE_FIELDS,
    SUBMISSION_FILE,
    SubmissionCheck,
    VariantScore,
    drop_identical_duplicates,
    group_by_variant,
    inspect_submission,
    predictions_files,
    read_card,
    rows_digest,
    scan_folder,
)
from ..text import METRICS
from .build import (
    DEFAULT_METRIC,
    LEADERBOARD_SCHEMA,
    LEADERBOARD_VERSION,
    MAX_EPOCH,
    N_MAIN_METRICS,
    PHASE_GROUPS,
    RANKING_RULE,
    RELIANCE_CONDITIONS,
    Leaderboard,
    SubmissionEntries,
    build_leaderboard,
    check_cache_dir,
    check_folder,
    check_metric,
    check_submission,
    default_build_time,
    find_gt,
    list_submissions,
    named_protocols,
    read_phase_views,
    submission_entries,
)
from .cache import (
    CACHE_VERSION,
    ENTRY_FILE,
    FIGURES_DIR,
    _entry_content,
    cache_key,
    default_cache_dir,
    read_entry,
    score_cached,
    strict_json,
    verify_entry,
)
from .site import check_site_out, embed_json, fill_template, public_data, render_page, write_site

__all__ = [
    "CACHE_VERSION", "CODES", "DEFAULT_METRIC", "ENTRY_FILE", "FIGURES_DIR", "LEADERBOARD_SCHEMA", "LEADERBOARD_VERSION",
    "MAX_CARD_BYTES", "MAX_EPOCH", "MAX_MESSAGE", "METRICS", "MULTILINE_FIELDS", "N_MAIN_METRICS", "PHASE_GROUPS",
    "RANKING_RULE", "RELIANCE_CONDITIONS", "SUBMISSION_FILE", "Leaderboard", "PairResult", "SeedValues",
    "SubmissionCheck", "SubmissionEntries", "VariantScore", "_entry_content", "build_leaderboard", "cache_key",
    "check_cache_dir", "check_folder",
    "check_metric", "check_site_out", "check_submission", "condition_effects", "default_build_time", "default_cache_dir",
    "drop_identical_duplicates", "embed_json", "fill_template", "find_gt", "group_by_variant", "higher_is_better",
    "inspect_submission", "list_submissions", "metric_label", "named_protocols", "paired_differences", "predictions_files",
    "public_data", "rank_view", "read_card", "read_entry", "read_phase_views", "render_page", "rows_digest",
    "scan_folder", "score_cached", "strict_json", "submission_entries", "tier_ranks", "tiers", "verify_entry", "write_site",
]
