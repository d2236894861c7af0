"""Attack round 3 (issue 25, section 1) on what lies below every command: JSON a user hands us (nesting depth,
repeated keys), paths judged through their links, caches and outputs that would land in a data root, and the
annotations file.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.errors import OutputError
from spvtp_bench.io import (
    MAX_JSON_DEPTH,
    JSONShapeError,
    json_depth,
    loads_json,
    protected_root,
    refuse_cache_location,
    refuse_output_over_inputs,
    refuse_protected_output,
)


def one_error_line(code: int, output: str) -> str:
    lines = output.strip().splitlines()
    assert code == 2 and "Traceback" not in output, output
    assert len(lines) == 1 and lines[0].startswith("error: "), output
    return lines[0]


# ---- JSON a user hands us -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("text", "depth"), [
    ("1", 0), ('"[[[["', 0), ("[]", 1), ('{"a": [{}]}', 3), ('["]\\"[", [[]]]', 3), ('{"k\\\\": ["}"]}', 2),
], ids=["scalar", "brackets-in-a-string", "list", "mixed", "escaped-quote", "escaped-backslash"])
def test_json_depth_counts_brackets_outside_strings(text: str, depth: int) -> None:
    assert json_depth(text) == depth
    assert json_depth(text) == _reference_depth(json.loads(text))


def _reference_depth(value: object) -> int:
    """The slow, obvious depth of a parsed (shallow) JSON value."""
    if isinstance(value, dict):
        return 1 + max((_reference_depth(v) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((_reference_depth(v) for v in value), default=0)
    return 0


def test_deep_json_is_refused_without_recursion() -> None:
    """4,900 nested lists in 9,806 characters once ended in a RecursionError traceback (json itself recurses)."""
    deep = '{"a":' + "[" * 4900 + "]" * 4900 + "}"
    assert len(deep) == 9806
    with pytest.raises(JSONShapeError, match=f"nested more than {MAX_JSON_DEPTH} levels deep"):
        loads_json(deep)
    with pytest.raises(JSONShapeError):
        loads_json("[" * 200_000)  # not even valid JSON: refused before the parser sees it
    ok = "[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH
    assert json_depth(ok) == MAX_JSON_DEPTH and loads_json(ok) is not None


def test_repeated_keys_are_refused_naming_the_key() -> None:
    assert loads_json('{"a": 1, "a": 2}') == {"a": 2}  # json's own rule, unless asked
    with pytest.raises(JSONShapeError, match="the key 'a' appears twice") as err:
        loads_json('{"b": {"a": 1, "a": 2}}', unique_keys=True)
    assert err.value.key == "a"
    long_key = "k" * 100_000
    with pytest.raises(JSONShapeError) as err:
        loads_json(json.dumps({"x": 1}).replace('"x"', f'"{long_key}": 0, "{long_key}"'), unique_keys=True)
    assert len(str(err.value)) < 300  # the key is quoted, not repeated


def test_duplicate_annotation_keys_are_refused_by_every_command(tiny_copy: Path, tiny_manifest_path: Path,
                                                               tmp_path: Path) -> None:
    """An exact duplicate key in annotations_merged.json was accepted by check, split, stats and gt (last wins)."""
    ann = tiny_copy / "annotations_merged.json"
    data = json.loads(ann.read_text())
    key = next(iter(data))
    changed = {**data[key], "object": [1.0, 1.0, 2.0, 2.0]}
    ann.write_text("{" + json.dumps(key) + ": " + json.dumps(changed) + ", " + ann.read_text().strip()[1:])
    for args in (["check", tiny_copy], ["split", tiny_copy, "--out", tmp_path / "m.json"],
                 ["stats", tiny_copy, "--manifest", tiny_manifest_path, "--out", tmp_path / "stats"],
                 ["gt", tiny_copy, "--manifest", tiny_manifest_path, "--out", tmp_path / "gt", "--no-register"]):
        r = CliRunner().invoke(main, [str(a) for a in args])
        line = one_error_line(r.exit_code, r.output)
        assert f"the key {key!r} appears twice" in line and "keep one entry per key" in line, (args[0], line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy"]  # nothing written


def test_deeply_nested_annotations_are_one_line(tiny_copy: Path) -> None:
    (tiny_copy / "annotations_merged.json").write_text('{"a": ' + "[" * 5000 + "]" * 5000 + "}")
    r = CliRunner().invoke(main, ["check", str(tiny_copy)])
    assert "nested more than 32 levels deep" in one_error_line(r.exit_code, r.output)


# ---- paths through links ------------------------------------------------------------------------------------


def test_protected_root_resolves_links(tiny_root: Path, tiny_gt: Path, tmp_path: Path) -> None:
    into_root = tmp_path / "link"
    into_root.symlink_to(next(p for p in tiny_root.iterdir() if p.is_dir()))
    assert protected_root(into_root / "p.parquet") == Path(os.path.realpath(tiny_root))
    with pytest.raises(OutputError, match="EgoSPT data root"):
        refuse_protected_output(into_root / "p.parquet", "predictions")
    # a link inside a bundle that points out of it: writing would replace the link, in the bundle
    outside = tmp_path / "elsewhere.json"
    bundle = tmp_path / "gt"
    shutil.copytree(tiny_gt, bundle)
    (bundle / "out.json").symlink_to(outside)
    with pytest.raises(OutputError, match="ground-truth bundle"):
        refuse_protected_output(bundle / "out.json")
    assert protected_root(tmp_path / "plain" / "p.parquet") is None


def test_predict_and_score_never_write_through_a_link_into_a_data_root_or_bundle(
        tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    before = sorted(str(p) for p in tiny_root.rglob("*"))
    link = tmp_path / "link"
    link.symlink_to(next(p for p in tiny_root.iterdir() if p.is_dir()))
    r = CliRunner().invoke(main, ["predict", "--predictor", "zero-motion", "--data-root", str(tiny_root), "--manifest",
                                  str(tiny_manifest_path), "--quiet", "--cache-dir", str(tmp_path / "c"),
                                  "--out", str(link / "p.parquet")])
    assert "EgoSPT data root" in one_error_line(r.exit_code, r.output)
    from spvtp_bench.submission import load_gt, write_predictions

    gt = load_gt(tiny_gt)
    preds = write_predictions(tmp_path / "p.parquet", gt.sample_ids, gt.actions, gt.protocol_id, "m", seed=0)
    glink = tmp_path / "glink"
    glink.symlink_to(tiny_gt)
    r = CliRunner().invoke(main, ["score", str(preds), "--gt", str(tiny_gt), "--out", str(glink / "eval")])
    assert "ground-truth bundle" in one_error_line(r.exit_code, r.output)
    assert not (tiny_gt / "eval").exists()
    assert sorted(str(p) for p in tiny_root.rglob("*")) == before


def test_gt_never_writes_through_a_link_into_a_data_root(tiny_root: Path, tiny_manifest_path: Path,
                                                          tmp_path: Path) -> None:
    link = tmp_path / "link"
    link.symlink_to(next(p for p in tiny_root.iterdir() if p.is_dir()))
    r = CliRunner().invoke(main, ["gt", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out",
                                  str(link / "gt"), "--no-register"])
    assert "EgoSPT data root" in one_error_line(r.exit_code, r.output)
    assert not (link / "gt").exists()


def test_inputs_inside_a_replaced_folder_are_refused(tiny_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    inside = out / "data"
    inside.mkdir(parents=True)
    refuse_output_over_inputs(out, [inside], "dataset")  # writing into a folder that holds an input is fine ...
    with pytest.raises(OutputError, match="the input .*data lies inside it"):  # ... replacing it is not
        refuse_output_over_inputs(out, [inside], "dataset", replaces_folder=True)
    link = tmp_path / "alias"
    link.symlink_to(out)
    with pytest.raises(OutputError, match="lies inside it"):
        refuse_output_over_inputs(link, [inside], "dataset", replaces_folder=True)
    with pytest.raises(OutputError, match="into the input folder"):
        refuse_output_over_inputs(inside / "x", [link], "dataset")


def test_gt_refuses_an_out_that_holds_its_manifest(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "gt"
    out.mkdir()
    (out / "protocol.json").write_text("{}")  # an (unreadable) bundle: replaced only with --overwrite
    manifest = out / "split_manifest.json"
    shutil.copy(tiny_manifest_path, manifest)
    r = CliRunner().invoke(main, ["gt", str(tiny_root), "--manifest", str(manifest), "--out", str(out),
                                  "--no-register", "--overwrite"])
    assert "lies inside it" in one_error_line(r.exit_code, r.output)
    assert sorted(p.name for p in out.iterdir()) == ["protocol.json", "split_manifest.json"]


# ---- caches -----------------------------------------------------------------------------------------------------


def test_a_frame_cache_inside_a_data_root_or_bundle_is_refused(tiny_root: Path, tiny_manifest_path: Path,
                                                               tiny_gt: Path, tmp_path: Path) -> None:
    before = sorted(str(p) for p in tiny_root.rglob("*"))
    for cache, kind in ((tiny_root / "cache", "an EgoSPT data root"), (tiny_gt / "cache", "a ground-truth bundle")):
        r = CliRunner().invoke(main, ["predict", "--predictor", "zero-motion", "--data-root", str(tiny_root),
                                      "--manifest", str(tiny_manifest_path), "--quiet", "--cache-dir", str(cache),
                                      "--out", str(tmp_path / "p.parquet")])
        line = one_error_line(r.exit_code, r.output)
        assert f"refusing to put the frame cache into {kind}" in line and "--cache-dir" in line
        assert not cache.exists()
    assert sorted(str(p) for p in tiny_root.rglob("*")) == before and not (tmp_path / "p.parquet").exists()


def test_refuse_cache_location_checks_the_folders_it_is_given(tmp_path: Path) -> None:
    subs = tmp_path / "subs"
    (subs / "b").mkdir(parents=True)
    refuse_cache_location(tmp_path / "cache", "cache", inside_of=[(subs, "the submissions folder")])
    refuse_cache_location(None, "cache")
    for bad in (subs, subs / "b" / "cache"):
        with pytest.raises(OutputError, match=r"into the submissions folder .* \(fix: choose a --cache-dir outside"):
            refuse_cache_location(bad, "cache", inside_of=[(subs, "the submissions folder")])
