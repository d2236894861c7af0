"""Sharded and resumed runs lose nothing: per-rank state, any finishing order, empty shards, damaged state."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.errors import SubmissionError
from spvtp_bench.harness.runner import RunSpec, run_predictor, shard_range
from spvtp_bench.submission import load_gt, validate_predictions, write_predictions
from tests.harness.fakes import Exploding, Recorder


def n_val(spec: RunSpec) -> int:
    return len(EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", frames=False))


def sharded(spec: RunSpec, i: int, n: int, **kw: object) -> RunSpec:
    return RunSpec(**{**spec.__dict__, "shard": (i, n), **kw})


def ids_of(path: Path) -> list[str]:
    return [str(s) for s in pq.read_table(path).column("sample_id").to_pylist()]


def test_shard_ranges_cover_every_sample_once() -> None:
    for n_samples in (0, 1, 2, 5, 113):
        for n in (1, 2, 3, 7):
            got = [i for k in range(n) for i in shard_range(n_samples, (k, n))]
            assert got == list(range(n_samples)), (n_samples, n)


@pytest.mark.parametrize("order", [(0, 1, 2), (2, 0, 1), (1, 2, 0)], ids=["in-order", "last-first", "middle-first"])
def test_shared_out_joins_every_sample_once_whatever_the_finishing_order(
        order: tuple[int, ...], spec: RunSpec, tmp_path: Path, small_parts: None) -> None:
    straight = run_predictor(Recorder(), spec, tmp_path / "straight.parquet", "rec", progress=False)
    out = tmp_path / "shared" / "p.parquet"
    returned = [run_predictor(Recorder(), sharded(spec, i, 3), out, "rec", progress=False) for i in order]
    assert returned[:2] == [out.parent / "p.parquet.partial" / f"shard-{i}-of-3.parquet" for i in order[:2]]
    assert returned[2] == out
    assert out.read_bytes() == straight.read_bytes()  # every sample exactly once, sorted as a straight run
    assert sorted(ids_of(out)) == sorted(set(ids_of(out))) and len(ids_of(out)) == n_val(spec)
    assert not (out.parent / "p.parquet.partial").exists()


def test_two_concurrent_processes_with_one_out(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path,
                                               tmp_path: Path) -> None:
    """What ``torchrun --nproc_per_node 2 spvtp-bench predict --shard auto`` does."""
    out = tmp_path / "p.parquet"
    args = ["predict", "--predictor", "constant-velocity", "--data-root", str(tiny_root), "--manifest",
            str(tiny_manifest_path), "--quiet", "--cache-dir", str(tmp_path / "cache"), "--batch-size", "4"]
    code = "import sys; from spvtp_bench.cli import main; sys.exit(main(sys.argv[1:]))"
    procs = [subprocess.Popen([sys.executable, "-c", code, *args, "--shard", "auto", "--out", str(out)],
                              env={**os.environ, "RANK": str(r), "WORLD_SIZE": "2"}, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for r in (0, 1)]
    logs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], logs
    assert sum(f"wrote {out}" in log for log in logs) >= 1, logs  # the rank that finished last joined
    r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "straight.parquet")])
    assert r.exit_code == 0, r.output
    assert out.read_bytes() == (tmp_path / "straight.parquet").read_bytes()
    assert validate_predictions([out], load_gt(tiny_gt)).ok
    assert not (tmp_path / "p.parquet.partial").exists()


def test_empty_shards_are_valid_and_merge_joins_them(spec: RunSpec, tmp_path: Path) -> None:
    limited = RunSpec(**{**spec.__dict__, "limit": 2})
    straight = run_predictor(Recorder(), limited, tmp_path / "straight.parquet", "rec", progress=False)
    files = []
    for i in range(3):  # 2 samples over 3 shards: shard 0 is empty; each rank writes beside its own --out
        files.append(run_predictor(Recorder(), sharded(limited, i, 3), tmp_path / f"rank{i}" / "p.parquet", "rec",
                                   progress=False))
    assert [pq.read_metadata(f).num_rows for f in files] == [0, 1, 1]
    r = CliRunner().invoke(main, ["merge", *map(str, files), "--out", str(tmp_path / "m.parquet")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "m.parquet").read_bytes() == straight.read_bytes()
    rec = Recorder()
    nothing = run_predictor(rec, RunSpec(**{**spec.__dict__, "limit": 0}), tmp_path / "zero.parquet", "rec",
                            progress=False)
    assert pq.read_metadata(nothing).num_rows == 0 and rec.batches == [] and rec.contexts == []
    r = CliRunner().invoke(main, ["merge", str(nothing), str(files[1]), "--out", str(tmp_path / "m1.parquet")])
    assert r.exit_code == 0 and ids_of(tmp_path / "m1.parquet") == ids_of(files[1])


def test_a_damaged_part_is_reported_removed_and_recomputed(spec: RunSpec, tmp_path: Path, small_parts: None) -> None:
    straight = run_predictor(Recorder(), spec, tmp_path / "straight.parquet", "rec", progress=False)
    out = tmp_path / "p.parquet"
    with pytest.raises(KeyboardInterrupt):
        run_predictor(Exploding(after=5), spec, out, "rec", progress=False)  # parts 0 and 1 finished
    state = tmp_path / "p.parquet.partial" / "shard-0-of-1"
    part = state / "part-00000.parquet"
    part.write_bytes(part.read_bytes()[:200])  # truncated, as a crash of the disk would leave it
    with pytest.raises(SubmissionError, match="damaged part file") as err:
        run_predictor(Recorder(), spec, out, "rec", progress=False)
    assert err.value.where == str(part) and "rerun" in (err.value.fix or "")
    assert not part.exists() and (state / "part-00001.parquet").exists()
    rec = Recorder()
    assert run_predictor(rec, spec, out, "rec", progress=False).read_bytes() == straight.read_bytes()
    assert sum(len(b) for b in rec.batches) == n_val(spec) - 16  # part 0 recomputed, part 1 kept


def test_an_empty_run_json_is_reported_and_the_rerun_resumes(spec: RunSpec, tmp_path: Path, small_parts: None) -> None:
    straight = run_predictor(Recorder(), spec, tmp_path / "straight.parquet", "rec", progress=False)
    out = tmp_path / "p.parquet"
    with pytest.raises(KeyboardInterrupt):
        run_predictor(Exploding(after=3), spec, out, "rec", progress=False)
    meta = tmp_path / "p.parquet.partial" / "shard-0-of-1" / "run.json"
    meta.write_text("")
    with pytest.raises(SubmissionError, match="run.json is empty or damaged") as err:
        run_predictor(Recorder(), spec, out, "rec", progress=False)
    assert err.value.where == str(meta) and "rerun the same command" in (err.value.fix or "")
    rec = Recorder()
    assert run_predictor(rec, spec, out, "rec", progress=False).read_bytes() == straight.read_bytes()
    assert sum(len(b) for b in rec.batches) == n_val(spec) - 16  # the finished part was checked and kept


def test_state_of_another_run_is_in_the_way(spec: RunSpec, tmp_path: Path, small_parts: None) -> None:
    out = tmp_path / "p.parquet"
    run_predictor(Recorder(), sharded(spec, 0, 2), out, "rec", progress=False)  # shard 1 of 2 never ran
    with pytest.raises(Exception, match="other settings is in the way"):
        run_predictor(Recorder(), sharded(spec, 0, 3), out, "rec", progress=False)
    with pytest.raises(Exception, match="other settings is in the way"):
        run_predictor(Recorder(), sharded(spec, 1, 2, seed=5), out, "rec", progress=False)
    assert run_predictor(Recorder(), sharded(spec, 1, 2), out, "rec", progress=False) == out


def test_merge_refuses_mixed_seed_columns_and_other_runs(tmp_path: Path) -> None:
    pid = "ab" * 32
    acts = np.zeros((1, 16, 10), np.float32)
    acts[..., 3] = acts[..., 7] = 1
    write_predictions(tmp_path / "a.parquet", ["s/t/e@4"], acts, pid, "m", seed=0)
    write_predictions(tmp_path / "b.parquet", ["s/t/e@5"], acts, pid, "m")
    write_predictions(tmp_path / "c.parquet", ["s/t/e@6"], acts, pid, "other", seed=0)
    write_predictions(tmp_path / "d.parquet", ["s/t/e@7"], acts, pid, "m", seed=0, variant="bbox")
    cases = {"b.parquet": "seed", "c.parquet": "spvtp.model", "d.parquet": "spvtp.variant"}
    for name, word in cases.items():
        r = CliRunner().invoke(main, ["merge", str(tmp_path / "a.parquet"), str(tmp_path / name),
                                      "--out", str(tmp_path / "m.parquet")])
        assert r.exit_code == 2 and word in r.output and name in r.output, r.output
        assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "m.parquet").exists()


def test_a_damaged_shard_file_is_reported_and_its_rank_redoes_it(spec: RunSpec, tmp_path: Path,
                                                                  caplog: pytest.LogCaptureFixture) -> None:
    straight = run_predictor(Recorder(), spec, tmp_path / "straight.parquet", "rec", progress=False)
    out = tmp_path / "p.parquet"
    first = run_predictor(Recorder(), sharded(spec, 0, 2), out, "rec", progress=False)
    first.write_bytes(b"PAR1 not really")
    second = run_predictor(Recorder(), sharded(spec, 1, 2), out, "rec", progress=False)  # does its own work
    assert second.name == "shard-1-of-2.parquet" and not first.exists()
    assert "damaged shard file" in caplog.text and "--shard 0/2" in caplog.text
    with pytest.raises(SubmissionError, match="damaged shard file") as err:  # its own rank: reported, then redone
        second.write_bytes(b"")
        run_predictor(Recorder(), sharded(spec, 1, 2), out, "rec", progress=False)
    assert "--shard 1/2" in (err.value.fix or "")
    assert run_predictor(Recorder(), sharded(spec, 1, 2), out, "rec", progress=False) == second
    assert run_predictor(Recorder(), sharded(spec, 0, 2), out, "rec", progress=False) == out
    assert out.read_bytes() == straight.read_bytes()


def _keep_rows(path: Path, n: int) -> None:
    """Rewrite ``path`` with its first ``n`` rows and the same metadata: a file that reads fine but is short."""
    table = pq.read_table(path)
    pq.write_table(table.slice(0, n), path)
    assert pq.read_metadata(path).num_rows == n and pq.read_schema(path).metadata == table.schema.metadata


def test_a_finished_part_with_too_few_rows_is_recomputed(spec: RunSpec, tmp_path: Path, small_parts: None) -> None:
    """Issue 15, section 6: the runner must never accept a finished part file with fewer rows than its slice.

    (Planted bug caught: dropping the row count from the part check in ``_RankState._check_file``.)"""
    straight = run_predictor(Recorder(), spec, tmp_path / "straight.parquet", "rec", progress=False)
    out = tmp_path / "p.parquet"
    with pytest.raises(KeyboardInterrupt):
        run_predictor(Exploding(after=5), spec, out, "rec", progress=False)  # parts 0 and 1 (16 each) finished
    part = tmp_path / "p.parquet.partial" / "shard-0-of-1" / "part-00000.parquet"
    _keep_rows(part, 10)
    with pytest.raises(SubmissionError, match="10 rows, expected 16") as err:
        run_predictor(Recorder(), spec, out, "rec", progress=False)
    assert err.value.where == str(part) and not part.exists()
    rec = Recorder()
    assert run_predictor(rec, spec, out, "rec", progress=False) == out
    assert sum(len(b) for b in rec.batches) == n_val(spec) - 16  # part 0 recomputed, part 1 kept
    assert out.read_bytes() == straight.read_bytes()


def test_a_finished_shard_with_too_few_rows_is_never_joined(spec: RunSpec, tmp_path: Path,
                                                            caplog: pytest.LogCaptureFixture) -> None:
    """A short shard file of another rank is removed (with a warning naming its --shard), never joined."""
    straight = run_predictor(Recorder(), spec, tmp_path / "straight.parquet", "rec", progress=False)
    out = tmp_path / "p.parquet"
    first = run_predictor(Recorder(), sharded(spec, 0, 2), out, "rec", progress=False)
    size = pq.read_metadata(first).num_rows
    _keep_rows(first, size - 1)
    second = run_predictor(Recorder(), sharded(spec, 1, 2), out, "rec", progress=False)
    assert second.name == "shard-1-of-2.parquet" and not out.exists() and not first.exists()
    assert f"{size - 1} rows, expected {size}" in caplog.text and "--shard 0/2" in caplog.text
    _keep_rows(second, 3)  # its own rank's short shard: reported, removed, then redone
    with pytest.raises(SubmissionError, match="rows, expected"):
        run_predictor(Recorder(), sharded(spec, 1, 2), out, "rec", progress=False)
    assert run_predictor(Recorder(), sharded(spec, 1, 2), out, "rec", progress=False) == second
    assert run_predictor(Recorder(), sharded(spec, 0, 2), out, "rec", progress=False) == out
    assert out.read_bytes() == straight.read_bytes()
