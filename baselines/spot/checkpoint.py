"""Run folders and checkpoints: what a SPOT training run leaves behind, and how it is loaded back.

``RUN_DIR/``::

    run.json                   model and training config, data (manifest sha, protocol id, variant, sample
                               config), seed, backbone weights identity: a resumed run must match it exactly
    backbone.safetensors       the frozen backbone's weights (a trainable one lives in each checkpoint)
    checkpoints/step-00000420/ model.safetensors (policy weights, action normalisation included),
                               training_state.pt (optimiser, scheduler, RNG), state.json (position, sha256
                               of both files, finished flag); written to a temporary folder and renamed
    checkpoints/latest         name of the newest checkpoint
    log.jsonl, val.jsonl       training loss and validation metrics (overall and per scene)
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

from spvtp_bench.errors import ConfigError
from spvtp_bench.io import atomic_write_json, atomic_write_text, sha256_file

RUN_FORMAT = "spot-run"
MODEL_FILE = "model.safetensors"
STATE_FILE = "training_state.pt"


def _backbone_prefix() -> str:
    return "backbone."


def checkpoints_dir(run_dir: Path) -> Path:
    return run_dir / "checkpoints"


def read_run(run_dir: str | Path) -> dict[str, Any]:
    """``run.json`` of a run folder; one-line error when it is not one."""
    p = Path(run_dir) / "run.json"
    if not p.is_file():
        raise ConfigError("not a SPOT run folder (no run.json)", where=str(run_dir),
                          fix="pass the --out folder of `spvtp-bench spot train`")
    try:
        run = json.loads(p.read_text())
    except ValueError:
        raise ConfigError("run.json is damaged", where=str(p), fix="restore it or retrain") from None
    if run.get("format") != RUN_FORMAT:
        raise ConfigError("run.json is not a SPOT run description", where=str(p), fix="pass a SPOT run folder")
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
        diff = first_difference({k: v for k, v in have.items() if k != "created_with"},
                                {k: v for k, v in run.items() if k != "created_with"})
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
    """``state.json`` of a checkpoint whose files match their recorded sha256; one-line error otherwise."""
    sp = ck / "state.json"
    try:
        state = json.loads(sp.read_text())
    except (OSError, ValueError):
        raise ConfigError("checkpoint has no readable state.json", where=str(ck),
                          fix="delete this checkpoint folder; the previous one is used") from None
    for name, digest in state.get("files", {}).items():
        f = ck / name
        if not f.is_file() or sha256_file(f) != digest:
            raise ConfigError(f"checkpoint file {name} is truncated or damaged (sha256 mismatch)", where=str(ck),
                              fix="delete this checkpoint folder to fall back to the previous one")
    return state


def save_checkpoint(run_dir: Path, name: str, model_state: dict[str, Any], training_state: dict[str, Any] | None,
                    state: dict[str, Any], keep: int) -> Path:
    """Write a checkpoint folder atomically (temporary folder, then rename) and prune old ones."""
    import torch
    from safetensors.torch import save_file

    d = checkpoints_dir(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    final = d / name
    tmp = d / f".tmp-{name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    save_file({k: v.detach().cpu().contiguous() for k, v in model_state.items()}, str(tmp / MODEL_FILE))
    files = {MODEL_FILE: sha256_file(tmp / MODEL_FILE)}
    if training_state is not None:
        torch.save(training_state, tmp / STATE_FILE)
        files[STATE_FILE] = sha256_file(tmp / STATE_FILE)
    atomic_write_json(tmp / "state.json", {**state, "files": files})
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    atomic_write_text(d / "latest", name + "\n")
    for old in list_checkpoints(run_dir)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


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
        os.replace(tmp, p)
    return sha256_file(p)


def load_policy(run_or_checkpoint: str | Path, device: str = "cpu") -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """A trained ``SpotPolicy`` in eval mode, its run description and checkpoint state.

    Accepts a run folder (its newest checkpoint) or one checkpoint folder.
    """
    import torch
    from safetensors.torch import load_file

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
    with torch.random.fork_rng(devices=[]):
        model = SpotPolicy(cfg)
    try:
        sd = load_file(str(ck / MODEL_FILE))
        if cfg.freeze_backbone:
            bb = load_file(str(run_dir / "backbone.safetensors"))
            sd.update({_backbone_prefix() + "model." + k: v for k, v in bb.items()})
    except Exception as exc:
        raise ConfigError(f"cannot read the checkpoint weights ({type(exc).__name__})", where=str(ck),
                          fix="the files are truncated or damaged; retrain or restore them") from None
    missing, unexpected = model.load_state_dict(sd, strict=False)
    if missing or unexpected:
        raise ConfigError(f"checkpoint weights do not fit the run's configuration ({len(missing)} missing, "
                          f"{len(unexpected)} unexpected)", where=str(ck), fix="use the run.json that came with it")
    model.to(device).eval()
    return model, run, state
