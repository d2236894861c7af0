"""Ground-truth bundle and the predictions contract: every validate error code from a crafted bad file."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.dataset import EgoSPTDataset
from spvtp_bench.errors import SubmissionError
from spvtp_bench.protocol import load_manifest
from spvtp_bench.submission import load_gt, lookup_gt, validate_predictions, write_predictions


def test_bundle_content_matches_the_dataset(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path) -> None:
    gt = load_gt(tiny_gt)
    ds = EgoSPTDataset(tiny_root, manifest=load_manifest(tiny_manifest_path), split="val", frames=False)
    assert gt.sample_ids.tolist() == [s.sample_id for s in ds.samples]
    np.testing.assert_array_equal(gt.actions, np.stack([s.future for s in ds]))
    np.testing.assert_array_equal(gt.endpoint_step, gt.t + 16)
    protocol = json.loads((tiny_gt / "protocol.json").read_text())
    assert protocol["manifest_sha256"] == load_manifest(tiny_manifest_path).sha256
    assert protocol["horizon"] == 16 and protocol["thresholds"]["gripper_open_mm"] == 30.0
    ep = gt.episodes[gt.episode_keys[0]]
    assert ep["positions"].shape == (len(ep["frame_index"]), 3) and ep["rotations"].shape[1:] == (3, 3)
    assert load_gt(lookup_gt(gt.protocol_id)).protocol_id == gt.protocol_id  # the latest bundle of this protocol


def test_bundle_is_reproducible_and_tamper_evident(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    from spvtp_bench.submission import build_gt

    build_gt(tiny_root, load_manifest(tiny_manifest_path), tmp_path / "gt2", register=False)
    for name in ("protocol.json", "samples.parquet", "episodes.parquet"):
        assert (tmp_path / "gt2" / name).read_bytes() == (tiny_gt / name).read_bytes()
    p = json.loads((tmp_path / "gt2" / "protocol.json").read_text())
    p["horizon"] = 15
    (tmp_path / "gt2" / "protocol.json").write_text(json.dumps(p))
    with pytest.raises(SubmissionError, match="does not match"):
        load_gt(tmp_path / "gt2")


def good_file(gt_dir: Path, path: Path, **kw: object) -> Path:
    gt = load_gt(gt_dir)
    return write_predictions(path, gt.sample_ids, gt.actions, gt.protocol_id, "oracle", **kw)  # type: ignore[arg-type]


def rewrite(path: Path, fn: Callable[[pa.Table], pa.Table]) -> None:
    pq.write_table(fn(pq.read_table(path)), path)


def set_actions(table: pa.Table, acts: np.ndarray) -> pa.Table:
    col = pa.FixedSizeListArray.from_arrays(pa.array(acts.astype(np.float32).reshape(-1)), 160)
    return table.set_column(table.column_names.index("actions"), "actions", col)


def acts_of(table: pa.Table) -> np.ndarray:
    return table.column("actions").combine_chunks().flatten().to_numpy().reshape(-1, 16, 10).copy()


def bad_not_parquet(p: Path) -> None:
    p.write_bytes(b"definitely not parquet")


def bad_missing_column(p: Path) -> None:
    rewrite(p, lambda t: t.drop_columns(["actions"]))


def bad_wrong_type(p: Path) -> None:
    rewrite(p, lambda t: t.set_column(0, "sample_id", pa.array(range(t.num_rows), pa.int64())))


def bad_wrong_length(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        rows = [v[:150] if i == 3 else v for i, v in enumerate(t.column("actions").to_pylist())]
        return t.set_column(t.column_names.index("actions"), "actions", pa.array(rows, pa.list_(pa.float32())))

    rewrite(p, f)


def bad_missing_ids(p: Path) -> None:
    rewrite(p, lambda t: t.slice(0, t.num_rows - 2))


def bad_extra_ids(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        ids = t.column("sample_id").to_pylist()
        ids[0] = "scene9/put_fork1_to_plate1/episode_000@4"
        return t.set_column(0, "sample_id", pa.array(ids, pa.string()))

    rewrite(p, f)


def bad_duplicate_ids(p: Path) -> None:
    rewrite(p, lambda t: pa.concat_tables([t, t.slice(0, 1)]))


def bad_nan(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[2, 5, 0] = np.nan
        a[3, 0, 9] = np.inf
        return set_actions(t, a)

    rewrite(p, f)


def bad_degenerate(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[1, 0, 3:9] = [1, 0, 0, 2, 0, 0]
        a[4, 7, 3:9] = 0
        return set_actions(t, a)

    rewrite(p, f)


def bad_gripper(p: Path) -> None:
    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[0, 0, 9] = -0.01
        a[5, 0, 9] = 0.5
        return set_actions(t, a)

    rewrite(p, f)


def bad_protocol(p: Path) -> None:
    rewrite(p, lambda t: t.replace_schema_metadata({b"spvtp.protocol_id": b"0" * 64, b"spvtp.model": b"m"}))


def bad_no_model(p: Path) -> None:
    rewrite(p, lambda t: t.replace_schema_metadata({k: v for k, v in t.schema.metadata.items() if k != b"spvtp.model"}))


BAD = [
    (bad_not_parquet, "not_parquet", 0),
    (bad_missing_column, "missing_column", 0),
    (bad_wrong_type, "wrong_type", 0),
    (bad_wrong_length, "wrong_length", 1),
    (bad_missing_ids, "missing_ids", 2),
    (bad_extra_ids, "extra_ids", 1),
    (bad_duplicate_ids, "duplicate_ids", 1),
    (bad_nan, "non_finite", 2),
    (bad_degenerate, "degenerate_rotation", 2),
    (bad_gripper, "gripper_out_of_range", 2),
    (bad_protocol, "protocol_mismatch", 0),
    (bad_no_model, "missing_metadata", 0),
]


@pytest.mark.parametrize("make_bad, code, count", BAD, ids=[c for _, c, _ in BAD])
def test_each_error_code(tiny_gt: Path, tmp_path: Path, make_bad: Callable[[Path], None], code: str, count: int) -> None:
    p = good_file(tiny_gt, tmp_path / "pred.parquet")
    make_bad(p)
    report = validate_predictions([p], load_gt(tiny_gt))
    codes = [i.code for i in report.issues]
    assert code in codes, codes
    issue = report.issues[codes.index(code)]
    assert issue.fix and issue.file == str(p)
    if count:
        assert issue.count == count and len(issue.examples) == min(count, 5)
    runner = CliRunner()
    r = runner.invoke(main, ["validate", str(p), "--gt", str(tiny_gt), "--json"])
    assert r.exit_code == 1 and code in {i["code"] for i in json.loads(r.output)["issues"]}
    r = runner.invoke(main, ["score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and code in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "out" / "all" / "summary.json").exists()


def test_clean_file_validates_and_partial_is_allowed(tiny_gt: Path, tmp_path: Path) -> None:
    p = good_file(tiny_gt, tmp_path / "p.parquet", seed=3)
    assert validate_predictions([p], load_gt(tiny_gt)).ok
    bad_missing_ids(p)
    rep = validate_predictions([p], load_gt(tiny_gt), allow_partial=True)
    assert rep.ok
    (label, cov), = rep.coverage.items()
    assert cov["n_scored"] == cov["n_total"] - 2


def test_write_predictions_rejects_bad_shapes(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    with pytest.raises(SubmissionError, match=r"\(N, H, 10\)"):
        write_predictions(tmp_path / "x.parquet", gt.sample_ids, gt.actions[:, :, :9], gt.protocol_id, "m")
    assert not (tmp_path / "x.parquet").exists()


# ----------------------------------------------------------------------------------------------------------
# integrity: what is scored is what was hashed


def copy_bundle(tiny_gt: Path, tmp_path: Path) -> Path:
    import shutil

    dst = tmp_path / "gt_copy"
    shutil.copytree(tiny_gt, dst)
    return dst


def edit_column(path: Path, name: str, fn: Callable[[list], list]) -> None:
    t = pq.read_table(path)
    col = t.column(name)
    values = fn(col.to_pylist())
    t = t.set_column(t.column_names.index(name), name, pa.array(values, col.type))
    pq.write_table(t, path)


def edit_protocol(path: Path, fn: Callable[[dict], None]) -> None:
    p = json.loads(path.read_text())
    fn(p)
    path.write_text(json.dumps(p))


def _flip_first_value(rows: list) -> list:
    row = list(rows[0])
    row[0] = row[0] + 0.001
    return [row, *rows[1:]]


EDITS = [
    ("samples.parquet", "scene", lambda v: ["scene9"] + v[1:]),
    ("samples.parquet", "episode_key", lambda v: v[:-1] + [v[0]]),
    ("samples.parquet", "t", lambda v: [v[0] + 1] + v[1:]),
    ("samples.parquet", "endpoint_step", lambda v: [v[0] - 1] + v[1:]),
    ("samples.parquet", "endpoint_frame", lambda v: [v[0] + 3] + v[1:]),
    ("samples.parquet", "task", lambda v: ["other_task"] + v[1:]),
    ("samples.parquet", "sample_id", lambda v: [v[1], v[0]] + v[2:]),
    ("samples.parquet", "actions", _flip_first_value),
    ("episodes.parquet", "positions_m", _flip_first_value),
    ("episodes.parquet", "rotations", _flip_first_value),
    ("episodes.parquet", "gripper_m", _flip_first_value),
    ("episodes.parquet", "frame_index", lambda v: [[x + 1 for x in v[0]], *v[1:]]),
    ("episodes.parquet", "scene", lambda v: ["scene9"] + v[1:]),
    ("episodes.parquet", "task", lambda v: ["other_task"] + v[1:]),
    ("episodes.parquet", "episode_key", lambda v: [v[1], v[0]] + v[2:]),  # two episodes' data swap keys
    ("episodes.parquet", "n_steps", lambda v: [v[0] - 1] + v[1:]),
]


@pytest.mark.parametrize("name, column, fn", EDITS, ids=[f"{n.split('.')[0]}.{c}" for n, c, _ in EDITS])
def test_every_hashed_column_is_recomputed_on_load(tiny_gt: Path, tmp_path: Path, name: str, column: str,
                                                   fn: Callable[[list], list]) -> None:
    """The content hash itself refuses the edit ("edited or damaged bundle"), not a later reshape that happens to
    fail: a hash that skipped n_steps would still refuse an edited n_steps, with another message."""
    bad = copy_bundle(tiny_gt, tmp_path)
    edit_column(bad / name, column, fn)
    with pytest.raises(SubmissionError, match=r"does not match protocol.json \(edited or damaged bundle\)"):
        load_gt(bad)


def test_the_tampering_list_covers_every_column_of_the_bundle(tiny_gt: Path) -> None:
    """A column added to the bundle without an edit above (and so, maybe, without a hash) fails here."""
    from spvtp_bench.submission import EPISODE_COLUMNS, SAMPLE_COLUMNS

    for name, hashed in (("samples.parquet", SAMPLE_COLUMNS), ("episodes.parquet", EPISODE_COLUMNS)):
        assert set(pq.read_schema(tiny_gt / name).names) == set(hashed), name
        assert {c for n, c, _ in EDITS if n == name} == set(hashed), name


@pytest.mark.parametrize("field, value", [("scenes", ["scene1"]), ("n_samples", 1), ("history", 3),
                                          ("thresholds", {"success_cm": [2.0]}), ("split", {}), ("image_size", 64)])
def test_every_protocol_field_is_hashed(tiny_gt: Path, tmp_path: Path, field: str, value: object) -> None:
    bad = copy_bundle(tiny_gt, tmp_path)
    edit_protocol(bad / "protocol.json", lambda p: p.__setitem__(field, value))
    with pytest.raises(SubmissionError, match="does not match protocol.json"):
        load_gt(bad)


def test_protocol_id_does_not_depend_on_how_targets_are_computed(tiny_root: Path, tiny_manifest_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Targets that differ in the last bit (another BLAS, another CPU) keep the protocol id; source bytes do not."""
    import dataclasses

    import spvtp_bench.data.dataset as dataset_mod
    from spvtp_bench.submission import dataset_protocol_id, gt_content, source_sha256

    m = load_manifest(tiny_manifest_path)
    ds = EgoSPTDataset(tiny_root, manifest=m, split="val", frames=False)
    ref = gt_content(ds)["protocol"]
    original = dataset_mod.episode_actions

    def other_blas(ep, cfg):  # type: ignore[no-untyped-def]
        t, fut, hist = original(ep, cfg)
        return t, np.nextafter(fut, np.inf) * (1 + 1e-6), hist

    monkeypatch.setattr(dataset_mod, "episode_actions", other_blas)
    ds2 = EgoSPTDataset(tiny_root, manifest=m, split="val", frames=False)
    got = gt_content(ds2)["protocol"]
    assert not np.array_equal(gt_content(ds2)["actions"], gt_content(ds)["actions"])
    assert got["gt_sha256"] != ref["gt_sha256"]  # the bundle's content hash sees the new targets
    assert got["protocol_id"] == ref["protocol_id"] == dataset_protocol_id(ds2)  # the id does not
    eps = list(ds.episodes)
    poses = eps[0].poses.copy()
    poses[5, 0, 3] = np.nextafter(poses[5, 0, 3], np.inf)  # one source value, one bit
    assert source_sha256([dataclasses.replace(eps[0], poses=poses), *eps[1:]]) != source_sha256(eps)
    grip = eps[-1].gripper_widths_m.copy()
    grip[0] += 1e-9
    assert source_sha256([*eps[:-1], dataclasses.replace(eps[-1], gripper_widths_m=grip)]) != source_sha256(eps)
    assert source_sha256(eps[::-1]) == source_sha256(eps)  # order of discovery does not matter


@pytest.mark.parametrize("damage, message", [
    (lambda d: edit_protocol(d / "protocol.json", lambda p: p.pop("horizon")), "protocol.json lacks 'horizon'"),
    (lambda d: pq.write_table(pq.read_table(d / "samples.parquet").drop_columns(["scene"]), d / "samples.parquet"),
     "samples.parquet lacks the column(s) scene"),
    (lambda d: pq.write_table(pq.read_table(d / "episodes.parquet").drop_columns(["rotations"]), d / "episodes.parquet"),
     "episodes.parquet lacks the column(s) rotations"),
    (lambda d: edit_protocol(d / "protocol.json", lambda p: p.__setitem__("version", 1)), "format version 1"),
], ids=["no-horizon", "no-scene-column", "no-rotations-column", "old-version"])
def test_incomplete_bundle_is_one_clear_error(tiny_gt: Path, tmp_path: Path, damage: Callable[[Path], None],
                                              message: str) -> None:
    bad = copy_bundle(tiny_gt, tmp_path)
    damage(bad)
    p = good_file(tiny_gt, tmp_path / "p.parquet")
    r = CliRunner().invoke(main, ["score", str(p), "--gt", str(bad), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and message in r.output and "rebuild" in r.output, r.output
    assert "Traceback" not in r.output


# ----------------------------------------------------------------------------------------------------------
# the registry


@pytest.fixture()
def own_store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("SPVTP_HOME", str(tmp_path / "home"))
    return tmp_path / "home" / "gt_registry.json"


def test_registry_keeps_other_entries_and_refuses_a_damaged_file(tiny_gt: Path, tmp_path: Path, own_store: Path) -> None:
    import shutil

    from spvtp_bench.submission import register_gt, registered_gt

    other = tmp_path / "other_gt"
    shutil.copytree(tiny_gt, other)
    pid = load_gt(tiny_gt).protocol_id
    assert register_gt("a" * 64, tmp_path / "elsewhere") is None
    assert register_gt(pid, tiny_gt) is None
    assert set(json.loads(own_store.read_text())) == {"a" * 64, pid}
    assert register_gt(pid, other, replace=False) == tiny_gt.resolve()  # a live registration is not re-pointed
    assert registered_gt(pid) == tiny_gt.resolve()
    assert register_gt(pid, other) == tiny_gt.resolve()  # an explicit build does re-point, and says from where
    assert registered_gt(pid) == other.resolve() and registered_gt("a" * 64) == (tmp_path / "elsewhere").resolve()
    good = own_store.read_bytes()
    own_store.write_bytes(good[:-3] + b"x" + good[-2:])  # one stray byte
    p = good_file(tiny_gt, tmp_path / "p.parquet")
    r = CliRunner().invoke(main, ["score", str(p), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "registry is damaged" in r.output and str(own_store) in r.output
    assert "delete" in r.output and "Traceback" not in r.output
    for action in (lambda: register_gt(pid, tiny_gt), lambda: lookup_gt(pid)):
        with pytest.raises(SubmissionError, match="registry is damaged"):
            action()
    assert own_store.read_bytes() == good[:-3] + b"x" + good[-2:]  # never rewritten over
    own_store.write_text(json.dumps(["not", "an", "object"]))
    with pytest.raises(SubmissionError, match="registry is damaged"):
        lookup_gt(pid)


def test_gt_command_says_when_it_repoints(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path, own_store: Path) -> None:
    runner = CliRunner()
    r1 = runner.invoke(main, ["gt", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", str(tmp_path / "g1")])
    assert r1.exit_code == 0 and "pointed at" not in r1.output, r1.output
    r2 = runner.invoke(main, ["gt", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", str(tmp_path / "g2")])
    assert r2.exit_code == 0 and f"pointed at {(tmp_path / 'g1').resolve()} before" in r2.output, r2.output


def test_outputs_get_the_umask_mode(tiny_gt: Path, tmp_path: Path) -> None:
    import os
    import stat

    old = os.umask(0o027)
    try:
        p = good_file(tiny_gt, tmp_path / "p.parquet")
        assert stat.S_IMODE(p.stat().st_mode) == 0o640
        os.umask(0o002)
        from spvtp_bench.io import atomic_write_json

        atomic_write_json(tmp_path / "x.json", {"a": 1})
        assert stat.S_IMODE((tmp_path / "x.json").stat().st_mode) == 0o664
    finally:
        os.umask(old)


# ----------------------------------------------------------------------------------------------------------
# validation: edges and user mistakes


def with_metadata(p: Path, **extra: str) -> Path:
    rewrite(p, lambda t: t.replace_schema_metadata({**t.schema.metadata, **{k.encode(): v.encode() for k, v in extra.items()}}))
    return p


def codes_of(paths: list[Path], gt_dir: Path) -> list[str]:
    return [i.code for i in validate_predictions(paths, load_gt(gt_dir)).issues]


@pytest.mark.parametrize("value, ok", [(0.0, True), (0.2, True), (0.19999, True), (0.2001, False), (0.25, False),
                                       (-1e-6, False)], ids=lambda v: str(v))
def test_gripper_bound_edges(tiny_gt: Path, tmp_path: Path, value: float, ok: bool) -> None:
    p = good_file(tiny_gt, tmp_path / "p.parquet")

    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[3, 15, 9] = value
        return set_actions(t, a)

    rewrite(p, f)
    assert ("gripper_out_of_range" not in codes_of([p], tiny_gt)) is ok


@pytest.mark.parametrize("r6, ok", [
    ([2e-6, 0, 0, 0, 1, 0], True), ([5e-7, 0, 0, 0, 1, 0], False),  # |a| on either side of 1e-6
    ([1, 0, 0, 5, 2e-6, 0], True), ([1, 0, 0, 5, 5e-7, 0], False),  # |b - (u.b) u| on either side of 1e-6
], ids=["a-above", "a-below", "b-perp-above", "b-perp-below"])
def test_degenerate_rotation_edges_in_a_file(tiny_gt: Path, tmp_path: Path, r6: list[float], ok: bool) -> None:
    p = good_file(tiny_gt, tmp_path / "p.parquet")

    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t)
        a[2, 4, 3:9] = r6
        return set_actions(t, a)

    rewrite(p, f)
    assert ("degenerate_rotation" not in codes_of([p], tiny_gt)) is ok


def test_float64_values_beyond_float32_are_non_finite(tiny_gt: Path, tmp_path: Path) -> None:
    p = good_file(tiny_gt, tmp_path / "p.parquet")

    def f(t: pa.Table) -> pa.Table:
        a = acts_of(t).astype(np.float64)
        a[1, 0, 0] = 1e300
        col = pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1), pa.float64()), 160)
        return t.set_column(t.column_names.index("actions"), "actions", col)

    rewrite(p, f)
    assert "non_finite" in codes_of([p], tiny_gt)


def test_null_inside_an_actions_row_is_reported_as_null(tiny_gt: Path, tmp_path: Path) -> None:
    p = good_file(tiny_gt, tmp_path / "p.parquet")

    def f(t: pa.Table) -> pa.Table:
        rows = t.column("actions").to_pylist()
        rows[4] = [None if j == 7 else v for j, v in enumerate(rows[4])]
        return t.set_column(t.column_names.index("actions"), "actions", pa.array(rows, pa.list_(pa.float32())))

    rewrite(p, f)
    report = validate_predictions([p], load_gt(tiny_gt))
    (issue,) = report.issues
    assert issue.code == "wrong_type" and "null values inside" in issue.message and "NaN" not in issue.code
    assert issue.examples == [load_gt(tiny_gt).sample_ids[4]]


@pytest.mark.parametrize("names, hint", [
    (["Correct"], "did you mean 'correct'"), (["swapp"], "did you mean 'swap'"), (["bogus-condition"], "bogus"),
    ([None], "null condition"),
], ids=["mis-cased", "typo", "unknown", "null"])
def test_condition_names_are_checked(tiny_gt: Path, tmp_path: Path, names: list[str | None], hint: str) -> None:
    gt = load_gt(tiny_gt)
    n = len(gt.sample_ids)
    p = write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m", condition="correct")
    rewrite(p, lambda t: t.set_column(t.column_names.index("condition"), "condition",
                                      pa.array(names * n, pa.string())))
    report = validate_predictions([p], gt)
    assert [i.code for i in report.issues] == ["unknown_condition"], report.issues
    assert hint in report.issues[0].message and "correct" in report.issues[0].fix
    r = CliRunner().invoke(main, ["score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "unknown_condition" in r.output


def test_condition_list_matches_the_harness() -> None:
    from spvtp_bench.harness.prompts import CONDITIONS
    from spvtp_bench.submission import KNOWN_CONDITIONS

    assert tuple(KNOWN_CONDITIONS) == tuple(CONDITIONS)


def test_zero_row_file_is_refused(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    p = write_predictions(tmp_path / "p.parquet", [], np.zeros((0, 16, 10)), gt.protocol_id, "oracle")
    assert codes_of([p], tiny_gt) == ["no_rows"]
    r = CliRunner().invoke(main, ["score", str(p), "--gt", str(tiny_gt), "--allow-partial", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "no_rows" in r.output and "Traceback" not in r.output
    full = good_file(tiny_gt, tmp_path / "full.parquet")
    assert validate_predictions([full, p], gt).ok  # an empty shard beside full files is fine


def test_model_clash_is_reported_first(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    a = write_predictions(tmp_path / "a.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "model-a", seed=0)
    b = write_predictions(tmp_path / "b.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "model-b", seed=0)
    report = validate_predictions([a, b], gt)
    assert report.issues[0].code == "model_mismatch" and "model-a, model-b" in report.issues[0].message
    assert "duplicate_ids" not in [i.code for i in report.issues]


def test_variants_are_refused_by_name_not_as_duplicates(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    files = [write_predictions(tmp_path / f"{v}.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "tiny-mlp", seed=0,
                               variant=v) for v in ("bbox", "point")]
    report = validate_predictions(files, gt)
    assert [i.code for i in report.issues] == ["variant_mismatch"]
    assert "bbox, point" in report.issues[0].message
    old = write_predictions(tmp_path / "old.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "tiny-mlp", seed=1)
    report = validate_predictions([files[0], old], gt)
    assert [i.code for i in report.issues] == ["variant_mismatch"] and "(not recorded)" in report.issues[0].message
    opts = [write_predictions(tmp_path / f"k{k}.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "knn", seed=k,
                              variant="bbox", predictor_options={"k": k}) for k in (1, 5)]
    assert [i.code for i in validate_predictions(opts, gt).issues] == ["model_mismatch"]
    bad = with_metadata(good_file(tiny_gt, tmp_path / "bad.parquet"), **{"spvtp.predictor_options": "[1, 2]"})
    assert codes_of([bad], tiny_gt) == ["missing_metadata"]
    r = CliRunner().invoke(main, ["score", *map(str, files), "--gt", str(tiny_gt), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "variant_mismatch" in r.output and "duplicate" not in r.output


# ----------------------------------------------------------------------------------------------------------
# text metadata: one printable line of bounded length, and messages that never repeat a long value

BAD_TEXT = [
    ("spvtp.model", "zz\n\\input{/etc/passwd}\n%"),
    ("spvtp.model", "nul\x00byte"),
    ("spvtp.model", "tab\tname"),
    ("spvtp.model", "line\u2028separator"),
    ("spvtp.model", "bidi\u202eoverride"),
    ("spvtp.model", "m" * 201),
    ("spvtp.variant", "bbox\n"),
    ("spvtp.notes", "two\nlines"),
    ("spvtp.notes", "n" * 10_001),
    ("spvtp.predictor_options", '{"path":"a\\nb"}'),  # a newline inside one of the options (JSON-escaped)
    ("spvtp.tool_version", "0.1\r"),
]


@pytest.mark.parametrize("key, value", BAD_TEXT, ids=[f"{k.split('.')[1]}-{i}" for i, (k, _) in enumerate(BAD_TEXT)])
def test_control_characters_and_long_text_in_metadata_are_refused(tiny_gt: Path, tmp_path: Path, key: str,
                                                                  value: str) -> None:
    p = with_metadata(good_file(tiny_gt, tmp_path / "p.parquet"), **{key: value})
    report = validate_predictions([p], load_gt(tiny_gt))
    assert [i.code for i in report.issues] == ["bad_text"], report.issues
    assert key in report.issues[0].message and "\n" not in report.issues[0].line()
    r = CliRunner().invoke(main, ["validate", str(p), "--gt", str(tiny_gt)])
    assert r.exit_code == 1 and "[bad_text]" in r.output and value not in r.output
    r = CliRunner().invoke(main, ["score", str(p), "--gt", str(tiny_gt), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "bad_text" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "out" / "all" / "summary.json").exists()


@pytest.mark.parametrize("key, value", [("spvtp.model", "m" * 200), ("spvtp.model", "modèle ü 模型"),
                                        ("spvtp.notes", "n" * 10_000), ("spvtp.notes", '{"seed": 0, "variant": "bbox"}')],
                         ids=["model-at-limit", "model-unicode", "notes-at-limit", "runner-notes"])
def test_printable_text_up_to_the_limit_is_accepted(tiny_gt: Path, tmp_path: Path, key: str, value: str) -> None:
    p = with_metadata(good_file(tiny_gt, tmp_path / "p.parquet"), **{key: value})
    assert codes_of([p], tiny_gt) == []


@pytest.mark.parametrize("kw", [{"model": "a\nb"}, {"notes": "x\x00y"}, {"model": "m" * 201},
                                {"predictor_options": {"k": "a\u2029b"}}, {"condition": "correct\n"}],
                         ids=["model-newline", "notes-nul", "model-long", "options", "condition"])
def test_write_predictions_refuses_what_validate_refuses_as_bad_text(tiny_gt: Path, tmp_path: Path,
                                                                      kw: dict[str, object]) -> None:
    gt = load_gt(tiny_gt)
    kw = {"model": "m", **kw}
    with pytest.raises(SubmissionError, match=r"\[bad_text\]"):
        write_predictions(tmp_path / "x.parquet", gt.sample_ids, gt.actions, gt.protocol_id, **kw)  # type: ignore[arg-type]
    assert not (tmp_path / "x.parquet").exists()


def test_no_validation_message_repeats_a_long_value(tiny_gt: Path, tmp_path: Path) -> None:
    """A 1 MB model name, condition and sample id: every message quotes at most ~200 characters of each."""
    gt = load_gt(tiny_gt)
    huge = "x" * 1_000_000
    a = with_metadata(good_file(tiny_gt, tmp_path / "a.parquet", seed=0), **{"spvtp.model": huge + "a"})
    b = with_metadata(good_file(tiny_gt, tmp_path / "b.parquet", seed=0), **{"spvtp.model": huge + "b",
                                                                              "spvtp.variant": huge})
    c = write_predictions(tmp_path / "c.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m", condition="correct")

    def f(t: pa.Table) -> pa.Table:
        ids = t.column("sample_id").to_pylist()
        ids[0] = huge
        conds = ["correct"] * t.num_rows
        conds[1] = "y" * 1_000_000
        t = t.set_column(0, "sample_id", pa.array(ids, pa.string()))
        return t.set_column(t.column_names.index("condition"), "condition", pa.array(conds, pa.string()))

    rewrite(c, f)
    for paths in ([a, b], [a], [c]):
        report = validate_predictions(paths, gt)
        assert report.issues
        for issue in report.issues:
            assert len(issue.line()) < 2_000, (issue.code, len(issue.line()))
    c2 = write_predictions(tmp_path / "c2.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m")
    rewrite(c2, lambda t: t.set_column(0, "sample_id", pa.array([huge, *t.column("sample_id").to_pylist()[1:]])))
    (extra,) = [i for i in validate_predictions([c2], gt).issues if i.code == "extra_ids"]
    assert extra.examples[0].startswith("'xxx") and "more characters" in extra.examples[0]
    r = CliRunner().invoke(main, ["score", str(a), str(b), "--gt", str(tiny_gt), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and len(r.output) < 3_000


# ----------------------------------------------------------------------------------------------------------
# one result, two files: interventions' correct.parquet beside seed0.parquet


def test_identical_rows_in_two_files_are_one_result(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    d = tmp_path / "preds"
    acts = gt.actions.astype(np.float64) + 0.001
    seed0 = write_predictions(d / "seed0.parquet", gt.sample_ids, acts, gt.protocol_id, "ridge", seed=0,
                              condition="correct", variant="bbox")
    correct = write_predictions(d / "correct.parquet", gt.sample_ids, acts, gt.protocol_id, "ridge", seed=0,
                                condition="correct", variant="bbox", notes='{"condition": "correct"}')
    swap = write_predictions(d / "swap.parquet", gt.sample_ids, acts + 0.01, gt.protocol_id, "ridge", seed=0,
                             condition="swap", variant="bbox")
    report = validate_predictions([correct, seed0, swap], gt)
    assert report.ok, report.issues
    assert report.notes == [f"{seed0} repeats {len(gt.sample_ids)} rows of {correct} with identical values "
                            "(condition=correct, seed=0): counted once"]
    r = CliRunner().invoke(main, ["validate", str(d), "--gt", str(tiny_gt)])
    assert r.exit_code == 0 and "counted once" in r.output, r.output
    r = CliRunner().invoke(main, ["score", str(d), "--gt", str(tiny_gt), "--out", str(tmp_path / "both"), "--no-phases"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["score", str(seed0), str(swap), "--gt", str(tiny_gt), "--out", str(tmp_path / "one"),
                                  "--no-phases"])
    both = json.loads((tmp_path / "both" / "all" / "summary.json").read_text())
    one = json.loads((tmp_path / "one" / "all" / "summary.json").read_text())
    assert both["per_condition"] == one["per_condition"] and both["seeds"] == [0]


def test_different_rows_in_two_files_name_the_files_to_choose_from(tiny_gt: Path, tmp_path: Path) -> None:
    gt = load_gt(tiny_gt)
    acts = gt.actions.astype(np.float64)
    seed0 = write_predictions(tmp_path / "seed0.parquet", gt.sample_ids, acts, gt.protocol_id, "ridge", seed=0)
    acts2 = acts.copy()
    acts2[3, 0, 0] += 0.01
    correct = write_predictions(tmp_path / "correct.parquet", gt.sample_ids, acts2, gt.protocol_id, "ridge", seed=0)
    (issue,) = validate_predictions([seed0, correct], gt).issues
    assert issue.code == "duplicate_ids" and issue.count == 1 and issue.examples == [gt.sample_ids[3]]
    assert f"in {seed0} and {correct}, within condition=correct, seed=0" in issue.message
    assert "drop correct.parquet or seed0.parquet" in issue.fix and issue.file == str(correct)
    other_seed = write_predictions(tmp_path / "seed1.parquet", gt.sample_ids, acts2, gt.protocol_id, "ridge", seed=1)
    assert validate_predictions([seed0, other_seed], gt).ok  # another seed is another result


def test_every_validation_code_is_documented() -> None:
    """A code that ``validate`` can report (``bad_text`` say) has a row in protocols/predictions.md's table."""
    import re

    import spvtp_bench.submission.validate as submission

    source = Path(submission.__file__).read_text()
    codes = set(re.findall(r'Issue\(\s*"([a-z_]+)"', source)) | {c for c, _, _ in submission.CONTRACT_RULES}
    doc = (Path(__file__).resolve().parents[1] / "protocols" / "predictions.md").read_text()
    documented = set(re.findall(r"^\| `([a-z_]+)` \|", doc, flags=re.M))
    assert "bad_text" in codes and codes <= documented, sorted(codes - documented)
