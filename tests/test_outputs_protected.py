"""No command writes over its own inputs, into a ground-truth bundle or a data root, or over a file that is not
one of its own earlier outputs: split, compare, claims, tables, report, stats, gt and predict (--overwrite or not);
and every validation issue is one line with the fix for what it is about."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.paths import REFERENCE_ROOT
from spvtp_bench.submission import load_gt, validate_predictions, write_predictions
from spvtp_bench.submission.validate import Issue


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, [str(a) for a in args])
    return r.exit_code, r.output


def refused(code: int, out: str, *words: str) -> None:
    assert code == 2, out
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in out, out
    for w in words:
        assert w in out, (w, out)


def listing(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def noisy(gt_dir: Path, seed: int, scale: float) -> np.ndarray:
    gt = load_gt(gt_dir)
    a = gt.actions.astype(np.float64).copy()
    a[..., :3] += np.random.default_rng(seed).normal(0, scale, a[..., :3].shape)
    return a


@pytest.fixture()
def two_models(tiny_gt: Path, tmp_path: Path) -> tuple[Path, Path]:
    gt = load_gt(tiny_gt)
    out = []
    for name, scale in (("good", 0.01), ("bad", 0.08)):
        p = tmp_path / name / "s0.parquet"
        p.parent.mkdir()
        write_predictions(p, gt.sample_ids, noisy(tiny_gt, 0, scale), gt.protocol_id, name, seed=0)
        out.append(p)
    return out[0], out[1]


# ---------------------------------------------------------------------------------------------------- F1 split


def test_split_never_overwrites_a_data_root_a_bundle_or_a_file_that_is_no_manifest(
        tiny_root: Path, tiny_gt: Path, tiny_manifest_path: Path, two_models: tuple[Path, Path],
        tmp_path: Path) -> None:
    ann = tiny_root / "annotations_merged.json"
    before = ann.read_bytes()
    refused(*run("split", tiny_root, "--out", ann), "EgoSPT data root")
    refused(*run("split", tiny_root, "--out", tiny_root / "new.json"), "EgoSPT data root")
    assert ann.read_bytes() == before and not (tiny_root / "new.json").exists()
    proto = tiny_gt / "protocol.json"
    pbefore = proto.read_bytes()
    refused(*run("split", tiny_root, "--out", proto), "ground-truth bundle")
    assert proto.read_bytes() == pbefore
    preds = two_models[0]
    pred_bytes = preds.read_bytes()
    refused(*run("split", tiny_root, "--out", preds), "not a split manifest", "parquet", "choose another --out")
    assert preds.read_bytes() == pred_bytes
    other = tmp_path / "other.json"
    other.write_text('{"a": 1}\n')
    refused(*run("split", tiny_root, "--out", other), "not a split manifest")
    assert other.read_text() == '{"a": 1}\n'
    # an earlier manifest (even an edited one) is replaced, a new path is written
    m = tmp_path / "m.json"
    shutil.copy(tiny_manifest_path, m)
    doc = json.loads(m.read_text())
    doc["params"]["seed"] = 7  # edited: its hash no longer matches
    m.write_text(json.dumps(doc))
    code, out = run("split", tiny_root, "--out", m)
    assert code == 0, out
    assert json.loads(m.read_text()) == json.loads(tiny_manifest_path.read_text())
    code, out = run("split", tiny_root, "--out", tmp_path / "fresh" / "m.json")
    assert code == 0, out


# -------------------------------------------------------------------------------------------------- F2 compare


def test_compare_never_writes_over_its_inputs_or_a_file_that_is_no_report(
        tiny_gt: Path, two_models: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two_models
    base = ["compare", a, b, "--gt", tiny_gt, "--resamples", "1000", "--allow-few-episodes", "--no-phases"]
    a_bytes, b_bytes = a.read_bytes(), b.read_bytes()
    refused(*run(*base, "--out", a), "over its input")
    refused(*run(*base, "--out", b), "over its input")
    by_folder = ["compare", a.parent, b.parent, *base[3:]]
    refused(*run(*by_folder, "--out", a.parent / "report.json"), "input folder")
    refused(*run(*base, "--out", tiny_gt / "report.json"), "ground-truth bundle")
    assert a.read_bytes() == a_bytes and b.read_bytes() == b_bytes and not (a.parent / "report.json").exists()
    other = tmp_path / "c.parquet"
    shutil.copy(a, other)
    refused(*run(*base, "--out", other), "not a compare report", "parquet")
    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": true}\n')
    refused(*run(*base, "--out", notes), "not a compare report")
    assert notes.read_text() == '{"mine": true}\n' and other.read_bytes() == a_bytes
    rep = tmp_path / "rep.json"
    for _ in range(2):  # a new report, then an earlier report replaced
        code, out = run(*base, "--out", rep)
        assert code == 0, out
    assert json.loads(rep.read_text())["difference"] == "A - B"


def test_compare_with_phases_refuses_its_input_too(tiny_gt: Path, two_models: tuple[Path, Path]) -> None:
    a, b = two_models
    before = a.read_bytes()
    refused(*run("compare", a, b, "--gt", tiny_gt, "--resamples", "1000", "--allow-few-episodes", "--out", a),
            "over its input")
    assert a.read_bytes() == before


# ---------------------------------------------------------------------------------------- F3 claims, tables, report


def _score_folder(tmp_path: Path) -> Path:
    """A folder that looks like a score output (the checks run before anything is read)."""
    d = tmp_path / "eval" / "zm"
    (d / "all").mkdir(parents=True)
    (d / "all" / "summary.json").write_text('{"schema": "x"}\n')
    return d


def test_claims_never_writes_into_its_results_or_over_a_json_that_is_no_claims_output(
        tmp_path: Path, tiny_manifest_path: Path, tiny_gt: Path) -> None:
    d = _score_folder(tmp_path)
    summary = d / "all" / "summary.json"
    refused(*run("claims", "--results", f"zm={d}", "--out", summary), "input folder")
    refused(*run("claims", "--results", d, "--out", d / "claims.txt"), "input folder")
    assert summary.read_text() == '{"schema": "x"}\n' and not (d / "claims.txt").exists()
    m = tmp_path / "split_manifest.json"
    shutil.copy(tiny_manifest_path, m)
    before = m.read_bytes()
    refused(*run("claims", "--paper", "--out", m), "JSON file that is not a claims output")
    refused(*run("claims", "--paper", "--out", tiny_gt / "claims.txt"), "ground-truth bundle")
    refused(*run("claims", "--paper", "--out", REFERENCE_ROOT / "paper" / "baseline-results.tex"), "input folder")
    assert m.read_bytes() == before
    pq.write_table(pa.table({"a": [1]}), tmp_path / "x.parquet")
    refused(*run("claims", "--paper", "--out", tmp_path / "x.parquet"), "parquet")
    out = tmp_path / "claims.json"
    for _ in range(2):  # a new file, then an earlier claims output replaced
        code, text = run("claims", "--paper", "--format", "json", "--out", out)
        assert code == 0, text
    code, text = run("claims", "--paper", "--out", tmp_path / "claims.txt")
    assert code == 0, text


def test_tables_and_report_never_write_into_their_inputs(tmp_path: Path, tiny_gt: Path) -> None:
    d = _score_folder(tmp_path)
    refused(*run("tables", "--row", f"zm={d}", "--out", d), "input folder")
    refused(*run("tables", "--row", f"zm={d}", "--out", d / "tables"), "input folder")
    paper = REFERENCE_ROOT / "paper"
    before = listing(paper)
    tex = (paper / "baseline-results.tex").read_bytes()
    refused(*run("tables", "--out", paper), "input folder")
    assert listing(paper) == before and (paper / "baseline-results.tex").read_bytes() == tex
    refused(*run("tables", "--out", tiny_gt / "t"), "ground-truth bundle")
    refused(*run("report", "--results", f"zm={d}", "--out", d), "input folder")
    refused(*run("report", "--results", d, "--out", d / "report"), "input folder")
    assert listing(d) == {"all", "all/summary.json"}
    elsewhere = tmp_path / "rep"
    elsewhere.mkdir()
    (elsewhere / "claims.json").write_text('{"mine": 1}\n')
    refused(*run("report", "--results", d, "--out", elsewhere), "not the claims file of an earlier report")
    assert (elsewhere / "claims.json").read_text() == '{"mine": 1}\n'


# ------------------------------------------------------------------------------------------------ F4 stats, gt


def test_stats_never_writes_into_a_bundle_or_a_data_root(tiny_root: Path, tiny_gt: Path,
                                                         tiny_manifest_path: Path) -> None:
    data_before, gt_before = listing(tiny_root), listing(tiny_gt)
    scene = next(p for p in sorted(tiny_root.iterdir()) if p.is_dir())
    for out in (tiny_root, scene, tiny_root / "stats", tiny_gt, tiny_gt / "stats"):
        refused(*run("stats", tiny_root, "--manifest", tiny_manifest_path, "--out", out, "--no-images"),
                "refusing to write the statistics")
    assert listing(tiny_root) == data_before and listing(tiny_gt) == gt_before


def test_gt_never_writes_into_a_data_root_a_foreign_folder_or_over_another_protocol(
        tiny_root: Path, tiny_gt: Path, tiny_manifest_path: Path, two_models: tuple[Path, Path],
        tmp_path: Path) -> None:
    base = ["gt", tiny_root, "--manifest", tiny_manifest_path, "--no-register"]
    data_before = listing(tiny_root)
    refused(*run(*base, "--out", tiny_root), "EgoSPT data root")
    refused(*run(*base, "--out", tiny_root / "gt"), "EgoSPT data root")
    assert listing(tiny_root) == data_before
    refused(*run(*base, "--out", tiny_gt / "inner"), "inside another bundle")
    preds = two_models[0].parent
    refused(*run(*base, "--out", preds), "non-empty folder that is not a bundle")
    assert listing(preds) == {"s0.parquet"}
    # a bundle of another protocol: kept unless --overwrite
    other = tmp_path / "other"
    shutil.copytree(tiny_gt, other)
    doc = json.loads((other / "protocol.json").read_text())
    real = doc["protocol_id"]
    doc["protocol_id"] = "f" * 64
    (other / "protocol.json").write_text(json.dumps(doc))
    refused(*run(*base, "--out", other), "bundle of another protocol", "--overwrite")
    assert json.loads((other / "protocol.json").read_text())["protocol_id"] == "f" * 64
    code, out = run(*base, "--out", other, "--overwrite")
    assert code == 0, out
    assert json.loads((other / "protocol.json").read_text())["protocol_id"] == real
    code, out = run(*base, "--out", other)  # a rebuild of the same protocol needs no flag
    assert code == 0, out


# ----------------------------------------------------------------------------------------------- L1 predict


def test_predict_never_replaces_its_own_manifest_even_with_overwrite(tiny_root: Path, tiny_manifest_path: Path,
                                                                     tmp_path: Path) -> None:
    m = tmp_path / "m.json"
    shutil.copy(tiny_manifest_path, m)
    before = m.read_bytes()
    args = ["predict", "--predictor", "zero-motion", "--data-root", tiny_root, "--manifest", m, "--quiet"]
    refused(*run(*args, "--out", m, "--overwrite"), "input of the run", "--overwrite never")
    refused(*run(*args, "--out", m), "input of the run")
    assert m.read_bytes() == before
    (tmp_path / "iv").mkdir()
    link = tmp_path / "iv" / "correct.parquet"
    link.symlink_to(m)
    refused(*run("interventions", *args[1:], "--conditions", "correct", "--out", tmp_path / "iv", "--overwrite"),
            "input of the run")
    assert m.read_bytes() == before


# ------------------------------------------------------------------------------------------------ L3, L11 validate


def test_not_parquet_issue_is_one_line(tiny_gt: Path, tmp_path: Path, two_models: tuple[Path, Path]) -> None:
    good = two_models[0].read_bytes()
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(good[:4] + b"x" * 64 + good[68:])  # pyarrow's message for this spans lines
    report = validate_predictions([bad], load_gt(tiny_gt))
    issue = next(i for i in report.issues if i.code == "not_parquet")
    assert "\n" not in issue.message and "\\n" not in issue.message, issue.message
    assert len(issue.line().splitlines()) == 1
    assert Issue("x", "a\nb\u2028  c", "fix\nit", "f").line() == "f: [x] a b c (fix: fix it)"


def test_bad_predictor_options_get_their_own_fix(tiny_gt: Path, two_models: tuple[Path, Path],
                                                 tmp_path: Path) -> None:
    table = pq.read_table(two_models[0])
    meta = dict(table.schema.metadata or {})
    meta[b"spvtp.predictor_options"] = b"not json"
    p = tmp_path / "opts.parquet"
    pq.write_table(table.replace_schema_metadata(meta), p)
    report = validate_predictions([p], load_gt(tiny_gt))
    issue = next(i for i in report.issues if i.code == "missing_metadata")
    assert "spvtp.predictor_options" in issue.fix and "JSON object" in issue.fix, issue.fix
    assert "spvtp.model" not in issue.fix
    del meta[b"spvtp.model"]
    p2 = tmp_path / "nomodel.parquet"
    pq.write_table(table.replace_schema_metadata({k: v for k, v in meta.items()
                                                  if k != b"spvtp.predictor_options"}), p2)
    issue = next(i for i in validate_predictions([p2], load_gt(tiny_gt)).issues if i.code == "missing_metadata")
    assert "set spvtp.model to your model's name" in issue.fix
