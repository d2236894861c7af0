"""SPOT run folders: a checkpoint's file list names files inside it only, a training state round-trips whatever
its dict keys look like, and weights of another dtype do not fit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

for _m in ("torch", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from spvtp_baselines.spot.checkpoint import (  # noqa: E402
    MODEL_FILE,
    check_tensors,
    read_training_state,
    verify_checkpoint,
    write_training_state,
)

from spvtp_bench.errors import ConfigError  # noqa: E402
from spvtp_bench.io import sha256_file  # noqa: E402


def _checkpoint_in(ck: Path, extra: dict[str, Path]) -> None:
    """A model file in ``ck`` and a state.json listing it and ``extra`` (name -> the file it resolves to), each
    with its true sha256."""
    (ck / MODEL_FILE).write_bytes(b"weights")
    files = {MODEL_FILE: sha256_file(ck / MODEL_FILE), **{n: sha256_file(t) for n, t in extra.items()}}
    (ck / "state.json").write_text(json.dumps({"files": files, "global_step": 1}))


def test_a_checkpoint_listing_its_own_files_verifies(tmp_path: Path) -> None:
    ck = tmp_path / "run" / "checkpoints" / "step-1"
    ck.mkdir(parents=True)
    (ck / "notes.json").write_text("{}")
    _checkpoint_in(ck, {"notes.json": ck / "notes.json"})
    assert set(verify_checkpoint(ck)["files"]) == {MODEL_FILE, "notes.json"}


@pytest.mark.parametrize("name", ["a/../../x", "a/../x", "a/x"])
def test_a_file_name_with_a_path_separator_is_refused(tmp_path: Path, name: str) -> None:
    """Even when the path resolves to a real file with the recorded digest (here outside the checkpoint, through
    a directory that exists): state.json names files of its own folder, nothing else is read."""
    ck = tmp_path / "run" / "checkpoints" / "step-1"
    (ck / "a").mkdir(parents=True)
    target = (ck / name).resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"outside")
    _checkpoint_in(ck, {name: target})
    with pytest.raises(ConfigError, match="missing, truncated or damaged"):
        verify_checkpoint(ck)


@pytest.mark.parametrize("tagged", [
    {"__tuple__": [1, 2]},
    {"__float__": "nan"},
    {"__tensor__": "t0"},
    {"__items__": [[1, 2]]},
    {"__private": 3, "plain": 4},
], ids=["tuple-tag", "float-tag", "tensor-tag", "items-tag", "dunder-key"])
def test_dicts_whose_keys_look_like_tags_round_trip(tmp_path: Path, tagged: dict) -> None:
    """A state dict key that reads like one of the encoding's tags (``__tuple__`` ...) is stored as data, so it
    comes back as the same dict, not as a tuple, a float or a tensor."""
    ts = {"optimizer": {"state": {0: {"step": torch.tensor(3.0)}}, "param_groups": [{"lr": 0.1, "meta": tagged}]},
          "scheduler": {"last_epoch": 2}, "rng_cpu": torch.arange(4, dtype=torch.uint8)}
    write_training_state(tmp_path, ts)
    back = read_training_state(tmp_path)
    assert back["optimizer"]["param_groups"][0]["meta"] == tagged
    assert type(back["optimizer"]["param_groups"][0]["meta"]) is dict
    assert torch.equal(back["optimizer"]["state"][0]["step"], torch.tensor(3.0))
    assert torch.equal(back["rng_cpu"], ts["rng_cpu"]) and back["scheduler"] == {"last_epoch": 2}


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64], ids=str)
def test_weights_of_another_dtype_do_not_fit(tmp_path: Path, dtype: torch.dtype) -> None:
    """A float16 checkpoint would load (``load_state_dict`` casts silently) and score other numbers."""
    own = {"head.weight": torch.zeros(2, 3), "head.bias": torch.zeros(2)}
    have = {"head.weight": torch.zeros(2, 3, dtype=dtype), "head.bias": torch.zeros(2)}
    with pytest.raises(ConfigError, match="1 of another shape or dtype; first 'head.weight'"):
        check_tensors(own, have, tmp_path, strict=True)
    check_tensors(own, {k: v.clone() for k, v in own.items()}, tmp_path, strict=True)  # same dtype: fits
