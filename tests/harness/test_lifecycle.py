"""The predictor lifecycle (setup once, reset per pass), training samples as test samples, run metadata."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data import SampleConfig
from spvtp_bench.harness.api import PredictorContext
from spvtp_bench.harness.conformance import run_conformance
from spvtp_bench.harness.prompts import OBJECT_COLOR, VARIANTS
from spvtp_bench.harness.runner import BatchBuilder, RunSpec, run_predictor
from spvtp_bench.protocol import load_manifest
from spvtp_bench.submission import META_PREDICTOR_OPTIONS, META_VARIANT, load_gt, validate_predictions
from tests.harness.fakes import Recorder

LOGGING_PREDICTOR = '''
import json
import numpy as np

class Logged:
    """Appends one JSON line per lifecycle call to ``log``."""

    def __init__(self, log, width=0.04):
        self.log, self.width = log, width

    def _note(self, **kw):
        with open(self.log, "a") as fh:
            fh.write(json.dumps(kw) + "\\n")

    def setup(self, context):
        self._note(call="setup", seed=context.seed, variant=context.variant)

    def reset(self, seed):
        self._note(call="reset", seed=seed)

    def predict(self, batch):
        out = np.zeros((len(batch), 16, 10)); out[..., 3] = out[..., 7] = 1; out[..., 9] = self.width
        return out
'''


def calls(log: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in log.read_text().splitlines()]


def test_interventions_set_up_once_and_reset_per_condition(tiny_root: Path, tiny_manifest_path: Path,
                                                            tmp_path: Path) -> None:
    f = tmp_path / "logged.py"
    f.write_text(LOGGING_PREDICTOR)
    log = tmp_path / "log.jsonl"
    r = CliRunner().invoke(main, ["interventions", "--predictor", f"{f}:Logged", "--predictor-arg", f"log={log}",
                                  "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--quiet",
                                  "--cache-dir", str(tmp_path / "c"), "--limit", "8", "--seed", "3",
                                  "--variant", "bbox", "--conditions", "correct,swap,jitter-0.05", "--out",
                                  str(tmp_path / "iv")])
    assert r.exit_code == 0, r.output
    assert calls(log) == [{"call": "setup", "seed": 3, "variant": "bbox"}] + [{"call": "reset", "seed": 3}] * 3
    for c in ("correct", "swap", "jitter-0.05"):
        meta = pq.read_schema(tmp_path / "iv" / f"{c}.parquet").metadata
        assert meta[META_VARIANT.encode()] == b"bbox"
        assert json.loads(meta[META_PREDICTOR_OPTIONS.encode()]) == {"log": str(log)}


def test_conformance_sets_up_once_and_resets_before_each_probe(spec: RunSpec) -> None:
    rec = Recorder()
    results = run_conformance(rec, spec, n_samples=5)
    assert all(r.ok for r in results), [r.line() for r in results]
    assert len(rec.contexts) == 1
    assert rec.seeds == [0] * (4 + 5)  # full, repeat, one-by-one, permuted, one per sample of the leakage probe


def test_setup_once_per_instance_and_context(spec: RunSpec, tmp_path: Path) -> None:
    rec = Recorder()
    small = RunSpec(**{**spec.__dict__, "limit": 4, "seed": 7, "variant": "point"})
    run_predictor(rec, small, tmp_path / "a.parquet", "rec", progress=False)
    run_predictor(rec, RunSpec(**{**small.__dict__, "condition": "swap"}), tmp_path / "b.parquet", "rec", progress=False)
    assert len(rec.contexts) == 1 and rec.seeds == [7, 7]
    ctx = rec.contexts[0]
    assert isinstance(ctx, PredictorContext) and (ctx.seed, ctx.variant) == (7, "point")
    run_predictor(rec, RunSpec(**{**small.__dict__, "seed": 8}), tmp_path / "c.parquet", "rec", progress=False)
    assert len(rec.contexts) == 2 and rec.contexts[1].seed == 8  # type: ignore[attr-defined]
    run_predictor(rec, small, tmp_path / "d.parquet", "rec", progress=False)  # the instance holds the last setup
    assert len(rec.contexts) == 3 and rec.seeds == [7, 7, 8, 7]
    first = Recorder()
    run_predictor(first, RunSpec(**{**small.__dict__, "shard": (0, 2)}), tmp_path / "e.parquet", "rec", progress=False)
    again = Recorder()  # shard 0 finished, shard 1 not run yet: nothing left for this rank, so no hooks
    run_predictor(again, RunSpec(**{**small.__dict__, "shard": (0, 2)}), tmp_path / "e.parquet", "rec", progress=False)
    assert (len(first.contexts), first.seeds, again.contexts, again.seeds) == (1, [7], [], [])


def test_predictions_record_variant_and_options(spec: RunSpec, tiny_gt: Path, tmp_path: Path) -> None:
    s = RunSpec(**{**spec.__dict__, "variant": "object_only", "predictor_options": {"weight": 3.0, "name": "a b"}})
    out = run_predictor(Recorder(), s, tmp_path / "p.parquet", "rec", progress=False)
    meta = pq.read_schema(out).metadata
    assert meta[b"spvtp.variant"] == b"object_only"
    assert meta[b"spvtp.predictor_options"] == b'{"name":"a b","weight":3.0}'  # canonical: sorted, no spaces
    assert validate_predictions([out], load_gt(tiny_gt)).ok


def test_metadata_schema_lists_the_variants() -> None:
    from spvtp_bench.data.layout import load_schema

    schema = load_schema("predictions-metadata.schema.json")
    assert schema["properties"]["spvtp.variant"]["enum"] == list(VARIANTS)


@pytest.fixture(scope="module")
def context(tiny_root: Path, tiny_manifest_path: Path, tmp_path_factory: pytest.TempPathFactory) -> PredictorContext:
    return PredictorContext(str(tiny_root), load_manifest(tiny_manifest_path), SampleConfig(), "0" * 64,
                            cache_dir=str(tmp_path_factory.mktemp("train-cache")))


@pytest.mark.parametrize("variant", ["vision_bbox_and_bbox", "object_only", "point", "none"])
def test_training_first_frames_are_the_test_time_pixels(variant: str, context: PredictorContext) -> None:
    train = context.train_dataset(variant=variant)
    builder = BatchBuilder(train.dataset, context.protocol_id, variant, "correct", 0)
    idx = [0, len(train) // 2, len(train) - 1]
    batch = builder.batch(idx)
    for j, i in enumerate(idx):
        s = train[i]
        np.testing.assert_array_equal(s.first_frame, batch.first_frame[j])  # the same pixels, bit for bit
        np.testing.assert_array_equal(s.current_frame, batch.current_frame[j])
        np.testing.assert_array_equal(s.prompt_object, batch.prompt_object[j])
        np.testing.assert_array_equal(s.prompt_mask, batch.prompt_mask[j])
    red = (train[0].first_frame.astype(int) - np.array(OBJECT_COLOR)).__abs__().sum(-1) < 60
    raw = train.dataset[0].first_frame
    assert red.any() == VARIANTS[variant][0]  # boxes drawn exactly for the visual variants
    assert np.array_equal(train[0].first_frame, raw) == (not VARIANTS[variant][0])
    assert train[0].prompt_object.shape == ({"box": 4, "point": 2, "none": 0}[VARIANTS[variant][4]],)


def test_training_samples_never_carry_stand_in_frames(context: PredictorContext) -> None:
    s = context.train_dataset(frames=False)[3]
    assert s.first_frame is None and s.current_frame is None
    assert s.future.shape == (16, 10) and s.prompt_object.shape == (4,)
    assert context.train_dataset().variant == context.variant == "vision_bbox_and_bbox"


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_training_items_carry_the_correct_prompt_with_the_variants_constant_mask(
        variant: str, context: PredictorContext) -> None:
    """What the README and ``TrainingSamples`` promise: every documented field, the correct prompt, and one mask
    for every item (the variant's coordinate roles), so a model fitted on it sees a constant mask column."""
    import dataclasses

    train = context.train_dataset(frames=False, variant=variant)
    items = [train[i] for i in range(0, len(train), 7)]
    assert [f.name for f in dataclasses.fields(items[0])] == [
        "sample_id", "scene", "task", "episode", "t", "first_frame", "current_frame", "prompt_object",
        "prompt_target", "history", "future", "is_final_chunk", "prompt_mask", "state"]
    _, _, use_obj, use_tgt, kind = VARIANTS[variant]
    want = [use_obj and kind != "none", use_tgt and kind != "none"]
    assert all(s.prompt_mask.tolist() == want for s in items)
    episodes = {str(e.key): e for e in train.episodes}
    for s in items:
        obj, tgt = episodes[f"{s.scene}/{s.task}/{s.episode}"].annotation.normalised()
        if kind == "box" and use_obj:
            np.testing.assert_allclose(s.prompt_object, obj, atol=1e-6)  # the correct prompt, never intervened
        if kind == "box" and use_tgt:
            np.testing.assert_allclose(s.prompt_target, tgt, atol=1e-6)
