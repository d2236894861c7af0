"""The runner refuses what validate refuses, and every user mistake is one line without a traceback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.errors import SubmissionError
from spvtp_bench.harness.conformance import run_conformance
from spvtp_bench.harness.runner import RunSpec, run_predictor
from spvtp_bench.submission import load_gt, validate_predictions, write_predictions
from tests.harness.fakes import Spoiler, still

# (what the predictor writes into one sample's chunk, the code validate gives it)
BAD_OUTPUTS = {
    "1e300-overflows-float32": (slice(0, 1), 1e300, "non_finite"),
    "zero-rot6d-half": (slice(3, 6), 0.0, "degenerate_rotation"),
    "5m-gripper": (slice(9, 10), 5.0, "gripper_out_of_range"),
}


def one_line_error(output: str) -> str:
    lines = output.strip().splitlines()
    assert "Traceback" not in output and len(lines) == 1 and lines[0].startswith("error: "), output
    return lines[0]


@pytest.mark.parametrize("case", list(BAD_OUTPUTS), ids=list(BAD_OUTPUTS))
def test_predict_refuses_what_validate_refuses_at_the_first_bad_batch(
        case: str, spec: RunSpec, tiny_gt: Path, tmp_path: Path) -> None:
    column, value, code = BAD_OUTPUTS[case]
    ds = EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", frames=False)
    bad = ds.samples[11].sample_id  # in the second batch of 8
    gt = load_gt(tiny_gt)
    acts = np.stack([still(1)[0] for _ in gt.sample_ids]).astype(np.float64)
    acts[list(gt.sample_ids).index(bad), 3, column] = value
    with np.errstate(over="ignore"):
        write_predictions(tmp_path / "v.parquet", list(gt.sample_ids), acts, gt.protocol_id, "m")
    assert [i.code for i in validate_predictions([tmp_path / "v.parquet"], gt).issues] == [code]

    p = Spoiler(bad, column, value)
    with pytest.raises(SubmissionError, match=code) as err:
        run_predictor(p, spec, tmp_path / "p.parquet", "spoiler", progress=False)
    assert err.value.where == bad
    assert len(p.batches) == 2  # stopped at the first bad batch
    assert not (tmp_path / "p.parquet").exists()

    conf = {r.name: r for r in run_conformance(Spoiler(ds.samples[3].sample_id, column, value), spec, n_samples=6)}
    check = conf["output contract (as validate)"]
    assert not check.ok and ds.samples[3].sample_id in check.detail and code in check.detail


def test_a_predictor_that_raises_is_one_line_with_the_sample_id(tiny_root: Path, tiny_manifest_path: Path,
                                                                 tmp_path: Path) -> None:
    ds = EgoSPTDataset(tiny_root, manifest=tiny_manifest_path, split="val", frames=False)
    bad = ds.samples[5].sample_id
    f = tmp_path / "boom.py"
    f.write_text(
        "import numpy as np\n"
        "class Boom:\n"
        "    def predict(self, batch):\n"
        f"        if {bad!r} in batch.sample_ids:\n"
        "            raise ValueError('weights not loaded')\n"
        "        out = np.zeros((len(batch), 16, 10)); out[..., 3] = out[..., 7] = 1\n"
        "        return out\n"
    )
    args = ["predict", "--predictor", f"{f}:Boom", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
            "--quiet", "--cache-dir", str(tmp_path / "c"), "--batch-size", "4", "--out", str(tmp_path / "p.parquet")]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2
    line = one_line_error(r.output)
    assert "ValueError: weights not loaded" in line and ds.samples[4].sample_id in line  # its batch starts at 4
    r = CliRunner().invoke(main, ["--debug", *args])
    assert r.exit_code == 2 and "Traceback" in r.output and "raise ValueError('weights not loaded')" in r.output


def test_interventions_checks_every_condition_before_running_any(tiny_root: Path, tiny_manifest_path: Path,
                                                                  tmp_path: Path) -> None:
    out = tmp_path / "iv"
    base = ["interventions", "--predictor", "zero-motion", "--data-root", str(tiny_root), "--manifest",
            str(tiny_manifest_path), "--quiet", "--cache-dir", str(tmp_path / "c"), "--out", str(out)]
    for conditions, word in (("correct,swap,jiter-0.10", "did you mean 'jitter-0.10'"), ("correct,swap,correct", "repeats"),
                             (",", "no condition")):
        r = CliRunner().invoke(main, [*base, "--conditions", conditions])
        assert r.exit_code == 2 and word in one_line_error(r.output)
        assert not list(out.glob("*.parquet")) if out.exists() else True  # nothing ran


def test_outputs_that_cannot_be_written_are_one_line(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    common = ["--predictor", "zero-motion", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
              "--quiet", "--cache-dir", str(tmp_path / "c")]
    r = CliRunner().invoke(main, ["predict", *common, "--out", str(blocker / "p.parquet")])
    assert r.exit_code != 0 and "afile" in one_line_error(r.output)
    r = CliRunner().invoke(main, ["interventions", *common, "--conditions", "swap", "--out", str(blocker / "iv")])
    assert r.exit_code != 0 and "afile" in one_line_error(r.output)
    acts = still(1)
    write_predictions(tmp_path / "a.parquet", ["s/t/e@4"], acts, "ab" * 32, "m", seed=0)
    r = CliRunner().invoke(main, ["merge", str(tmp_path / "a.parquet"), "--out", str(blocker / "m.parquet")])
    assert r.exit_code != 0 and "afile" in one_line_error(r.output)


@pytest.mark.skipif(hasattr(__import__("os"), "geteuid") and __import__("os").geteuid() == 0,
                    reason="root writes into read-only folders")
def test_read_only_out_folder_is_one_line(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        r = CliRunner().invoke(main, ["predict", "--predictor", "zero-motion", "--data-root", str(tiny_root),
                                      "--manifest", str(tiny_manifest_path), "--quiet", "--out", str(ro / "p.parquet")])
        assert r.exit_code != 0 and "permission" in one_line_error(r.output)
    finally:
        ro.chmod(0o755)


def test_a_predictors_own_error_is_shown_as_it_is_and_leaves_nothing_in_the_way(
        tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    """A predictor refusing its options (e.g. a checkpoint of another protocol) must not block the corrected rerun."""
    f = tmp_path / "picky.py"
    f.write_text(
        "import numpy as np\n"
        "from spvtp_bench.errors import ConfigError\n"
        "class Picky:\n"
        "    def __init__(self, ok='no'):\n"
        "        self.ok = ok\n"
        "    def setup(self, context):\n"
        "        if self.ok != 'yes':\n"
        "            raise ConfigError('checkpoint trained on another protocol', fix='pass ok=yes')\n"
        "    def predict(self, batch):\n"
        "        out = np.zeros((len(batch), 16, 10)); out[..., 3] = out[..., 7] = 1\n"
        "        return out\n"
    )
    out = tmp_path / "p.parquet"
    args = ["predict", "--predictor", f"{f}:Picky", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
            "--quiet", "--cache-dir", str(tmp_path / "c"), "--out", str(out)]
    r = CliRunner().invoke(main, args)
    line = one_line_error(r.output)
    assert r.exit_code == 2 and line.count("(fix:") == 1 and "checkpoint trained on another protocol" in line
    assert "pass ok=yes" in line and not (tmp_path / "p.parquet.partial").exists()
    r = CliRunner().invoke(main, [*args, "--predictor-arg", "ok=yes"])
    assert r.exit_code == 0, r.output
    assert out.is_file()
