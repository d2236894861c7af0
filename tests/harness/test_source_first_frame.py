"""``batch.first_frame_source`` with several resolutions in one batch: one array per sample, at its own size.

Issue 15, section 9: frames padded to the batch's largest size made a sample's array (and any prompt position
normalised by its shape) change with ``--batch-size``. The tiny protocol has one resolution, so odd episodes'
source frames are enlarged to another (odd-sized) one here; everything downstream is the runner's own code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spvtp_bench.harness.api import SampleBatch
from spvtp_bench.harness.conformance import run_conformance
from spvtp_bench.harness.first_frame import FirstFrames
from spvtp_bench.harness.prompts import OBJECT_COLOR, render_boxes
from spvtp_bench.harness.runner import RunSpec, run_predictor
from tests.harness.fakes import WantsSource, still


def _enlarged(frame: np.ndarray) -> np.ndarray:
    """(2H - 1, 3W - 5, 3): another resolution, odd-sized, another aspect ratio."""
    return np.ascontiguousarray(np.repeat(np.repeat(frame, 2, axis=0), 3, axis=1)[:-1, :-5])


@pytest.fixture()
def two_resolutions(monkeypatch: pytest.MonkeyPatch) -> None:
    real = FirstFrames.source

    def source(self: FirstFrames, ep_i: int) -> np.ndarray:
        frame = real(self, ep_i)
        return _enlarged(frame) if ep_i % 2 else frame

    monkeypatch.setattr(FirstFrames, "source", source)


def _seen(spec: RunSpec, tmp_path: Path, batch_size: int) -> dict[str, tuple[SampleBatch, int]]:
    rec = WantsSource()
    run = RunSpec(**{**spec.__dict__, "batch_size": batch_size, "limit": 40})
    run_predictor(rec, run, tmp_path / f"b{batch_size}.parquet", "w", progress=False)
    return {sid: (b, i) for b in rec.batches for i, sid in enumerate(b.sample_ids)}


def test_each_sample_keeps_its_own_size_whatever_the_batch(spec: RunSpec, tmp_path: Path, two_resolutions: None) -> None:
    from spvtp_bench.data.dataset import EgoSPTDataset, EpisodeReader

    big, ones = _seen(spec, tmp_path, 32), _seen(spec, tmp_path, 1)
    first = next(b for b, _ in big.values())
    assert isinstance(first.first_frame_source, list) and len(first.first_frame_source) == len(first)
    assert len({a.shape for a in first.first_frame_source}) == 2  # both resolutions in one batch
    ds = EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", config=spec.config)
    episode_of = {r.sample_id: r.episode for r in ds.samples}
    for sid, (b, i) in big.items():
        ep = episode_of[sid]
        raw = EpisodeReader(ds.episodes[ep], ds.config).first_frame_source_resolution()
        raw = _enlarged(raw) if ep % 2 else raw
        src = b.first_frame_source[i]  # type: ignore[index]
        assert src.shape == raw.shape and src.dtype == np.uint8
        drawn = render_boxes(raw, tuple(map(float, b.prompt_object[i])), tuple(map(float, b.prompt_target[i])))
        np.testing.assert_array_equal(src, drawn)  # the boxes where the normalised prompt says, at this size
        b1, i1 = ones[sid]
        np.testing.assert_array_equal(b1.first_frame_source[i1], src)  # type: ignore[index]


class RedCentre(WantsSource):
    """Predicts a gripper width from where the red object box lies in the source frame, normalised by its shape
    (what a predictor that maps pixels to normalised prompts does)."""

    def predict(self, batch: SampleBatch) -> np.ndarray:
        out = still(len(batch)).astype(np.float64)
        assert batch.first_frame_source is not None
        for j, frame in enumerate(batch.first_frame_source):
            red = (np.abs(frame.astype(int) - np.array(OBJECT_COLOR)).sum(-1) < 30)
            ys, xs = np.nonzero(red)
            out[j, :, 9] = 0.1 * (xs.mean() / frame.shape[1] + ys.mean() / frame.shape[0]) / 2
        return out


def test_a_predictor_that_normalises_by_the_frame_size_is_conformant(spec: RunSpec, two_resolutions: None) -> None:
    """With padding to the batch's largest frame, the batch-size check failed (the shape of a padded frame is not
    its own); the leakage probe replaces the other samples' source frames by noise too."""
    from spvtp_bench.data.dataset import EgoSPTDataset

    ds = EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", frames=False)
    assert len({ds.samples[i].episode % 2 for i in range(20)}) == 2  # the probed samples have both resolutions
    results = {r.name: r for r in run_conformance(RedCentre(), spec, n_samples=20)}
    assert all(r.ok for r in results.values()), [r.line() for r in results.values()]
