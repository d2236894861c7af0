"""``LeRobotPolicy``: a LeRobot policy trained on ``spvtp-bench export lerobot`` as a harness predictor (``lerobot``).

    spvtp-bench predict --predictor lerobot \\
        --predictor-arg policy=outputs/train/act/checkpoints/last/pretrained_model \\
        --data-root R --manifest M --image-size 64 --variant vision_bbox_and_bbox --out preds.parquet

``policy`` is a ``lerobot-train`` output's ``pretrained_model/`` folder (or the checkpoint folder holding it):
``config.json``, ``model.safetensors`` and the ``policy_preprocessor``/``policy_postprocessor`` pipelines saved
beside them. Everything is read from that folder as JSON and safetensors (never a pickle, never the Hub: a path
that is not a local policy folder is refused before LeRobot sees it; a backbone's ``pretrained_backbone_weights``
download is switched off, the trained backbone is in ``model.safetensors``; weights must match the model exactly).
Before LeRobot reads the folder: a symbolic link in it that points outside it is refused, the processor pipelines
may hold only the steps ACT and Diffusion Policy save (``ALLOWED_STEPS``, each by its registry name, with its state
file in the folder), and the features' shapes are bounded (an image side at most ``MAX_IMAGE_SIDE``). The whole
load runs with the Hugging Face Hub offline (``hub_offline``: ``HF_HUB_OFFLINE=1``), so no step can reach it.

What the policy sees, per sample at step t (the export's features, ``spvtp_bench.interop.lerobot``):

- ``observation.images.camera``: the current frame, ``observation.images.first_frame``: the first frame as the
  harness renders it for the run's ``--variant``; each float32 (1, 3, S, S) in [0, 1], as LeRobot's dataset
  decodes them (``resize_images=true`` resizes, bilinear, when the policy was trained at another side).
- ``observation.state``: the pose of step t in the end-effector frame of the episode's first strided step,
  ``T_0^{-1} T_t``, with the gripper width of step t, float32 (1, 10): the batch's ``state`` (the recorded pose
  in ``predict``, the executed one in ``closed-loop``), a pose of the past and present, never a future one. The
  same state, in float64, is the anchor of the output.
- ``observation.prompt.object``/``.target``: the batch's coordinate prompts as (1, 4) boxes (a ``point`` as
  ``[cx, cy, cx, cy]``, an absent role zeros), ``observation.prompt.mask``: (1, 2) float32 0/1 (LeRobot's
  normalizer cannot subtract booleans); ``observation.environment_state``: the three as one (1, 10) vector
  ``[object, target, mask]`` (the prompt input of ACT and Diffusion Policy). ``task``: the episode's task name, as in the export.

Only the features the policy's config lists are passed; a config that asks for any other input, another shape
(the image side included: pass ``--image-size``), or an ``action`` other than (10,) is refused in one line, as is
an unknown policy type, a PEFT adapter, a DCP-only checkpoint, or more than one observation step.

The output: ``predict_action_chunk`` through the postprocessor gives T predicted states (the export's ``action``
is the next step's state), in the same frame. Action h of the protocol is ``state_t^{-1} chunk_h`` (rot6d of the
Gram-Schmidt-decoded rotation) with the predicted gripper width, clipped to the contract's [0, 0.2] m. A chunk
longer than the horizon H keeps its first H states; a shorter one is refused (one line naming both lengths):
padding it would score a made-up tail.

Determinism: each sample runs alone (batch of one), under ``torch.manual_seed(stable_int(run seed, sample id))``
in a forked RNG, so a sampling policy (diffusion, a VAE prior) draws the same noise for a sample whatever its
batch, shard or order, another run seed draws other noise, and outputs are byte-identical across batch sizes.
``reset(seed)`` stores the seed and calls the policy's ``reset()`` (its action queues; they are never filled,
``select_action`` is not used).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from spvtp_bench.data.config import LIMITS
from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import PredictorContext, SampleBatch, exception_line
from spvtp_bench.io import loads_json, stable_int
from spvtp_bench.values import parse_bool, parse_device, parse_int, parse_path, quote, shown

PRETRAINED_DIR = "pretrained_model"
CONFIG = "config.json"
WEIGHTS = "model.safetensors"
PREPROCESSOR = "policy_preprocessor.json"
POSTPROCESSOR = "policy_postprocessor.json"
FOLDER_FIX = ("pass the pretrained_model/ folder of a lerobot-train checkpoint "
              "(outputs/train/RUN/checkpoints/last/pretrained_model)")
#: the processor steps (LeRobot registry names) the pipelines of a policy trained on the export may hold: what
#: ACT's and Diffusion Policy's ``make_pre_post_processors`` save (rename, batch, device, normalize; unnormalize,
#: device; some LeRobot versions add ACT's audio step, which reads no feature of the export). Any other step (one
#: that loads a model from the Hub, say) is refused before LeRobot reads the pipeline.
ALLOWED_STEPS = frozenset({"rename_observations_processor", "to_batch_processor", "device_processor",
                           "normalizer_processor", "unnormalizer_processor", "audio_processor"})
#: the largest image side a policy's input feature may have: the largest ``--image-size`` of a run
MAX_IMAGE_SIDE = LIMITS["image_size"][1]
#: the largest length of a vector feature (the export's are 2 to 10 long)
MAX_VECTOR_LEN = 4096
#: the environment variables that switch the Hugging Face libraries offline while a policy loads
OFFLINE_ENV = {"HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}


@contextlib.contextmanager
def hub_offline() -> Iterator[None]:
    """Keep the Hugging Face Hub out of reach for the block: ``OFFLINE_ENV`` set before lerobot or huggingface_hub
    is imported (they read it at import) and, when huggingface_hub is imported already, its constants patched;
    both put back afterwards."""
    saved = {k: os.environ.get(k) for k in OFFLINE_ENV}
    os.environ.update(OFFLINE_ENV)
    constants = sys.modules.get("huggingface_hub.constants")
    patched = {}
    if constants is not None:
        for name in ("HF_HUB_OFFLINE",):
            if hasattr(constants, name):
                patched[name] = getattr(constants, name)
                setattr(constants, name, True)
    try:
        yield
    finally:
        for name, value in patched.items():
            setattr(constants, name, value)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def policy_folder(value: Any) -> Path:
    """The ``pretrained_model/`` folder ``value`` names (itself, or the one inside a checkpoint folder).

    Raises:
        ConfigError: not a folder, or no ``config.json``, weights or processor pipelines in it; a PEFT adapter.
    """
    p = parse_path("policy", value)
    if (p / PRETRAINED_DIR / CONFIG).is_file() and not (p / CONFIG).is_file():
        p = p / PRETRAINED_DIR
    if not p.is_dir():
        raise ConfigError("the LeRobot policy folder does not exist" if not p.exists() else
                          "the LeRobot policy is not a folder", where=str(p), fix=FOLDER_FIX)
    refuse_outside_links(p)
    if not (p / CONFIG).is_file():
        raise ConfigError(f"not a LeRobot policy folder (no {CONFIG})", where=str(p), fix=FOLDER_FIX)
    if (p / "adapter_config.json").is_file():
        raise ConfigError("the folder holds a PEFT adapter, which this predictor does not load", where=str(p),
                          fix="merge the adapter into its base policy and save_pretrained the merged policy")
    if not (p / WEIGHTS).is_file() and not (p / f"{WEIGHTS}.index.json").is_file():
        raise ConfigError(f"the policy folder has no {WEIGHTS} (a DCP-only checkpoint?)", where=str(p),
                          fix="convert it with lerobot's lerobot_convert_dcp, or " + FOLDER_FIX)
    missing = [f for f in (PREPROCESSOR, POSTPROCESSOR) if not (p / f).is_file()]
    if missing:
        raise ConfigError(f"the policy folder has no {' or '.join(missing)} (its processor pipelines)", where=str(p),
                          fix="save the pre- and post-processors beside the policy, as lerobot-train does")
    return p


def refuse_outside_links(folder: Path) -> None:
    """Refuse a symbolic link under ``folder`` whose target lies outside it (a link inside it is fine).

    Raises:
        ConfigError: naming the link.
    """
    root = Path(os.path.realpath(folder))
    for dirpath, dirnames, filenames in os.walk(folder):  # links to folders are listed, never descended
        for name in [*dirnames, *filenames]:
            link = Path(dirpath) / name
            if not link.is_symlink():
                continue
            target = Path(os.path.realpath(link))
            if target != root and not target.is_relative_to(root):
                raise ConfigError(f"{shown(link.relative_to(folder).as_posix(), 120)} in the policy folder is a "
                                  "symbolic link to a file outside it", where=str(folder),
                                  fix="copy the file into the policy folder (everything is read from there)")


def check_processor_steps(folder: Path) -> None:
    """Refuse a processor pipeline that holds a step outside ``ALLOWED_STEPS``, names a step by its Python class
    instead of a registry name, or points a step's state file outside the folder; read as JSON, before LeRobot.

    Raises:
        ConfigError: naming the pipeline file and the step.
    """
    for name in (PREPROCESSOR, POSTPROCESSOR):
        path = folder / name
        steps = _read_json(path).get("steps")
        if not isinstance(steps, list):
            raise ConfigError(f"{name} has no list of steps", where=str(path), fix=FOLDER_FIX)
        for i, step in enumerate(steps):
            reg = step.get("registry_name") if isinstance(step, dict) else None
            if not isinstance(step, dict) or "class" in step or not isinstance(reg, str):
                raise ConfigError(f"step {i} of {name} is not named by a LeRobot registry name", where=str(path),
                                  fix="save the pipeline with LeRobot's registered processor steps")
            if reg not in ALLOWED_STEPS:
                raise ConfigError(f"step {i} of {name} is {quote(reg, 80)}, not a step of the policies trained on "
                                  f"the export (allowed: {', '.join(sorted(ALLOWED_STEPS))})", where=str(path),
                                  fix="serve a policy whose processors are the ones lerobot-train saves for ACT or "
                                      "Diffusion Policy")
            state = step.get("state_file")
            if state is not None and (not isinstance(state, str) or Path(state).name != state
                                      or state in ("", ".", "..") or not (folder / state).is_file()):
                raise ConfigError(f"step {i} of {name} names the state file {quote(state, 80)}, which is not a file "
                                  "of the policy folder", where=str(path),
                                  fix="keep each step's state file (a .safetensors name) in the policy folder")


def check_feature_shapes(doc: dict[str, Any], where: str) -> None:
    """Bound the feature shapes of a policy's ``config.json`` before LeRobot builds anything from them: at most
    three positive dimensions, an image side at most ``MAX_IMAGE_SIDE``, a vector at most ``MAX_VECTOR_LEN``.

    Raises:
        ConfigError: naming the feature and its shape.
    """
    for group in ("input_features", "output_features"):
        feats = doc.get(group)
        if feats is None:
            continue
        if not isinstance(feats, dict):
            raise ConfigError(f"{CONFIG}'s {group} is not an object", where=where, fix=FOLDER_FIX)
        for key, ft in feats.items():
            shape = ft.get("shape") if isinstance(ft, dict) else None
            ok = (isinstance(shape, list) and 1 <= len(shape) <= 3
                  and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in shape))
            if ok and len(shape) == 3:
                ok = shape[0] <= 4 and max(shape[1:]) <= MAX_IMAGE_SIDE
            elif ok:
                ok = max(shape) <= MAX_VECTOR_LEN
            if not ok:
                raise ConfigError(f"the policy's feature {quote(key, 80)} has the shape {quote(shape, 80)} (images "
                                  f"at most (3, {MAX_IMAGE_SIDE}, {MAX_IMAGE_SIDE}), vectors at most "
                                  f"{MAX_VECTOR_LEN:,} long)", where=where,
                                  fix="train the policy on `spvtp-bench export lerobot` with the export's features")


def _read_json(path: Path) -> dict[str, Any]:
    if path.is_symlink() and not Path(os.path.realpath(path)).is_relative_to(os.path.realpath(path.parent)):
        raise ConfigError(f"{path.name} is a symbolic link to a file outside the policy folder", where=str(path),
                          fix="copy the file into the policy folder (everything is read from there)")
    try:
        doc = loads_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"cannot read {path.name} ({exception_line(exc, 120)})", where=str(path),
                          fix=FOLDER_FIX) from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path.name} is not a JSON object", where=str(path), fix=FOLDER_FIX)
    return doc


def check_features(config: Any, where: str) -> dict[str, tuple[int, ...]]:
    """The policy's inputs (key -> shape), checked against the export's observation features.

    Raises:
        ConfigError: an input the export does not have, of another type or shape (images: (3, S, S), any S),
            no input at all, an output other than ``action`` (10,), or ``n_obs_steps`` other than 1.
    """
    from spvtp_bench.interop.lerobot import policy_input_specs

    specs = policy_input_specs(1)  # any side here: setup checks it against the run's --image-size
    fix = "train the policy on `spvtp-bench export lerobot` with the export's feature names"
    inputs = dict(config.input_features or {})
    if not inputs:
        raise ConfigError("the policy lists no input features", where=where, fix=fix)
    out: dict[str, tuple[int, ...]] = {}
    for key, ft in inputs.items():
        kind = getattr(ft.type, "value", str(ft.type))
        shape = tuple(int(n) for n in ft.shape)
        if key not in specs:
            raise ConfigError(f"the policy's input feature {quote(key)} is not in the export "
                              f"(it has {', '.join(specs)})", where=where, fix=fix)
        want_kind, want_shape = specs[key]
        if want_kind == "VISUAL":
            ok = kind == "VISUAL" and len(shape) == 3 and shape[0] == 3 and shape[1] == shape[2] and shape[1] >= 1
            want = "VISUAL (3, S, S)"
        else:
            ok = kind == want_kind and shape == want_shape
            want = f"{want_kind} {want_shape}"
        if not ok:
            raise ConfigError(f"the policy's input feature {quote(key)} is {kind} {shape}, the export's is {want}",
                              where=where, fix=fix)
        out[key] = shape
    action = dict(config.output_features or {})
    shapes = {k: tuple(int(n) for n in ft.shape) for k, ft in action.items()}
    if shapes != {"action": (10,)}:
        raise ConfigError(f"the policy's outputs are {shapes or 'none'}, the export's is action (10,)", where=where,
                          fix=fix)
    n_obs = int(getattr(config, "n_obs_steps", 1) or 1)
    if n_obs != 1:
        raise ConfigError(f"the policy takes n_obs_steps = {n_obs} observations, the harness gives one frame "
                          "per sample", where=where, fix="train it with n_obs_steps=1")
    return out


#: the most denoising steps ``inference_steps`` takes
MAX_INFERENCE_STEPS = 1000


class LeRobotPolicy:
    """Predicts with a LeRobot policy trained on the LeRobot export of EgoSPT (see the module docstring).

    Args:
        policy: the ``pretrained_model/`` folder of a ``lerobot-train`` checkpoint (or the checkpoint folder);
            ``{seed}`` in it stands for the run seed (``policy=runs/act-s{seed}/checkpoints/last/pretrained_model``),
            so the per-seed predictions of a model trained once per seed share one option string and score as
            one model.
        device: ``auto`` (CUDA when available), ``cpu``, ``cuda`` or ``cuda:N``.
        resize_images: resize the frames to the policy's image side when the run's ``--image-size`` differs
            (off by default: the mismatch is refused, naming the side to pass).
        inference_steps: the denoising steps of a diffusion policy at prediction (default: the policy's own,
            ``num_inference_steps`` or its training timesteps, 100 for LeRobot's default); fewer are faster and
            usually coarser. Refused for a policy that does not denoise.
    """

    wants_source_first_frame = False

    def __init__(self, policy: str, device: str = "auto", resize_images: bool = False,
                 inference_steps: int | str | None = None) -> None:
        self.template = str(policy)
        self.resize_images = parse_bool("resize_images", resize_images)
        self.inference_steps = None if inference_steps in (None, "", "default") else \
            parse_int("inference_steps", inference_steps, 1, MAX_INFERENCE_STEPS)
        self.device = parse_device(device)
        if "{seed}" in self.template:  # one policy per training seed: the run seed picks it (in reset)
            import glob

            found = sorted(glob.glob(self.template.replace("{seed}", "*")))
            if not found:
                raise ConfigError("no LeRobot policy folder matches the template", where=self.template,
                                  fix="train the seeds first, or check the path ({seed} stands for the run seed)")
            first = found[0]
        else:
            first = self.template
        self._open(first)
        self.name = f"lerobot-{self.type}"
        self.run_notes: dict[str, Any] = {"lerobot_policy": self.template, "lerobot_policy_type": self.type}
        if self.inference_steps is not None:
            self.run_notes["lerobot_inference_steps"] = self.inference_steps
        self.seed = 0
        self.horizon: int | None = None

    def _open(self, policy: str) -> None:
        """Load the policy folder ``policy``: its config (checked against the export's features), weights and
        processors, with the Hub offline (``hub_offline``) from before lerobot is imported to the end."""
        folder = policy_folder(policy)
        self.folder = str(folder)
        doc = _read_json(folder / CONFIG)
        check_feature_shapes(doc, self.folder)
        with hub_offline():
            self._load_with_lerobot(folder, doc)

    def _load_with_lerobot(self, folder: Path, doc: dict[str, Any]) -> None:
        """The LeRobot part of ``_open``: the extra is required first, the pipelines checked before LeRobot reads
        them (``check_processor_steps``)."""
        from spvtp_bench.interop.lerobot import require_lerobot_policies

        policies = require_lerobot_policies()
        check_processor_steps(folder)
        from lerobot.configs.policies import PreTrainedConfig

        known = sorted(PreTrainedConfig.get_known_choices())
        kind = doc.get("type")
        if not isinstance(kind, str) or kind not in known:
            raise ConfigError(f"unknown LeRobot policy type {quote(kind)} in {CONFIG} (this lerobot knows "
                              f"{', '.join(known)})", where=self.folder,
                              fix="install the lerobot version or plugin that registers it, or pass another policy")
        if getattr(self, "type", kind) != kind:
            raise ConfigError(f"the template's policies are of different types ({self.type}, {kind})",
                              where=self.template, fix="one policy type per template")
        self.type = kind
        self.config = self._load(lambda: PreTrainedConfig.from_pretrained(folder, local_files_only=True),
                                 "config")
        self.inputs = check_features(self.config, self.folder)
        self.config.device = self.device
        if getattr(self.config, "pretrained_backbone_weights", None) is not None:
            self.config.pretrained_backbone_weights = None  # the trained backbone is in model.safetensors
        cls = self._load(lambda: policies.get_policy_class(kind), "policy class")
        self.policy = self._load(lambda: cls.from_pretrained(folder, config=self.config, local_files_only=True,
                                                             strict=True), WEIGHTS)
        overrides = self._device_overrides(folder)
        self.preprocessor, self.postprocessor = self._load(
            lambda: policies.make_pre_post_processors(self.config, pretrained_path=folder,
                                                      preprocessor_overrides=overrides), "processors")
        self._set_inference_steps()
        images = [s[1] for k, s in self.inputs.items() if len(s) == 3]
        self.image_side = images[0] if images else None
        if len(set(images)) > 1:
            raise ConfigError(f"the policy's images have different sides {sorted(set(images))}", where=self.folder,
                              fix="train on one export (one --image-size)")

    def _set_inference_steps(self) -> None:
        """Apply ``inference_steps`` to a denoising policy (LeRobot's diffusion model reads
        ``num_inference_steps`` at every sample); refuse it for a policy that does not denoise."""
        if self.inference_steps is None:
            return
        model = getattr(self.policy, "diffusion", None)
        if model is None or not hasattr(model, "num_inference_steps"):
            raise ConfigError(f"inference_steps is for a denoising policy; this one is {self.type}",
                              where=self.folder, fix="drop --predictor-arg inference_steps")
        model.num_inference_steps = self.inference_steps
        self.config.num_inference_steps = self.inference_steps

    def _load(self, fn: Any, what: str) -> Any:
        """``fn()``, with LeRobot's exception as one line naming the folder."""
        from spvtp_bench.errors import SpvtpError

        try:
            return fn()
        except SpvtpError:
            raise
        except Exception as exc:  # LeRobot's ValueError, FileNotFoundError, a safetensors or draccus error
            raise ConfigError(f"cannot load the LeRobot {self.type} policy's {what}: {type(exc).__name__}: "
                              f"{exception_line(exc, 160)}", where=self.folder, fix=FOLDER_FIX) from exc

    def _device_overrides(self, folder: Path) -> dict[str, Any]:
        """Run the preprocessor's device step on this predictor's device (when the pipeline has one)."""
        steps = _read_json(folder / PREPROCESSOR).get("steps")
        names = {s.get("registry_name") for s in steps if isinstance(s, dict)} if isinstance(steps, list) else set()
        return {"device_processor": {"device": self.device}} if "device_processor" in names else {}

    def setup(self, context: PredictorContext) -> None:
        """Check the image side against the run's."""
        side = int(context.config.image_size)
        if self.image_side is not None and self.image_side != side and not self.resize_images:
            raise ConfigError(f"the policy takes {self.image_side} x {self.image_side} images, this run gives "
                              f"{side} x {side}", where=self.folder,
                              fix=f"pass --image-size {self.image_side} (or --predictor-arg resize_images=true)")
        self.horizon = int(context.config.horizon)

    def reset(self, seed: int) -> None:
        self.seed = int(seed)
        if "{seed}" in self.template:
            path = self.template.replace("{seed}", str(self.seed))
            if str(policy_folder(path)) != self.folder:
                side = self.image_side
                self._open(path)
                if self.image_side != side:
                    raise ConfigError(f"the policy of seed {self.seed} takes {self.image_side} px images, another "
                                      f"seed's {side} px", where=self.folder, fix="train every seed on one export")
        self.policy.reset()

    @staticmethod
    def _state(batch: SampleBatch, i: int) -> np.ndarray:
        """(10,) float64 state of sample ``i``: the batch's (the recorded pose open loop, the executed one in the
        closed loop)."""
        if batch.state is None:
            raise ConfigError(f"the batch of {quote(batch.sample_ids[i])} carries no state (SampleBatch.state)",
                              fix="run the policy through spvtp-bench predict or closed-loop, whose batches carry it")
        return np.asarray(batch.state[i], dtype=np.float64)

    def observation(self, batch: SampleBatch, i: int) -> dict[str, Any]:
        """Sample ``i`` of ``batch`` as the policy's (1, ...) float32 inputs (only the features it lists)."""
        import torch

        from spvtp_bench.data.samples import parse_sample_id
        from spvtp_bench.interop.lerobot import (
            CAMERA,
            FIRST_FRAME,
            PROMPT_ENV,
            PROMPT_MASK,
            PROMPT_OBJECT,
            PROMPT_TARGET,
            STATE,
            boxes_from_prompts,
            prompt_env,
        )

        def image(frame: np.ndarray) -> Any:
            x = torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1)[None].float() / 255.0
            if self.image_side is not None and x.shape[-1] != self.image_side:
                x = torch.nn.functional.interpolate(x, size=(self.image_side, self.image_side), mode="bilinear",
                                                    align_corners=False, antialias=True).clamp(0.0, 1.0)
            return x

        sid = batch.sample_ids[i]
        values = {
            CAMERA: lambda: image(batch.current_frame[i]),
            FIRST_FRAME: lambda: image(batch.first_frame[i]),
            STATE: lambda: torch.from_numpy(self._state(batch, i).astype(np.float32))[None],
            PROMPT_OBJECT: lambda: torch.from_numpy(boxes_from_prompts(batch.prompt_object[i : i + 1])),
            PROMPT_TARGET: lambda: torch.from_numpy(boxes_from_prompts(batch.prompt_target[i : i + 1])),
            PROMPT_MASK: lambda: torch.from_numpy(np.asarray(batch.prompt_mask[i : i + 1], dtype=np.float32)),
            PROMPT_ENV: lambda: torch.from_numpy(prompt_env(boxes_from_prompts(batch.prompt_object[i : i + 1]),
                                                            boxes_from_prompts(batch.prompt_target[i : i + 1]),
                                                            batch.prompt_mask[i : i + 1])),
        }
        obs = {key: values[key]() for key in self.inputs}
        if self.config.observation_delta_indices is not None:  # trained on stacked steps (B, n_obs = 1, ...)
            obs = {key: x[:, None] for key, x in obs.items()}
        key, _ = parse_sample_id(sid)
        obs["task"] = [key.split("/")[1] if key.count("/") == 2 else ""]
        return obs

    def chunk(self, obs: dict[str, Any], seed: int) -> np.ndarray:
        """The policy's (T, 10) chunk for one observation, through its pre- and post-processors, float64."""
        import torch

        devices = [torch.device(self.device).index or 0] if self.device.startswith("cuda") else []
        with torch.random.fork_rng(devices=devices), torch.inference_mode():
            torch.manual_seed(seed)
            out = self.policy.predict_action_chunk(self.preprocessor(obs))
            if isinstance(out, dict):  # a PolicyOutput: the action beside a prediction
                out = out["action"]
            out = self.postprocessor(out)
        arr = out.detach().to("cpu", torch.float64).numpy()
        if arr.ndim != 3 or arr.shape[0] != 1 or arr.shape[2] != 10:
            raise ConfigError(f"the policy's chunk has shape {tuple(arr.shape)}, expected (1, T, 10)",
                              where=self.folder, fix="serve a policy trained on the LeRobot export")
        return np.asarray(arr[0])

    def predict(self, batch: SampleBatch) -> np.ndarray:
        from spvtp_bench.interop.lerobot import relative_actions
        from spvtp_bench.submission import GRIPPER_MAX_M

        if self.horizon is None:
            raise ConfigError("LeRobotPolicy.predict called before setup", fix="run it through spvtp-bench predict")
        H = self.horizon
        out = np.zeros((len(batch), H, 10), np.float32)
        for i, sid in enumerate(batch.sample_ids):
            c = self.chunk(self.observation(batch, i), stable_int("spvtp-lerobot", self.seed, sid))
            if len(c) < H:
                raise ConfigError(f"the policy predicts chunks of {len(c)} actions, the protocol needs {H}",
                                  where=self.folder, fix=f"train it with a chunk of at least {H} actions "
                                                         "(ACT: chunk_size; diffusion: n_action_steps)")
            out[i] = relative_actions(self._state(batch, i)[None], c[None, :H])[0]
        top = np.float32(GRIPPER_MAX_M)
        if float(top) > GRIPPER_MAX_M:  # the largest float32 still within the limit once widened
            top = np.nextafter(top, np.float32(0))
        out[..., 9] = np.clip(out[..., 9], np.float32(0), top)
        return out
