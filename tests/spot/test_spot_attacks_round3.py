"""Attack round 3 (issue 25, section 1) on SPOT: a training that diverges (``--set lr=1e12``, NaN weights), a
``run.json`` that asks for a model of hundreds of GB, a tensor name of 100,000 characters, a training state whose
``rng_cpu`` is ``"abc"``, a feature cache inside a data root, and a run.json nested too deeply."""

from __future__ import annotations

import json
import resource
import shutil
from pathlib import Path
from typing import Any

import pytest

for _m in ("torch", "timm", "accelerate", "diffusers", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from click.testing import CliRunner  # noqa: E402
from safetensors.torch import load_file, save_file  # noqa: E402
from spvtp_baselines.spot.checkpoint import (  # noqa: E402
    LEGACY_STATE_FILE,
    MAX_PARAMETERS,
    STATE_JSON,
    STATE_TENSORS,
    latest_checkpoint,
    load_policy,
    model_layout,
    read_training_state,
)

from spvtp_bench.cli import main  # noqa: E402
from spvtp_bench.errors import ConfigError  # noqa: E402
from spvtp_bench.io import sha256_file  # noqa: E402
from tests.spot.factory import tiny_config, tiny_train, train_run  # noqa: E402


def one_error_line(r: Any) -> str:
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    return lines[0]


def _strict_lines(path: Path) -> list[dict[str, Any]]:
    """Every line of a JSON-lines file, parsed as strict JSON (a bare NaN is refused)."""
    def refuse(name: str) -> Any:
        raise ValueError(f"{name} is not JSON")

    return [json.loads(line, parse_constant=refuse) for line in path.read_text().splitlines()]


def _rehash(ck: Path) -> None:
    state = json.loads((ck / "state.json").read_text())
    state["files"] = {name: sha256_file(ck / name) for name in state["files"] if (ck / name).is_file()}
    (ck / "state.json").write_text(json.dumps(state))


@pytest.fixture()
def run_copy(tiny_run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(tiny_run, out)
    return out


# ---- a training that diverges ----------------------------------------------------------------------------------


def test_a_diverging_training_stops_in_one_line_naming_the_step(tiny_root: Path, tiny_manifest_path: Path,
                                                               tmp_path: Path) -> None:
    """``--set lr=1e12`` once ran on to a TypeError traceback at the first validation, with no checkpoint, and
    wrote bare NaN (not JSON) into log.jsonl."""
    out = tmp_path / "run"
    r = CliRunner().invoke(main, ["spot", "train", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
                                  "--preset", "tiny", "--set", "lr=1e12", "--cpu", "--threads", "1", "--quiet",
                                  "--cache-dir", str(tmp_path / "cache"), "--feature-cache", str(tmp_path / "f"),
                                  "--out", str(out)])
    line = one_error_line(r)
    assert "training diverged at step" in line and "the training loss is nan" in line and "--set lr=" in line
    step = int(line.split("training diverged at step ")[1].split(":")[0])
    rows = _strict_lines(out / "log.jsonl")
    assert rows[-1]["step"] == step and rows[-1]["loss"] is None
    assert latest_checkpoint(out) is None


def test_nan_weights_stop_at_the_first_step(tiny_root: Path, tiny_manifest_path: Path, vit_weights: Path,
                                            tmp_path: Path) -> None:
    sd = load_file(str(vit_weights))
    sd = {k: torch.full_like(v, float("nan")) if v.is_floating_point() else v for k, v in sd.items()}
    bad = tmp_path / "nan.safetensors"
    save_file(sd, str(bad))
    with pytest.raises(ConfigError, match=r"training diverged at step 1: the training loss is nan"):
        train_run(tiny_root, tiny_manifest_path, tmp_path / "run", bad, None, tc=tiny_train(epochs=1))
    assert [row["loss"] for row in _strict_lines(tmp_path / "run" / "log.jsonl")] == [None]


# ---- memory bombs --------------------------------------------------------------------------------------------


BOMB = {"dim": 8192, "fusion_layers": 64, "decoder_layers": 64, "ffn_mult": 16}


def test_a_run_json_asking_for_a_huge_model_is_refused_before_it_is_built(run_copy: Path) -> None:
    """Every field within its limit, the whole a model of 344 G parameters: it was built before any check."""
    d = json.loads((run_copy / "run.json").read_text())
    d["model"].update(BOMB)
    (run_copy / "run.json").write_text(json.dumps(d))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(ConfigError, match=r"builds a model of [\d,]+ parameters \(at most 2,000,000,000\)") as err:
        load_policy(run_copy)
    assert err.value.where == str(run_copy / "run.json")
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < 1 << 20  # under 1 GiB more, nowhere near the model


def test_spot_train_refuses_a_huge_configuration_in_one_line(tiny_root: Path, tiny_manifest_path: Path,
                                                            tmp_path: Path) -> None:
    sets = [a for k, v in BOMB.items() for a in ("--set", f"{k}={v}")]
    r = CliRunner().invoke(main, ["spot", "train", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
                                  "--preset", "tiny", *sets, "--cpu", "--quiet", "--cache-dir", str(tmp_path / "c"),
                                  "--out", str(tmp_path / "run")])
    assert "parameters (at most 2,000,000,000)" in one_error_line(r)
    assert not (tmp_path / "run").exists()


def test_the_layout_is_the_models_without_memory() -> None:
    cfg = tiny_config()
    from spvtp_baselines.spot.modeling import SpotPolicy

    real = SpotPolicy(cfg).state_dict()
    layout = model_layout(cfg, "test")
    assert set(layout) == set(real)
    assert all(layout[k].shape == tuple(v.shape) and layout[k].dtype == v.dtype for k, v in real.items())
    assert sum(v.numel() for v in real.values()) < MAX_PARAMETERS


def test_a_header_that_does_not_fit_is_refused_from_the_header(run_copy: Path) -> None:
    """A 100,000-character tensor name is quoted, not repeated."""
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    sd = load_file(str(ck / "model.safetensors"))
    sd["x" * 100_000] = torch.zeros(1)
    save_file(sd, str(ck / "model.safetensors"))
    _rehash(ck)
    with pytest.raises(ConfigError, match=r"1 unexpected.*first 'xxxx.*more characters") as err:
        load_policy(run_copy)
    assert len(err.value.one_line()) < 600


def test_a_backbone_weights_file_with_a_huge_tensor_name_is_one_short_line(tiny_root: Path, tiny_manifest_path: Path,
                                                                          vit_weights: Path, tmp_path: Path) -> None:
    sd = load_file(str(vit_weights))
    sd["y" * 100_000] = torch.zeros(1)
    bad = tmp_path / "w.safetensors"
    save_file(sd, str(bad))
    r = CliRunner().invoke(main, ["spot", "train", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
                                  "--preset", "tiny", "--backbone-weights", str(bad), "--cpu", "--quiet",
                                  "--cache-dir", str(tmp_path / "c"), "--out", str(tmp_path / "run")])
    line = one_error_line(r)
    assert "the weights do not fit" in line and len(line) < 600


def test_a_deeply_nested_run_json_is_one_line(run_copy: Path) -> None:
    (run_copy / "run.json").write_text('{"a": ' + "[" * 5000 + "]" * 5000 + "}")
    with pytest.raises(ConfigError, match="run.json: lists and objects nested more than 32 levels deep"):
        load_policy(run_copy)


# ---- migrate, caches ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("rng", "message"), [("abc", "rng_cpu is 'abc'"),
                                              (torch.zeros(3, dtype=torch.uint8), "rng_cpu (3 bytes) is not a CPU")])
def test_migrate_checks_the_rng_state_before_rewriting(rng: Any, message: str, run_copy: Path) -> None:
    ck = latest_checkpoint(run_copy)
    assert ck is not None
    state = read_training_state(ck)
    state["rng_cpu"] = rng
    for name in (STATE_TENSORS, STATE_JSON):
        (ck / name).unlink()
    torch.save(state, ck / LEGACY_STATE_FILE)
    _rehash(ck)
    r = CliRunner().invoke(main, ["spot", "migrate", str(run_copy)])
    line = one_error_line(r)
    assert "is not a SPOT training state" in line and message in line, line
    assert (ck / LEGACY_STATE_FILE).exists() and not (ck / STATE_TENSORS).exists()


def test_a_feature_cache_inside_a_data_root_is_refused(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    before = sorted(str(p) for p in tiny_root.rglob("*"))
    r = CliRunner().invoke(main, ["spot", "train", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
                                  "--preset", "tiny", "--cpu", "--quiet", "--cache-dir", str(tmp_path / "c"),
                                  "--feature-cache", str(tiny_root / "features"), "--out", str(tmp_path / "run")])
    line = one_error_line(r)
    assert "refusing to put the SPOT feature cache into an EgoSPT data root" in line and "--feature-cache" in line
    assert sorted(str(p) for p in tiny_root.rglob("*")) == before and not (tmp_path / "run").exists()
