"""The ground-truth bundle, the predictions contract and its validation.

Scoring needs only a ground-truth bundle (``samples.parquet``, ``episodes.parquet``, ``protocol.json``) and a
predictions file: no video, no torch. See ``protocols/predictions.md``.

- ``bundle``: build, write, load and hash the ground truth; the local registry of bundles by protocol id.
- ``contract``: what a predictions file holds, the table of value rules, ``write_predictions``.
- ``validate``: one pass of those rules over predictions files, against a bundle (``validate_predictions``).

The names below are the public ones; import them from here.
"""

from .bundle import (
    EPISODE_COLUMNS,
    GT_FORMAT,
    GT_VERSION,
    PARAM_FIELDS,
    PROTOCOL_FIELDS,
    REGISTRY_FILE,
    SAMPLE_COLUMNS,
    STORE_ENV,
    UNHASHED_PROTOCOL_FIELDS,
    GroundTruth,
    build_gt,
    bundle_sha256,
    dataset_protocol_id,
    gt_content,
    load_gt,
    lookup_gt,
    make_protocol_id,
    protocol_params,
    register_gt,
    registered_gt,
    registry_path,
    source_sha256,
    store_dir,
    write_gt,
)
from .contract import (
    ACTION_DIM,
    CONTRACT_RULES,
    DEFAULT_CONDITION,
    DRAWN_VARIANTS,
    GRIPPER_MAX_M,
    KNOWN_CONDITIONS,
    META_MODEL,
    META_NOTES,
    META_PREDICTOR_OPTIONS,
    META_PROTOCOL,
    META_TEXT_LIMITS,
    META_TOOL,
    META_VARIANT,
    check_actions_batch,
    contract_masks,
    read_protocol_id,
    write_predictions,
)
from .validate import Issue, Predictions, ValidationReport, validate_predictions

__all__ = [
    "ACTION_DIM", "CONTRACT_RULES", "DEFAULT_CONDITION", "DRAWN_VARIANTS", "EPISODE_COLUMNS", "GRIPPER_MAX_M", "GT_FORMAT", "GT_VERSION",
    "KNOWN_CONDITIONS", "META_MODEL", "META_NOTES", "META_PREDICTOR_OPTIONS", "META_PROTOCOL", "META_TEXT_LIMITS",
    "META_TOOL", "META_VARIANT", "PARAM_FIELDS", "PROTOCOL_FIELDS", "REGISTRY_FILE", "SAMPLE_COLUMNS", "STORE_ENV",
    "UNHASHED_PROTOCOL_FIELDS", "GroundTruth", "Issue", "Predictions", "ValidationReport", "build_gt",
    "bundle_sha256", "check_actions_batch", "contract_masks", "dataset_protocol_id", "gt_content", "load_gt",
    "lookup_gt", "make_protocol_id", "protocol_params", "read_protocol_id", "register_gt", "registered_gt",
    "registry_path", "source_sha256", "store_dir", "validate_predictions", "write_gt", "write_predictions",
]
