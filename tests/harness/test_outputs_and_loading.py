"""Nothing is overwritten by accident, and a broken predictor or a bad option is one line with a non-zero exit.

Issue 15, sections 3 and 4: ``predict``/``interventions``/``merge`` never write into a ground-truth bundle or a
data root, replace an existing file only when it is that run's own predictions (or with ``--overwrite``), and
a predictor that fails to import, to construct, to name itself, or that calls ``exit()`` anywhere, ends the
command with one line naming the file and the exception.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner, Result

from spvtp_bench.cli import main
from spvtp_bench.errors import ConfigError
from spvtp_bench.harness.registry import parse_args
from spvtp_bench.submission import write_predictions
from tests.harness.fakes import still

STILL = '''
import numpy as np

class Still:
    def predict(self, batch):
        out = np.zeros((len(batch), 16, 10)); out[..., 3] = out[..., 7] = 1; out[..., 9] = 0.04
        return out
'''


def invoke(*args: str) -> Result:
    return CliRunner().invoke(main, list(args))


def one_line_error(r: Result) -> str:
    lines = r.output.strip().splitlines()
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and len(lines) == 1 and lines[0].startswith("error: "), r.output
    return lines[0]


@pytest.fixture()
def base(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> list[str]:
    """The data options of a short run (8 samples)."""
    return ["--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path), "--quiet", "--limit", "8",
            "--cache-dir", str(tmp_path / "cache")]


# --- section 3: nothing is overwritten ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["samples.parquet", "protocol.json", "new.parquet"])
def test_predict_never_writes_into_a_ground_truth_bundle(name: str, base: list[str], tiny_gt: Path) -> None:
    target = tiny_gt / name
    before = {p.name: p.read_bytes() for p in tiny_gt.iterdir() if p.is_file()}
    for extra in ([], ["--overwrite"]):
        r = invoke("predict", "--predictor", "zero-motion", *base, "--out", str(target), *extra)
        assert "ground-truth bundle" in one_line_error(r)
    assert {p.name: p.read_bytes() for p in tiny_gt.iterdir() if p.is_file()} == before
    assert not (tiny_gt / f"{name}.partial").exists()


def test_predict_and_interventions_never_write_into_a_data_root(base: list[str], tiny_root: Path) -> None:
    r = invoke("predict", "--predictor", "zero-motion", *base, "--out", str(tiny_root / "p.parquet"), "--overwrite")
    assert "EgoSPT data root" in one_line_error(r)
    r = invoke("interventions", "--predictor", "zero-motion", *base, "--conditions", "swap", "--out",
               str(tiny_root / "iv"))
    assert "EgoSPT data root" in one_line_error(r)
    assert not (tiny_root / "p.parquet").exists() and not (tiny_root / "iv").exists()


def test_interventions_never_write_into_a_bundle(base: list[str], tiny_gt: Path) -> None:
    r = invoke("interventions", "--predictor", "zero-motion", *base, "--conditions", "correct", "--out", str(tiny_gt))
    assert "ground-truth bundle" in one_line_error(r)
    assert not (tiny_gt / "correct.parquet").exists()


def test_predict_replaces_only_its_own_predictions(base: list[str], tmp_path: Path) -> None:
    out = tmp_path / "p.parquet"
    r = invoke("predict", "--predictor", "zero-motion", *base, "--out", str(out))
    assert r.exit_code == 0, r.output
    first = out.read_bytes()
    r = invoke("predict", "--predictor", "zero-motion", *base, "--out", str(out))  # the same run again
    assert r.exit_code == 0, r.output
    assert out.read_bytes() == first
    for other in (["--seed", "1"], ["--condition", "swap"], ["--variant", "bbox"], ["--limit", "4"]):
        line = one_line_error(invoke("predict", "--predictor", "zero-motion", *base, *other, "--out", str(out)))
        assert "predictions of another run" in line and "--overwrite" in line, other
        assert out.read_bytes() == first
    line = one_line_error(invoke("predict", "--predictor", "constant-velocity", *base, "--out", str(out)))
    assert "spvtp.model" in line and "zero-motion" in line
    r = invoke("predict", "--predictor", "zero-motion", *base, "--seed", "1", "--out", str(out), "--overwrite")
    assert r.exit_code == 0, r.output
    assert pq.read_table(out).column("seed").to_pylist() == [1] * 8


def test_predict_does_not_replace_a_file_that_is_not_predictions(base: list[str], tmp_path: Path) -> None:
    out = tmp_path / "notes.txt"
    out.write_text("my notes")
    line = one_line_error(invoke("predict", "--predictor", "zero-motion", *base, "--out", str(out)))
    assert "not a predictions file" in line and out.read_text() == "my notes"
    assert not (tmp_path / "notes.txt.partial").exists()
    r = invoke("predict", "--predictor", "zero-motion", *base, "--out", str(out), "--overwrite")
    assert r.exit_code == 0, r.output
    assert pq.read_metadata(out).num_rows == 8


def test_interventions_checks_every_file_before_running_any(base: list[str], tmp_path: Path) -> None:
    out = tmp_path / "iv"
    out.mkdir()
    (out / "swap.parquet").write_text("not mine")
    r = invoke("interventions", "--predictor", "zero-motion", *base, "--conditions", "correct,swap", "--out", str(out))
    assert "swap.parquet" in one_line_error(r)
    assert not (out / "correct.parquet").exists()  # nothing ran
    r = invoke("interventions", "--predictor", "zero-motion", *base, "--conditions", "correct,swap", "--out",
               str(out), "--overwrite")
    assert r.exit_code == 0, r.output
    hint = r.output.strip().splitlines()[-1]
    assert hint == f"score them together: spvtp-bench score {out} --out {out}-eval"  # outside the folder it scores
    r = invoke("interventions", "--predictor", "zero-motion", *base, "--conditions", "correct,swap", "--out", str(out))
    assert r.exit_code == 0, r.output  # a rerun of the same run replaces its own files


def _files(tmp_path: Path) -> dict[str, Path]:
    pid = "ab" * 32
    acts = still(1)
    paths = {}
    for name, sid, seed, condition in (("a", "s/t/e@4", 0, "correct"), ("b", "s/t/e@5", 0, "correct"),
                                       ("s1", "s/t/e@6", 1, "correct"), ("sw", "s/t/e@7", 0, "swap")):
        paths[name] = write_predictions(tmp_path / f"{name}.parquet", [sid], acts, pid, "m", seed=seed,
                                        condition=condition)
    return paths


def test_merge_refuses_to_write_over_its_input(tmp_path: Path) -> None:
    f = _files(tmp_path)
    before = f["a"].read_bytes()
    for out in (f["a"], f["b"]):
        line = one_line_error(invoke("merge", str(f["a"]), str(f["b"]), "--out", str(out)))
        assert "over one of its inputs" in line
    assert f["a"].read_bytes() == before
    line = one_line_error(invoke("merge", str(f["a"]), str(f["b"]), "--out", str(tmp_path / "." / "a.parquet"),
                                 "--overwrite"))
    assert "over one of its inputs" in line  # the same file by another spelling, and --overwrite does not help


def test_merge_refuses_files_of_different_seeds_or_conditions(tmp_path: Path) -> None:
    f = _files(tmp_path)
    line = one_line_error(invoke("merge", str(f["a"]), str(f["s1"]), "--out", str(tmp_path / "m.parquet")))
    assert "different seeds" in line and "0 in a.parquet" in line and "1 in s1.parquet" in line
    line = one_line_error(invoke("merge", str(f["a"]), str(f["sw"]), "--out", str(tmp_path / "m.parquet")))
    assert "different conditions" in line and "swap in sw.parquet" in line
    assert not (tmp_path / "m.parquet").exists()
    r = invoke("merge", str(f["a"]), str(f["b"]), "--out", str(tmp_path / "m.parquet"))
    assert r.exit_code == 0, r.output


def test_merge_refuses_a_bundle_and_another_runs_file(tmp_path: Path, tiny_gt: Path) -> None:
    f = _files(tmp_path)
    line = one_line_error(invoke("merge", str(f["a"]), str(f["b"]), "--out", str(tiny_gt / "samples.parquet"),
                                 "--overwrite"))
    assert "ground-truth bundle" in line
    other = write_predictions(tmp_path / "other.parquet", ["x/y/z@1"], still(1), "ab" * 32, "another-model", seed=0)
    kept = other.read_bytes()
    line = one_line_error(invoke("merge", str(f["a"]), str(f["b"]), "--out", str(other)))
    assert "another run" in line and other.read_bytes() == kept
    r = invoke("merge", str(f["a"]), str(f["b"]), "--out", str(other), "--overwrite")
    assert r.exit_code == 0 and pq.read_metadata(other).num_rows == 2


# --- section 4: a broken predictor is one line --------------------------------------------------------------

BROKEN = {
    "syntax-error": ("class Broken(:\n    pass\n", "SyntaxError"),
    "raises-at-import": ("raise RuntimeError('no GPU here')\n", "RuntimeError: no GPU here"),
    "exits-at-import": ("raise SystemExit(0)\n", "SystemExit"),
    "name-raises": (STILL + "class Broken(Still):\n    @property\n    def name(self):\n"
                    "        raise KeyError('cfg')\n", "KeyError"),
    "name-has-a-newline": (STILL + "class Broken(Still):\n    name = 'zz\\n\\\\input{x}'\n", "control character"),
    "constructor-memory": (STILL + "class Broken(Still):\n    def __init__(self):\n"
                           "        raise MemoryError('cannot allocate 80 GiB')\n", "MemoryError: cannot allocate 80 GiB"),
    "constructor-exits": (STILL + "import sys\nclass Broken(Still):\n    def __init__(self):\n        sys.exit(0)\n",
                          "SystemExit"),
    "setup-exits": (STILL + "class Broken(Still):\n    def setup(self, context):\n        raise SystemExit(0)\n",
                    "setup(context) raised SystemExit"),
    "reset-exits": (STILL + "class Broken(Still):\n    def reset(self, seed):\n        exit(0)\n", "reset(0) raised SystemExit"),
    "predict-exits": (STILL + "import sys\nclass Broken(Still):\n    def predict(self, batch):\n        sys.exit(0)\n",
                      "predict(batch) raised SystemExit"),
}
LOAD_TIME = {"syntax-error", "raises-at-import", "exits-at-import", "constructor-memory", "constructor-exits",
             "name-has-a-newline"}


@pytest.mark.parametrize("case", list(BROKEN), ids=list(BROKEN))
def test_a_broken_predictor_is_one_line_naming_the_file(case: str, base: list[str], tmp_path: Path) -> None:
    code, word = BROKEN[case]
    f = tmp_path / f"{case}.py"
    f.write_text(code)
    out = tmp_path / "p.parquet"
    line = one_line_error(invoke("predict", "--predictor", f"{f}:Broken", *base, "--out", str(out)))
    assert word in line, line
    if case in LOAD_TIME or case == "name-raises":
        assert str(f) in line, line  # the file is named
    assert not out.exists()
    r = invoke("--debug", "predict", "--predictor", f"{f}:Broken", *base, "--out", str(out))
    assert r.exit_code == 2 and (case == "name-has-a-newline" or "Traceback" in r.output), r.output


@pytest.mark.parametrize("case", ["exits-at-import", "constructor-exits", "setup-exits", "predict-exits"])
def test_conformance_fails_on_a_predictor_that_exits(case: str, tiny_root: Path, tiny_manifest_path: Path,
                                                     tmp_path: Path) -> None:
    code, word = BROKEN[case]
    f = tmp_path / f"{case}.py"
    f.write_text(code)
    r = invoke("conformance", "--predictor", f"{f}:Broken", "--data-root", str(tiny_root), "--manifest",
               str(tiny_manifest_path), "--samples", "2")
    assert word in one_line_error(r)


@pytest.mark.parametrize("option, value, word", [
    ("--seed", "99999999999999999999", "--seed"), ("--seed", "-1", "--seed"), ("--seed", str(2**32), "--seed"),
    ("--batch-size", "0", "--batch-size"), ("--batch-size", "99999999999999999999", "--batch-size"),
    ("--limit", "-1", "--limit"), ("--threads", "0", "--threads"),
])
def test_numbers_out_of_range_are_one_line_before_the_predictor_is_built(
        option: str, value: str, word: str, base: list[str], tmp_path: Path) -> None:
    f = tmp_path / "marker.py"
    marker = tmp_path / "constructed"
    f.write_text(STILL + f"class Marked(Still):\n    def __init__(self):\n        open({str(marker)!r}, 'w').close()\n")
    args = [a for a in base if a != "--limit" and a != "8"] if option == "--limit" else base
    line = one_line_error(invoke("predict", "--predictor", f"{f}:Marked", *args, option, value, "--out",
                                 str(tmp_path / "p.parquet")))
    assert word in line and "range" in line, line
    assert not marker.exists()


def test_the_largest_seed_runs(base: list[str], tmp_path: Path) -> None:
    r = invoke("predict", "--predictor", "zero-motion", *base, "--seed", str(2**32 - 1), "--out", str(tmp_path / "p.parquet"))
    assert r.exit_code == 0, r.output
    assert pq.read_table(tmp_path / "p.parquet").column("seed").to_pylist() == [2**32 - 1] * 8


def test_conformance_refuses_a_sample_count_out_of_range(tiny_root: Path, tiny_manifest_path: Path) -> None:
    r = invoke("conformance", "--predictor", "zero-motion", "--data-root", str(tiny_root), "--manifest",
               str(tiny_manifest_path), "--samples", "0")
    assert "--samples" in one_line_error(r)


def test_predictor_args_stay_json_or_string_and_refuse_repeats() -> None:
    assert parse_args(["k=0.5", "name=abc", "flag=true", "device=cuda:0", "xs=[1,2]"]) == {
        "k": 0.5, "name": "abc", "flag": True, "device": "cuda:0", "xs": [1, 2]}
    with pytest.raises(ConfigError, match="given twice"):
        parse_args(["k=1", "k=2"])
    with pytest.raises(ConfigError, match="identifier"):
        parse_args(["a b=1"])


def test_threads_sets_torchs_intra_op_threads(base: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        monkeypatch.setenv(var, "7")  # restored after the test
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    try:
        r = invoke("predict", "--predictor", "zero-motion", *base, "--threads", "1", "--out", str(tmp_path / "p.parquet"))
        assert r.exit_code == 0, r.output
        assert torch.get_num_threads() == 1
        import os

        assert os.environ["OMP_NUM_THREADS"] == "1"
    finally:
        torch.set_num_threads(before)


def test_limit_threads_is_harmless_without_torch(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    from spvtp_bench.harness.runner import limit_threads

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in ("torch", "threadpoolctl")
                        else real(name, *a))
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    limit_threads(2)
    import os

    assert os.environ["OMP_NUM_THREADS"] == "2"
    with pytest.raises(ConfigError, match="--threads"):
        limit_threads(0)


def test_an_existing_output_is_checked_after_the_run_identity_is_known(tmp_path: Path) -> None:
    """A library caller gets the same protection as the command line (``run_predictor(overwrite=False)``)."""
    from spvtp_bench.errors import OutputError
    from spvtp_bench.harness.runner import _spvtp_meta, check_overwrite

    p = write_predictions(tmp_path / "p.parquet", ["s/t/e@4"], still(1), "ab" * 32, "m", seed=0)
    mine = _spvtp_meta(pq.read_schema(p).metadata)
    check_overwrite(p, mine, False)  # its own predictions: fine
    other = {**mine, b"spvtp.model": b"other"}
    with pytest.raises(OutputError, match="another run"):
        check_overwrite(p, other, False)
    check_overwrite(p, other, True)
    assert np.asarray(pq.read_table(p).column("seed")).tolist() == [0]
