"""Run folders and checkpoints: what a SPOT training run leaves behind, and how it is loaded back.

``RUN_DIR/``::

    run.json                   model and training config, data (manifest sha, protocol id, variant, sample
                               config), seed, backbone weights identity: a resumed run must match it exactly
    backbone.safetensors       the frozen backbone's weights (a trainable one lives in each checkpoint)
    checkpoints/step-00000420/ model.safetensors (policy weights, action normalisation included),
                               training_state.safetensors + training_state.json (optimiser, scheduler and
                               RNG state: tensors in safetensors, the rest in JSON), state.json (position,
                               sha256 of every file, finished flag); written to a temporary folder and renamed
    checkpoints/latest         name of the newest checkpoint
    log.jsonl, val.jsonl       training loss and validation metrics (overall and per scene)

Nothing in a run folder is ever unpickled: weights and tensors are safetensors, everything else JSON, both
checked against the run's configuration before a model is built. Run folders written by spvtp-bench 0.2 hold a pickled
``training_state.pt``; it is refused with the command that re-saves it (``spvtp-bench spot migrate RUN``, which
reads it with torch's restricted ``weights_only=True`` loader: tensors and plain containers only).

The sha256 list in ``state.json`` sits beside the files it covers, so it detects damage (a truncated copy, a
flipped bit), not tampering: whoever can edit a file can edit its digest too. Safety never rests on it; it rests
on the formats, which hold data only.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

from spvtp_bench.errors import ConfigError
from spvtp_bench.io import (
    JSONShapeError,
    atomic_write_json,
    atomic_write_text,
    default_file_mode,
    loads_json,
    sha256_file,
)
from spvtp_bench.values import quote

RUN_FORMAT = "spot-run"
MODEL_FILE = "model.safetensors"
STATE_TENSORS = "training_state.safetensors"
STATE_JSON = "training_state.json"
#: the pickled training state of run folders written by spvtp-bench 0.2: never loaded, only migrated
LEGACY_STATE_FILE = "training_state.pt"


def _backbone_prefix() -> str:
    return "backbone."


def checkpoints_dir(run_dir: Path) -> Path:
    return run_dir / "checkpoints"


#: what ``run.json`` must hold (checked before anything is built from it); the model and training sections are
#: then checked field by field by ``SpotConfig`` / ``TrainConfig``, whose ranges bound every size
RUN_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["format", "version", "model", "train", "seed", "data", "backbone"],
    "properties": {
        "format": {"const": RUN_FORMAT},
        "version": {"const": 1},
        "model": {"type": "object"},
        "train": {"type": "object"},
        "seed": {"type": "integer", "minimum": 0},
        "data": {
            "type": "object",
            "required": ["protocol_id", "variant", "sample_config"],
            "properties": {"protocol_id": {"type": "string", "pattern": "^[0-9a-f]{8,64}$"},
                           "variant": {"type": "string"}, "manifest_sha256": {"type": "string"},
                           "sample_config": {"type": "object"}},
        },
        "backbone": {
            "type": "object",
            "required": ["weights_sha256"],
            "properties": {"weights_sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
                           "weights_file_name": {"type": ["string", "null"]}},
        },
        "conditions": {"type": "object", "description": "provenance.conditions of the process that started the run"},
    },
}
#: what ``state.json`` of a checkpoint must hold
STATE_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["files", "global_step"],
    "properties": {
        "files": {"type": "object", "additionalProperties": {"type": "string", "pattern": "^[0-9a-f]{64}$"}},
        "global_step": {"type": "integer", "minimum": 0},
        "epoch": {"type": "integer", "minimum": 0},
        "step_in_epoch": {"type": "integer", "minimum": 0},
        "finished": {"type": "boolean"},
        "train_s": {"type": ["number", "null"], "minimum": 0,
                    "description": "seconds in the epochs loop (steps, validation, checkpoints) up to this "
                                   "checkpoint, summed over resumed processes; the setup before it (frames, "
                                   "feature cache) is not counted; null where a resumed run began without it"},
        "conditions": {"type": "object", "description": "provenance.conditions of the process that wrote it"},
    },
}


def _schema_error(doc: Any, schema: dict[str, Any], what: str, where: Path) -> None:
    import jsonschema

    err = jsonschema.exceptions.best_match(jsonschema.Draft202012Validator(schema).iter_errors(doc))
    if err is not None:
        at = "/".join(str(p) for p in err.absolute_path) or "<top>"
        raise ConfigError(f"{what} is not valid at {at}: {quote(err.message)}", where=str(where),
                          fix="restore the file from the run's own training, or retrain")


def _read_json(p: Path, what: str, fix: str) -> Any:
    try:
        return loads_json(p.read_text(encoding="utf-8"))
    except JSONShapeError as exc:
        raise ConfigError(f"{what}: {exc}", where=str(p), fix=fix) from None
    except (OSError, ValueError, UnicodeDecodeError):
        raise ConfigError(f"{what} is unreadable or damaged", where=str(p), fix=fix) from None


#: the most parameters (and buffer values) a SPOT model may have: about 8 GB in float32, ten times the paper's
#: model (183 M); a larger configuration is refused before anything is allocated
MAX_PARAMETERS = 2_000_000_000
#: the longest safetensors header read (safetensors' own limit is 100 MB)
MAX_HEADER_BYTES = 100_000_000
#: safetensors dtype names -> torch dtype names
_DTYPES = {"F64": "float64", "F32": "float32", "F16": "float16", "BF16": "bfloat16", "I64": "int64", "I32": "int32",
           "I16": "int16", "I8": "int8", "U8": "uint8", "BOOL": "bool"}


class TensorSpec:
    """A tensor's name-free description, as a checkpoint's header or a model built on the meta device gives it."""

    def __init__(self, shape: tuple[int, ...], dtype: Any) -> None:
        self.shape, self.dtype = shape, dtype


def model_layout(cfg: Any, where: str | Path) -> dict[str, TensorSpec]:
    """The names, shapes and dtypes of ``SpotPolicy(cfg)``'s state, built on the meta device (no memory, no RNG).

    Raises:
        ConfigError: the model would hold more than ``MAX_PARAMETERS`` values.
    """
    import torch

    from .modeling import SpotPolicy

    with torch.device("meta"), torch.random.fork_rng(devices=[]):
        sd = SpotPolicy(cfg).state_dict()
    layout = {k: TensorSpec(tuple(int(n) for n in v.shape), v.dtype) for k, v in sd.items()}
    n = sum(math.prod(t.shape) for t in layout.values())
    if n > MAX_PARAMETERS:
        raise ConfigError(f"the SPOT configuration builds a model of {n:,} parameters (at most {MAX_PARAMETERS:,}): "
                          f"dim {cfg.dim}, {cfg.fusion_layers} fusion and {cfg.decoder_layers} decoder layers, "
                          f"ffn_mult {cfg.ffn_mult}", where=str(where),
                          fix="use a smaller configuration (dim, layers, ffn_mult)")
    return layout


def safetensors_layout(path: Path) -> dict[str, TensorSpec]:
    """The tensors a safetensors file holds (name -> shape, dtype), read from its header only.

    Raises:
        ConfigError: the file is missing, shorter than its header says, or its header is not a safetensors header.
    """
    import torch

    fix = "the file is truncated or damaged; retrain or restore it"
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            n = int.from_bytes(fh.read(8), "little")
            if size < 8 or n > min(MAX_HEADER_BYTES, size - 8):
                raise ValueError("header length")
            header = loads_json(fh.read(n))
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {path.name} ({type(exc).__name__})", where=str(path), fix=fix) from None
    if not isinstance(header, dict):
        raise ConfigError(f"{path.name} has no safetensors header", where=str(path), fix=fix)
    out = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        shape = entry.get("shape") if isinstance(entry, dict) else None
        dtype = _DTYPES.get(entry.get("dtype")) if isinstance(entry, dict) else None
        if (dtype is None or not isinstance(shape, list)
                or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape)):
            raise ConfigError(f"{path.name} describes the tensor {quote(name, 80)} in a way safetensors does not",
                              where=str(path), fix=fix)
        out[name] = TensorSpec(tuple(shape), getattr(torch, dtype))
    return out


def read_run(run_dir: str | Path) -> dict[str, Any]:
    """``run.json`` of a run folder, checked against ``RUN_SCHEMA`` and the configs; one-line error otherwise."""
    p = Path(run_dir) / "run.json"
    if not p.is_file():
        raise ConfigError("not a SPOT run folder (no run.json)", where=str(run_dir),
                          fix="pass the --out folder of `spvtp-bench spot train`")
    run = _read_json(p, "run.json", "restore it or retrain")
    if not isinstance(run, dict) or run.get("format") != RUN_FORMAT:
        raise ConfigError("run.json is not a SPOT run description", where=str(p), fix="pass a SPOT run folder")
    _schema_error(run, RUN_SCHEMA, "run.json", p)
    from .configuration import SpotConfig, TrainConfig

    try:
        cfg = SpotConfig.from_dict(run["model"])
        TrainConfig.from_dict(run["train"])
    except ConfigError as exc:
        raise ConfigError(f"run.json describes an invalid configuration: {exc.what}", where=str(p),
                          fix="restore run.json from the run's own training, or retrain") from None
    sc = run["data"]["sample_config"]
    if run["data"]["variant"] != cfg.variant:
        raise ConfigError(f"run.json is inconsistent: data.variant {quote(run['data']['variant'])} but the model is "
                          f"built for {quote(cfg.variant, 80)}", where=str(p), fix="restore run.json, or retrain")
    if sc.get("horizon") != cfg.horizon or not isinstance(sc.get("history"), int) or sc["history"] < cfg.history:
        raise ConfigError(f"run.json is inconsistent: the samples (horizon {quote(sc.get('horizon'))}, history "
                          f"{quote(sc.get('history'))}) do not fit the model (H = {cfg.horizon}, K = {cfg.history})",
                          where=str(p), fix="restore run.json, or retrain")
    return run


def first_difference(a: Any, b: Any, path: str = "") -> str | None:
    """Dotted path of the first place where two JSON values differ (None when equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else k)
            if d:
                return d
        return None
    return None if a == b else (path or "<root>")


def start_run(run_dir: Path, run: dict[str, Any], resume: bool, write: bool = True) -> bool:
    """Create the run folder, or check that a resumed one asks for the same run. Returns True if resuming.

    ``write=False`` (processes other than the first) only checks."""
    existing = run_dir / "run.json"
    if existing.exists():
        if not resume:
            raise ConfigError("the output folder already holds a SPOT run", where=str(run_dir),
                              fix="add --resume to continue it, or pass another --out")
        have = read_run(run_dir)
        # the version and the machine's conditions may change on a resume; each checkpoint's state.json says
        # which conditions trained up to it
        diff = first_difference({k: v for k, v in have.items() if k not in ("created_with", "conditions")},
                                {k: v for k, v in run.items() if k not in ("created_with", "conditions")})
        if diff:
            raise ConfigError(f"--resume with a changed configuration ({diff} differs from the run's)",
                              where=str(existing), fix="resume with the run's own options, or train into another --out")
        return True
    if resume and run_dir.exists() and any(run_dir.iterdir()):
        raise ConfigError("--resume of a folder that holds no run.json", where=str(run_dir),
                          fix="pass the run folder of an earlier `spot train`")
    if write:
        write_run(run_dir, run)
    return False


def write_run(run_dir: Path, run: dict[str, Any]) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(run_dir / "run.json", run)


def list_checkpoints(run_dir: Path) -> list[Path]:
    d = checkpoints_dir(run_dir)
    return sorted(p for p in d.glob("step-*") if p.is_dir()) if d.is_dir() else []


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The newest complete checkpoint folder, or None."""
    ck = list_checkpoints(run_dir)
    return ck[-1] if ck else None


def verify_checkpoint(ck: Path) -> dict[str, Any]:
    """``state.json`` of a checkpoint whose files match their recorded sha256; one-line error otherwise.

    The digests detect damage, not tampering (see the module docstring).
    """
    sp = ck / "state.json"
    fix = "delete this checkpoint folder; the previous one is used"
    state = _read_json(sp, "checkpoint state.json", fix)
    _schema_error(state, STATE_SCHEMA, "checkpoint state.json", sp)
    for name, digest in state["files"].items():
        f = ck / name
        if "/" in name or "\\" in name or name.startswith(".") or not f.is_file() or sha256_file(f) != digest:
            raise ConfigError(f"checkpoint file {quote(name, 80)} is missing, truncated or damaged (sha256 mismatch)",
                              where=str(ck), fix="delete this checkpoint folder to fall back to the previous one")
    if MODEL_FILE not in state["files"]:
        raise ConfigError(f"checkpoint state.json does not cover {MODEL_FILE}", where=str(sp), fix=fix)
    return state


# --- training state without pickle ------------------------------------------------------------------------
# Optimiser, scheduler and RNG state are trees of dicts, lists, tuples, numbers, strings and tensors. The tensors
# go to a safetensors file under generated names, the rest to JSON with small tags for what JSON lacks (tuples,
# non-string keys, non-finite floats, tensor references). Loading accepts exactly these node kinds.

def _encode(obj: Any, tensors: dict[str, Any], path: str) -> Any:
    import torch

    if isinstance(obj, torch.Tensor):
        name = f"t{len(tensors)}"
        tensors[name] = obj.detach().cpu().contiguous()
        return {"__tensor__": name}
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else {"__float__": repr(obj)}
    if isinstance(obj, tuple):
        return {"__tuple__": [_encode(v, tensors, f"{path}[{i}]") for i, v in enumerate(obj)]}
    if isinstance(obj, list):
        return [_encode(v, tensors, f"{path}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, dict):
        if all(isinstance(k, str) and not k.startswith("__") for k in obj):
            return {k: _encode(v, tensors, f"{path}.{k}") for k, v in obj.items()}
        return {"__items__": [[_encode(k, tensors, path), _encode(v, tensors, f"{path}.{k}")] for k, v in obj.items()]}
    raise TypeError(f"training state at {path or '<root>'} holds a {type(obj).__name__}, which is not stored")


def _decode(obj: Any, tensors: dict[str, Any]) -> Any:
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, list):
        return [_decode(v, tensors) for v in obj]
    if isinstance(obj, dict):
        if set(obj) == {"__tensor__"}:
            return tensors[obj["__tensor__"]]
        if set(obj) == {"__float__"}:
            return float(obj["__float__"])
        if set(obj) == {"__tuple__"}:
            return tuple(_decode(v, tensors) for v in obj["__tuple__"])
        if set(obj) == {"__items__"}:
            return {_decode(k, tensors): _decode(v, tensors) for k, v in obj["__items__"]}
        return {k: _decode(v, tensors) for k, v in obj.items()}
    raise ValueError(f"unexpected {type(obj).__name__}")


def write_training_state(folder: Path, training_state: dict[str, Any]) -> dict[str, str]:
    """Write ``training_state.safetensors`` and ``.json`` into ``folder``; returns their sha256 by name."""
    from safetensors.torch import save_file

    tensors: dict[str, Any] = {}
    tree = _encode(training_state, tensors, "")
    save_file(tensors, str(folder / STATE_TENSORS))
    os.chmod(folder / STATE_TENSORS, default_file_mode())
    atomic_write_text(folder / STATE_JSON, json.dumps(tree, sort_keys=True, allow_nan=False) + "\n")
    return {name: sha256_file(folder / name) for name in (STATE_TENSORS, STATE_JSON)}


def read_training_state(ck: Path) -> dict[str, Any]:
    """The optimiser, scheduler and RNG state of a verified checkpoint (no pickle anywhere)."""
    from safetensors.torch import load_file

    fix = "delete this checkpoint folder to fall back to the previous one, or train into another --out"
    for name in (STATE_TENSORS, STATE_JSON):
        if not (ck / name).is_file():
            if (ck / LEGACY_STATE_FILE).exists():
                raise ConfigError(f"checkpoint holds the pickled {LEGACY_STATE_FILE} of spvtp-bench 0.2, which is never loaded",
                                  where=str(ck), fix=f"re-save it with `spvtp-bench spot migrate {ck.parent.parent}`")
            raise ConfigError(f"checkpoint has no {name}, so it cannot be resumed", where=str(ck), fix=fix)
    try:
        tensors = load_file(str(ck / STATE_TENSORS))
        tree = json.loads((ck / STATE_JSON).read_text(encoding="utf-8"))
        out = _decode(tree, tensors)
    except Exception as exc:  # a damaged or crafted file: data formats only, so nothing ran
        raise ConfigError(f"checkpoint training state is damaged ({type(exc).__name__})", where=str(ck), fix=fix) from None
    if not isinstance(out, dict) or not {"optimizer", "scheduler", "rng_cpu"} <= set(out):
        raise ConfigError("checkpoint training state lacks optimizer, scheduler or rng_cpu", where=str(ck), fix=fix)
    return out


def training_state_problem(ts: Any) -> str | None:
    """What makes ``ts`` no SPOT training state (None when it is one): an ``optimizer`` with ``state`` and
    ``param_groups``, a ``scheduler`` dict, an ``rng_cpu`` that torch accepts as its CPU generator state, and
    ``rng_cuda`` (optional) a list of byte tensors."""
    import torch

    if not isinstance(ts, dict) or not {"optimizer", "scheduler", "rng_cpu"} <= set(ts):
        return "no optimizer, scheduler and rng_cpu"
    opt = ts["optimizer"]
    if not isinstance(opt, dict) or not isinstance(opt.get("state"), dict) or not isinstance(opt.get("param_groups"), list):
        return "optimizer is not an optimiser state (state and param_groups)"
    if not isinstance(ts["scheduler"], dict):
        return "scheduler is not a scheduler state (a dict)"
    rng = ts["rng_cpu"]
    if not isinstance(rng, torch.Tensor) or rng.dtype != torch.uint8 or rng.dim() != 1:
        return f"rng_cpu is {quote(rng, 60) if not isinstance(rng, torch.Tensor) else f'a {rng.dtype} tensor'}, " \
               "not the byte tensor of a generator state"
    try:
        with torch.random.fork_rng(devices=[]):
            torch.random.set_rng_state(rng)
    except (RuntimeError, ValueError, TypeError):
        return f"rng_cpu ({rng.numel()} bytes) is not a CPU generator state"
    cuda = ts.get("rng_cuda", [])
    if not isinstance(cuda, (list, tuple)) or not all(isinstance(t, torch.Tensor) and t.dtype == torch.uint8
                                                      for t in cuda):
        return "rng_cuda is not a list of generator states"
    return None


def migrate_run(run_dir: str | Path) -> list[Path]:
    """Re-save every 0.2-format checkpoint of a run (pickled ``training_state.pt``) in the safetensors + JSON format.

    The old file is read with ``torch.load(weights_only=True)``: torch's restricted loader, which builds tensors
    and plain containers only and refuses anything else (a crafted file runs nothing). Returns the checkpoints
    migrated.
    """
    import torch

    rd = Path(run_dir)
    read_run(rd)
    done = []
    for ck in list_checkpoints(rd):
        legacy = ck / LEGACY_STATE_FILE
        if not legacy.is_file():
            continue
        try:
            import warnings

            with warnings.catch_warnings():  # torch's note on the pickle protocol of a file it refuses anyway
                warnings.simplefilter("ignore")
                ts = torch.load(str(legacy), map_location="cpu", weights_only=True)
        except Exception as exc:
            raise ConfigError(f"{LEGACY_STATE_FILE} holds more than tensors and plain containers, or is damaged "
                              f"({type(exc).__name__}); it was not loaded", where=str(legacy),
                              fix="delete this checkpoint and resume from an earlier one, or retrain") from None
        state = _read_json(ck / "state.json", "checkpoint state.json", "retrain")
        if not isinstance(state, dict) or not isinstance(state.get("files"), dict):
            raise ConfigError("checkpoint state.json is not valid", where=str(ck / "state.json"), fix="retrain")
        problem = training_state_problem(ts)
        if problem is not None:  # checked before anything is rewritten
            raise ConfigError(f"{LEGACY_STATE_FILE} is not a SPOT training state: {problem}", where=str(legacy),
                              fix="delete this checkpoint and resume from an earlier one, or retrain")
        files = {k: v for k, v in state["files"].items() if k != LEGACY_STATE_FILE}
        try:
            files.update(write_training_state(ck, ts))
        except TypeError as exc:  # a value no training state holds (bytes, complex ...)
            for name in (STATE_TENSORS, STATE_JSON):
                (ck / name).unlink(missing_ok=True)
            raise ConfigError(f"{LEGACY_STATE_FILE} is not a SPOT training state ({exc})", where=str(legacy),
                              fix="delete this checkpoint and resume from an earlier one, or retrain") from None
        atomic_write_json(ck / "state.json", {**state, "files": files})
        legacy.unlink()
        done.append(ck)
    return done


def save_checkpoint(run_dir: Path, name: str, model_state: dict[str, Any], training_state: dict[str, Any] | None,
                    state: dict[str, Any], keep: int) -> Path:
    """Write a checkpoint folder atomically (temporary folder, then rename) and prune old ones."""
    from safetensors.torch import save_file

    d = checkpoints_dir(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    final = d / name
    tmp = d / f".tmp-{name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    save_file({k: v.detach().cpu().contiguous() for k, v in model_state.items()}, str(tmp / MODEL_FILE))
    os.chmod(tmp / MODEL_FILE, default_file_mode())  # safetensors creates 0600; give the mode a plain write gives
    files = {MODEL_FILE: sha256_file(tmp / MODEL_FILE)}
    if training_state is not None:
        files.update(write_training_state(tmp, training_state))
    atomic_write_json(tmp / "state.json", {**state, "files": files})
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    atomic_write_text(d / "latest", name + "\n")
    for old in list_checkpoints(run_dir)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def _load_tensors(path: Path) -> dict[str, Any]:
    """The tensors of a safetensors file; one line naming the file when it is missing, truncated or not one."""
    from safetensors.torch import load_file

    try:
        return load_file(str(path))
    except Exception as exc:
        raise ConfigError(f"cannot read {path.name} ({type(exc).__name__})", where=str(path),
                          fix="the file is truncated or damaged; retrain or restore it") from None


def check_tensors(own: dict[str, Any], have: dict[str, Any], where: Path, strict: bool) -> None:
    """Raise one clear line unless the checkpoint tensors ``have`` fit the model's ``own`` (names, shapes, dtypes).

    ``strict=False`` allows a frozen backbone's tensors to be absent (they live in ``backbone.safetensors``).
    """
    missing = [k for k in own if k not in have and (strict or not k.startswith(_backbone_prefix()))]
    unexpected = [k for k in have if k not in own]
    wrong = [k for k in own if k in have and (tuple(have[k].shape) != tuple(own[k].shape) or have[k].dtype != own[k].dtype)]
    if missing or unexpected or wrong:
        first = (missing or unexpected or wrong)[0]
        detail = ""
        if first in wrong:
            detail = f": {tuple(have[first].shape)} {have[first].dtype} where the configuration gives {tuple(own[first].shape)} {own[first].dtype}"
        raise ConfigError(f"checkpoint weights do not fit the run's configuration ({len(missing)} missing, "
                          f"{len(unexpected)} unexpected, {len(wrong)} of another shape or dtype; first {quote(first, 80)}{detail})",
                          where=str(where), fix="use the run.json that came with it, or retrain")


def policy_state(model: Any) -> dict[str, Any]:
    """The weights a checkpoint stores: everything but a frozen backbone (saved once in backbone.safetensors)."""
    sd = model.state_dict()
    if model.cfg.freeze_backbone:
        sd = {k: v for k, v in sd.items() if not k.startswith(_backbone_prefix())}
    return sd


def save_backbone(run_dir: Path, model: Any) -> str:
    """Write the frozen backbone's weights once; returns the file's sha256."""
    from safetensors.torch import save_file

    p = run_dir / "backbone.safetensors"
    if not p.exists():
        tmp = run_dir / f".backbone-{os.getpid()}.safetensors"
        save_file({k: v.detach().cpu().contiguous() for k, v in model.backbone.model.state_dict().items()}, str(tmp))
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, p)
    return sha256_file(p)


def load_policy(run_or_checkpoint: str | Path, device: str = "cpu") -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """A trained ``SpotPolicy`` in eval mode, its run description and checkpoint state.

    Accepts a run folder (its newest checkpoint) or one checkpoint folder.
    """
    import torch

    from .configuration import SpotConfig
    from .modeling import SpotPolicy

    p = Path(run_or_checkpoint)
    if (p / "state.json").is_file() and p.parent.name == "checkpoints":
        ck, run_dir = p, p.parent.parent
    else:
        run_dir = p
        found = latest_checkpoint(p) if (p / "run.json").is_file() else None
        if (p / "run.json").is_file() and found is None:
            raise ConfigError("the run has no checkpoint yet", where=str(p), fix="train it (or resume it) first")
        ck = found or p
    run = read_run(run_dir)
    state = verify_checkpoint(ck)
    cfg = SpotConfig.from_dict(run["model"])
    # the shapes first, from the meta device and the files' headers: a run.json edited to a huge model (or a
    # header that names huge tensors) is one line before any memory is taken
    header = safetensors_layout(ck / MODEL_FILE)
    if cfg.freeze_backbone:
        bb_layout = safetensors_layout(run_dir / "backbone.safetensors")
        header.update({_backbone_prefix() + "model." + k: v for k, v in bb_layout.items()})
    check_tensors(model_layout(cfg, run_dir / "run.json"), header, ck, strict=True)
    with torch.random.fork_rng(devices=[]):
        model = SpotPolicy(cfg)
    sd = _load_tensors(ck / MODEL_FILE)
    if cfg.freeze_backbone:
        bb = _load_tensors(run_dir / "backbone.safetensors")
        sd.update({_backbone_prefix() + "model." + k: v for k, v in bb.items()})
    check_tensors(model.state_dict(), sd, ck, strict=True)
    model.load_state_dict(sd, strict=True)
    model.to(device).eval()
    return model, run, state
