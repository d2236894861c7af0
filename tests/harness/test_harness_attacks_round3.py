"""Attack round 3 (issue 25, section 1) on predictions files and predictors: metadata nested thousands of levels
deep (``validate``, ``score``, the writer, ``--predictor-arg``), and a predictor's own error kept as one line
with one fix."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.errors import ConfigError, SubmissionError
from spvtp_bench.harness.registry import parse_args, parse_value
from spvtp_bench.submission import load_gt, validate_predictions, write_predictions

DEEP = '{"a":' + "[" * 4900 + "]" * 4900 + "}"  # 9,806 characters: under the 10,000-character limit


def one_error_line(code: int, output: str) -> str:
    lines = output.strip().splitlines()
    assert code == 2 and "Traceback" not in output, output
    assert len(lines) == 1 and lines[0].startswith("error: "), output
    return lines[0]


@pytest.fixture()
def predictions(tiny_gt: Path, tmp_path: Path) -> Path:
    gt = load_gt(tiny_gt)
    return write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m", seed=0)


def _with_meta(path: Path, key: str, value: str) -> Path:
    table = pq.read_table(path)
    pq.write_table(table.replace_schema_metadata({**table.schema.metadata, key.encode(): value.encode()}), path)
    return path


@pytest.mark.parametrize("key", ["spvtp.predictor_options", "spvtp.notes"])
def test_deeply_nested_metadata_is_bad_text_in_validate_and_score(key: str, predictions: Path, tiny_gt: Path,
                                                                   tmp_path: Path) -> None:
    """Both once ended in a RecursionError traceback (the JSON parser recurses once per level)."""
    _with_meta(predictions, key, DEEP)
    report = validate_predictions([predictions], load_gt(tiny_gt))
    assert [i.code for i in report.issues] == ["bad_text"]
    assert f"{key}: lists and objects nested more than 32 levels deep" in report.issues[0].message
    r = CliRunner().invoke(main, ["validate", str(predictions), "--gt", str(tiny_gt)])
    assert r.exit_code == 1 and "Traceback" not in r.output and "[bad_text]" in r.output, r.output
    r = CliRunner().invoke(main, ["score", str(predictions), "--gt", str(tiny_gt), "--out",
                                                  str(tmp_path / "eval")])
    assert r.exit_code == 2 and "Traceback" not in r.output + r.stderr, r.output + r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "[bad_text]" in errors[0] and "nested more than 32 levels deep" in errors[0]
    assert not (tmp_path / "eval").exists()


def test_the_writer_refuses_what_validate_refuses(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    with pytest.raises(SubmissionError, match=r"\[bad_text\] spvtp.notes nests brackets more than 32 levels"):
        write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m", notes=DEEP)
    assert not (tmp_path / "p.parquet").exists()


def test_a_deep_predictor_argument_is_refused_before_the_run(tiny_root: Path, tiny_manifest_path: Path,
                                                            tmp_path: Path) -> None:
    assert parse_value("[[1]]") == [[1]] and parse_value("plain") == "plain"
    with pytest.raises(ConfigError, match="nests lists and objects more than 32 levels deep"):
        parse_args((f"x={'[' * 5000}",))
    r = CliRunner().invoke(main, ["predict", "--predictor", "zero-motion", "--predictor-arg", f"x={DEEP}",
                                  "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--quiet",
                                  "--cache-dir", str(tmp_path / "c"), "--out", str(tmp_path / "p.parquet")])
    assert "32 levels deep" in one_error_line(r.exit_code, r.output)
    assert not (tmp_path / "p.parquet").exists()


def test_a_predictor_files_own_error_keeps_one_fix(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    """A predictor file that refuses something at import with a ``ConfigError`` was wrapped in a second error:
    "... (fix: A) (fix: fix the predictor ...)"."""
    f = tmp_path / "strict.py"
    f.write_text("from spvtp_bench.errors import ConfigError\n"
                 "raise ConfigError('no weights', fix='download the weights first')\n")
    r = CliRunner().invoke(main, ["predict", "--predictor", f"{f}:P", "--data-root", str(tiny_root), "--manifest",
                                  str(tiny_manifest_path), "--quiet", "--out", str(tmp_path / "p.parquet")])
    line = one_error_line(r.exit_code, r.output)
    assert line == "error: no weights (fix: download the weights first)"
