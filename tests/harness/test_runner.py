"""predict, resume, shards and merge, interventions, predictor loading: end to end on the tiny protocol."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.api import SampleBatch
from spvtp_bench.harness.registry import load_predictor
from spvtp_bench.harness.runner import RunSpec, run_predictor
from spvtp_bench.submission import load_gt, validate_predictions
from tests.harness.fakes import Exploding, Recorder, WantsSource


def test_batches_hold_exactly_what_the_protocol_allows(spec: RunSpec, tiny_root: Path, tiny_gt: Path, tmp_path: Path) -> None:
    rec = Recorder()
    out = run_predictor(rec, spec, tmp_path / "p.parquet", "recorder", progress=False)
    assert rec.seeds == [0]
    ds = EgoSPTDataset(tiny_root, manifest=spec.manifest, split="val")
    seen = {sid: (b, i) for b in rec.batches for i, sid in enumerate(b.sample_ids)}
    assert len(seen) == len(ds)
    for k in (0, len(ds) // 2, len(ds) - 1):
        s = ds[k]
        b, i = seen[s.sample_id]
        np.testing.assert_array_equal(b.current_frame[i], s.current_frame)
        np.testing.assert_array_equal(b.history[i], s.history)
        np.testing.assert_allclose(b.prompt_object[i], s.prompt_object)
        assert b.prompt_mask[i].all() and b.variant == "vision_bbox_and_bbox"
        assert not np.array_equal(b.first_frame[i], s.first_frame)  # boxes are rendered on it
    fields = set(SampleBatch.__dataclass_fields__)
    assert not {f for f in fields if "future" in f or "target_action" in f}  # never the future
    assert validate_predictions([out], load_gt(tiny_gt)).ok


def test_same_seed_same_bytes_and_resume(spec: RunSpec, tmp_path: Path, small_parts: None) -> None:
    a = run_predictor(load_predictor("constant-velocity"), spec, tmp_path / "a.parquet", "cv", progress=False)
    b = run_predictor(load_predictor("constant-velocity"), spec, tmp_path / "b.parquet", "cv", progress=False)
    assert a.read_bytes() == b.read_bytes()
    n = len(EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", frames=False))
    straight = run_predictor(Recorder(), spec, tmp_path / "s.parquet", "rec", progress=False)
    with pytest.raises(KeyboardInterrupt):
        run_predictor(Exploding(after=3), spec, tmp_path / "r.parquet", "rec", progress=False)
    assert (tmp_path / "r.parquet.partial").is_dir() and not (tmp_path / "r.parquet").exists()
    resumed_rec = Recorder()
    resumed = run_predictor(resumed_rec, spec, tmp_path / "r.parquet", "rec", progress=False)
    assert resumed.read_bytes() == straight.read_bytes()
    assert sum(len(x) for x in resumed_rec.batches) == n - 16  # the finished part (16 samples) was not redone
    assert not (tmp_path / "r.parquet.partial").exists()


def test_predict_cli_forms_and_errors(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    user = tmp_path / "mine.py"
    user.write_text(
        "import numpy as np\n"
        "class Still:\n"
        "    def __init__(self, width=0.05):\n"
        "        self.width = width\n"
        "    def predict(self, batch):\n"
        "        out = np.zeros((len(batch), 16, 10)); out[..., 3] = out[..., 7] = 1; out[..., 9] = self.width\n"
        "        return out\n"
    )
    base = ["predict", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--quiet", "--cache-dir", str(tmp_path / "c")]
    runner = CliRunner()
    forms = [["zero-motion"], ["spvtp_baselines.zero_motion:ZeroMotion"], [f"{user}:Still", "--predictor-arg", "width=0.02"]]
    for i, form in enumerate(forms):
        r = runner.invoke(main, [*base, "--predictor", *form, "--out", str(tmp_path / f"p{i}.parquet")])
        assert r.exit_code == 0, r.output
    assert validate_predictions([tmp_path / "p2.parquet"], load_gt(tiny_gt)).ok
    r = runner.invoke(main, [*base, "--predictor", "zero-moton", "--out", str(tmp_path / "x.parquet")])
    assert r.exit_code == 2 and "did you mean 'zero-motion'" in r.output
    r = runner.invoke(main, [*base, "--predictor", f"{user}:Stil", "--out", str(tmp_path / "x.parquet")])
    assert r.exit_code == 2 and "did you mean 'Still'" in r.output
    from spvtp_bench.harness.registry import parse_args

    assert parse_args(["k=0.5", "name=abc", "flag=true"]) == {"k": 0.5, "name": "abc", "flag": True}
    with pytest.raises(ConfigError, match="key=value"):
        parse_args(["oops"])


def test_interventions_end_to_end(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    out = tmp_path / "iv"
    r = CliRunner().invoke(main, ["interventions", "--predictor", "nearest-neighbour", "--data-root", str(tiny_root),
                                  "--manifest", str(tiny_manifest_path), "--quiet", "--cache-dir", str(tmp_path / "c"),
                                  "--conditions", "correct,swap,jitter-0.10,missing-target", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.glob("*.parquet")) == ["correct.parquet", "jitter-0.10.parquet", "missing-target.parquet", "swap.parquet"]
    r = CliRunner().invoke(main, ["score", str(out), "--out", str(tmp_path / "eval")])
    assert r.exit_code == 0, r.output
    assert "dFDE %" in r.output and "swap" in r.output
    s = json.loads((tmp_path / "eval/all/summary.json").read_text())
    assert s["conditions"] == ["correct", "jitter-0.10", "missing-target", "swap"]


def test_parse_shard(monkeypatch: pytest.MonkeyPatch) -> None:
    from spvtp_bench.harness.runner import parse_shard

    assert parse_shard("1/4") == (1, 4)
    monkeypatch.setenv("RANK", "2")
    monkeypatch.setenv("WORLD_SIZE", "3")
    assert parse_shard("auto") == (2, 3)
    for bad in ("4/4", "x", "1/0"):
        with pytest.raises(ConfigError):
            parse_shard(bad)


def test_source_resolution_first_frame_on_request(spec: RunSpec, tmp_path: Path) -> None:
    from spvtp_bench.data.video import probe_video

    rec = WantsSource()
    s = RunSpec(**{**spec.__dict__, "variant": "vision_bbox", "limit": 8})
    run_predictor(rec, s, tmp_path / "p.parquet", "w", progress=False)
    b = rec.batches[0]
    ds = EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", frames=False)
    info = probe_video(ds.episodes[0].video_path)
    assert b.first_frame_source is not None and len(b.first_frame_source) == len(b)
    assert {a.shape for a in b.first_frame_source} == {(info.height, info.width, 3)}
    assert (b.first_frame_source[0] == np.array([255, 48, 48], np.uint8)).all(axis=-1).any()  # rendered object box
    assert (b.prompt_object.shape, b.prompt_mask.any()) == ((len(b), 0), False)  # vision_bbox: no coordinates
    plain = Recorder()
    run_predictor(plain, s, tmp_path / "q.parquet", "w", progress=False)
    assert plain.batches[0].first_frame_source is None


@pytest.mark.parametrize("seed", [3])
def test_the_first_frame_shows_the_intervened_prompt_of_the_run_seed(seed: int, spec: RunSpec, tmp_path: Path) -> None:
    """Under swap, shuffle and jitter the rendered boxes are the coordinates the batch carries, drawn with this
    run's seed: re-rendering the carried coordinates on the raw first frame gives the same pixels."""
    from spvtp_bench.data.dataset import EpisodeReader
    from spvtp_bench.data.video import resize_rgb
    from spvtp_bench.harness.prompts import PromptConditioner, render_boxes
    from spvtp_bench.harness.runner import open_validation

    prepared = open_validation(spec)
    ds, protocol = prepared
    boxes = {str(e.key): e.annotation.normalised() for e in ds.episodes}
    episode_of = {r.sample_id: ds.episodes[r.episode] for r in ds.samples}
    pick = list(range(0, len(ds), 9))  # every episode, a few samples each

    def seen(condition: str, s: int) -> dict[str, tuple[SampleBatch, int]]:
        rec = WantsSource()
        run = RunSpec(**{**spec.__dict__, "condition": condition, "seed": s})
        run_predictor(rec, run, tmp_path / f"{condition}-{s}.parquet", "w", progress=False, prepared=prepared)
        return {sid: (b, i) for b in rec.batches for i, sid in enumerate(b.sample_ids)}

    for condition in ("swap", "shuffle-object", "shuffle-target", "jitter-0.10"):
        got, base = seen(condition, seed), seen(condition, 0)
        expected = PromptConditioner(boxes, protocol["protocol_id"], seed)
        moved = 0
        for k in pick:
            sid = ds.samples[k].sample_id
            ep = episode_of[sid]
            b, i = got[sid]
            want = expected.prompts(condition, sid, str(ep.key))
            np.testing.assert_allclose(b.prompt_object[i], want.object_box, atol=1e-6)  # the run seed's prompt
            np.testing.assert_allclose(b.prompt_target[i], want.target_box, atol=1e-6)
            correct_obj, correct_tgt = boxes[str(ep.key)]
            if condition == "swap":
                np.testing.assert_allclose(b.prompt_object[i], correct_tgt, atol=1e-6)
            moved += not np.allclose(b.prompt_target[i], correct_tgt) or not np.allclose(b.prompt_object[i], correct_obj)
            raw = EpisodeReader(ep, ds.config).first_frame_source_resolution()
            drawn = render_boxes(raw, tuple(map(float, b.prompt_object[i])), tuple(map(float, b.prompt_target[i])))
            src = b.first_frame_source[i]  # type: ignore[index]
            np.testing.assert_array_equal(src, drawn)
            np.testing.assert_array_equal(b.first_frame[i], resize_rgb(drawn, ds.config.image_size, ds.config.resize))
        assert moved == len(pick), condition  # every checked prompt is intervened
        if condition != "swap":  # swap has no randomness; the others change with the seed
            differs = [not np.array_equal(got[sid][0].first_frame[got[sid][1]], base[sid][0].first_frame[base[sid][1]])
                       for sid in (ds.samples[k].sample_id for k in pick)]
            assert any(differs), condition
