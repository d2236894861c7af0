"""The simple baselines: hand cases and agreement with the training data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data import SampleConfig
from spvtp_bench.geometry import rot6d_from_matrix, rotation_about_axis
from spvtp_bench.harness.api import PredictorContext, SampleBatch
from spvtp_bench.harness.conformance import run_conformance
from spvtp_bench.harness.registry import PREDICTORS, load_predictor
from spvtp_bench.harness.runner import RunSpec
from spvtp_bench.protocol import load_manifest


def batch_with_history(history: np.ndarray) -> SampleBatch:
    B = len(history)
    z = np.zeros((B, 8, 8, 3), np.uint8)
    return SampleBatch([f"s/t/e@{i}" for i in range(B)], "bbox", z, z, history.astype(np.float32),
                       np.zeros((B, 4), np.float32), np.zeros((B, 4), np.float32), np.ones((B, 2), bool))


def constant_motion_history(step_m: float, step_deg: float, k: int = 4) -> np.ndarray:
    """History of an EE moving step_m along its own x and turning step_deg about z per step."""
    h = np.zeros((k, 10))
    for row, back in enumerate(range(k, 0, -1)):
        ang = np.radians(-step_deg * back)
        # pose at t-back relative to t for a constant twist: rotate back and translate along the arc
        T = np.eye(4)
        for _ in range(back):
            S = np.eye(4)
            S[:3, :3] = rotation_about_axis(np.array([0.0, 0.0, 1.0]), np.radians(step_deg))
            S[0, 3] = step_m
            T = T @ S
        Tinv = np.linalg.inv(T)
        h[row, :3] = Tinv[:3, 3]
        h[row, 3:9] = rot6d_from_matrix(Tinv[:3, :3])
        assert np.isclose(np.degrees(np.arctan2(Tinv[1, 0], Tinv[0, 0])), np.degrees(ang))
        h[row, 9] = 0.04
    return h


def test_zero_motion_holds_pose_and_gripper() -> None:
    hist = np.zeros((2, 4, 10))
    hist[:, -1, 9] = [0.01, 0.07]
    out = load_predictor("zero-motion").predict(batch_with_history(hist))
    assert out.shape == (2, 16, 10)
    assert np.all(out[..., :3] == 0) and np.all(out[..., 3:9] == [1, 0, 0, 0, 1, 0])
    np.testing.assert_allclose(out[:, :, 9], [[0.01] * 16, [0.07] * 16], rtol=1e-6)


def test_constant_velocity_extrapolates_a_constant_twist() -> None:
    hist = constant_motion_history(0.01, 3.0)[None]
    out = load_predictor("constant-velocity").predict(batch_with_history(hist))
    T = np.eye(4)
    for h in range(16):
        S = np.eye(4)
        S[:3, :3] = rotation_about_axis(np.array([0.0, 0.0, 1.0]), np.radians(3.0))
        S[0, 3] = 0.01
        T = T @ S
        np.testing.assert_allclose(out[0, h, :3], T[:3, 3], atol=1e-6)
        np.testing.assert_allclose(out[0, h, 3:9], rot6d_from_matrix(T[:3, :3]), atol=1e-6)
    np.testing.assert_allclose(out[0, :, 9], 0.04, rtol=1e-6)


@pytest.fixture()
def context(tiny_root: Path, tiny_manifest_path: Path) -> PredictorContext:
    return PredictorContext(str(tiny_root), load_manifest(tiny_manifest_path), SampleConfig(), "0" * 64)


def test_mean_chunk_is_the_training_mean(context: PredictorContext) -> None:
    p = load_predictor("mean-chunk")
    p.setup(context)
    ds = context.train_dataset()
    expected = np.concatenate([ds.actions(i)[1] for i in range(len(ds.episodes))]).astype(np.float64).mean(0)
    out = p.predict(batch_with_history(np.zeros((3, 4, 10))))
    np.testing.assert_allclose(out, np.broadcast_to(expected, out.shape), rtol=1e-6)


def test_nearest_neighbour_retrieves_the_training_chunk(context: PredictorContext) -> None:
    p = load_predictor("nearest-neighbour")
    p.setup(context)
    ds = context.train_dataset()
    samples = [ds[i] for i in (0, 7, len(ds) - 1)]
    out = p.predict(batch_with_history(np.stack([s.history for s in samples])))
    for o, s in zip(out, samples):
        np.testing.assert_allclose(o, s.future, atol=1e-6)


#: the predictors that need no argument (SPOT needs a checkpoint, lerobot a policy: tests/spot/, tests/interop/)
SIMPLE_BASELINES = sorted(n for n, target in PREDICTORS.items()
                          if not target.startswith(("spvtp_baselines.spot", "spvtp_baselines.lerobot_policy")))


@pytest.mark.parametrize("name", SIMPLE_BASELINES)  # SPOT needs a checkpoint: tests/spot/ checks its conformance
def test_baselines_are_conformant(name: str, tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), cache_dir=str(tmp_path / "c"))
    results = run_conformance(load_predictor(name), spec, n_samples=10)
    assert all(r.ok for r in results), [r.line() for r in results]


class BatchMean:
    """Violates batch invariance and leaks across samples."""

    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = np.zeros((len(batch), 16, 10))
        out[..., 3] = out[..., 7] = 1
        out[..., 0] = batch.history[..., 0].mean()
        return out


class Noisy:
    """Ignores the seed."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng()

    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = np.zeros((len(batch), 16, 10))
        out[..., 3] = out[..., 7] = 1
        out[..., 0] = self.rng.normal(size=(len(batch), 16))
        return out


def test_conformance_catches_violations(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), cache_dir=str(tmp_path / "c"))
    failed = {r.name for r in run_conformance(BatchMean(), spec, n_samples=8) if not r.ok}
    assert failed == {"batch-size invariance (1 vs all)", "cross-sample leakage probe"}
    failed = {r.name for r in run_conformance(Noisy(), spec, n_samples=8) if not r.ok}
    assert "deterministic under a fixed seed" in failed
    for r in run_conformance(BatchMean(), spec, n_samples=8):
        assert r.ok or r.fix


def test_conformance_cli_exit_codes(tmp_path: Path) -> None:
    f = tmp_path / "bad.py"
    f.write_text("import numpy as np\nclass Wrong:\n    def predict(self, batch):\n        return np.zeros((len(batch), 15, 10))\n")
    r = CliRunner().invoke(main, ["conformance", "--predictor", f"{f}:Wrong", "--samples", "4"])
    assert r.exit_code == 1 and "[FAIL] shape and dtype" in r.output
    r = CliRunner().invoke(main, ["conformance", "--predictor", "zero-motion", "--samples", "4"])
    assert r.exit_code == 0 and "conformant" in r.output


def test_conformance_builds_its_tiny_dataset_once_and_reuses_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The default dataset is synthesised into the cache folder once; a later call reuses it and says so."""
    import spvtp_bench.synth as synth

    monkeypatch.setenv("SPVTP_CACHE_DIR", str(tmp_path / "cache"))
    calls = []
    real = synth.generate

    def counted(*a: object, **k: object) -> Path:
        calls.append(1)
        return real(*a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(synth, "generate", counted)
    r = CliRunner().invoke(main, ["conformance", "--predictor", "zero-motion", "--samples", "4"])
    assert r.exit_code == 0 and "synthesising the tiny synthetic dataset once" in r.output and len(calls) == 1
    r = CliRunner().invoke(main, ["conformance", "--predictor", "zero-motion", "--samples", "4"])
    assert r.exit_code == 0 and "reusing the tiny synthetic dataset at" in r.output and len(calls) == 1
    assert [p.name for p in (tmp_path / "cache" / "conformance").iterdir()][0].startswith("tiny-seed0-g")


def test_prompt_retrieval_uses_the_prompt(context: PredictorContext) -> None:
    p = load_predictor("prompt-retrieval")
    p.setup(context)
    ds = context.train_dataset()
    s = ds[5]
    hist = np.stack([s.history, s.history])
    z = np.zeros((2, 8, 8, 3), np.uint8)
    obj = np.stack([s.prompt_object, s.prompt_object])
    tgt = np.stack([s.prompt_target, 1.0 - s.prompt_target[[2, 3, 0, 1]]])  # second row: target moved away
    b = SampleBatch(["a@1", "b@1"], "bbox", z, z, hist, obj, tgt, np.ones((2, 2), bool))
    out = p.predict(b)
    np.testing.assert_allclose(out[0], s.future, atol=1e-6)  # its own training sample
    masked = SampleBatch(["a@1", "b@1"], "bbox", z, z, hist, obj, tgt, np.array([[True, False], [True, False]]))
    out2 = p.predict(masked)
    np.testing.assert_array_equal(out2[0], out2[1])  # an absent role does not count


def test_synthetic_prompts_matter(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    """Identical-looking receptacles make the target ambiguous: ignoring or corrupting the prompt costs FDE."""
    from spvtp_bench.harness.runner import open_validation, run_predictor
    from spvtp_bench.scoring import score

    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), variant="bbox",
                   cache_dir=str(tmp_path / "c"))
    prepared = open_validation(spec)
    fde = {}
    for name, cond in (("prompt-retrieval", "correct"), ("prompt-retrieval", "swap"),
                       ("prompt-retrieval", "shuffle-target"), ("nearest-neighbour", "correct")):
        s = RunSpec(**{**spec.__dict__, "condition": cond})
        path = run_predictor(load_predictor(name), s, tmp_path / f"{name}-{cond}.parquet", name, progress=False, prepared=prepared)
        fde[(name, cond)] = score([path], gt_dir=tiny_gt)["all"]["metrics"]["fde_cm"]
    correct = fde[("prompt-retrieval", "correct")]
    # tiny has 12 training episodes with human hesitations (generator v3): history-only retrieval is ~24% worse
    assert correct < 0.85 * fde[("nearest-neighbour", "correct")]
    assert correct < 0.8 * fde[("prompt-retrieval", "swap")]
    assert correct < 0.8 * fde[("prompt-retrieval", "shuffle-target")]


@pytest.mark.parametrize("name", SIMPLE_BASELINES)
def test_baselines_predict_the_protocols_horizon(name: str, tiny_root: Path, tiny_manifest_path: Path,
                                                 tmp_path: Path) -> None:
    """`predict --horizon 4` must get (B, 4, 10) chunks from every baseline, not the default 16."""
    out = tmp_path / "p.parquet"
    r = CliRunner().invoke(main, ["predict", "--predictor", name, "--data-root", str(tiny_root), "--manifest",
                                  str(tiny_manifest_path), "--quiet", "--cache-dir", str(tmp_path / "c"), "--horizon",
                                  "4", "--limit", "12", "--out", str(out)])
    assert r.exit_code == 0, r.output
    import pyarrow.parquet as pq

    assert len(pq.read_table(out).column("actions")[0]) == 4 * 10
