"""``spvtp-bench phases``, and the phase groups of ``score`` and ``compare``, end to end on the tiny protocol."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from spvtp_bench.analysis.five_phase import FIVE_PHASE_VERSION, PHASES
from spvtp_bench.analysis.segmentation import _check_bundle, segment_bundle
from spvtp_bench.cli import main
from spvtp_bench.errors import SubmissionError
from spvtp_bench.submission import load_gt, write_predictions


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def noisy(gt, seed: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    a = gt.actions.astype(np.float64).copy()
    a[..., :3] += rng.normal(0, 0.03, a[..., :3].shape)
    return a


def test_phases_command(tiny_gt: Path, tmp_path: Path) -> None:
    code, out = run("phases", str(tiny_gt), "--out", str(tmp_path / "ph"))
    assert code == 0, out
    seg = segment_bundle(load_gt(tiny_gt))
    diag = seg.diagnostics()
    assert diag["five_phase"]["line"] in out and diag["pick_place"]["line"] in out
    assert "order checks: five-phase 6/6 ordered" in out
    fallback = [k for k, e in seg.episodes.items() if e.five.path == "fallback"]
    assert fallback and all(f"{k}: five-phase fallback" in out for k in fallback)
    eps = pd.read_csv(tmp_path / "ph" / "episodes.csv")
    assert len(eps) == len(seg.episodes) == 6
    assert (eps.five_phase_path == "fallback").sum() == diag["five_phase"]["fallback"] >= 1  # tiny val has defects
    assert (eps.pick_step < eps.apex_step).all() and (eps.apex_step < eps.place_step).all()
    doc = json.loads((tmp_path / "ph" / "segmentation.json").read_text())
    assert doc["five_phase"]["version"] == FIVE_PHASE_VERSION and doc["protocol_id"] == seg.protocol_id
    code, out = run("phases", str(tiny_gt), "--json")
    assert code == 0 and json.loads(out)["diagnostics"] == json.loads(json.dumps(diag))


def test_phases_command_refuses_a_missing_bundle(tmp_path: Path) -> None:
    code, out = run("phases", str(tmp_path / "nope"))
    assert code == 2 and out.startswith("error:") and "Traceback" not in out


def test_old_or_incomplete_bundles_are_refused(tmp_path: Path) -> None:
    with pytest.raises(SubmissionError, match="predates phase analysis"):
        _check_bundle(SimpleNamespace(protocol={"version": 0}, directory=tmp_path, episodes={}))
    bare = {"k": {"frame_index": np.arange(30), "positions": np.zeros((30, 3))}}  # no gripper widths
    with pytest.raises(SubmissionError, match="rebuild the bundle"):
        _check_bundle(SimpleNamespace(protocol={"version": 2}, directory=tmp_path, episodes=bare))


def test_score_writes_the_phase_groups(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, noisy(gt, 0), gt.protocol_id, "noisy", seed=0)
    code, out = run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "ev"))
    assert code == 0, out
    assert "Grasp/occl." in out and "Contact +-15" in out and "high-confidence episodes" in out
    ev = tmp_path / "ev"
    five = json.loads((ev / "phases" / "summary.json").read_text())
    assert five["segmentation"]["five_phase"]["version"] == FIVE_PHASE_VERSION
    assert five["protocol_id"] == gt.protocol_id and five["aggregation"] == "sample"
    # the per-phase FDE is the mean FDE of the chunks whose endpoint lies in the phase (from per_sample + episodes)
    ps = pd.read_parquet(ev / "per_sample.parquet")
    eps = pd.read_csv(ev / "phases" / "episodes.csv").set_index("episode_key")
    bounds = eps[[f"{n}_step" for n in PHASES[1:]]]
    phase = [PHASES[int(sum(e >= b for b in bounds.loc[k]))] for k, e in zip(ps.episode_key, ps.endpoint_step)]
    ref = ps.assign(phase=phase).groupby("phase").fde_cm.mean()
    for name in PHASES:
        got = five["scopes"]["all"]["correct"][name]["metrics"]["fde_cm"]
        assert (got is None and name not in ref) or got == pytest.approx(ref[name])
    pp = json.loads((ev / "pick_place" / "summary.json").read_text())
    assert pp["n_episodes"]["all"] == 6 and pp["aggregation"] == "episode-balanced"
    hz = pd.read_csv(ev / "all" / "horizon.csv")
    mean = hz[(hz.stat == "value") & (hz.group == "all")].sort_values("h")
    np.testing.assert_allclose(mean.pos_l2_cm, np.stack(ps.pos_err_cm_steps.to_numpy()).mean(axis=0), rtol=1e-6)
    assert set(hz.group) == {"all", *PHASES} and (hz.segmenter.str.contains("five-phase v1")).all()
    assert (ev / "scene1" / "horizon.csv").is_file() and (ev / "phases" / "metrics.csv").is_file()
    code, out = run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "ev2"), "--no-phases")
    assert code == 0 and not (tmp_path / "ev2" / "phases").exists() and "Grasp/occl." not in out


def test_score_episode_balanced(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, noisy(gt, 1), gt.protocol_id, "noisy", seed=0)
    code, out = run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "ev"), "--episode-balanced",
                    "--no-phases")
    assert code == 0, out
    s = json.loads((tmp_path / "ev" / "all" / "summary.json").read_text())
    ps = pd.read_parquet(tmp_path / "ev" / "per_sample.parquet")
    assert s["aggregation"] == "episode-balanced"
    assert s["metrics"]["fde_cm"] == pytest.approx(ps.groupby("episode_key").fde_cm.mean().mean())
    assert s["metrics"]["fde_cm"] != pytest.approx(ps.fde_cm.mean())  # episodes of unequal length: it matters
    scene = json.loads((tmp_path / "ev" / "scene2" / "summary.json").read_text())
    sub = ps[ps.scene == "scene2"]
    assert scene["metrics"]["s5_pct"] == pytest.approx(sub.groupby("episode_key").s5_pct.mean().mean())


def test_compare_bootstraps_each_group(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, noisy(gt, 2), gt.protocol_id, "A", seed=0)
    worse = noisy(gt, 3)
    worse[..., :3] *= 1.5
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids, worse, gt.protocol_id, "B", seed=0)
    code, out = run("compare", str(a), str(b), "--gt", str(tiny_gt), "--allow-few-episodes", "--resamples", "1000",
                    "--out", str(tmp_path / "c.json"))
    assert code == 0, out
    assert "phase/placement" in out and "all/contact_window/pick" in out
    res = json.loads((tmp_path / "c.json").read_text())
    assert res["segmentation"]["five_phase"]["version"] == FIVE_PHASE_VERSION
    lab = segment_bundle(gt).sample_labels(gt.episode_keys, gt.t, gt.horizon)
    g = res["groups"]["phase/placement"]
    assert g["n_samples"] == int(np.sum(lab.endpoint_phase == 4)) and g["metrics"]["fde_cm"]["delta"] < 0
    assert res["groups"]["phase/approach"]["metrics"] is None  # no tiny chunk ends in the approach


def test_phases_json_gives_boundaries_in_steps_and_raw_frames(tiny_gt: Path, tmp_path: Path) -> None:
    """segmentation.json: ``boundaries`` (strided steps) with ``boundary_frames`` (raw frames), and each contact's
    ``*_step`` with ``*_frame``, the same values as episodes.csv and the bundle's frame index."""
    code, out = run("phases", str(tiny_gt), "--out", str(tmp_path / "ph"))
    assert code == 0, out
    gt = load_gt(tiny_gt)
    doc = json.loads((tmp_path / "ph" / "segmentation.json").read_text())
    csv = pd.read_csv(tmp_path / "ph" / "episodes.csv").set_index("episode_key")
    assert set(doc["episodes"]) == set(csv.index) == set(gt.episodes)
    for key, e in doc["episodes"].items():
        f = np.asarray(gt.episodes[key]["frame_index"])
        five, pp = e["five_phase"], e["pick_place"]
        assert five["boundary_frames"] == [int(f[b]) for b in five["boundaries"]]
        assert five["boundary_frames"] == [int(csv.loc[key, f"{n}_frame"]) for n in PHASES[1:]]
        assert five["boundaries"] == [int(csv.loc[key, f"{n}_step"]) for n in PHASES[1:]]
        for name in ("pick", "apex", "place"):
            assert pp[f"{name}_frame"] == int(f[pp[f"{name}_step"]]) == int(csv.loc[key, f"{name}_frame"])


def test_phases_never_writes_into_the_bundle(tiny_gt: Path) -> None:
    before = sorted(p.name for p in tiny_gt.iterdir())
    for out in (tiny_gt, tiny_gt / "phases"):
        code, text = run("phases", str(tiny_gt), "--out", str(out))
        assert code == 2 and text.startswith("error:") and "ground-truth bundle" in text and "Traceback" not in text
    assert sorted(p.name for p in tiny_gt.iterdir()) == before
