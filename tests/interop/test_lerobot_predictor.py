"""``--predictor lerobot``: a LeRobot policy folder served through the harness, and its refusals.

The policies are built here, without downloads: tiny ACT (and diffusion) models, random weights, the export's
feature spec (``lerobot_features``, the function the export writes with) and LeRobot's own ``save_pretrained`` for
the policy and its processors, the layout of a ``lerobot-train`` ``pretrained_model/``. The pure-numpy helpers
and the refusals made before LeRobot is imported run everywhere; the rest skips without lerobot (Python >= 3.12).
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.config import SampleConfig
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.prompts import Prompts, coordinate_prompts
from spvtp_bench.interop import lerobot as lr
from spvtp_bench.protocol import load_manifest

SIZE = 64
CFG = SampleConfig(image_size=SIZE)
H = CFG.horizon


# ---- references: the slow, obvious versions ------------------------------------------------------------------


def _gram_schmidt(r6: np.ndarray) -> np.ndarray:
    a, b = np.asarray(r6[:3], float), np.asarray(r6[3:], float)
    u = a / np.linalg.norm(a)
    v = b - (u @ b) * u
    v = v / np.linalg.norm(v)
    return np.stack([u, v, np.cross(u, v)])


def _reference_relative(state: np.ndarray, chunk: np.ndarray) -> np.ndarray:
    """One step at a time: ``R_t^T R_h`` and ``R_t^T (p_h - p_t)``, the gripper as predicted."""
    Rt, pt = _gram_schmidt(state[3:9]), state[:3]
    rows = []
    for c in chunk:
        R = Rt.T @ _gram_schmidt(c[3:9])
        rows.append([*(Rt.T @ (c[:3] - pt)), *R[0], *R[1], c[9]])
    return np.array(rows)


def _reference_state(ep: Any, t: int) -> np.ndarray:
    """The export's state of strided step t, from the raw EgoSPT arrays (rows 0, stride, 2 stride ...)."""
    rows = np.arange(0, len(ep.valid_indices), CFG.stride)
    T0, Tt = ep.poses[rows[0]], ep.poses[rows[t]]
    R = T0[:3, :3].T @ Tt[:3, :3]
    p = T0[:3, :3].T @ (Tt[:3, 3] - T0[:3, 3])
    return np.array([*p, *R[0], *R[1], ep.gripper_widths_m[rows[t]]])


# ---- everywhere: the helpers and the refusals before LeRobot --------------------------------------------------


def test_relative_actions_match_the_loop_reference() -> None:
    rng = np.random.default_rng(3)
    state = rng.normal(size=(3, 10))
    chunk = rng.normal(size=(3, 20, 10))
    got = lr.relative_actions(state, chunk)
    for b in range(3):
        np.testing.assert_allclose(got[b], _reference_relative(state[b], chunk[b]), atol=1e-12)
    same = lr.relative_actions(state, np.repeat(state[:, None], 4, axis=1))  # the current state: no motion
    np.testing.assert_allclose(same[..., :9], np.tile([0, 0, 0, 1, 0, 0, 0, 1, 0], (3, 4, 1)), atol=1e-12)


@pytest.mark.parametrize("variant", ["bbox", "point", "none", "vision_bbox", "object_only", "target_only",
                                     "vision_bbox_and_bbox"])
def test_batch_prompts_become_the_exports_boxes(variant: str, tiny_root: Path) -> None:
    ann = EgoSPTDataset(tiny_root, config=CFG, frames=False).episodes[0].annotation
    po, pt, _ = coordinate_prompts(variant, [Prompts(*ann.normalised())])  # type: ignore[arg-type]
    want_o, want_t, _ = lr.prompt_arrays(variant, ann)
    np.testing.assert_array_equal(lr.boxes_from_prompts(po)[0], want_o)
    np.testing.assert_array_equal(lr.boxes_from_prompts(pt)[0], want_t)


def _one_line(r: Any) -> str:
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip() and not ln.startswith(("frame cache", "predict"))]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    return lines[0]


def _predict(root: Path, manifest: Path, out: Path, *extra: str, policy: Path | str | None = None) -> Any:
    args = ["predict", "--predictor", "lerobot", "--data-root", str(root), "--manifest", str(manifest),
            "--image-size", str(SIZE), "--threads", "1", "--quiet", "--out", str(out), *extra]
    if policy is not None:
        args += ["--predictor-arg", f"policy={policy}", "--predictor-arg", "device=cpu"]
    return CliRunner().invoke(main, args)


@pytest.mark.parametrize("kind", ["missing", "file", "no-config", "no-weights", "no-processors", "peft"])
def test_a_path_that_is_not_a_policy_folder_is_one_line(kind: str, tiny_root: Path, tiny_manifest_path: Path,
                                                         tmp_path: Path) -> None:
    p = tmp_path / "policy"
    if kind == "file":
        p.write_text("{}")
    elif kind != "missing":
        p.mkdir()
        if kind != "no-config":
            (p / "config.json").write_text(json.dumps({"type": "act"}))
        if kind in ("no-processors", "peft"):
            (p / "model.safetensors").write_bytes(b"")
        if kind == "peft":
            (p / "adapter_config.json").write_text("{}")
    line = _one_line(_predict(tiny_root, tiny_manifest_path, tmp_path / "p.parquet", policy=p))
    assert str(p) in line
    want = {"missing": "does not exist", "file": "is not a folder", "no-config": "no config.json",
            "no-weights": "no model.safetensors", "no-processors": "no policy_preprocessor.json or policy_postprocessor",
            "peft": "PEFT adapter"}[kind]
    assert want in line and not (tmp_path / "p.parquet").exists()


def test_a_missing_policy_argument_is_one_line(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    assert "--predictor-arg" in _one_line(_predict(tiny_root, tiny_manifest_path, tmp_path / "p.parquet"))


def test_without_lerobot_the_extra_is_named(monkeypatch: pytest.MonkeyPatch, tiny_root: Path,
                                            tiny_manifest_path: Path, tmp_path: Path) -> None:
    p = tmp_path / "policy"
    p.mkdir()
    for name in ("config.json", "policy_preprocessor.json", "policy_postprocessor.json"):
        (p / name).write_text(json.dumps({"type": "act"}))
    (p / "model.safetensors").write_bytes(b"")
    for name in ("lerobot", "lerobot.policies"):
        monkeypatch.setitem(sys.modules, name, None)
    line = _one_line(_predict(tiny_root, tiny_manifest_path, tmp_path / "p.parquet", policy=p))
    assert "[lerobot] extra on Python >= 3.12" in line and "pip install 'spvtp-bench[lerobot]'" in line


# ---- through LeRobot ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def torch_one_thread() -> Iterator[Any]:
    """One torch thread: these models are tiny and the test machines' cores are shared."""
    pytest.importorskip("lerobot", minversion="0.7")
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield torch
    torch.set_num_threads(n)


def _features() -> tuple[dict[str, Any], dict[str, Any]]:
    from lerobot.utils.feature_utils import dataset_to_policy_features

    feats = dataset_to_policy_features({k: v for k, v in lr.lerobot_features(SIZE).items()
                                        if k in lr.OBSERVATION_FEATURES or k == lr.ACTION})
    return ({k: v for k, v in feats.items() if k != lr.ACTION}, {lr.ACTION: feats[lr.ACTION]})


def _stats(torch: Any, inputs: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Mean 0, std 1 for the vectors (the action unnormalizer is then the identity); ImageNet-like for images."""
    stats: dict[str, dict[str, Any]] = {}
    for key, ft in inputs.items():
        if len(ft.shape) == 3:
            stats[key] = {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.25),
                          "min": torch.zeros(3, 1, 1), "max": torch.ones(3, 1, 1)}
        else:
            n = ft.shape[0]
            stats[key] = {"mean": torch.zeros(n), "std": torch.ones(n), "min": -torch.ones(n), "max": torch.ones(n)}
    stats[lr.ACTION] = {"mean": torch.zeros(10), "std": torch.ones(10), "min": -torch.ones(10), "max": torch.ones(10)}
    return stats


def make_policy_folder(out: Path, kind: str = "act", chunk: int = 20, drop: tuple[str, ...] = ()) -> Path:
    """A random tiny policy saved as ``lerobot-train`` saves ``pretrained_model/``."""
    import torch
    from lerobot.policies import get_policy_class, make_pre_post_processors

    inputs, outputs = _features()
    inputs = {k: v for k, v in inputs.items() if k not in drop}
    torch.manual_seed(0)
    if kind == "act":
        from lerobot.policies.act.configuration_act import ACTConfig

        cfg: Any = ACTConfig(device="cpu", chunk_size=chunk, n_action_steps=chunk, dim_model=16, n_heads=2,
                             dim_feedforward=32, n_encoder_layers=1, n_decoder_layers=1, n_vae_encoder_layers=1,
                             latent_dim=4, pretrained_backbone_weights=None, input_features=inputs,
                             output_features=outputs)
    else:
        from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

        cfg = DiffusionConfig(device="cpu", n_obs_steps=1, horizon=chunk, n_action_steps=chunk, down_dims=(16, 32),
                              kernel_size=3, n_groups=4, diffusion_step_embed_dim=16, spatial_softmax_num_keypoints=4,
                              crop_shape=None, pretrained_backbone_weights=None, use_group_norm=True,
                              noise_scheduler_type="DDIM", num_train_timesteps=10, num_inference_steps=3,
                              input_features=inputs, output_features=outputs)
    policy = get_policy_class(kind)(cfg)
    pre, post = make_pre_post_processors(cfg, dataset_stats=_stats(torch, inputs))
    out.mkdir(parents=True)
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    return out


@pytest.fixture(scope="module")
def act_folder(torch_one_thread: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_policy_folder(tmp_path_factory.mktemp("act") / "checkpoints" / "last" / "pretrained_model")


def test_input_specs_are_lerobots_view_of_the_export(torch_one_thread: Any) -> None:
    inputs, _ = _features()
    assert {k: (v.type.value, tuple(v.shape)) for k, v in inputs.items()} == lr.policy_input_specs(SIZE)
    assert (inputs[lr.PROMPT_ENV].type.value, tuple(inputs[lr.PROMPT_ENV].shape)) == ("ENV", (10,))


def test_the_test_policies_take_the_environment_state(act_folder: Path) -> None:
    """The random ACT these tests serve lists the export's ENV input, as one trained by lerobot-train does."""
    doc = json.loads((act_folder / "config.json").read_text())
    assert doc["input_features"][lr.PROMPT_ENV] == {"type": "ENV", "shape": [10]}


@pytest.fixture(scope="module")
def gt_64(tiny_root: Path, tiny_manifest_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny protocol's ground truth at --image-size 64 (the size is part of the protocol id)."""
    from spvtp_bench.submission import build_gt

    out = tmp_path_factory.mktemp("gt64") / "gt"
    build_gt(tiny_root, load_manifest(tiny_manifest_path), out, cfg=CFG, register=False)
    return out


def test_predict_validate_score_and_conformance(act_folder: Path, tiny_root: Path, tiny_manifest_path: Path,
                                                gt_64: Path, tmp_path: Path) -> None:
    """A checkpoint folder (holding pretrained_model/) works too; a 20-action chunk keeps its first 16."""
    tiny_gt = gt_64
    out = tmp_path / "p.parquet"
    r = _predict(tiny_root, tiny_manifest_path, out, policy=act_folder.parent)
    assert r.exit_code == 0, r.output
    meta = pq.read_schema(out).metadata
    assert meta[b"spvtp.model"] == b"lerobot-act" and b"lerobot_policy_type" in meta[b"spvtp.notes"]
    r = CliRunner().invoke(main, ["validate", str(out), "--gt", str(tiny_gt)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["score", str(out), "--gt", str(tiny_gt), "--no-phases"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["conformance", "--predictor", "lerobot", "--predictor-arg", f"policy={act_folder}",
                                  "--predictor-arg", "device=cpu", "--predictor-arg", "resize_images=true",
                                  "--samples", "4"])
    assert r.exit_code == 0 and r.output.strip().endswith("conformant"), r.output


def test_conformance_at_the_policys_size(act_folder: Path, tiny_root: Path, tiny_manifest_path: Path,
                                         tmp_path: Path) -> None:
    from spvtp_bench.harness.conformance import run_conformance
    from spvtp_bench.harness.registry import load_predictor
    from spvtp_bench.harness.runner import RunSpec

    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), config=CFG,
                   cache_dir=str(tmp_path / "c"))
    results = run_conformance(load_predictor("lerobot", {"policy": str(act_folder), "device": "cpu"}), spec,
                              n_samples=6)
    assert all(r.ok for r in results), [r.line() for r in results]


def _setup(predictor: Any, tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path,
           variant: str = "vision_bbox_and_bbox", condition: str = "correct") -> tuple[Any, Any]:
    from spvtp_bench.harness.api import ensure_setup
    from spvtp_bench.harness.runner import BatchBuilder, RunSpec, make_context, open_validation

    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), config=CFG,
                   cache_dir=str(tmp_path / "c"), variant=variant, condition=condition)
    ds, protocol = open_validation(spec)
    ensure_setup(predictor, make_context(spec, ds, protocol["protocol_id"]))
    predictor.reset(0)
    return ds, BatchBuilder(ds, protocol["protocol_id"], spec.variant, spec.condition, spec.seed)


def _picks(ds: Any) -> list[int]:
    """The first and the last sample of two episodes (t = K: the history reaches step 0; t late: it does not)."""
    firsts = [i for i, r in enumerate(ds.samples) if i == 0 or ds.samples[i - 1].episode != r.episode]
    return sorted({firsts[0], firsts[1] - 1, firsts[1], len(ds) - 1})


def test_outputs_against_a_direct_call_of_the_policy(act_folder: Path, tiny_root: Path, tiny_manifest_path: Path,
                                                     tmp_path: Path) -> None:
    """The reference loads the folder with LeRobot's own calls, builds the observation from the raw data
    (its own image conversion and state), and converts the chunk with the loop reference."""
    import torch
    from lerobot.policies import get_policy_class, make_pre_post_processors
    from lerobot.policies.act.configuration_act import ACTConfig

    from spvtp_bench.harness.registry import load_predictor

    pred = load_predictor("lerobot", {"policy": str(act_folder), "device": "cpu"})
    ds, builder = _setup(pred, tiny_root, tiny_manifest_path, tmp_path)
    idx = _picks(ds)
    got = pred.predict(builder.batch(idx))
    cfg = ACTConfig.from_pretrained(act_folder)
    cfg.device = "cpu"
    policy = get_policy_class("act").from_pretrained(act_folder, config=cfg)
    pre, post = make_pre_post_processors(cfg, pretrained_path=act_folder)
    batch = builder.batch(idx)
    for n, i in enumerate(idx):
        ref = ds.samples[i]
        ep = ds.episodes[ref.episode]
        state = _reference_state(ep, ref.t)

        def img(a: np.ndarray) -> Any:
            return torch.tensor(a.transpose(2, 0, 1)[None] / 255.0, dtype=torch.float32)

        obs = {"observation.images.camera": img(ds.episode_frames(ref.episode)[ref.t]),
               "observation.images.first_frame": img(batch.first_frame[n]),
               "observation.state": torch.tensor(state[None], dtype=torch.float32),
               "observation.prompt.object": torch.tensor(np.asarray(ep.annotation.normalised()[0])[None], dtype=torch.float32),
               "observation.prompt.target": torch.tensor(np.asarray(ep.annotation.normalised()[1])[None], dtype=torch.float32),
               "observation.prompt.mask": torch.ones(1, 2),
               "observation.environment_state": torch.tensor(
                   np.concatenate([*map(np.asarray, ep.annotation.normalised()), [1.0, 1.0]])[None], dtype=torch.float32),
               "task": [ep.key.task]}
        with torch.inference_mode():
            chunk = post(policy.predict_action_chunk(pre(obs)))[0].double().numpy()
        assert chunk.shape == (20, 10)
        want = _reference_relative(state, chunk[:H])
        want[:, 9] = np.clip(want[:, 9], 0, 0.2)
        np.testing.assert_allclose(got[n], want, atol=2e-5)


def test_a_policy_that_predicts_the_recorded_states_gives_the_target(act_folder: Path, tiny_root: Path,
                                                                       tiny_manifest_path: Path, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """A chunk we control: the recorded next 20 states of the sample (the action unnormalizer is the identity
    here). The output must be the protocol's target chunk a_{t+1..t+16}, computed by the dataset."""
    import torch

    from spvtp_bench.harness.registry import load_predictor

    pred = load_predictor("lerobot", {"policy": str(act_folder), "device": "cpu"})
    ds, builder = _setup(pred, tiny_root, tiny_manifest_path, tmp_path)
    idx = _picks(ds)
    seen: list[Any] = []

    def recorded(batch: dict[str, Any]) -> Any:
        i = idx[len(seen)]
        seen.append(batch["observation.state"])
        ref = ds.samples[i]
        ep = ds.episodes[ref.episode]
        states = [_reference_state(ep, t) for t in range(ref.t + 1, min(ref.t + 21, ep.n_strided))]
        return torch.tensor(np.array(states)[None], dtype=torch.float32)

    monkeypatch.setattr(pred.policy, "predict_action_chunk", recorded)
    got = pred.predict(builder.batch(idx))
    for n, i in enumerate(idx):
        ref = ds.samples[i]
        t0, future, _ = ds.actions(ref.episode)
        np.testing.assert_allclose(got[n], future[ref.t - int(t0[0])], atol=2e-5)
        # the state it fed, normalised with mean 0 and std 1: the export's state of step t
        np.testing.assert_allclose(seen[n][0].numpy(), _reference_state(ds.episodes[ref.episode], ref.t), atol=1e-6)


def _want_env(variant: str, ann: Any) -> np.ndarray:
    """The ENV vector of the correct prompt, from the raw annotation: [object box, target box, mask]."""
    from spvtp_bench.harness.prompts import VARIANTS

    _, _, has_object, has_target, kind = VARIANTS[variant]
    out = []
    for box, present in zip(ann.normalised(), (has_object, has_target)):
        b = np.asarray(box, float)
        if not present:
            b = np.zeros(4)
        elif kind == "point":
            b = np.concatenate([(b[:2] + b[2:]) / 2] * 2)
        out.append(b)
    return np.concatenate([*out, [float(has_object), float(has_target)]])


@pytest.mark.parametrize(("variant", "condition", "only_env"), [
    ("vision_bbox_and_bbox", "correct", False), ("object_only", "correct", False), ("target_only", "correct", False),
    ("point", "correct", False), ("none", "correct", False), ("bbox", "jitter-0.10", False), ("bbox", "swap", False),
    ("vision_bbox_and_bbox", "missing-target", False), ("object_only", "correct", True), ("bbox", "swap", True),
], ids=lambda v: str(v))
def test_the_environment_state_is_the_batchs_prompt(variant: str, condition: str, only_env: bool,
                                                    torch_one_thread: Any, act_folder: Path, tiny_root: Path,
                                                    tiny_manifest_path: Path, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A policy that lists observation.environment_state gets [object box, target box, mask] of the batch's
    prompts (the condition's, not the annotation's), as (1, 10) float32; one that lists only it (no separate
    prompt keys) gets no others."""
    import torch

    from spvtp_bench.harness.registry import load_predictor

    folder = act_folder if not only_env else make_policy_folder(
        tmp_path / "env-only", drop=(lr.PROMPT_OBJECT, lr.PROMPT_TARGET, lr.PROMPT_MASK))
    pred = load_predictor("lerobot", {"policy": str(folder), "device": "cpu"})
    ds, builder = _setup(pred, tiny_root, tiny_manifest_path, tmp_path, variant, condition)
    idx = _picks(ds)
    seen: list[dict[str, Any]] = []

    def capture(batch: dict[str, Any]) -> Any:
        seen.append(dict(batch))
        return batch["observation.state"][:, None].repeat(1, 20, 1)  # no motion

    monkeypatch.setattr(pred.policy, "predict_action_chunk", capture)
    batch = builder.batch(idx)
    pred.predict(batch)
    assert len(seen) == len(idx)
    for n, i in enumerate(idx):
        got = seen[n][lr.PROMPT_ENV]
        assert tuple(got.shape) == (1, 10) and got.dtype == torch.float32
        po, pt = (np.asarray(x[n], float) for x in (batch.prompt_object, batch.prompt_target))
        box = {4: lambda b: b, 2: lambda b: np.concatenate([b, b]), 0: lambda b: np.zeros(4)}
        want = np.concatenate([box[len(po)](po), box[len(pt)](pt), np.asarray(batch.prompt_mask[n], float)])
        np.testing.assert_allclose(got[0].numpy(), want, atol=1e-6)  # normalised with mean 0, std 1
        ann = ds.episodes[ds.samples[i].episode].annotation
        if condition == "correct":
            np.testing.assert_allclose(got[0].numpy(), _want_env(variant, ann), atol=1e-6)
        elif condition == "missing-target":
            assert got[0, 9].item() == 0 and got[0, 8].item() == 1
        else:  # a changed prompt reaches the policy
            assert not np.allclose(got[0].numpy(), _want_env(variant, ann), atol=1e-6)
        keys = {k for k in seen[n] if k.startswith("observation.")}
        dropped = {lr.PROMPT_OBJECT, lr.PROMPT_TARGET, lr.PROMPT_MASK}
        assert keys.isdisjoint(dropped) if only_env else keys >= dropped


def test_an_env_only_policy_runs_through_predict_and_conformance(torch_one_thread: Any, tiny_root: Path,
                                                                 tiny_manifest_path: Path, gt_64: Path,
                                                                 tmp_path: Path) -> None:
    """ACT as lerobot-train would build it if the prompt came only as the ENV vector."""
    folder = make_policy_folder(tmp_path / "env-only", drop=(lr.PROMPT_OBJECT, lr.PROMPT_TARGET, lr.PROMPT_MASK))
    out = tmp_path / "p.parquet"
    r = _predict(tiny_root, tiny_manifest_path, out, "--limit", "4", policy=folder)
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["conformance", "--predictor", "lerobot", "--predictor-arg", f"policy={folder}",
                                  "--predictor-arg", "device=cpu", "--predictor-arg", "resize_images=true",
                                  "--samples", "4"])
    assert r.exit_code == 0 and r.output.strip().endswith("conformant"), r.output


def _copy_with_config(src: Path, dst: Path, edit: Any) -> Path:
    shutil.copytree(src, dst)
    doc = json.loads((dst / "config.json").read_text())
    edit(doc)
    (dst / "config.json").write_text(json.dumps(doc))
    return dst


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.update(type="nonesuch"), "unknown LeRobot policy type 'nonesuch'"),
    (lambda d: d["input_features"]["observation.state"].update(shape=[7]),
     "input feature 'observation.state' is STATE (7,), the export's is STATE (10,)"),
    (lambda d: d["input_features"].update({"observation.images.wrist": {"type": "VISUAL", "shape": [3, 64, 64]}}),
     "input feature 'observation.images.wrist' is not in the export"),
    (lambda d: d["output_features"]["action"].update(shape=[7]), "outputs are {'action': (7,)}"),
], ids=["unknown-type", "state-shape", "extra-camera", "action-shape"])
def test_a_policy_that_does_not_fit_the_export_is_one_line(edit: Any, message: str, act_folder: Path,
                                                           tiny_root: Path, tiny_manifest_path: Path,
                                                           tmp_path: Path) -> None:
    folder = _copy_with_config(act_folder, tmp_path / "policy", edit)
    line = _one_line(_predict(tiny_root, tiny_manifest_path, tmp_path / "p.parquet", policy=folder))
    assert message in line and str(folder) in line


def test_another_image_size_names_the_option(act_folder: Path, tiny_root: Path, tiny_manifest_path: Path,
                                             tmp_path: Path) -> None:
    r = CliRunner().invoke(main, ["predict", "--predictor", "lerobot", "--predictor-arg", f"policy={act_folder}",
                                  "--predictor-arg", "device=cpu", "--data-root", str(tiny_root), "--manifest",
                                  str(tiny_manifest_path), "--image-size", "32", "--quiet", "--out",
                                  str(tmp_path / "p.parquet")])
    line = _one_line(r)
    assert "takes 64 x 64 images, this run gives 32 x 32" in line and "--image-size 64" in line


def test_damaged_weights_are_one_line(act_folder: Path, tiny_root: Path, tiny_manifest_path: Path,
                                      tmp_path: Path) -> None:
    folder = _copy_with_config(act_folder, tmp_path / "policy", lambda d: None)
    (folder / "model.safetensors").write_bytes(b"not safetensors")
    line = _one_line(_predict(tiny_root, tiny_manifest_path, tmp_path / "p.parquet", policy=folder))
    assert "cannot load the LeRobot act policy's model.safetensors" in line


def test_a_short_chunk_is_refused(torch_one_thread: Any, tiny_root: Path, tiny_manifest_path: Path,
                                  tmp_path: Path) -> None:
    folder = make_policy_folder(tmp_path / "short", chunk=8)
    line = _one_line(_predict(tiny_root, tiny_manifest_path, tmp_path / "p.parquet", "--limit", "2", policy=folder))
    assert "predicts chunks of 8 actions, the protocol needs 16" in line and not (tmp_path / "p.parquet").exists()


def test_seeds_make_a_sampling_policy_reproducible(torch_one_thread: Any, tiny_root: Path, tiny_manifest_path: Path,
                                                   tmp_path: Path) -> None:
    """Diffusion draws its noise: the same seed gives the same bytes at any batch size; another seed, other
    actions. ACT (no sampling at inference) gives the same actions under any seed."""
    folder = make_policy_folder(tmp_path / "diffusion", kind="diffusion", chunk=16)
    outs = {}
    for name, extra in (("s0-b1", ("--batch-size", "1")), ("s0-b5", ("--batch-size", "5")),
                        ("s1", ("--seed", "1"))):
        outs[name] = tmp_path / f"{name}.parquet"
        r = _predict(tiny_root, tiny_manifest_path, outs[name], "--limit", "5", *extra, policy=folder)
        assert r.exit_code == 0, r.output
    assert outs["s0-b1"].read_bytes() == outs["s0-b5"].read_bytes()
    a0 = np.array(pq.read_table(outs["s0-b1"]).column("actions").to_pylist())
    a1 = np.array(pq.read_table(outs["s1"]).column("actions").to_pylist())
    assert a0.shape == a1.shape and not np.allclose(a0, a1)


def test_act_ignores_the_seed(act_folder: Path, tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    for seed in ("0", "7"):
        r = _predict(tiny_root, tiny_manifest_path, tmp_path / f"{seed}.parquet", "--limit", "3", "--seed", seed,
                     policy=act_folder)
        assert r.exit_code == 0, r.output
    a = [np.array(pq.read_table(tmp_path / f"{s}.parquet").column("actions").to_pylist()) for s in ("0", "7")]
    np.testing.assert_array_equal(a[0], a[1])


def test_the_policy_type_name_is_the_model_name(act_folder: Path) -> None:
    from spvtp_bench.harness.registry import load_predictor

    pred = load_predictor("lerobot", {"policy": str(act_folder), "device": "cpu"})
    assert pred.name == "lerobot-act" and pred.run_notes["lerobot_policy_type"] == "act"
    with pytest.raises(ConfigError, match="before setup"):
        pred.predict(None)


def test_a_seed_template_serves_each_seeds_policy_as_one_model(act_folder: Path, tiny_root: Path,
                                                               tiny_manifest_path: Path, gt_64: Path,
                                                               tmp_path: Path) -> None:
    """``policy=runs/act-s{seed}/...``: the run seed picks the policy; the files share one option string, so the
    seeds score together, and each equals a prediction with that seed's own folder."""
    import torch

    for seed, weight_seed in ((0, None), (1, 7)):
        dest = tmp_path / "runs" / f"act-s{seed}" / "pretrained_model"
        shutil.copytree(act_folder, dest)
        if weight_seed is not None:  # another policy: other weights for seed 1
            from safetensors.torch import load_file, save_file

            w = load_file(dest / "model.safetensors")
            g = torch.Generator().manual_seed(weight_seed)
            save_file({k: (v + 0.05 * torch.randn(v.shape, generator=g) if v.is_floating_point() else v)
                       for k, v in w.items()}, dest / "model.safetensors")
    template = tmp_path / "runs" / "act-s{seed}" / "pretrained_model"
    outs = []
    for seed in (0, 1):
        out = tmp_path / "t" / f"seed{seed}.parquet"
        r = _predict(tiny_root, tiny_manifest_path, out, "--seed", str(seed), policy=template)
        assert r.exit_code == 0, r.output
        own = tmp_path / "own" / f"seed{seed}.parquet"
        r = _predict(tiny_root, tiny_manifest_path, own, "--seed", str(seed),
                     policy=tmp_path / "runs" / f"act-s{seed}" / "pretrained_model")
        assert r.exit_code == 0, r.output
        assert pq.read_table(out).column("actions").to_pylist() == pq.read_table(own).column("actions").to_pylist()
        outs.append(out)
    a, b = (pq.read_table(f).column("actions").to_pylist() for f in outs)
    assert a != b  # the two seeds' policies differ
    options = {pq.read_schema(f).metadata[b"spvtp.predictor_options"] for f in outs}
    assert len(options) == 1 and b"{seed}" in options.pop()
    r = CliRunner().invoke(main, ["score", *map(str, outs), "--gt", str(gt_64), "--no-phases"])
    assert r.exit_code == 0, r.output
    r = _predict(tiny_root, tiny_manifest_path, tmp_path / "x.parquet", policy=tmp_path / "none-s{seed}" / "p")
    assert r.exit_code == 2 and "no LeRobot policy folder matches the template" in r.output, r.output
