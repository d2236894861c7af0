"""SPOT run folders are data: no pickle is ever loaded, and a tampered or damaged folder is one clear line.

Every file a user can hand SPOT (a run folder's checkpoint files, ``--backbone-weights``, a feature cache, the
predictor's options) is tried here with a crafted pickle whose unpickling would create a marker file: the marker
must never appear, and the refusal must be a ``ConfigError`` (one line, exit 2 on the command line).
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import stat
from pathlib import Path
from typing import Any

import numpy as np
import pytest

for _m in ("torch", "timm", "accelerate", "diffusers", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from click.testing import CliRunner  # noqa: E402
from safetensors.torch import load_file, save_file  # noqa: E402
from spvtp_baselines.spot.checkpoint import (  # noqa: E402
    LEGACY_STATE_FILE,
    STATE_JSON,
    STATE_TENSORS,
    latest_checkpoint,
    load_policy,
    migrate_run,
    read_training_state,
)
from spvtp_baselines.spot.predictor import SpotPredictor  # noqa: E402

from spvtp_bench.cli import main  # noqa: E402
from spvtp_bench.errors import ConfigError  # noqa: E402
from spvtp_bench.io import sha256_file  # noqa: E402
from tests.spot.factory import tiny_config, tiny_train, train_run  # noqa: E402


class _Payload:
    """Unpickling this runs ``os.system`` (touching a marker file): what an attacker's checkpoint would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.system, (f"touch {self.marker}",))


def crafted_pickle(path: Path, marker: Path, wrap: bool = True) -> None:
    obj: Any = _Payload(marker)
    if wrap:  # the shape of a real training state, with the payload inside
        obj = {"optimizer": {"state": {}, "param_groups": []}, "scheduler": {}, "rng_cpu": obj}
    path.write_bytes(pickle.dumps(obj))


def _rehash(ck: Path) -> None:
    """Recompute state.json's digests, as an attacker would: the digests detect damage, not tampering."""
    state = json.loads((ck / "state.json").read_text())
    state["files"] = {name: sha256_file(ck / name) for name in state["files"] if (ck / name).is_file()}
    (ck / "state.json").write_text(json.dumps(state))


@pytest.fixture()
def run_copy(tiny_run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(tiny_run, out)
    return out


def test_checkpoints_hold_no_pickle_and_the_mode_a_plain_write_gives(tiny_run: Path) -> None:
    ck = latest_checkpoint(tiny_run)
    assert ck is not None
    names = sorted(p.name for p in ck.iterdir())
    assert names == sorted(["model.safetensors", STATE_TENSORS, STATE_JSON, "state.json"])
    state = read_training_state(ck)
    assert {"optimizer", "scheduler", "rng_cpu"} <= set(state)
    assert isinstance(state["rng_cpu"], torch.Tensor) and state["rng_cpu"].dtype == torch.uint8
    assert all(isinstance(k, int) for k in state["optimizer"]["state"])  # keys come back as they went in
    umask = os.umask(0)
    os.umask(umask)
    for f in (ck / "model.safetensors", ck / STATE_TENSORS, tiny_run / "backbone.safetensors"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~umask, f


@pytest.mark.parametrize("name", [STATE_TENSORS, STATE_JSON, "model.safetensors"])
def test_a_crafted_pickle_in_a_checkpoint_never_runs(name: str, run_copy: Path, tiny_root: Path,
                                                    tiny_manifest_path: Path, vit_weights: Path, feature_dir: Path,
                                                    tmp_path: Path) -> None:
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    marker = tmp_path / "pwned"
    crafted_pickle(ck / name, marker)
    _rehash(ck)  # even with matching digests
    state = json.loads((ck / "state.json").read_text())
    state["finished"] = False
    (ck / "state.json").write_text(json.dumps(state))
    with pytest.raises(ConfigError):
        if name == "model.safetensors":
            load_policy(run_copy)
        else:
            read_training_state(ck)
    with pytest.raises(ConfigError):
        train_run(tiny_root, tiny_manifest_path, run_copy, vit_weights, feature_dir, tc=tiny_train(epochs=2),
                  resume=True)
    assert not marker.exists()


def test_a_pre_0_3_run_is_refused_with_the_migration_and_migrates(run_copy: Path, tmp_path: Path) -> None:
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    state = read_training_state(ck)
    for name in (STATE_TENSORS, STATE_JSON):  # back to the old layout: one torch pickle of the same tree
        (ck / name).unlink()
    torch.save(state, ck / LEGACY_STATE_FILE)
    _rehash(ck)
    with pytest.raises(ConfigError, match="pickled training_state.pt of spvtp-bench 0.2.*spvtp-bench spot migrate"):
        read_training_state(ck)
    load_policy(run_copy)  # predicting needs only the safetensors weights: a 0.2 run still predicts
    r = CliRunner().invoke(main, ["spot", "migrate", str(run_copy)])
    assert r.exit_code == 0, r.output
    assert not (ck / LEGACY_STATE_FILE).exists()
    again = read_training_state(ck)
    assert torch.equal(again["rng_cpu"], state["rng_cpu"])
    assert again["optimizer"]["param_groups"] == state["optimizer"]["param_groups"]
    load_policy(run_copy)  # digests were rewritten with the new files


def test_migrate_refuses_a_crafted_legacy_pickle_without_running_it(run_copy: Path, tmp_path: Path) -> None:
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    for name in (STATE_TENSORS, STATE_JSON):
        (ck / name).unlink()
    marker = tmp_path / "pwned"
    crafted_pickle(ck / LEGACY_STATE_FILE, marker)
    _rehash(ck)
    r = CliRunner().invoke(main, ["spot", "migrate", str(run_copy)])
    assert r.exit_code == 2 and "error:" in r.output and "Traceback" not in r.output
    assert "was not loaded" in r.output
    assert not marker.exists()
    with pytest.raises(ConfigError):
        migrate_run(run_copy)
    assert not marker.exists()


def test_a_crafted_pickle_as_backbone_weights_never_runs(tiny_root: Path, tiny_manifest_path: Path,
                                                         tmp_path: Path) -> None:
    from spvtp_baselines.spot.backbone import Backbone

    marker = tmp_path / "pwned"
    for suffix in (".pth", ".bin", ".safetensors"):
        path = tmp_path / f"weights{suffix}"
        crafted_pickle(path, marker, wrap=False)
        with pytest.raises(ConfigError, match="cannot read the weights"):
            Backbone(tiny_config(), path)
    assert not marker.exists()


def test_a_crafted_pickle_in_the_feature_cache_never_runs(tiny_run: Path, feature_dir: Path, tmp_path: Path) -> None:
    from spvtp_baselines.spot.features import FeatureStore

    cache = tmp_path / "features"
    shutil.copytree(feature_dir, cache)
    marker = tmp_path / "pwned"
    chunk = sorted((cache / "chunks").glob("*.keys.npy"))[0]
    np.save(chunk, np.array([_Payload(marker)], dtype=object), allow_pickle=True)
    identity = json.loads((cache / "cache.json").read_text())
    store = FeatureStore(cache, identity)  # the object array is refused (allow_pickle=False): a damaged chunk
    assert not store.has_chunk(chunk.name[: -len(".keys.npy")])  # is skipped and rebuilt when needed
    assert not marker.exists()


def _edit_run(run: Path, edit: Any) -> None:
    d = json.loads((run / "run.json").read_text())
    d = edit(d)
    (run / "run.json").write_text(json.dumps(d))


TAMPERED_RUNS = {
    "list": lambda d: [d],
    "dim string": lambda d: {**d, "model": {**d["model"], "dim": "abc"}},
    "dim huge": lambda d: {**d, "model": {**d["model"], "dim": 1e9}},
    "dim other": lambda d: {**d, "model": {**d["model"], "dim": 64}},
    "horizon other": lambda d: {**d, "model": {**d["model"], "horizon": 8}},
    "history other": lambda d: {**d, "model": {**d["model"], "history": 2}},
    "no model": lambda d: {k: v for k, v in d.items() if k != "model"},
    "no data": lambda d: {k: v for k, v in d.items() if k != "data"},
    "seed string": lambda d: {**d, "seed": "42"},
    "bad protocol id": lambda d: {**d, "data": {**d["data"], "protocol_id": "../../etc"}},
}


@pytest.mark.parametrize("case", list(TAMPERED_RUNS))
def test_a_tampered_run_json_is_one_line(case: str, run_copy: Path) -> None:
    _edit_run(run_copy, TAMPERED_RUNS[case])
    with pytest.raises(ConfigError):
        load_policy(run_copy)
    r = CliRunner().invoke(main, ["conformance", "--predictor", "spot", "--predictor-arg", f"checkpoint={run_copy}"])
    assert r.exit_code != 0 and "Traceback" not in r.output and "error:" in r.output, r.output


TAMPERED_STATES = {
    "list": lambda d: [d],
    "files string": lambda d: {**d, "files": "model.safetensors"},
    "files escape": lambda d: {**d, "files": {**d["files"], "../run.json": "0" * 64}},
    "no files": lambda d: {k: v for k, v in d.items() if k != "files"},
    "step string": lambda d: {**d, "global_step": "x"},
}


@pytest.mark.parametrize("case", list(TAMPERED_STATES))
def test_a_tampered_state_json_is_one_line(case: str, run_copy: Path) -> None:
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    d = json.loads((ck / "state.json").read_text())
    (ck / "state.json").write_text(json.dumps(TAMPERED_STATES[case](d)))
    with pytest.raises(ConfigError):
        load_policy(run_copy)


def test_a_reshaped_tensor_is_one_line(run_copy: Path) -> None:
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    sd = load_file(str(ck / "model.safetensors"))
    name = sorted(k for k in sd if sd[k].ndim == 2)[0]
    sd[name] = sd[name].reshape(-1).contiguous()
    save_file(sd, str(ck / "model.safetensors"))
    _rehash(ck)
    with pytest.raises(ConfigError, match="do not fit the run's configuration.*of another shape"):
        load_policy(run_copy)


BAD_ARGS = [
    ("device", "banana", "device must be"),
    ("device", 3, "device must be"),
    ("device", "cuda:0", "not available"),
    ("memo_gib", "abc", "memo_gib must be a finite number"),
    ("memo_gib", float("nan"), "memo_gib must be a finite number"),
    ("memo_gib", 1e300, "out of range"),
    ("allow_mismatch", "maybe", "allow_mismatch must be true or false"),
    ("noise_seed", -1, "out of range"),
    ("noise_seed", "x", "noise_seed must be an integer"),
]


@pytest.mark.parametrize(("key", "value", "msg"), BAD_ARGS)
def test_bad_predictor_options_are_one_line(key: str, value: Any, msg: str, tiny_run: Path) -> None:
    if key == "device" and value == "cuda:0" and torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    with pytest.raises(ConfigError, match=msg):
        SpotPredictor(str(tiny_run), **{key: value})


def test_feature_cache_must_be_a_feature_cache(tiny_run: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a feature-cache folder"):
        SpotPredictor(str(tiny_run), feature_cache="/etc/passwd")
    with pytest.raises(ConfigError, match="not a feature-cache folder"):
        SpotPredictor(str(tiny_run), feature_cache=str(tmp_path))
    assert not (tmp_path / "chunks").exists()  # nothing created in a folder that was not a cache


@pytest.mark.parametrize(("text", "expect"), [("False", False), ("false", False), ("0", False), ("no", False),
                                              ("True", True), ("yes", True), ("1", True)])
def test_allow_mismatch_parses_strictly(text: str, expect: bool, tiny_run: Path) -> None:
    from spvtp_bench.harness.registry import parse_value

    assert SpotPredictor(str(tiny_run), allow_mismatch=parse_value(text)).allow_mismatch is expect


def test_checkpoint_path_expands_the_home_folder(tiny_run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(tiny_run.parent))
    p = SpotPredictor(f"~/{tiny_run.name}")
    assert p.checkpoint == str(tiny_run)


def test_bad_settings_on_the_command_line_are_one_line(tiny_root: Path, tiny_manifest_path: Path,
                                                       tmp_path: Path) -> None:
    for setting in ("dim=abc", "dim=1e9", "freeze_backbone=maybe", "epochs=0"):
        r = CliRunner().invoke(main, ["spot", "train", "--data-root", str(tiny_root), "--manifest",
                                      str(tiny_manifest_path), "--preset", "tiny", "--set", setting, "--out",
                                      str(tmp_path / "r")])
        assert r.exit_code == 2 and "error:" in r.output and "Traceback" not in r.output, (setting, r.output)
        assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("kwargs", ['{"pretrained": true}', '{"bogus": 1}', '{"mlp_ratio": 4000}',
                                    '{"checkpoint_path": "/tmp/x.pth"}', '{"depth": "2"}'])
def test_backbone_kwargs_are_checked_before_timm_sees_them(kwargs: str, tiny_root: Path, tiny_manifest_path: Path,
                                                           tmp_path: Path) -> None:
    """Only architecture sizes, bounded: never ``pretrained`` (a download) nor a path to a checkpoint."""
    r = CliRunner().invoke(main, ["spot", "train", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
                                  "--preset", "tiny", "--set", f"backbone_kwargs={kwargs}", "--out", str(tmp_path / "r")])
    assert r.exit_code == 2 and "error:" in r.output and "backbone_kwargs" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "r").exists()


def test_a_tampered_run_json_cannot_ask_timm_for_a_download(run_copy: Path) -> None:
    _edit_run(run_copy, lambda d: {**d, "model": {**d["model"], "backbone_kwargs": {"pretrained": True}}})
    with pytest.raises(ConfigError, match="backbone_kwargs may not set 'pretrained'"):
        load_policy(run_copy)


@pytest.mark.parametrize("state", [{"optimizer": b"abc", "scheduler": {}, "rng_cpu": torch.zeros(3, dtype=torch.uint8)},
                                   [1, 2, 3], {"optimizer": {}, "scheduler": {}, "rng_cpu": 1j}])
def test_migrate_refuses_what_no_training_state_holds(state: Any, run_copy: Path) -> None:
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    for name in (STATE_TENSORS, STATE_JSON):
        (ck / name).unlink()
    torch.save(state, ck / LEGACY_STATE_FILE)
    _rehash(ck)
    r = CliRunner().invoke(main, ["spot", "migrate", str(run_copy)])
    assert r.exit_code == 2 and "is not a SPOT training state" in r.output and "Traceback" not in r.output, r.output
    assert (ck / LEGACY_STATE_FILE).exists() and not (ck / STATE_TENSORS).exists()


def test_a_damaged_backbone_file_is_named(run_copy: Path) -> None:
    (run_copy / "backbone.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ConfigError, match=r"backbone\.safetensors: cannot read backbone\.safetensors"):
        load_policy(run_copy)


def test_spot_train_never_writes_into_a_bundle_or_data_root(tiny_root: Path, tiny_manifest_path: Path) -> None:
    before = sorted(p.name for p in tiny_root.iterdir())
    r = CliRunner().invoke(main, ["spot", "train", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
                                  "--preset", "tiny", "--out", str(tiny_root / "run")])
    assert r.exit_code == 2 and "data root" in r.output
    assert sorted(p.name for p in tiny_root.iterdir()) == before
