"""SPOT training: harness pixels, global batches, exact resume, refusals, checkpoints, the two-process step."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

for _m in ("torch", "timm", "accelerate", "diffusers", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from safetensors.torch import load_file  # noqa: E402
from spvtp_baselines.spot.checkpoint import latest_checkpoint, load_policy  # noqa: E402
from spvtp_baselines.spot.data import GlobalBatchSampler, HarnessSamples, TrainItems, action_statistics  # noqa: E402

from spvtp_bench.data.config import SampleConfig  # noqa: E402
from spvtp_bench.errors import ConfigError  # noqa: E402
from spvtp_bench.harness.api import PredictorContext  # noqa: E402
from spvtp_bench.protocol import load_manifest  # noqa: E402
from tests.spot.factory import tiny_config, tiny_train, train_run  # noqa: E402


def _weights(ck: Path) -> dict[str, torch.Tensor]:
    return load_file(str(ck / "model.safetensors"))


@pytest.mark.parametrize("variant", ["vision_bbox_and_bbox", "target_only", "bbox"])
def test_training_pixels_are_the_harness_pixels(tiny_root: Path, tiny_manifest_path: Path, variant: str) -> None:
    """The first frames SPOT trains on equal the harness's own training view and an independent rendering."""
    from spvtp_bench.data.video import resize_rgb
    from spvtp_bench.harness.prompts import Prompts, render_boxes, rendered_roles

    manifest = load_manifest(tiny_manifest_path)
    ours = HarnessSamples(str(tiny_root), manifest, "train", variant, SampleConfig(), None)
    ctx = PredictorContext(str(tiny_root), manifest, SampleConfig(), "p", variant=variant)
    theirs = ctx.train_dataset()
    for i in (0, len(ours) // 2, len(ours) - 1):
        b = ours.batch([i])
        s = theirs[i]
        assert b.sample_ids[0] == s.sample_id
        assert np.array_equal(b.first_frame[0], s.first_frame)
        assert np.array_equal(b.current_frame[0], s.current_frame)
        ep = ours.ds.episodes[ours.ds.samples[i].episode]
        roles = rendered_roles(variant, Prompts(*ep.annotation.normalised()))
        if roles is not None:
            from spvtp_bench.data.dataset import EpisodeReader

            src = EpisodeReader(ep, ours.ds.config).first_frame_source_resolution()
            expect = resize_rgb(render_boxes(src, *roles), 224, "squash")
            assert np.array_equal(b.first_frame[0], expect)
        np.testing.assert_array_equal(ours.future([i])[0], s.future)


@pytest.mark.parametrize("world", [2, 4])
def test_global_batches_do_not_depend_on_the_process_count(world: int) -> None:
    one = list(GlobalBatchSampler(100, 16, 0, 1, seed=3, epoch=2))
    parts = [list(GlobalBatchSampler(100, 16, r, world, seed=3, epoch=2)) for r in range(world)]
    assert len(one) == 6 and all(len(p) == 6 for p in parts)
    for s in range(6):
        assert sorted(sum((p[s] for p in parts), [])) == sorted(one[s])
        assert len({len(p[s]) for p in parts}) == 1
    resumed = list(GlobalBatchSampler(100, 16, 0, 1, seed=3, epoch=2, start_step=4))
    assert resumed == one[4:]
    assert list(GlobalBatchSampler(100, 16, 0, 1, seed=3, epoch=3)) != one
    with pytest.raises(ConfigError, match="not divisible"):
        GlobalBatchSampler(100, 16, 0, 3, seed=0, epoch=0)


def test_finished_run_round_trips(tiny_run: Path, tiny_root: Path, tiny_manifest_path: Path) -> None:
    run = json.loads((tiny_run / "run.json").read_text())
    ck = latest_checkpoint(tiny_run)
    assert ck is not None and json.loads((ck / "state.json").read_text())["finished"]
    policy, run2, state = load_policy(tiny_run)
    assert run2 == run and state["global_step"] > 0
    sd = _weights(ck)
    own = policy.state_dict()
    assert all(torch.equal(own[k], v) for k, v in sd.items())
    assert not any(k.startswith("backbone.") for k in sd)  # the frozen backbone is stored once, beside
    train = HarnessSamples(str(tiny_root), tiny_manifest_path, "train", "vision_bbox_and_bbox", SampleConfig(), None)
    mean, std = action_statistics(train.all_futures())
    np.testing.assert_allclose(policy.action_mean.numpy(), mean, rtol=1e-6)
    np.testing.assert_allclose(policy.action_std.numpy(), std, rtol=1e-6)
    val = [json.loads(line) for line in (tiny_run / "val.jsonl").read_text().splitlines()]
    assert [v["epoch"] for v in val] == [1, 2] and {"all", "scene1", "scene2", "scene3"} <= set(val[-1])


@pytest.mark.parametrize("stop", ["mid-epoch", "epoch-end"])
def test_an_interrupted_run_resumes_exactly(stop: str, tiny_run: Path, tiny_root: Path, tiny_manifest_path: Path,
                                            vit_weights: Path, feature_dir: Path, tmp_path: Path) -> None:
    run = json.loads((tiny_run / "run.json").read_text())
    per_epoch = run["data"]["n_train_samples"] // 8
    at = per_epoch + 3 if stop == "mid-epoch" else per_epoch
    out = tmp_path / "run"
    first = train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, tc=tiny_train(epochs=2),
                      stop_after_steps=at)
    assert not first.finished and first.global_step == at
    before = json.loads((latest_checkpoint(out) / "state.json").read_text())["train_s"]  # type: ignore[operator]
    done = train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, tc=tiny_train(epochs=2), resume=True)
    assert done.finished
    after = json.loads((latest_checkpoint(out) / "state.json").read_text())["train_s"]  # type: ignore[operator]
    assert isinstance(before, float) and 0 <= before <= after  # summed over both processes (rounded to 0.1 s)
    a, b = _weights(latest_checkpoint(tiny_run)), _weights(latest_checkpoint(out))  # type: ignore[arg-type]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_resume_restores_the_saved_rng_state(tiny_root: Path, tiny_manifest_path: Path, vit_weights: Path,
                                            feature_dir: Path, tmp_path: Path) -> None:
    """With dropout the global RNG matters: a resume that re-seeds instead of restoring it diverges."""
    cfg, tc = tiny_config(dropout=0.3), tiny_train(epochs=2)
    straight = tmp_path / "straight"
    train_run(tiny_root, tiny_manifest_path, straight, vit_weights, feature_dir, cfg=cfg, tc=tc)
    out = tmp_path / "resumed"
    train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, cfg=cfg, tc=tc, stop_after_steps=3)
    train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, cfg=cfg, tc=tc, resume=True)
    a, b = _weights(latest_checkpoint(straight)), _weights(latest_checkpoint(out))  # type: ignore[arg-type]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_refusals_leave_the_run_alone(tiny_run: Path, tiny_root: Path, tiny_manifest_path: Path, vit_weights: Path,
                                      feature_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    shutil.copytree(tiny_run, out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(ConfigError, match="already holds a SPOT run.*--resume"):
        train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, tc=tiny_train(epochs=2))
    with pytest.raises(ConfigError, match=r"changed configuration \(train.lr differs"):
        train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, tc=tiny_train(epochs=2, lr=5e-4),
                  resume=True)
    with pytest.raises(ConfigError, match=r"changed configuration \(model.head differs"):
        train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, cfg=tiny_config(head="diffusion"),
                  tc=tiny_train(epochs=2), resume=True)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    ck = latest_checkpoint(out)
    assert ck is not None
    blob = (ck / "model.safetensors").read_bytes()
    (ck / "model.safetensors").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ConfigError, match="truncated or damaged"):
        load_policy(out)
    with pytest.raises(ConfigError, match="truncated or damaged"):
        train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, tc=tiny_train(epochs=2), resume=True)


def test_cached_items_equal_online_items(tiny_root: Path, tiny_manifest_path: Path, tiny_run: Path,
                                         feature_dir: Path) -> None:
    """A cached training step sees the tokens an online step computes (same loss within fp tolerance)."""
    from spvtp_baselines.spot.features import FeatureStore, cache_identity

    policy, run, _ = load_policy(tiny_run)
    samples = HarnessSamples(str(tiny_root), tiny_manifest_path, "train", "vision_bbox_and_bbox", SampleConfig(), None)
    ident = cache_identity(policy.cfg, run["backbone"]["weights_sha256"], policy.backbone)
    cached = TrainItems(samples, policy.cfg, 0, FeatureStore(feature_dir, ident))
    online = TrainItems(samples, policy.cfg, 0, None)
    collate = torch.utils.data.default_collate
    items = [(1, 3), (1, 40), (0, 11)]
    a, b = collate([cached[i] for i in items]), collate([online[i] for i in items])
    assert torch.equal(a["noise"], b["noise"]) and torch.equal(a["time"], b["time"])
    with torch.no_grad():
        la, lb = policy.loss(a), policy.loss(b)
    torch.testing.assert_close(la, lb, rtol=1e-3, atol=1e-5)


@pytest.mark.slow
def test_two_processes_take_the_same_first_step(tiny_root: Path, tiny_manifest_path: Path, vit_weights: Path,
                                                feature_dir: Path, tmp_path: Path) -> None:
    """torchrun, 2 CPU processes (gloo), 4 samples each = 1 process with the global batch of 8."""
    from spvtp_baselines.spot.configuration import parse_overrides, preset

    exe = Path(sys.executable).parent / "spvtp-bench"
    sets = _TINY_SETS
    cfg, tc = preset("cpu", "vision_bbox_and_bbox", parse_overrides(sets))
    train_run(tiny_root, tiny_manifest_path, tmp_path / "one", vit_weights, feature_dir, cfg=cfg, tc=tc, seed=5,
              stop_after_steps=1)
    cli = ["spot", "train", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--preset", "cpu",
           *(x for kv in sets for x in ("--set", kv)), "--backbone-weights", str(vit_weights),
           "--feature-cache", str(feature_dir), "--seed", "5", "--stop-after-steps", "1", "--cpu", "--quiet"]
    subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
                    str(29400 + os.getpid() % 500), str(exe), *cli, "--out", str(tmp_path / "two")],
                   check=True, env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)
    one, two = (tmp_path / r for r in ("one", "two"))
    assert json.loads((two / "run.json").read_text())["train"]["global_batch"] == 8
    log1, log2 = (json.loads((r / "log.jsonl").read_text().splitlines()[0]) for r in (one, two))
    assert log1["step"] == log2["step"] == 1 and abs(log1["loss"] - log2["loss"]) < 1e-6
    w1, w2 = _weights(latest_checkpoint(one)), _weights(latest_checkpoint(two))  # type: ignore[arg-type]
    lr = 3e-4
    diffs = torch.cat([(w1[k] - w2[k]).abs().flatten() for k in w1])
    # Adam's first step is ~lr * sign(grad): a different global batch would move most weights differently
    assert float(diffs.max()) < 0.1 * lr and float(diffs.mean()) < 1e-3 * lr


_TINY_SETS = ["backbone=vit_small_patch14_dinov2", 'backbone_kwargs={"depth":2,"embed_dim":48,"num_heads":2}',
              "backbone_image_size=28", "dim=32", "fusion_layers=1", "fusion_heads=2", "decoder_layers=2",
              "decoder_heads=2", "global_batch=8", "warmup_steps=0", "num_workers=0"]


def test_cli_features_presets_and_one_line_errors(tiny_root: Path, tiny_manifest_path: Path, vit_weights: Path,
                                                  tmp_path: Path) -> None:
    from click.testing import CliRunner

    from spvtp_bench.cli import main

    data = ["--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--preset", "cpu",
            *(x for kv in _TINY_SETS for x in ("--set", kv)), "--backbone-weights", str(vit_weights), "--quiet"]
    feats = tmp_path / "f"
    r = CliRunner().invoke(main, ["spot", "features", *data, "--split", "val", "--feature-cache", str(feats)])
    assert r.exit_code == 0 and "encoded" in r.output and (feats / "cache.json").exists(), r.output
    r = CliRunner().invoke(main, ["spot", "features", *data, "--split", "val", "--feature-cache", str(feats)])
    assert "encoded 0 new frame(s)" in r.output  # resumed: all there
    r = CliRunner().invoke(main, ["spot", "presets"])
    assert json.loads(r.output)["paper"]["model"]["dim"] == 768
    for extra, msg in ((["--set", "backbone=vit_nope"], "timm does not know the backbone 'vit_nope'"),
                       (["--set", "dims=3"], "unknown setting 'dims'"),
                       (["--set", "backbone_image_size=42"], "another backbone or size")):
        r = CliRunner().invoke(main, ["spot", "features", *data, *extra, "--feature-cache", str(feats)])
        assert r.exit_code == 2 and msg in r.output and "Traceback" not in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1
