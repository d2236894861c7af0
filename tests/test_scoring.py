"""score and compare end to end through the CLI on the synthetic protocol."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.layout import load_schema
from spvtp_bench.metrics.core import METRIC_KEYS, per_sample_values, summarize
from spvtp_bench.submission import load_gt, write_predictions


def noisy(gt_dir: Path, seed: int, scale: float = 0.03) -> np.ndarray:
    gt = load_gt(gt_dir)
    rng = np.random.default_rng(seed)
    a = gt.actions.astype(np.float64).copy()
    a[..., :3] += rng.normal(0, scale, a[..., :3].shape)
    a[..., 9] = np.clip(a[..., 9] + rng.normal(0, 0.01, a[..., 9].shape), 0, 0.2)
    return a


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def test_file_written_from_the_contract_alone(tiny_gt: Path, tmp_path: Path) -> None:
    """Plain pyarrow, a variable-size list column, no helper: what a reader of predictions.md writes."""
    protocol = json.loads((tiny_gt / "protocol.json").read_text())
    samples = pq.read_table(tiny_gt / "samples.parquet")
    ids = samples.column("sample_id").to_pylist()
    actions = [list(map(float, row)) for row in samples.column("actions").to_pylist()]
    table = pa.table({"sample_id": pa.array(ids), "actions": pa.array(actions, pa.list_(pa.float32()))},
                     metadata={"spvtp.protocol_id": protocol["protocol_id"], "spvtp.model": "hand-rolled"})
    pq.write_table(table, tmp_path / "predictions.parquet")
    code, out = run("score", str(tmp_path / "predictions.parquet"), "--out", str(tmp_path / "eval"))  # --gt from the store
    assert code == 0, out
    s = json.loads((tmp_path / "eval" / "all" / "summary.json").read_text())
    assert s["metrics"]["fde_cm"] == 0.0 and s["metrics"]["s2_pct"] == 100.0
    assert s["model"] == "hand-rolled" and s["coverage"]["fraction"] == 1.0


def test_outputs_schema_and_per_scene(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    pred = noisy(tiny_gt, 0)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, pred, gt.protocol_id, "noisy", seed=0)
    code, out = run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "eval"))
    assert code == 0, out
    assert "correct/all" in out and "FDE cm" in out
    validator = jsonschema.Draft202012Validator(load_schema("summary.schema.json"))
    pred32 = pred.astype(np.float32)
    for scope in ["all", *gt.protocol["scenes"]]:
        s = json.loads((tmp_path / "eval" / scope / "summary.json").read_text())
        validator.validate(s)
        assert set(s["metrics"]) == set(METRIC_KEYS)
        mask = np.ones(len(gt.sample_ids), bool) if scope == "all" else gt.scenes == scope
        ref = summarize(per_sample_values(pred32[mask], gt.actions[mask]))
        for k in METRIC_KEYS:
            assert s["metrics"][k] == pytest.approx(ref[k], rel=1e-9), (scope, k)
        csv = pd.read_csv(tmp_path / "eval" / scope / "metrics.csv")
        assert list(csv.columns[4:]) == list(METRIC_KEYS)
        assert (csv.coverage == f"{int(mask.sum())}/{int(mask.sum())}").all()
    per = pq.read_table(tmp_path / "eval" / "per_sample.parquet").to_pandas()
    assert len(per) == len(gt.sample_ids)
    np.testing.assert_allclose(per.fde_cm.mean(), json.loads((tmp_path / "eval/all/summary.json").read_text())["metrics"]["fde_cm"])
    np.testing.assert_allclose(np.stack(per.pos_err_cm_steps.to_numpy())[:, -1], per.fde_cm)


def test_seeds_mean_and_sample_std(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    files = []
    for s in (42, 0, 1):
        files.append(write_predictions(tmp_path / f"seed{s}.parquet", gt.sample_ids, noisy(tiny_gt, s), gt.protocol_id, "m", seed=s))
    code, out = run("score", *map(str, files), "--gt", str(tiny_gt), "--out", str(tmp_path / "eval"))
    assert code == 0, out
    s = json.loads((tmp_path / "eval/all/summary.json").read_text())
    assert s["seeds"] == [0, 1, 42]
    per = [summarize(per_sample_values(noisy(tiny_gt, x).astype(np.float32), gt.actions))["fde_cm"] for x in (0, 1, 42)]
    assert [p["metrics"]["fde_cm"] for p in s["per_seed"]] == pytest.approx(per)
    assert s["metrics"]["fde_cm"] == pytest.approx(np.mean(per))
    assert s["metrics_std"]["fde_cm"] == pytest.approx(np.std(per, ddof=1))
    # one file with a seed column scores the same
    ids = np.concatenate([gt.sample_ids] * 3)
    acts = np.concatenate([noisy(tiny_gt, x) for x in (42, 0, 1)])
    seeds = np.repeat([42, 0, 1], len(gt.sample_ids))
    one = write_predictions(tmp_path / "all_seeds.parquet", ids, acts, gt.protocol_id, "m", seed=seeds)
    code, _ = run("score", str(one), "--gt", str(tiny_gt), "--out", str(tmp_path / "eval2"))
    assert code == 0
    s2 = json.loads((tmp_path / "eval2/all/summary.json").read_text())
    assert s2["metrics"] == s["metrics"] and s2["metrics_std"] == s["metrics_std"]


def test_conditions_partial_and_bit_identical_reruns(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    n = len(gt.sample_ids)
    keep = n - 5
    ids = np.concatenate([gt.sample_ids, gt.sample_ids[:keep]])
    acts = np.concatenate([noisy(tiny_gt, 0), noisy(tiny_gt, 1, 0.1)[:keep]])
    cond = ["correct"] * n + ["swap"] * keep
    p = write_predictions(tmp_path / "c.parquet", ids, acts, gt.protocol_id, "m", condition=cond)
    code, out = run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "e"))
    assert code == 2 and "missing_ids" in out
    code, out = run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "e"), "--allow-partial")
    assert code == 0, out
    s = json.loads((tmp_path / "e/all/summary.json").read_text())
    assert s["conditions"] == ["correct", "swap"] and s["condition"] == "correct"
    assert s["per_condition"]["swap"]["coverage"] == {"n_scored": keep, "n_total": n, "fraction": keep / n}
    assert s["per_condition"]["swap"]["metrics"]["fde_cm"] > s["metrics"]["fde_cm"]
    csv = pd.read_csv(tmp_path / "e/all/metrics.csv")
    assert set(csv[csv.condition == "swap"].coverage) == {f"{keep}/{n}"}
    meta = pq.read_schema(tmp_path / "e/per_sample.parquet").metadata
    assert json.loads(meta[b"spvtp.coverage"])["swap"]["n_scored"] == keep
    run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "e2"), "--allow-partial")
    for f in sorted((tmp_path / "e").rglob("*.*")):
        assert f.read_bytes() == (tmp_path / "e2" / f.relative_to(tmp_path / "e")).read_bytes(), f


def test_compare_cli(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    for name, scale in (("good", 0.01), ("bad", 0.08)):
        (tmp_path / name).mkdir()
        for s in (0, 1, 42):
            write_predictions(tmp_path / name / f"s{s}.parquet", gt.sample_ids, noisy(tiny_gt, s, scale), gt.protocol_id, name, seed=s)
    code, out = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--gt", str(tiny_gt), "--resamples", "2000", "--json")
    assert code == 0, out
    res = json.loads(out)
    assert res["seeds"] == [0, 1, 42] and res["n_episodes"] == len(gt.episodes)
    assert res["metrics"]["fde_cm"]["delta"] < 0 and res["metrics"]["fde_cm"]["excludes_zero"]
    assert res["metrics"]["fde_cm"]["ci_low"] <= res["metrics"]["fde_cm"]["delta"] <= res["metrics"]["fde_cm"]["ci_high"]
    code, out2 = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--gt", str(tiny_gt), "--resamples", "2000", "--json")
    assert out2 == out  # deterministic
    code, table = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--resamples", "1000")
    assert code == 0 and "dFDE (cm)" in table and "95% CI" in table
    (tmp_path / "bad" / "s42.parquet").unlink()
    code, out = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--gt", str(tiny_gt))
    assert code == 2 and "unpaired" in out and "Traceback" not in out


def test_missing_gt_and_files_are_clear_errors(tiny_gt: Path, tmp_path: Path) -> None:
    code, out = run("score", str(tmp_path / "nope.parquet"))
    assert code == 2 and "file not found" in out
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, "f" * 64, "m")
    code, out = run("score", str(p))
    assert code == 2 and "no ground-truth bundle is registered" in out and "--gt" in out


def test_damaged_bundle_and_foreign_manifest(tiny_gt: Path, tiny_root: Path, tmp_path: Path) -> None:
    import shutil

    bad = tmp_path / "gt"
    shutil.copytree(tiny_gt, bad)
    (bad / "samples.parquet").write_bytes(b"garbage")
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m")
    code, out = run("score", str(p), "--gt", str(bad))
    assert code == 2 and "cannot be read" in out and "Traceback" not in out
    from spvtp_bench.data.layout import EpisodeKey
    from spvtp_bench.protocol import build_manifest, write_manifest

    foreign = build_manifest([EpisodeKey("x", f"t{i}", "e") for i in range(4)])
    write_manifest(foreign, tmp_path / "m.json")
    for cmd in (["stats", str(tiny_root), "--manifest", str(tmp_path / "m.json"), "--out", str(tmp_path / "s")],
                ["gt", str(tiny_root), "--manifest", str(tmp_path / "m.json"), "--out", str(tmp_path / "g")],
                ["predict", "--predictor", "zero-motion", "--data-root", str(tiny_root), "--manifest", str(tmp_path / "m.json"),
                 "--out", str(tmp_path / "p2.parquet"), "--quiet"]):
        code, out = run(*cmd)
        assert code == 2 and "Traceback" not in out, (cmd[0], out)
