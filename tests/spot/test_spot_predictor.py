"""The SPOT predictor through the harness: conformance, predict/interventions CLI, every variant, refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

for _m in ("torch", "timm", "accelerate", "diffusers", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

from click.testing import CliRunner  # noqa: E402
from spvtp_baselines.spot import predictor as spot_predictor  # noqa: E402
from spvtp_baselines.spot.predictor import SpotPredictor, contract_safe  # noqa: E402

from spvtp_bench.cli import main  # noqa: E402
from spvtp_bench.harness.conformance import run_conformance  # noqa: E402
from spvtp_bench.harness.prompts import VARIANTS  # noqa: E402
from spvtp_bench.harness.runner import RunSpec, run_predictor  # noqa: E402
from spvtp_bench.protocol import load_manifest  # noqa: E402
from spvtp_bench.submission import check_actions_batch  # noqa: E402
from tests.spot.factory import tiny_config, tiny_train, train_run  # noqa: E402


def test_spot_passes_conformance(tiny_run: Path, tiny_root: Path, tiny_manifest_path: Path) -> None:
    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path))
    results = run_conformance(SpotPredictor(str(tiny_run), device="cpu"), spec, n_samples=12)
    assert all(r.ok for r in results), [r.line() for r in results if not r.ok]


def _args(run: Path, root: Path, manifest: Path) -> list[str]:
    return ["--predictor", "spot", "--predictor-arg", f"checkpoint={run}", "--predictor-arg", "device=cpu",
            "--data-root", str(root), "--manifest", str(manifest), "--quiet"]


def test_predict_and_interventions_load_the_model_once(tiny_run: Path, tiny_root: Path, tiny_manifest_path: Path,
                                                       tiny_gt: Path, tmp_path: Path) -> None:
    spot_predictor._LOADED.clear()
    before = spot_predictor.LOADS["count"]
    r = CliRunner().invoke(main, ["interventions", *_args(tiny_run, tiny_root, tiny_manifest_path),
                                  "--conditions", "correct,swap,shuffle-target", "--out", str(tmp_path / "iv")])
    assert r.exit_code == 0, r.output
    assert spot_predictor.LOADS["count"] - before == 1
    files = sorted((tmp_path / "iv").glob("*.parquet"))
    assert [f.stem for f in files] == ["correct", "shuffle-target", "swap"]
    checked = CliRunner().invoke(main, ["validate", *map(str, files), "--gt", str(tiny_gt)])
    assert checked.exit_code == 0, checked.output
    import pyarrow.parquet as pq

    meta = pq.read_schema(files[0]).metadata
    notes = json.loads(meta[b"spvtp.notes"])
    run = json.loads((tiny_run / "run.json").read_text())
    assert notes["spot_trained_protocol_id"] == run["data"]["protocol_id"] == meta[b"spvtp.protocol_id"].decode()
    acts = {f.stem: np.stack(pq.read_table(f).column("actions").to_numpy(zero_copy_only=False)) for f in files}
    assert np.abs(acts["swap"] - acts["correct"]).max() > 1e-4  # the prompt reaches the prediction


def test_a_mismatched_checkpoint_is_refused_unless_allowed(tiny_run: Path, tiny_root: Path, tiny_manifest_path: Path,
                                                           tmp_path: Path) -> None:
    out = tmp_path / "p.parquet"
    r = CliRunner().invoke(main, ["predict", *_args(tiny_run, tiny_root, tiny_manifest_path), "--variant", "bbox",
                                  "--out", str(out)])
    assert r.exit_code != 0 and "trained on variant 'vision_bbox_and_bbox'" in r.output
    assert "allow_mismatch=true" in r.output and "Traceback" not in r.output and not out.exists()
    out2 = tmp_path / "p2.parquet"
    r = CliRunner().invoke(main, ["predict", *_args(tiny_run, tiny_root, tiny_manifest_path), "--history", "5",
                                  "--out", str(out2)])
    assert r.exit_code != 0 and "protocol id" in r.output and "--history 4" in r.output and not out2.exists()
    out = tmp_path / "p3.parquet"
    r = CliRunner().invoke(main, ["predict", *_args(tiny_run, tiny_root, tiny_manifest_path), "--variant", "bbox",
                                  "--predictor-arg", "allow_mismatch=true", "--limit", "6", "--out", str(out)])
    assert r.exit_code == 0, r.output
    import pyarrow.parquet as pq

    meta = pq.read_schema(out).metadata
    assert meta[b"spvtp.variant"] == b"bbox"
    assert json.loads(meta[b"spvtp.notes"])["spot_trained_variant"] == "vision_bbox_and_bbox"
    assert json.loads(meta[b"spvtp.notes"])["spot_encoder"] == "vit_small_patch14_dinov2, weights tiny_vit.safetensors, frozen"
    assert json.loads(meta[b"spvtp.predictor_options"])["allow_mismatch"] is True


@pytest.mark.parametrize("variant, head", [*((v, "flow") for v in VARIANTS if v != "vision_bbox_and_bbox"),
                                           ("bbox", "diffusion")])
def test_every_variant_trains_and_predicts(variant: str, head: str, tiny_root: Path, tiny_manifest_path: Path,
                                           vit_weights: Path, feature_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    train_run(tiny_root, tiny_manifest_path, out, vit_weights, feature_dir, cfg=tiny_config(variant=variant, head=head),
              tc=tiny_train(), stop_after_steps=1)
    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), variant=variant, limit=6,
                   batch_size=4)
    pred = SpotPredictor(str(out), device="cpu")
    path = run_predictor(pred, spec, tmp_path / "p.parquet", pred.name, progress=False)
    assert path.exists() and pred.name == f"spot-{variant}"


def test_outputs_are_kept_inside_the_contract() -> None:
    a = np.zeros((2, 3, 10), np.float32)
    a[..., 9] = [[-0.1, 0.05, 0.5], [0.0, 0.1, 0.2]]
    a[0, 0, 3:9] = [1, 0, 0, 0, 1, 0]
    out = contract_safe(a)
    np.testing.assert_allclose(out[..., 9], [[0.0, 0.05, 0.2], [0.0, 0.1, 0.2]], atol=1e-7)
    check_actions_batch(out, ["a", "b"])  # what the runner and validate check
    np.testing.assert_array_equal(out[..., 3:9], np.broadcast_to([1, 0, 0, 0, 1, 0], (2, 3, 6)))


def test_a_seed_template_scores_as_one_model(tiny_run: Path, tiny_root: Path, tiny_manifest_path: Path,
                                             tiny_gt: Path, tmp_path: Path) -> None:
    """checkpoint=runs/vbb-s{seed}: one set of predictor options for every seed, so the folder scores together."""
    import shutil

    for seed in (0, 3):
        shutil.copytree(tiny_run, tmp_path / f"vbb-s{seed}")
    template = str(tmp_path / "vbb-s{seed}")
    base = ["predict", *_args(Path(template), tiny_root, tiny_manifest_path), "--limit", "10"]
    for seed in (0, 3):
        r = CliRunner().invoke(main, [*base, "--seed", str(seed), "--out", str(tmp_path / "preds" / f"s{seed}.parquet")])
        assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["score", str(tmp_path / "preds"), "--gt", str(tiny_gt), "--allow-partial",
                                  "--no-phases", "--out", str(tmp_path / "eval")])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, [*base, "--seed", "7", "--out", str(tmp_path / "s7.parquet")])
    assert r.exit_code != 0 and "no checkpoint for seed 7" in r.output


def test_the_encoder_is_described_in_words() -> None:
    from spvtp_baselines.spot.predictor import encoder_description

    frozen = {"model": {"backbone": "tf_efficientnet_lite0", "freeze_backbone": True, "backbone_frozen_blocks": 0},
              "backbone": {"weights_file_name": "efficientnet-lite0"}}
    assert encoder_description(frozen) == "tf_efficientnet_lite0, weights efficientnet-lite0, frozen"
    tuned = {**frozen, "model": {**frozen["model"], "freeze_backbone": False, "backbone_frozen_blocks": 8}}
    assert encoder_description(tuned) == "tf_efficientnet_lite0, weights efficientnet-lite0, fine-tuned (first 8 blocks frozen)"
    assert encoder_description({"model": {"backbone": "vit_small_patch14_dinov2"}, "backbone": {}}) == (
        "vit_small_patch14_dinov2, random init, frozen")
