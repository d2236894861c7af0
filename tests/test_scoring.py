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
        assert list(csv.columns[4:4 + len(METRIC_KEYS)]) == list(METRIC_KEYS)
        assert (csv.coverage == f"{int(mask.sum())}/{int(mask.sum())}").all()
        assert (csv.protocol_id == gt.protocol_id).all() and (csv.model == "noisy").all()
        assert (csv.tool_version.astype(str) == s["tool_version"]).all()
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
    code, out = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--gt", str(tiny_gt), "--resamples", "2000", "--json",
                    "--allow-few-episodes")
    assert code == 0, out
    res = json.loads(out)
    assert res["seeds"] == [0, 1, 42] and res["n_episodes"] == len(gt.episodes)
    assert res["metrics"]["fde_cm"]["delta"] < 0 and res["metrics"]["fde_cm"]["excludes_zero"]
    assert res["metrics"]["fde_cm"]["ci_low"] <= res["metrics"]["fde_cm"]["delta"] <= res["metrics"]["fde_cm"]["ci_high"]
    code, out2 = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--gt", str(tiny_gt), "--resamples", "2000", "--json",
                     "--allow-few-episodes")
    assert out2 == out  # deterministic
    code, table = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--resamples", "1000")
    assert code == 2 and "only 6 validation episodes" in table and "--allow-few-episodes" in table  # tiny has 6
    code, table = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--resamples", "1000",
                      "--allow-few-episodes")
    assert code == 0 and "dFDE (cm)" in table and "95% CI" in table
    assert "WARNING: interval over 6 validation episodes, fewer than the minimum of 10" in table
    assert table.startswith("good [correct] minus bad [correct]")
    (tmp_path / "bad" / "s42.parquet").unlink()
    code, out = run("compare", str(tmp_path / "good"), str(tmp_path / "bad"), "--gt", str(tiny_gt), "--allow-few-episodes")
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


def test_seeds_are_scored_on_the_rows_they_all_cover(tiny_gt: Path, tmp_path: Path) -> None:
    """Seed 0 lacks the first 7 samples, seed 1 the last 5: both are scored on the rows in between."""
    gt = load_gt(tiny_gt)
    n = len(gt.sample_ids)
    keep = {0: np.arange(7, n), 1: np.arange(0, n - 5)}
    files = []
    for s, rows in keep.items():
        order = rows[::-1]  # rows in a file need not follow the bundle's order
        files.append(write_predictions(tmp_path / f"s{s}.parquet", gt.sample_ids[order], noisy(tiny_gt, s)[order],
                                       gt.protocol_id, "m", seed=s))
    code, out = run("score", *map(str, files), "--gt", str(tiny_gt), "--out", str(tmp_path / "e"), "--allow-partial")
    assert code == 0, out
    s = json.loads((tmp_path / "e/all/summary.json").read_text())
    shared = np.arange(7, n - 5)
    assert s["coverage"] == {"n_scored": len(shared), "n_total": n, "fraction": len(shared) / n}
    for ps, seed in zip(s["per_seed"], (0, 1)):
        pred = noisy(tiny_gt, seed).astype(np.float32)[shared]
        ref = summarize(per_sample_values(pred, gt.actions[shared]))
        assert ps["seed"] == seed and ps["metrics"]["n_samples"] == len(shared)
        for k in ("fde_cm", "pos_l2_cm", "rot_geo_deg", "s10_pct"):
            assert ps["metrics"][k] == pytest.approx(ref[k], rel=1e-9), (seed, k)
    per = pq.read_table(tmp_path / "e/per_sample.parquet").to_pandas()
    assert sorted(per[per.seed == 1].sample_id) == sorted(gt.sample_ids[shared].tolist())


def test_score_records_model_variant_and_options(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "tiny-mlp",
                          seed=0, variant="bbox", predictor_options={"width": 64, "lr": 0.001})
    code, out = run("score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "e"))
    assert code == 0, out
    assert out.startswith("model tiny-mlp  variant bbox  ")
    s = json.loads((tmp_path / "e/all/summary.json").read_text())
    assert s["variant"] == "bbox" and s["predictor_options"] == {"lr": 0.001, "width": 64}
    assert "sample standard deviation" in s["metrics_std_note"]
    assert pq.read_schema(tmp_path / "e/per_sample.parquet").metadata[b"spvtp.variant"] == b"bbox"
    old = write_predictions(tmp_path / "old.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "m", seed=0)
    code, out = run("score", str(old), "--gt", str(tiny_gt), "--out", str(tmp_path / "e2"))
    s = json.loads((tmp_path / "e2/all/summary.json").read_text())
    assert code == 0 and s["variant"] is None and s["predictor_options"] is None and "variant (not recorded)" in out
    jsonschema.Draft202012Validator(load_schema("summary.schema.json")).validate(s)
    files = [write_predictions(tmp_path / f"s{x}.parquet", gt.sample_ids, noisy(tiny_gt, x), gt.protocol_id, "m", seed=x)
             for x in (0, 1)]
    code, out = run("score", *map(str, files), "--gt", str(tiny_gt), "--out", str(tmp_path / "e3"))
    assert code == 0 and "±" in out and "sample std over seeds" in out


def test_score_dir_into_itself_does_not_read_its_outputs(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    d = tmp_path / "preds"
    write_predictions(d / "p.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "m", seed=0)
    code, out = run("score", str(d), "--gt", str(tiny_gt), "--out", str(d))
    assert code == 0 and (d / "per_sample.parquet").exists(), out
    first = (d / "all" / "summary.json").read_bytes()
    code, out = run("score", str(d), "--gt", str(tiny_gt), "--out", str(d))
    assert code == 0, out
    assert (d / "all" / "summary.json").read_bytes() == first


def test_compare_two_conditions_of_one_model_and_save_the_report(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    n = len(gt.sample_ids)
    keep = n - 4
    ids = np.concatenate([gt.sample_ids, gt.sample_ids[:keep]])
    acts = np.concatenate([noisy(tiny_gt, 0, 0.01), noisy(tiny_gt, 0, 0.2)[:keep]])
    p = write_predictions(tmp_path / "p.parquet", ids, acts, gt.protocol_id, "tiny-mlp", seed=0, variant="bbox",
                          condition=["correct"] * n + ["swap"] * keep)
    args = ["compare", str(p), str(p), "--gt", str(tiny_gt), "--condition", "swap", "--condition-b", "correct",
            "--resamples", "1000", "--allow-few-episodes"]
    code, out = run(*args)
    assert code == 2 and "missing_ids" in out  # swap covers a subset: refused unless --allow-partial
    code, out = run(*args, "--allow-partial", "--out", str(tmp_path / "rep" / "swap.json"))
    assert code == 0, out
    assert out.startswith("tiny-mlp (bbox) [swap] minus tiny-mlp (bbox) [correct]")
    assert f"coverage {keep}/{n}" in out and f"partial: compared on {keep} of {n} samples" in out
    res = json.loads((tmp_path / "rep" / "swap.json").read_text())
    assert res["condition_a"] == "swap" and res["condition_b"] == "correct" and res["partial"]
    assert res["coverage"] == {"n_scored": keep, "n_total": n, "fraction": keep / n}
    assert res["metrics"]["fde_cm"]["delta"] > 0 and res["few_episodes"] and res["min_episodes"] == 10
    code, out = run("compare", str(p), str(p), "--gt", str(tiny_gt), "--allow-few-episodes", "--resamples", "1000",
                    "--allow-partial")
    assert code == 2 and "same predictions" in out


@pytest.mark.parametrize("option, message", [
    (["--seed", "-1"], "--seed -1 is negative"),
    (["--resamples", "500"], "--resamples 500 is below the minimum of 1000"),
    (["--resamples", "999"], "pass --resamples 1000 or more"),
    (["--resamples", "99999999999999999999"], "--resamples 99999999999999999999 is above the maximum of 1,000,000"),
    (["--resamples", "1000001"], "pass --resamples between 1000 and 1000000"),
], ids=["negative-seed", "few-resamples", "resamples-edge", "resamples-huge", "resamples-above-max"])
def test_compare_option_errors(tiny_gt: Path, tmp_path: Path, option: list[str], message: str) -> None:
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m")
    code, out = run("compare", str(p), str(p), "--gt", str(tiny_gt), *option)
    assert code == 2 and message in out and "Traceback" not in out, out
    assert len(out.strip().splitlines()) == 1, out  # one line


def test_compare_accepts_the_minimum_resamples(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "a")
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids, noisy(tiny_gt, 1), gt.protocol_id, "b")
    code, out = run("compare", str(a), str(b), "--gt", str(tiny_gt), "--resamples", "1000", "--allow-few-episodes",
                    "--json")
    assert code == 0 and json.loads(out)["resamples"] == 1000, out


@pytest.mark.parametrize("command", ["score", "gt", "split", "synth", "stats"])
def test_out_under_a_file_is_one_clear_error(command: str, tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path,
                                             tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    target = str(blocker / "sub" / "out")
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m")
    args = {
        "score": ["score", str(p), "--gt", str(tiny_gt), "--out", target],
        "gt": ["gt", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", target],
        "split": ["split", str(tiny_root), "--out", target + ".json"],
        "synth": ["synth", target],
        "stats": ["stats", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", target, "--no-images"],
    }[command]
    code, out = run(*args)
    assert code == 2 and f"{blocker} is a file" in out and "fix:" in out and "Traceback" not in out, out
    assert blocker.read_text() == "not a folder"


def test_atomic_writers_turn_os_errors_into_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import os
    import tempfile

    from spvtp_bench.errors import OutputError
    from spvtp_bench.io import atomic_write_json

    def denied(*a: object, **k: object) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    with pytest.raises(OutputError, match="permission denied") as e:
        atomic_write_json(tmp_path / "x.json", {})
    assert e.value.fix and str(tmp_path / "x.json") in e.value.one_line()
    monkeypatch.undo()
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(OutputError, match="this is a folder"):
        atomic_write_json(tmp_path / "dir.json", {})
    if os.geteuid() != 0:  # root writes anywhere: only an unprivileged user can see a read-only folder refused
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o555)
        with pytest.raises(OutputError, match="permission denied"):
            atomic_write_json(ro / "x.json", {})


def test_tilde_is_expanded_in_path_options(tiny_gt: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(tmp_path)
    gt = load_gt(tiny_gt)
    write_predictions(home / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m")
    code, out = run("score", "~/p.parquet", "--gt", str(tiny_gt), "--out", "~/eval")
    assert code == 0, out
    assert (home / "eval" / "all" / "summary.json").exists() and not (tmp_path / "~").exists()
    from spvtp_bench.scoring import score

    score(["~/p.parquet"], gt_dir=tiny_gt, out="~/eval2")  # the library expands it too
    assert (home / "eval2" / "per_sample.parquet").exists() and not (tmp_path / "~").exists()


def test_broken_pipe_ends_quietly(tiny_gt: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m", seed=0)
    code = (
        "import sys, os; r, w = os.pipe(); os.close(r); os.dup2(w, 1); sys.argv = ['spvtp-bench', 'score', "
        f"{str(p)!r}, '--gt', {str(tiny_gt)!r}, '--out', {str(tmp_path / 'e')!r}]; "
        "from spvtp_bench.cli import main; main()"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.returncode == 141
    assert (tmp_path / "e" / "per_sample.parquet").exists()


def test_plain_pyarrow_example_of_the_contract_doc_runs(tiny_gt: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The plain-pyarrow block of protocols/predictions.md, run as written, gives a valid seeded file."""
    import re

    doc = (Path(__file__).resolve().parents[1] / "protocols" / "predictions.md").read_text()
    block = re.search(r"Without spvtp-bench \(plain pyarrow.*?```python\n(.*?)```", doc, re.S)
    assert block is not None
    gt = load_gt(tiny_gt)
    monkeypatch.chdir(tmp_path)
    env = {"ids": gt.sample_ids.tolist(), "actions": noisy(tiny_gt, 0), "protocol_id": gt.protocol_id}
    exec(block.group(1), env)  # noqa: S102 - the documentation's own example
    code, out = run("score", "predictions.parquet", "--gt", str(tiny_gt), "--out", "eval")
    assert code == 0, out
    s = json.loads((tmp_path / "eval/all/summary.json").read_text())
    assert s["seeds"] == [42] and s["model"] == "my-model"
    assert pq.read_schema(tmp_path / "predictions.parquet").field("actions").type.list_size == 160


def test_a_group_over_too_few_episodes_is_never_called_significant(tiny_gt: Path, tmp_path: Path) -> None:
    """One episode: every resample is that episode, the interval collapses onto the point and would exclude zero."""
    from spvtp_bench.scoring import compare

    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a" / "s0.parquet", gt.sample_ids, noisy(tiny_gt, 0, 0.01), gt.protocol_id, "good",
                          seed=0)
    b = write_predictions(tmp_path / "b" / "s0.parquet", gt.sample_ids, noisy(tiny_gt, 0, 0.3), gt.protocol_id, "bad",
                          seed=0)
    episodes = np.asarray(gt.episode_keys)

    def groups(g: object) -> dict[str, np.ndarray]:
        return {"one-episode": episodes == episodes[0], "all": np.ones(len(episodes), bool)}

    res = compare(a, b, gt_dir=tiny_gt, resamples=1000, allow_few_episodes=True, groups=groups)
    one = res["groups"]["one-episode"]
    fde = one["metrics"]["fde_cm"]
    assert one["n_episodes"] == 1 and one["few_episodes"]
    assert fde["ci_low"] == fde["ci_high"] == fde["delta"] < 0  # collapsed ...
    assert not fde["excludes_zero"]  # ... and therefore not significant
    assert res["metrics"]["fde_cm"]["excludes_zero"]  # the overall interval the user asked for keeps its verdict


def test_the_largest_bootstrap_is_accepted_by_the_range_check() -> None:
    from spvtp_bench.scoring import MAX_RESAMPLES, MIN_RESAMPLES, check_bootstrap_options

    check_bootstrap_options(MIN_RESAMPLES, 0)
    check_bootstrap_options(MAX_RESAMPLES, 99999999999999999999)  # numpy seeds any integer >= 0


# ----------------------------------------------------------------------------------------------------------
# no command writes into a ground-truth bundle or a data root


def _tree(d: Path) -> dict[str, bytes]:
    return {str(f.relative_to(d)): f.read_bytes() for f in sorted(d.rglob("*")) if f.is_file()}


@pytest.mark.parametrize("where", ["bundle", "inside-bundle", "data-root"])
def test_score_and_compare_never_write_into_a_bundle_or_a_data_root(tiny_gt: Path, tmp_path: Path, where: str) -> None:
    import shutil

    from spvtp_bench.analysis.report import compare_with_phases, score_with_phases
    from spvtp_bench.errors import OutputError
    from spvtp_bench.scoring import compare, score

    gt_copy = tmp_path / "gt_copy"
    shutil.copytree(tiny_gt, gt_copy)
    root = tmp_path / "root"
    root.mkdir()
    (root / "annotations_merged.json").write_text("{}")
    protected = {"bundle": gt_copy, "inside-bundle": gt_copy, "data-root": root}[where]
    out = {"bundle": gt_copy, "inside-bundle": gt_copy / "eval", "data-root": root / "eval"}[where]
    before = _tree(protected)
    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "a", seed=0)
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids, noisy(tiny_gt, 1), gt.protocol_id, "b", seed=0)
    code, text = run("score", str(a), "--gt", str(tiny_gt), "--out", str(out))
    kind = "an EgoSPT data root" if where == "data-root" else "a ground-truth bundle"
    assert code == 2 and f"refusing to write the score outputs into {kind}" in text and "Traceback" not in text, text
    code, text = run("compare", str(a), str(b), "--gt", str(tiny_gt), "--resamples", "1000", "--allow-few-episodes",
                     "--out", str(out / "report.json"))
    assert code == 2 and f"refusing to write the comparison report into {kind}" in text, text
    code, text = run("compare", str(a), str(b), "--gt", str(tiny_gt), "--resamples", "1000", "--allow-few-episodes",
                     "--no-phases", "--out", str(out / "report.json"))
    assert code == 2 and "refusing to write the comparison report" in text, text
    for call in (lambda: score([a], gt_dir=tiny_gt, out=out), lambda: score_with_phases([a], gt_dir=tiny_gt, out=out),
                 lambda: compare(a, b, gt_dir=tiny_gt, resamples=1000, allow_few_episodes=True, out=out / "r.json"),
                 lambda: compare_with_phases(a, b, gt_dir=tiny_gt, resamples=1000, allow_few_episodes=True,
                                             out=out / "r.json")):
        with pytest.raises(OutputError, match="refusing to write"):
            call()
    assert _tree(protected) == before
    if where != "data-root":
        load_gt(gt_copy)  # still a whole bundle


# ----------------------------------------------------------------------------------------------------------
# intervals that say nothing are never significant


def test_a_zero_width_interval_is_never_significant(tiny_gt: Path, tmp_path: Path) -> None:
    """One shared episode under one seed: every resample is the same draw, so the interval is [d, d]."""
    gt = load_gt(tiny_gt)
    keys = np.asarray(gt.episode_keys).astype(str)
    one = keys == keys[0]
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids[one], noisy(tiny_gt, 0, 0.01)[one], gt.protocol_id,
                          "good", seed=0)
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids[one], noisy(tiny_gt, 0, 0.3)[one], gt.protocol_id,
                          "bad", seed=0)
    args = ["compare", str(a), str(b), "--gt", str(tiny_gt), "--resamples", "1000", "--allow-few-episodes",
            "--allow-partial"]
    code, out = run(*args, "--json")
    assert code == 0, out
    res = json.loads(out)
    fde = res["metrics"]["fde_cm"]
    assert res["n_episodes"] == 1 and fde["ci_low"] == fde["ci_high"] == fde["delta"] < 0
    assert fde["zero_width"] and not fde["excludes_zero"]
    assert not any(m["excludes_zero"] for m in res["metrics"].values())
    assert any("zero-width interval for" in w and "fde_cm" in w for w in res["warnings"])
    code, table = run(*args, "--no-phases")
    assert code == 0 and "WARNING: zero-width interval" in table and "never marked as excluding zero" in table
    fde_row = next(line for line in table.splitlines() if line.startswith("dFDE"))
    assert not fde_row.rstrip().endswith("*"), fde_row


def test_compare_never_prints_a_negative_zero(tiny_gt: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A bootstrap that returns -0.0 (a difference of exact zeros taken the other way round) prints +0.0000."""
    import spvtp_bench.scoring as scoring
    from spvtp_bench.stats.bootstrap import BootstrapResult

    real = scoring.paired_bootstrap

    def negative_zeros(*args: object, **kw: object) -> BootstrapResult:
        r = real(*args, **kw)  # type: ignore[arg-type]
        neg = np.full_like(r.point, -0.0)
        return BootstrapResult(neg, neg.copy(), neg.copy(), r.samples)

    monkeypatch.setattr(scoring, "paired_bootstrap", negative_zeros)
    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "a", seed=0)
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids, noisy(tiny_gt, 1), gt.protocol_id, "b", seed=0)
    code, out = run("compare", str(a), str(b), "--gt", str(tiny_gt), "--resamples", "1000", "--allow-few-episodes")
    assert code == 0, out
    assert "-0.0" not in out and "+0.0000" in out and "[+0.00, +0.00]" in out  # the table and the groups
    res = scoring.compare(a, b, gt_dir=tiny_gt, resamples=1000, allow_few_episodes=True)
    assert all(np.copysign(1.0, v) > 0 for m in res["metrics"].values() for v in (m["delta"], m["ci_low"], m["ci_high"]))


def test_score_and_compare_say_when_files_were_made_under_two_rendering_rules(tiny_gt: Path, tmp_path: Path) -> None:
    """Predictions of a visual variant record the prompt rendering version; files of one score or comparison that
    differ in it (or in SPOT's evaluation-noise seed) are named, since their values are not comparable."""
    gt = load_gt(tiny_gt)
    for name, rendering in (("new", 3), ("old", 2)):
        (tmp_path / name).mkdir()
        for s in (0, 1):
            notes = {"variant": "vision_bbox", "rendering": rendering if not (name == "old" and s == 1) else 3}
            write_predictions(tmp_path / name / f"s{s}.parquet", gt.sample_ids, noisy(tiny_gt, s), gt.protocol_id,
                              name, seed=s, notes=json.dumps(notes))
    code, out = run("score", str(tmp_path / "old"), "--gt", str(tiny_gt), "--out", str(tmp_path / "eval-old"))
    assert code == 0, out
    assert "differ in their prompt rendering version" in out and "'2' in s0.parquet" in out and "'3' in s1.parquet" in out
    code, out = run("score", str(tmp_path / "new"), "--gt", str(tiny_gt), "--out", str(tmp_path / "eval-new"))
    assert code == 0 and "differ in their" not in out
    code, out = run("compare", str(tmp_path / "new"), str(tmp_path / "old"), "--gt", str(tiny_gt), "--resamples", "1000",
                    "--allow-few-episodes", "--json")
    assert code == 0, out
    assert any("prompt rendering version" in w for w in json.loads(out)["warnings"])
    code, table = run("compare", str(tmp_path / "new"), str(tmp_path / "new"), "--gt", str(tiny_gt), "--resamples", "1000",
                      "--allow-few-episodes")
    assert "rendering" not in table


def test_a_visual_file_without_a_rendering_version_is_told_apart_from_one_with(tiny_gt: Path, tmp_path: Path) -> None:
    from spvtp_bench.scoring import rule_notes

    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "m",
                          notes=json.dumps({"variant": "bbox"}))
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "m",
                          notes=json.dumps({"variant": "vision_bbox_and_bbox", "rendering": 3}))
    c = write_predictions(tmp_path / "c.parquet", gt.sample_ids, noisy(tiny_gt, 0), gt.protocol_id, "m",
                          notes=json.dumps({"variant": "vision_bbox_and_bbox"}))
    assert rule_notes([a, b]) == []  # bbox draws nothing: no rendering to compare
    (line,) = rule_notes([a, b, c])
    assert "'3' in b.parquet" in line and "'unrecorded (before 3)' in c.parquet" in line


def test_common_seeds_compares_at_the_seeds_both_have_and_says_so(tiny_gt: Path, tmp_path: Path) -> None:
    """A over seeds 0-2 and B at 0, 1, 42: refused as unpaired (naming --common-seeds), or with --common-seeds the
    bootstrap of seeds 0 and 1 alone, equal to the comparison of just those files."""
    gt = load_gt(tiny_gt)
    for name, seeds, scale in (("a", (0, 1, 2), 0.01), ("b", (0, 1, 42), 0.05), ("a01", (0, 1), 0.01),
                               ("b01", (0, 1), 0.05)):
        (tmp_path / name).mkdir()
        for s in seeds:
            write_predictions(tmp_path / name / f"s{s}.parquet", gt.sample_ids, noisy(tiny_gt, s, scale),
                              gt.protocol_id, name[0], seed=s)
    base = ["--gt", str(tiny_gt), "--resamples", "1000", "--allow-few-episodes", "--json", "--no-phases"]
    code, out = run("compare", str(tmp_path / "a"), str(tmp_path / "b"), *base)
    assert code == 2 and "seeds are unpaired: A has 0, 1, 2, B has 0, 1, 42" in out and "--common-seeds" in out
    code, out = run("compare", str(tmp_path / "a"), str(tmp_path / "b"), *base, "--common-seeds")
    assert code == 0, out
    res = json.loads(out)
    assert res["seeds"] == [0, 1]
    assert "compared at the seeds both have, 0, 1 (A also has 2, B also has 42)" in res["warnings"]
    code, out2 = run("compare", str(tmp_path / "a01"), str(tmp_path / "b01"), *base)
    ref = json.loads(out2)
    for k in ("fde_cm", "pos_l2_cm", "s10_pct"):
        assert res["metrics"][k] == ref["metrics"][k]
    (tmp_path / "c").mkdir()
    write_predictions(tmp_path / "c" / "s7.parquet", gt.sample_ids, noisy(tiny_gt, 7), gt.protocol_id, "c", seed=7)
    code, out = run("compare", str(tmp_path / "a"), str(tmp_path / "c"), *base, "--common-seeds")
    assert code == 2 and "share none" in out


def test_compare_names_where_two_models_of_one_name_come_from(tiny_gt: Path, tmp_path: Path) -> None:
    """The same model name on both sides (SPOT with two encoders writes ``spot-<variant>`` for each): the header
    says which folder each side is, not "spot-x minus spot-x"."""
    from spvtp_bench.scoring import distinguishing_parts

    gt = load_gt(tiny_gt)
    for enc, scale in (("frozen", 0.01), ("tuned", 0.05)):
        (tmp_path / enc / "preds").mkdir(parents=True)
        write_predictions(tmp_path / enc / "preds" / "seed42.parquet", gt.sample_ids, noisy(tiny_gt, 42, scale),
                          gt.protocol_id, "spot-x", seed=42)
    code, out = run("compare", str(tmp_path / "tuned" / "preds" / "seed42.parquet"),
                    str(tmp_path / "frozen" / "preds" / "seed42.parquet"), "--gt", str(tiny_gt), "--resamples", "1000",
                    "--allow-few-episodes", "--no-phases")
    assert code == 0, out
    assert out.splitlines()[0].startswith("spot-x [correct] from tuned/… minus spot-x [correct] from frozen/…")
    assert distinguishing_parts(Path("a/b/c.parquet"), Path("a/d/c.parquet")) == ("b/…", "d/…")
    assert distinguishing_parts(Path("r/m1.parquet"), Path("r/m2.parquet")) == ("m1.parquet", "m2.parquet")
    assert distinguishing_parts(Path("r/x"), Path("r/x/y")) == ("r/x", "y")
    write_predictions(tmp_path / "other.parquet", gt.sample_ids, noisy(tiny_gt, 42, 0.05), gt.protocol_id, "spot-y",
                      seed=42)
    code, out = run("compare", str(tmp_path / "other.parquet"), str(tmp_path / "frozen" / "preds" / "seed42.parquet"),
                    "--gt", str(tiny_gt), "--resamples", "1000", "--allow-few-episodes", "--no-phases")
    assert code == 0 and out.splitlines()[0].startswith("spot-y [correct] minus spot-x [correct]  ")  # no tags
