"""EgoSPT as a LeRobot v3 dataset, written through LeRobot's own writer (``spvtp-bench export lerobot``).

One LeRobot frame per strided step, so a policy's chunk of H = 16 actions spans exactly the protocol's
horizon, at ``fps = source fps / stride`` (10 for EgoSPT's 30 fps and stride 3). For an episode of M strided
steps, LeRobot frame j is strided step j, j = 0 .. M-2 (``frame_index`` = the protocol's step t)::

    observation.images.camera       video (S, S, 3)  the harness's frame of step j (decoded, --resize to S x S)
    observation.images.first_frame  image (S, S, 3)  valid frame 0 as the harness renders it for --variant
                                                     (boxes drawn for the visual variants), lossless PNG
    observation.state               float32 (10,)    [x, y, z (m), rot6d (6), gripper width (m)] of step j,
                                                     in the end-effector frame of step 0
    action                          float32 (10,)    observation.state of step j + 1 (the next step's pose)
    observation.prompt.object       float32 (4,)     normalised [x1, y1, x2, y2] the variant gives as
    observation.prompt.target       float32 (4,)     coordinates; zeros where it gives none (``point``: the
                                                     centre as a zero-size box [cx, cy, cx, cy])
    observation.prompt.mask         float32 (2,)     1 where the object / target coordinates are present, else 0
                                                     (float, not bool: LeRobot normalises every state-like feature)
    observation.environment_state   float32 (10,)    the three above in one vector, [object, target, mask]:
                                                     LeRobot's ENV input, the one ACT and Diffusion Policy read
                                                     beside observation.state (they ignore other state keys)
    egospt.episode                  string           the episode key ``<scene>/<task>/<episode>``
    egospt.split                    string           ``train`` or ``val``, from the manifest
    egospt.raw_frame                int64            the raw video frame of step j, ``valid_indices[stride j]``
    task                            (LeRobot's)      the task name of the episode key, e.g. ``put_fork1_to_plate1``

The state frame. The stored poses are in each recording's own world frame (the tracking origin), which is an
arbitrary rigid transform away from any other recording's and from any robot's base, so a policy cannot act
in it. The end-effector frame at the episode's first strided step (valid frame 0, the frame the prompts were
drawn on) is one a robot can reproduce: take the gripper pose at the start of a rollout as the origin. So
``state_j = T_0^{-1} T_j`` (step 0 is the identity, ``[0, 0, 0, 1, 0, 0, 0, 1, 0, g_0]`` up to rounding). Nothing of the
protocol is lost: ``T_t^{-1} T_{t+h} = state_t^{-1} state_{t+h}``, so the 16 actions from frame t give the
protocol's target chunk ``a_{t+1..t+16}`` of sample t (``tests/interop`` checks it within float32 rounding).

The last strided step has no next pose, so it is no frame: every action is a recorded pose, never a padded
one, and the last sample of the protocol (t = M-1-H) still gets its full chunk. LeRobot's timestamps are
``frame_index / fps``, nominal: ``valid_indices`` may skip a raw frame, ``egospt.raw_frame`` keeps the truth.

Splits: training episodes come first, then validation episodes (each sorted by key), and ``meta/info.json``
says so (``"splits": {"train": "0:n", "val": "n:N"}``); every frame names its split and episode as well. The
export writes into a hidden sibling folder and renames it into place when LeRobot has finalised it, with
``meta/spvtp_export.json`` (what was exported from which inputs, by which versions) beside LeRobot's metadata,
so ``--out`` is either absent, a finished export, or untouched.

The other direction, serving a policy trained on an export (``--predictor lerobot``,
``spvtp_baselines.lerobot_policy``), uses the pure-numpy helpers of the section "the other direction":
``policy_input_specs`` (the features a policy may take), ``boxes_from_prompts`` (a batch's prompts as the export
stores them) and ``relative_actions`` (predicted states to the protocol's actions, ``state_t^{-1} state_{t+h}``).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..data.config import SampleConfig
from ..data.dataset import SPLITS, EgoSPTDataset
from ..data.episodes import Episode
from ..data.layout import Annotation
from ..data.manifest import SplitManifest, load_manifest
from ..data.samples import episode_states
from ..errors import ConfigError, DataError, OutputError
from ..geometry import actions_from_relative, pose_from_action, relative_pose
from ..harness.first_frame import FirstFrames
from ..harness.prompts import Prompts, check_variant, coordinate_prompts
from ..io import (
    atomic_write_json,
    canonical_json,
    check_output_path,
    ensure_dir,
    refuse_output_over_inputs,
    refuse_protected_output,
    sha256_bytes,
)
from ..submission.bundle import source_sha256
from ..types import Float32Array, FloatArray
from ..values import check_text, quote

EXPORT_FORMAT = "spvtp-lerobot-export"
EXPORT_VERSION = 1
#: our record of an export, beside LeRobot's own metadata; its presence marks a finished export
EXPORT_INFO = Path("meta") / "spvtp_export.json"
MIN_LEROBOT = (0, 7)
EXTRA_FIX = "pip install 'spvtp-bench[lerobot]' (the extra needs Python >= 3.12)"
DEFAULT_REPO_ID = "spvtp/egospt"
#: the longest --repo-id (a Hub repository id is at most 96 characters per part)
MAX_REPO_ID = 200
DEFAULT_VARIANT = "vision_bbox_and_bbox"
#: the relative tolerance on ``source fps / stride`` being a whole number (29.97 fps / 3 gives 10 steps/s)
FPS_TOLERANCE = 0.01

CAMERA = "observation.images.camera"
FIRST_FRAME = "observation.images.first_frame"
STATE = "observation.state"
ACTION = "action"
PROMPT_OBJECT = "observation.prompt.object"
PROMPT_TARGET = "observation.prompt.target"
PROMPT_MASK = "observation.prompt.mask"
#: the prompt as LeRobot's environment state (``OBS_ENV_STATE``): ACT, Diffusion Policy and others take this key
#: and ``observation.state`` as their vector inputs and ignore any other ``observation.*`` vector
PROMPT_ENV = "observation.environment_state"
EPISODE_KEY = "egospt.episode"
SPLIT = "egospt.split"
RAW_FRAME = "egospt.raw_frame"
POSE_NAMES = ["x_m", "y_m", "z_m", "r00", "r01", "r02", "r10", "r11", "r12", "gripper_width_m"]
BOX_NAMES = ["x1", "y1", "x2", "y2"]
STATE_FRAME = "end-effector frame at the episode's first strided step (valid frame 0); meters"


class MissingExtraError(ConfigError):
    """An optional part of spvtp-bench whose extra is not installed."""


def _lerobot(module: str, attribute: str | None, what: str) -> Any:
    """``module`` (or its ``attribute``), imported from an installed lerobot >= 0.7, or a one-line
    ``MissingExtraError`` naming the ``[lerobot]`` extra; ``what`` is the part of spvtp-bench that needs it."""
    import importlib

    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        py = f"{sys.version_info.major}.{sys.version_info.minor}"
        raise MissingExtraError(f"{what} needs the [lerobot] extra on Python >= 3.12 (this is Python {py}; "
                                f"importing lerobot failed: {exc})", fix=EXTRA_FIX) from None
    version = lerobot_version()
    if _version_tuple(version) < MIN_LEROBOT:
        raise MissingExtraError(f"lerobot {version} is installed, but {what} needs LeRobot's v3 format, lerobot >= "
                                f"{'.'.join(map(str, MIN_LEROBOT))}", fix=EXTRA_FIX)
    return getattr(mod, attribute) if attribute else mod


def require_lerobot() -> Any:
    """LeRobot's ``LeRobotDataset`` class, or a one-line ``MissingExtraError`` naming the ``[lerobot]`` extra.

    Raises:
        MissingExtraError: lerobot cannot be imported (it needs Python >= 3.12), or is older than 0.7 (the
            v3 dataset format).
    """
    return _lerobot("lerobot.datasets.lerobot_dataset", "LeRobotDataset", "the LeRobot export")


def lerobot_version() -> str:
    """The installed lerobot's version, or ``"unknown"``."""
    from importlib import metadata

    try:
        return metadata.version("lerobot")
    except metadata.PackageNotFoundError:
        return "unknown"


def _version_tuple(version: str) -> tuple[int, ...]:
    parts = []
    for p in version.split(".")[:2]:
        digits = "".join(c for c in p if c.isdigit())
        parts.append(int(digits) if digits else 0)
    return tuple(parts)


# ---- what a frame holds (pure numpy, no LeRobot) ------------------------------------------------------------


def episode_state_action(ep: Episode) -> tuple[Float32Array, Float32Array]:
    """(state (M-1, 10), action (M-1, 10)) float32 of one episode's frames: action j is the state of step j + 1."""
    s = episode_states(ep.strided_poses, ep.strided_gripper_m).astype(np.float32)
    return s[:-1], s[1:]


def prompt_arrays(variant: str, annotation: Annotation) -> tuple[Float32Array, Float32Array, np.ndarray]:
    """(object (4,), target (4,), mask (2,) float32 0/1) of one episode under ``variant``, as the harness gives them.

    The coordinates are ``coordinate_prompts``' (float32, normalised by the source size); a ``point`` variant's
    centre becomes the zero-size box ``[cx, cy, cx, cy]``, a role the variant does not give is zeros.
    """
    po, pt, mask = coordinate_prompts(check_variant(variant), [Prompts(*annotation.normalised())])  # type: ignore[arg-type]

    def as_box(a: np.ndarray) -> Float32Array:
        if a.shape[-1] == 4:
            return a[0].astype(np.float32)
        if a.shape[-1] == 2:
            return np.concatenate([a[0], a[0]]).astype(np.float32)
        return np.zeros(4, np.float32)

    return as_box(po), as_box(pt), mask[0].astype(np.float32)


def prompt_env(prompt_object: np.ndarray, prompt_target: np.ndarray, mask: np.ndarray) -> Float32Array:
    """``observation.environment_state``: ``[object box, target box, mask]`` along the last axis, float32."""
    return np.concatenate([np.asarray(a, np.float32) for a in (prompt_object, prompt_target, mask)], axis=-1)


def lerobot_features(image_size: int) -> dict[str, dict[str, Any]]:
    """The LeRobot feature spec of an export at image side ``image_size``."""
    image = {"shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]}
    return {
        CAMERA: {"dtype": "video", **image},
        FIRST_FRAME: {"dtype": "image", **image},
        STATE: {"dtype": "float32", "shape": (10,), "names": list(POSE_NAMES)},
        ACTION: {"dtype": "float32", "shape": (10,), "names": list(POSE_NAMES)},
        PROMPT_OBJECT: {"dtype": "float32", "shape": (4,), "names": list(BOX_NAMES)},
        PROMPT_TARGET: {"dtype": "float32", "shape": (4,), "names": list(BOX_NAMES)},
        PROMPT_MASK: {"dtype": "float32", "shape": (2,), "names": ["object", "target"]},
        PROMPT_ENV: {"dtype": "float32", "shape": (10,),
                     "names": [f"{role}_{n}" for role in ("object", "target") for n in BOX_NAMES] + ["mask_object",
                                                                                                    "mask_target"]},
        EPISODE_KEY: {"dtype": "string", "shape": (1,), "names": None},
        SPLIT: {"dtype": "string", "shape": (1,), "names": None},
        RAW_FRAME: {"dtype": "int64", "shape": (1,), "names": None},
    }


def export_fps(episodes: Sequence[Episode], stride: int) -> int:
    """LeRobot's (integer) fps: the videos' frame rate over the stride.

    Raises:
        DataError: the episodes' videos have different frame rates.
        ConfigError: ``fps / stride`` is not within 1% of a whole number (LeRobot's fps is an integer).
    """
    rates = sorted({round(float(ep.video.fps), 6) for ep in episodes})
    if len(rates) > 1:
        raise DataError(f"the episodes' videos have {len(rates)} frame rates ({', '.join(f'{r:g}' for r in rates[:4])} fps); "
                        "a LeRobot dataset has one", fix="export the episodes of each frame rate with their own manifest")
    steps = rates[0] / stride
    fps = round(steps)
    if fps < 1 or abs(steps - fps) > FPS_TOLERANCE * steps:
        raise ConfigError(f"the videos' {rates[0]:g} fps over stride {stride} is {steps:g} steps per second, not a whole "
                          "number (LeRobot's fps is an integer)", fix="choose a --stride that divides the frame rate")
    return fps


# ---- the other direction: serving a policy trained on an export (pure numpy, no LeRobot) ----------------------

#: the export's observation features, the inputs a policy trained on it may take
OBSERVATION_FEATURES = (CAMERA, FIRST_FRAME, STATE, PROMPT_OBJECT, PROMPT_TARGET, PROMPT_MASK, PROMPT_ENV)


def policy_input_specs(image_size: int) -> dict[str, tuple[str, tuple[int, ...]]]:
    """LeRobot's view of the export's observation features: key -> (feature type, shape).

    What ``lerobot-train`` writes into a policy's ``input_features`` for an export at image side ``image_size``
    (LeRobot's ``dataset_to_policy_features``): images channel-first ``("VISUAL", (3, S, S))``,
    ``observation.environment_state`` ``("ENV", (10,))``, every other ``observation.*`` key ``("STATE", shape)``.
    """
    out: dict[str, tuple[str, tuple[int, ...]]] = {}
    for key, ft in lerobot_features(image_size).items():
        if key not in OBSERVATION_FEATURES:
            continue
        if ft["dtype"] in ("image", "video"):
            h, w, c = ft["shape"]
            out[key] = ("VISUAL", (c, h, w))
        elif key == PROMPT_ENV:
            out[key] = ("ENV", tuple(ft["shape"]))
        else:
            out[key] = ("STATE", tuple(ft["shape"]))
    return out


def boxes_from_prompts(prompt: np.ndarray) -> Float32Array:
    """(B, 4) float32 boxes of a batch's coordinate prompts, as the export stores them (``prompt_arrays``).

    Args:
        prompt: (B, 4) boxes, (B, 2) points (the zero-size box ``[cx, cy, cx, cy]``) or (B, 0) (zeros).
    """
    a = np.asarray(prompt, dtype=np.float32)
    if a.ndim != 2 or a.shape[1] not in (0, 2, 4):
        raise ConfigError(f"a coordinate prompt of shape {a.shape} is none of (B, 4), (B, 2), (B, 0)",
                          fix="pass the SampleBatch the harness built")
    if a.shape[1] == 4:
        return a.copy()
    if a.shape[1] == 2:
        return np.concatenate([a, a], axis=1)
    return np.zeros((len(a), 4), np.float32)


def relative_actions(state: FloatArray, chunk: FloatArray) -> FloatArray:
    """The protocol's actions of a chunk of predicted states: ``state^{-1} chunk_h``, the gripper width as predicted.

    Args:
        state: (B, 10) the current states (export frame).
        chunk: (B, T, 10) predicted states of the next T steps, in the same frame (a policy's ``action``).

    Returns:
        (B, T, 10) float64 ``[dp (m), rot6d of dR, g (m)]``, relative to the current end-effector frame.
    """
    chunk = np.asarray(chunk, dtype=np.float64)
    rel = relative_pose(pose_from_action(state)[:, None], pose_from_action(chunk))
    return actions_from_relative(rel, chunk[..., 9])


def require_lerobot_policies() -> Any:
    """LeRobot's ``lerobot.policies`` package, or a one-line ``MissingExtraError`` naming the ``[lerobot]`` extra.

    Raises:
        MissingExtraError: lerobot cannot be imported, or is older than 0.7.
    """
    return _lerobot("lerobot.policies", None, "the LeRobot predictor")


# ---- the plan: every check before LeRobot writes a byte ------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LeRobotExportPlan:
    """What an export writes, decided before anything is written.

    Attributes:
        dataset: the ``EgoSPTDataset`` of the exported split (with frames).
        order: dataset episode indices in export order (training episodes, then validation, each by key).
        split_of: episode key -> ``"train"`` / ``"val"``.
        splits: LeRobot's ``splits`` (split -> ``"start:stop"`` episode range).
        fps: LeRobot frames per second.
        out: the output folder.
        variant: the prompt variant the first frame and the coordinates follow.
        repo_id: LeRobot's repository id (a name only: nothing is uploaded).
        inputs: what the export is a function of (hashed into ``inputs_sha256``).
        inputs_sha256: sha256 of the canonical JSON of ``inputs``.
        up_to_date: ``out`` already holds the finished export of these inputs.
    """

    dataset: EgoSPTDataset
    order: tuple[int, ...]
    split_of: dict[str, str]
    splits: dict[str, str]
    fps: int
    out: Path
    variant: str
    repo_id: str
    inputs: dict[str, Any]
    inputs_sha256: str
    up_to_date: bool


def read_export_info(folder: str | Path) -> dict[str, Any] | None:
    """The ``meta/spvtp_export.json`` of a finished export in ``folder``, or None."""
    import json

    p = Path(folder) / EXPORT_INFO
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == EXPORT_FORMAT else None


def _existing_output(out: Path) -> tuple[str, dict[str, Any] | None]:
    """``("absent" | "empty" | "export" | "other", export info)`` of the output folder."""
    if not out.exists():
        return "absent", None
    if not any(out.iterdir()):
        return "empty", None
    info = read_export_info(out)
    return ("export", info) if info is not None else ("other", None)


def check_export_output(out: str | Path, inputs: Sequence[str | Path | None]) -> tuple[Path, str, dict[str, Any] | None]:
    """Check that the export may write to ``out``; return (path, state, the info of an export already there).

    Raises:
        OutputError: ``out`` lies in a data root or a ground-truth bundle, in (or is, or holds) an input, cannot
            be written, or is a non-empty folder that is not a LeRobot export of spvtp-bench.
    """
    refuse_protected_output(out, "LeRobot dataset")
    refuse_output_over_inputs(out, inputs, "LeRobot dataset", replaces_folder=True)  # neither inside the other
    p = check_output_path(out, folder=True)
    state, info = _existing_output(p)
    if state == "other":
        raise OutputError("refusing to write into a non-empty folder that is not a LeRobot export of spvtp-bench",
                          where=str(p), fix="choose a new or empty --out folder")
    return p, state, info


def plan_lerobot_export(
    data_root: str | Path,
    manifest: SplitManifest | str | Path,
    out: str | Path,
    split: str = "all",
    variant: str = DEFAULT_VARIANT,
    config: SampleConfig | None = None,
    repo_id: str = DEFAULT_REPO_ID,
    overwrite: bool = False,
) -> LeRobotExportPlan:
    """Check every option, the output folder and the data, and decide what the export writes (no LeRobot needed).

    Raises:
        ConfigError: a bad split, variant, repo id or frame rate.
        ManifestError: the manifest cannot be read or was edited.
        OutputError: see ``check_export_output``; or ``out`` holds an export of other inputs and not
            ``overwrite``.
        DataError: an episode of the split is unusable (the export would not be the manifest's split).
    """
    config = config or SampleConfig()
    if split not in SPLITS:
        raise ConfigError(f"unknown split {quote(split, 80)}", fix=f"use one of {', '.join(SPLITS)}")
    variant = check_variant(variant)
    check_text("repo id", repo_id, max_len=MAX_REPO_ID)
    if repo_id.count("/") != 1 or not all(repo_id.split("/")) or any(c.isspace() for c in repo_id):
        raise ConfigError(f"repo id {quote(repo_id, 80)} is not '<owner>/<name>'", fix=f"e.g. --repo-id {DEFAULT_REPO_ID}")
    manifest_path = None if isinstance(manifest, SplitManifest) else Path(manifest).expanduser()
    m = manifest if isinstance(manifest, SplitManifest) else load_manifest(manifest_path)  # type: ignore[arg-type]
    out_path, state, info = check_export_output(out, [data_root, manifest_path])

    ds = EgoSPTDataset(data_root, m, split, config, frames=True)
    have = {str(e.key) for e in ds.episodes}
    missing = [k for k in m.keys(split) if k not in have]
    if missing:
        first = next((p for p in ds.index.problems if p.key == missing[0]), None)
        # the problem's own fix joins the fix, so the line holds one "(fix: ...)" only
        raise DataError(f"{len(missing)} episode(s) of the {split} split are unusable, first {missing[0]}"
                        + (f": [{first.code}] {first.what}" if first else ""), where=str(ds.root),
                        fix=(f"{first.fix}; " if first else "") + "run `spvtp-bench check DATA_ROOT` and repair the "
                            "data, or rebuild the manifest with the same --horizon/--history/--stride")
    if not ds.episodes:
        raise DataError(f"the {split} split has no episodes", where=str(ds.root), fix="use another --split or manifest")

    split_of = m.split_of()
    rank = {"train": 0, "val": 1}
    order = tuple(sorted(range(len(ds.episodes)), key=lambda i: (rank[split_of[str(ds.episodes[i].key)]],
                                                                 str(ds.episodes[i].key))))
    counts = [sum(split_of[str(ds.episodes[i].key)] == s for i in order) for s in ("train", "val")]
    splits, start = {}, 0
    for name, n in zip(("train", "val"), counts):
        if n:
            splits[name] = f"{start}:{start + n}"
            start += n
    fps = export_fps(ds.episodes, config.stride)
    inputs = {
        "format": EXPORT_FORMAT, "version": EXPORT_VERSION, "manifest_sha256": m.sha256,
        "source_sha256": source_sha256(ds.episodes),
        "videos": {str(e.key): [e.video_path.stat().st_size, e.video.width, e.video.height, e.video.fps,
                                e.video.n_frames] for e in ds.episodes},
        "config": config.to_dict(), "split": split, "variant": variant, "repo_id": repo_id, "fps": fps,
    }
    digest = sha256_bytes(canonical_json(inputs))
    up_to_date = state == "export" and info is not None and info.get("inputs_sha256") == digest
    if state == "export" and not up_to_date and not overwrite:
        raise OutputError("the folder holds a LeRobot export of other inputs (data, manifest or options differ)",
                          where=str(out_path), fix="pass --overwrite to replace it, or choose another --out")
    return LeRobotExportPlan(dataset=ds, order=order, split_of=split_of, splits=splits, fps=fps, out=out_path,
                             variant=variant, repo_id=repo_id, inputs=inputs, inputs_sha256=digest,
                             up_to_date=up_to_date)


# ---- writing ------------------------------------------------------------------------------------------------


def export_lerobot(
    data_root: str | Path,
    manifest: SplitManifest | str | Path,
    out: str | Path,
    split: str = "all",
    variant: str = DEFAULT_VARIANT,
    config: SampleConfig | None = None,
    repo_id: str = DEFAULT_REPO_ID,
    overwrite: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Write the ``split`` episodes of a data root as a LeRobot v3 dataset in ``out`` (atomically).

    A rerun on the same inputs finds the finished export and writes nothing; an export of other inputs is
    replaced only with ``overwrite``. See the module docstring for what each frame holds.

    Returns:
        the export's ``meta/spvtp_export.json`` content, plus ``"unchanged": True`` when nothing was written.

    Raises:
        MissingExtraError: lerobot is not installed (checked first, before anything is read).
        SpvtpError: see ``plan_lerobot_export``.
    """
    dataset_cls = require_lerobot()
    plan = plan_lerobot_export(data_root, manifest, out, split, variant, config, repo_id, overwrite)
    removed, kept = remove_stale_partials(plan.out)
    said = {"removed_partials": [str(p) for p in removed], "other_partials": [str(p) for p in kept]}
    if plan.up_to_date:
        return {**(read_export_info(plan.out) or {}), "unchanged": True, **said}
    return {**write_export(plan, dataset_cls, progress=progress), **said}


#: the file in a partial export folder that names the process writing it (``<host> <pid>``)
PARTIAL_OWNER = "owner"


def _partial_prefix(out: Path) -> str:
    return f".{out.name}.partial-"


def _owner_alive(folder: Path) -> bool | None:
    """Whether the process that writes the partial export ``folder`` still runs (None: cannot tell)."""
    import socket

    try:
        host, pid_text = (folder / PARTIAL_OWNER).read_text(encoding="ascii").split()
        pid = int(pid_text)
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if host != socket.gethostname() or pid <= 0:
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # it runs, as another user
        return True
    return True


def remove_stale_partials(out: str | Path) -> tuple[list[Path], list[Path]]:
    """Remove the hidden partial folders an interrupted export of ``out`` left beside it (``.OUT.partial-*``).

    A partial folder is stale when the process named in its ``owner`` file ran on this machine and is gone.
    Returns (the folders removed, the partial folders left alone because their writer may still run or is
    unknown: the export says so, so they can be removed by hand).
    """
    out = Path(out)
    removed: list[Path] = []
    kept: list[Path] = []
    try:
        siblings = sorted(out.parent.glob(_partial_prefix(out) + "*"))
    except OSError:
        return removed, kept
    for d in siblings:
        if not d.is_dir() or d.is_symlink():
            continue
        if _owner_alive(d) is False:
            shutil.rmtree(d, ignore_errors=True)
            (removed if not d.exists() else kept).append(d)
        else:
            kept.append(d)
    return removed, kept


def write_export(plan: LeRobotExportPlan, dataset_cls: Any, progress: bool = False) -> dict[str, Any]:
    """Write ``plan`` with LeRobot's ``LeRobotDataset`` class into a hidden sibling of ``plan.out``, then rename.

    On any failure (or an interrupt) the sibling is removed and ``plan.out`` is left as it was; a sibling a killed
    process left behind names that process (``PARTIAL_OWNER``) and the next export removes it
    (``remove_stale_partials``).
    """
    from lerobot.datasets.io_utils import write_info
    from tqdm import tqdm

    out = plan.out
    ensure_dir(out.parent)
    try:
        work = Path(tempfile.mkdtemp(prefix=_partial_prefix(out), dir=out.parent))
    except OSError as exc:
        raise OutputError(f"cannot write here ({exc.strerror or type(exc).__name__})", where=str(out.parent),
                          fix="choose another --out") from None
    try:
        import socket

        (work / PARTIAL_OWNER).write_text(f"{socket.gethostname()} {os.getpid()}\n", encoding="ascii")
        root = work / "dataset"
        ds = plan.dataset
        first_frames = FirstFrames(ds, plan.variant)
        records = []
        with _quiet_writers():
            lr = dataset_cls.create(repo_id=plan.repo_id, fps=plan.fps, features=lerobot_features(ds.config.image_size),
                                    root=root, use_videos=True)
            try:
                for n, e in enumerate(tqdm(plan.order, desc="export lerobot", unit="ep", disable=not progress)):
                    records.append(write_episode(lr, plan, first_frames, e, n))
            except BaseException:
                with contextlib.suppress(Exception):
                    lr.finalize()  # close LeRobot's writers before their folder goes
                raise
            lr.finalize()
        lr.meta.info.splits = dict(plan.splits)
        write_info(lr.meta.info, lr.meta.root)
        _remove_empty_dirs(root / "images")  # LeRobot's scratch folders for frames before encoding
        info = {
            "format": EXPORT_FORMAT, "version": EXPORT_VERSION, "created_with": f"spvtp-bench {__version__}",
            "lerobot_version": lerobot_version(), "inputs_sha256": plan.inputs_sha256, "inputs": plan.inputs,
            "data_root": str(Path(ds.root).resolve()), "manifest_sha256": plan.inputs["manifest_sha256"],
            "repo_id": plan.repo_id, "fps": plan.fps, "variant": plan.variant, "splits": dict(plan.splits),
            "state_frame": STATE_FRAME, "n_episodes": len(records), "n_frames": sum(r["length"] for r in records),
            "episodes": records,
        }
        atomic_write_json(root / EXPORT_INFO, info)
        _move_into_place(root, out, work)
        return info
    finally:
        shutil.rmtree(work, ignore_errors=True)


def write_episode(lr: Any, plan: LeRobotExportPlan, first_frames: FirstFrames, e: int, episode_index: int) -> dict[str, Any]:
    """Add one episode's frames to the LeRobot dataset ``lr`` and save it; return its record."""
    ds = plan.dataset
    ep = ds.episodes[e]
    key = str(ep.key)
    frames = ds.episode_frames(e)  # (M, S, S, 3): the harness's frames, one decode pass
    first = first_frames.get(e, Prompts(*ep.annotation.normalised()))[0]  # type: ignore[arg-type]
    state, action = episode_state_action(ep)
    po, pt, mask = prompt_arrays(plan.variant, ep.annotation)
    split = plan.split_of[key]
    raw = ep.strided_frames
    for j in range(len(state)):
        lr.add_frame({
            CAMERA: frames[j], FIRST_FRAME: first, STATE: state[j], ACTION: action[j],
            PROMPT_OBJECT: po, PROMPT_TARGET: pt, PROMPT_MASK: mask, PROMPT_ENV: prompt_env(po, pt, mask),
            EPISODE_KEY: key, SPLIT: split, RAW_FRAME: np.array([raw[j]], dtype=np.int64), "task": ep.key.task,
        })
    lr.save_episode()
    return {"episode_index": episode_index, "episode_key": key, "split": split, "task": ep.key.task,
            "length": len(state), "first_raw_frame": int(raw[0])}


def _move_into_place(root: Path, out: Path, work: Path) -> None:
    """Rename the finished ``root`` onto ``out`` (an absent or empty folder, or an export being replaced)."""
    previous = work / "previous"
    try:
        if out.exists():
            if any(out.iterdir()):
                os.replace(out, previous)
            else:
                out.rmdir()
        os.replace(root, out)
    except OSError as exc:
        if previous.exists() and not out.exists():
            os.replace(previous, out)  # put the old export back
        raise OutputError(f"cannot move the finished export into place ({exc.strerror or type(exc).__name__})",
                          where=str(out), fix="check the folder's permissions, or choose another --out") from None


def _remove_empty_dirs(top: Path) -> None:
    if not top.is_dir():
        return
    for d, _, _ in sorted(os.walk(top), key=lambda w: -len(w[0])):
        with contextlib.suppress(OSError):
            os.rmdir(d)  # only succeeds on an empty folder


#: FFmpeg's notice per video that LeRobot's encoders print, in our process and in the processes it starts for
#: each camera (where PyAV's log level does not reach): ``[mp4 @ 0x...] Starting second pass: moving the moov ...``
FFMPEG_NOTICE = re.compile(rb"^\[mp4 @ 0x[0-9a-f]+\] Starting second pass: moving the moov atom")


@contextlib.contextmanager
def _without_ffmpeg_notices() -> Iterator[None]:
    """Standard error (file descriptor 2, which the encoding processes inherit) through a filter that drops the
    lines :data:`FFMPEG_NOTICE` matches and passes everything else on as it comes (progress bars too)."""
    import threading

    sys.stderr.flush()
    try:
        original = os.dup(2)
        read_end, write_end = os.pipe()
    except OSError:
        yield  # no descriptor to spare: the notices stay
        return

    def forward() -> None:
        pending = b""
        while chunk := os.read(read_end, 65536):
            pending += chunk
            *lines, pending = pending.split(b"\n")
            out = b"".join(line + b"\n" for line in lines if not FFMPEG_NOTICE.match(line))
            if pending and not pending.startswith(b"["):  # a progress bar's line ends in \r, not \n
                out, pending = out + pending, b""
            if out:
                os.write(original, out)
        if pending and not FFMPEG_NOTICE.match(pending):
            os.write(original, pending)

    reader = threading.Thread(target=forward, name="ffmpeg-notice-filter", daemon=True)
    os.dup2(write_end, 2)
    os.close(write_end)
    reader.start()
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(original, 2)  # closes the pipe's last write end this process holds: the reader drains and stops
        reader.join(timeout=10)
        os.close(original)
        if not reader.is_alive():
            os.close(read_end)


@contextlib.contextmanager
def _quiet_writers() -> Iterator[None]:
    """Hide the ``datasets`` progress bars LeRobot's writer opens per episode, FFmpeg's notices per video (PyAV's
    log level ERROR here, :func:`_without_ffmpeg_notices` for the encoding processes) and SVT-AV1's banner
    (``SVT_LOG`` 1: errors only, unless the user set it), so our one progress bar stays readable."""
    previous_svt = os.environ.get("SVT_LOG")
    if previous_svt is None:
        os.environ["SVT_LOG"] = "1"
    try:
        import datasets
    except ImportError:
        datasets = None
    was_enabled = datasets is not None and datasets.is_progress_bar_enabled()
    if datasets is not None:
        datasets.disable_progress_bars()
    import av.logging as av_logging

    av_level = av_logging.get_level()  # FFmpeg's "[mp4 @ ...] Starting second pass" per video: errors only
    av_logging.set_level(av_logging.ERROR)
    try:
        with _without_ffmpeg_notices():
            yield
    finally:
        av_logging.set_level(av_level)
        if was_enabled:
            datasets.enable_progress_bars()
        if previous_svt is None:
            os.environ.pop("SVT_LOG", None)
