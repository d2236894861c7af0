"""Attack round 3 (issue 25, section 1) on the LeRobot export and the LeRobot policy predictor: a data root inside
the export it replaces, partial exports a killed run left, over-long names, a processor step that reaches the
Hub, links out of the policy folder and image shapes of gigabytes. None of these needs lerobot: every check runs
before LeRobot sees anything (the tests that load real policies are in ``test_lerobot_predictor.py``)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from spvtp_baselines import lerobot_policy as lp

from spvtp_bench.cli import main
from spvtp_bench.data.config import SampleConfig
from spvtp_bench.errors import ConfigError, DataError, OutputError
from spvtp_bench.interop import lerobot as lr_export

CFG = SampleConfig(image_size=64)


def one_error_line(r: Any) -> str:
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    return lines[0]


# ---- the export --------------------------------------------------------------------------------------------------


def _finished_export(out: Path) -> None:
    """A folder that reads as a finished export of other inputs (what --overwrite replaces)."""
    (out / "meta").mkdir(parents=True)
    (out / lr_export.EXPORT_INFO).write_text(json.dumps({"format": lr_export.EXPORT_FORMAT, "inputs_sha256": "old"}))


@pytest.mark.parametrize("inside", ["data_root", "manifest"])
def test_overwrite_never_replaces_the_folder_that_holds_the_inputs(inside: str, tiny_root: Path,
                                                                   tiny_manifest_path: Path, tmp_path: Path) -> None:
    """``export lerobot OUT/data --out OUT --overwrite`` once deleted the data root it was reading (exit 0)."""
    out = tmp_path / "export"
    _finished_export(out)
    root, manifest = tiny_root, tiny_manifest_path
    if inside == "data_root":
        root = out / "data"
        shutil.copytree(tiny_root, root)
    else:
        manifest = out / "split_manifest.json"
        shutil.copy(tiny_manifest_path, manifest)
    with pytest.raises(OutputError, match="refusing to replace the folder .*lies inside it") as err:
        lr_export.plan_lerobot_export(root, manifest, out, config=CFG, overwrite=True)
    assert err.value.fix and "--out" in err.value.fix
    assert (root / "annotations_merged.json").is_file() and manifest.is_file()


def test_a_link_to_the_output_is_the_output(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "export"
    _finished_export(out)
    shutil.copytree(tiny_root, out / "data")
    alias = tmp_path / "alias"
    alias.symlink_to(out)
    with pytest.raises(OutputError, match="lies inside it"):
        lr_export.plan_lerobot_export(out / "data", tiny_manifest_path, alias, config=CFG, overwrite=True)


def test_stale_partial_exports_are_removed_and_live_ones_named(tmp_path: Path) -> None:
    """A killed export left ``.OUT.partial-*`` behind, and the next run neither removed nor mentioned it."""
    import socket

    out = tmp_path / "export"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    partials = {}
    for name, owner in (("dead", f"{socket.gethostname()} {int(dead.stdout)}"),
                        ("alive", f"{socket.gethostname()} {os.getpid()}"), ("unknown", None)):
        d = tmp_path / f".export.partial-{name}"
        (d / "dataset").mkdir(parents=True)
        if owner is not None:
            (d / lr_export.PARTIAL_OWNER).write_text(owner)
        partials[name] = d
    (tmp_path / ".other.partial-x").mkdir()  # another OUT's: not ours to judge
    removed, kept = lr_export.remove_stale_partials(out)
    assert removed == [partials["dead"]] and not partials["dead"].exists()
    assert sorted(kept) == sorted([partials["alive"], partials["unknown"]])
    assert partials["alive"].is_dir() and (tmp_path / ".other.partial-x").is_dir()


def test_an_over_long_repo_id_is_quoted_not_repeated(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as err:
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, tmp_path / "o", repo_id="a/" + "b" * 9000,
                                      config=CFG)
    assert "repo id is 9,002 characters long (at most 200)" in err.value.one_line()
    assert len(err.value.one_line()) < 300


def test_an_unusable_split_has_one_fix(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    """The episode's own problem line was quoted whole: "... (fix: A) (fix: B)"."""
    with pytest.raises(DataError) as err:
        lr_export.plan_lerobot_export(tiny_root, tiny_manifest_path, tmp_path / "o",
                                      config=SampleConfig(image_size=64, horizon=30))
    line = err.value.one_line()
    assert "[too_short]" in line and line.count("(fix: ") == 1, line


# ---- the policy folder --------------------------------------------------------------------------------------------


ACT_PRE = {"name": "policy_preprocessor", "steps": [
    {"registry_name": "rename_observations_processor", "config": {"rename_map": {}}},
    {"registry_name": "to_batch_processor", "config": {}},
    {"registry_name": "device_processor", "config": {"device": "cpu", "float_dtype": None}},
    {"registry_name": "normalizer_processor", "config": {"eps": 1e-8},
     "state_file": "policy_preprocessor_step_3_normalizer_processor.safetensors"}]}
ACT_POST = {"name": "policy_postprocessor", "steps": [
    {"registry_name": "unnormalizer_processor", "config": {"eps": 1e-8},
     "state_file": "policy_postprocessor_step_0_unnormalizer_processor.safetensors"},
    {"registry_name": "device_processor", "config": {"device": "cpu", "float_dtype": None}}]}


def policy_dir(tmp_path: Path, pre: dict[str, Any] | None = None, config: dict[str, Any] | None = None) -> Path:
    """A folder shaped as lerobot-train saves an ACT policy (the weights are not real: nothing here loads them)."""
    p = tmp_path / "pretrained_model"
    p.mkdir()
    feats = {"observation.state": {"type": "STATE", "shape": [10]},
             "observation.images.camera": {"type": "VISUAL", "shape": [3, 64, 64]}}
    (p / "config.json").write_text(json.dumps(config or {"type": "act", "input_features": feats,
                                                         "output_features": {"action": {"type": "ACTION", "shape": [10]}}}))
    (p / "model.safetensors").write_bytes(b"")
    (p / "policy_preprocessor.json").write_text(json.dumps(pre or ACT_PRE))
    (p / "policy_postprocessor.json").write_text(json.dumps(ACT_POST))
    for step in (*(pre or ACT_PRE)["steps"], *ACT_POST["steps"]):
        if isinstance(step.get("state_file"), str) and "/" not in step["state_file"]:
            (p / step["state_file"]).write_bytes(b"")
    return p


def test_the_act_and_diffusion_pipelines_pass_the_allow_list(tmp_path: Path) -> None:
    lp.check_processor_steps(policy_dir(tmp_path))


@pytest.mark.parametrize(("step", "message"), [
    ({"registry_name": "reward_classifier_processor", "config": {"pretrained_path": "evil/classifier"}},
     "step 4 of policy_preprocessor.json is 'reward_classifier_processor', not a step of the policies"),
    ({"class": "os.system", "config": {}}, "step 4 of policy_preprocessor.json is not named by a LeRobot registry"),
    ({"registry_name": "normalizer_processor", "state_file": "../../elsewhere.safetensors"},
     "names the state file '../../elsewhere.safetensors', which is not a file of the policy folder"),
], ids=["hub-step", "python-class", "state-file-outside"])
def test_a_pipeline_step_outside_the_allow_list_is_refused_before_lerobot(
        step: dict[str, Any], message: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A reward-classifier step sent a HEAD request to the Hub for ``pretrained_path`` while the policy loaded."""
    folder = policy_dir(tmp_path, pre={**ACT_PRE, "steps": [*ACT_PRE["steps"], step]})
    with pytest.raises(ConfigError, match="not a step of the policies|not named by|not a file of") as err:
        lp.check_processor_steps(folder)
    assert message in err.value.one_line()
    # through the predictor: refused right after lerobot is found, before any of it reads the folder
    calls: list[str] = []
    monkeypatch.setattr(lr_export, "require_lerobot_policies", lambda: calls.append("lerobot") or object())
    with pytest.raises(ConfigError) as err2:
        lp.LeRobotPolicy(str(folder), device="cpu")
    assert message in err2.value.one_line() and calls == ["lerobot"]


def test_the_hub_is_offline_for_the_whole_load(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("huggingface_hub")
    import huggingface_hub.constants as constants

    for k in lp.OFFLINE_ENV:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    with lp.hub_offline():
        assert all(os.environ[k] == "1" for k in lp.OFFLINE_ENV)
        assert constants.HF_HUB_OFFLINE is True and constants.is_offline_mode()
    assert not any(k in os.environ for k in lp.OFFLINE_ENV) and constants.HF_HUB_OFFLINE is False


def test_the_policy_is_loaded_inside_hub_offline(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    seen: dict[str, Any] = {}

    def fake_lerobot() -> Any:  # the first thing the load does with lerobot: the environment it imports under
        seen.update({k: os.environ.get(k) for k in lp.OFFLINE_ENV})
        raise lr_export.MissingExtraError("no lerobot here", fix="install it")

    monkeypatch.setattr(lr_export, "require_lerobot_policies", fake_lerobot)
    for k in lp.OFFLINE_ENV:
        monkeypatch.delenv(k, raising=False)
    with pytest.raises(lr_export.MissingExtraError):
        lp.LeRobotPolicy(str(policy_dir(tmp_path)), device="cpu")
    assert seen == dict.fromkeys(lp.OFFLINE_ENV, "1")
    assert not any(k in os.environ for k in lp.OFFLINE_ENV)


@pytest.mark.parametrize("what", ["file", "folder", "config"])
def test_a_link_out_of_the_policy_folder_is_refused(what: str, tiny_root: Path, tiny_manifest_path: Path,
                                                    tmp_path: Path) -> None:
    folder = policy_dir(tmp_path)
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "config.json").write_text((folder / "config.json").read_text())
    if what == "file":
        (folder / "extra.safetensors").symlink_to(outside / "config.json")
    elif what == "folder":
        (folder / "sub").symlink_to(outside)
    else:
        (folder / "config.json").unlink()
        (folder / "config.json").symlink_to(outside / "config.json")
    (folder / "inner.json").symlink_to(folder / "policy_postprocessor.json")  # a link inside it is fine
    r = CliRunner().invoke(main, ["predict", "--predictor", "lerobot", "--predictor-arg", f"policy={folder}",
                                  "--predictor-arg", "device=cpu", "--data-root", str(tiny_root), "--manifest",
                                  str(tiny_manifest_path), "--image-size", "64", "--quiet", "--out",
                                  str(tmp_path / "p.parquet")])
    line = one_error_line(r)
    assert "in the policy folder is a symbolic link to a file outside it" in line and str(folder) in line
    assert not (tmp_path / "p.parquet").exists()


@pytest.mark.parametrize("shape", [[3, 30000, 30000], [3, 64, -1], [10**7], [3, 64, 64, 64], [0], "64"])
def test_feature_shapes_are_bounded_before_lerobot(shape: Any, tiny_root: Path, tiny_manifest_path: Path,
                                                   tmp_path: Path) -> None:
    """``[3, 30000, 30000]`` had no bound: LeRobot would build for images of 2.7 GB each."""
    config = {"type": "act", "input_features": {"observation.images.camera": {"type": "VISUAL", "shape": shape}},
              "output_features": {"action": {"type": "ACTION", "shape": [10]}}}
    folder = policy_dir(tmp_path, config=config)
    r = CliRunner().invoke(main, ["predict", "--predictor", "lerobot", "--predictor-arg", f"policy={folder}",
                                  "--predictor-arg", "device=cpu", "--data-root", str(tiny_root), "--manifest",
                                  str(tiny_manifest_path), "--image-size", "64", "--quiet", "--out",
                                  str(tmp_path / "p.parquet")])
    line = one_error_line(r)
    assert "has the shape" in line and "at most (3, 2048, 2048)" in line, line


def test_a_load_failure_reads_as_english() -> None:
    """"the LeRobot act policy's its config" once."""
    p = lp.LeRobotPolicy.__new__(lp.LeRobotPolicy)
    p.type, p.folder = "act", "/policy"
    with pytest.raises(ConfigError, match="cannot load the LeRobot act policy's config: ZeroDivisionError") as err:
        p._load(lambda: 1 / 0, "config")
    assert "'s its" not in err.value.one_line()
    assert "'s its" not in Path(lp.__file__).read_text()
