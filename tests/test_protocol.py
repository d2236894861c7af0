"""The scene-task split manifest: determinism, coverage, no leakage, hash verification."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.layout import EpisodeKey
from spvtp_bench.errors import ConfigError, ManifestError
from spvtp_bench.protocol import build_manifest, load_manifest, n_val_tasks
from spvtp_bench.synth import synthetic_manifest

PROTOCOLS = Path(__file__).resolve().parents[1] / "protocols"


def keys(n_scenes: int = 3, n_tasks: int = 10, n_eps: int = 3) -> list[EpisodeKey]:
    return [EpisodeKey(f"s{s}", f"task{t}", f"ep{e}") for s in range(n_scenes) for t in range(n_tasks) for e in range(n_eps)]


def test_deterministic_and_seed_dependent() -> None:
    a = build_manifest(keys(), seed=42, val_ratio=0.2)
    b = build_manifest(list(reversed(keys())), seed=42, val_ratio=0.2)
    c = build_manifest(keys(), seed=7, val_ratio=0.2)
    assert a.content == b.content
    assert a.sha256 != c.sha256
    assert a.keys("val") != c.keys("val")


def test_whole_tasks_every_scene_in_both_splits() -> None:
    m = build_manifest(keys(), seed=42, val_ratio=0.2)
    train, val = set(m.keys("train")), set(m.keys("val"))
    assert not train & val
    assert len(train) + len(val) == len(keys())
    task_split = {}
    for k in train | val:
        ek = EpisodeKey.parse(k)
        split = "val" if k in val else "train"
        assert task_split.setdefault((ek.scene, ek.task), split) == split  # no task straddles
    for s in ("s0", "s1", "s2"):
        assert s in m.content["train"]["scenes"] and s in m.content["val"]["scenes"]
        assert len(m.content["val"]["tasks"][s]) == 2  # floor(0.2 * 10) tasks


@pytest.mark.parametrize(
    "n, ratio, expected",
    [(45, 0.1, 4), (49, 0.1, 4), (50, 0.1, 5), (3, 0.1, 1), (2, 0.9, 1), (10, 0.25, 2), (100, 0.29, 29), (20, 0.1, 2)],
    ids=["paper-45", "49-floors", "50", "min-one", "max-n-minus-1", "floor-not-round", "float-product", "exact"],
)
def test_n_val_tasks(n: int, ratio: float, expected: int) -> None:
    """The paper's rule: floor(ratio * n_tasks), at least one task, at most n_tasks - 1."""
    assert n_val_tasks(n, ratio) == expected


def test_paper_task_counts_give_its_split_sizes() -> None:
    """45 tasks per scene at ratio 0.1 -> 4 validation tasks per scene, 12 in all.

    The paper's per-scene episode counts (931 / 919 / 991 over 45 tasks, i.e. 20-21, 20-21 and 22-23 episodes per
    task) then allow 248-257 validation episodes; the paper reports 257. Rounding half up (the old rule) would give
    5 tasks per scene and at least 310 episodes, which the paper's 257 rules out.
    """
    per_task = {"scene1": (931, 45), "scene2": (919, 45), "scene3": (991, 45)}
    lo = hi = 0
    for n_eps, n_tasks in per_task.values():
        k = n_val_tasks(n_tasks, 0.1)
        assert k == 4
        base, extra = divmod(n_eps, n_tasks)
        lo += k * base
        hi += k * base + min(k, extra)
    assert lo <= 257 <= hi
    assert 5 * (20 + 20 + 22) > 257  # the old half-up rule cannot give the paper's size
    full = synthetic_manifest("full")
    assert {s: len(t) for s, t in full.content["val"]["tasks"].items()} == {"scene1": 4, "scene2": 4, "scene3": 4}
    assert lo <= full.content["n_episodes"]["val"] <= hi
    assert full.content["params"]["rule"] == "scene-task, v2"


def test_scene_with_one_task_is_refused() -> None:
    with pytest.raises(ConfigError, match="at least 2"):
        build_manifest([EpisodeKey("s", "t", "e0"), EpisodeKey("s", "t", "e1")])


def test_hash_verified_on_load(tmp_path: Path, tiny_manifest_path: Path) -> None:
    m = load_manifest(tiny_manifest_path)
    data = json.loads(tiny_manifest_path.read_text())
    data["val"]["episodes"] = data["val"]["episodes"][1:]
    bad = tmp_path / "edited.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(ManifestError, match="hash mismatch"):
        load_manifest(bad)
    r = CliRunner().invoke(main, ["stats", str(tmp_path), "--manifest", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "hash mismatch" in r.output and "Traceback" not in r.output
    assert m.sha256 == data["sha256"]


def test_overlap_refused_even_with_matching_hash(tmp_path: Path, tiny_manifest_path: Path) -> None:
    from spvtp_bench.data.manifest import _hash_content

    data = json.loads(tiny_manifest_path.read_text())
    data["val"]["episodes"].append(data["train"]["episodes"][0])
    data["sha256"] = _hash_content(data)
    p = tmp_path / "overlap.json"
    p.write_text(json.dumps(data))
    with pytest.raises(ManifestError, match="both splits"):
        load_manifest(p)


def test_frozen_synthetic_manifests_are_current(tiny_manifest_path: Path) -> None:
    """Regenerate with: spvtp-bench reference --scale <scale> ... (or spvtp_bench.reference.freeze_manifest(scale))"""
    def split_of(content: dict) -> dict:  # everything but the version of the tool that froze it
        return {k: v for k, v in content.items() if k != "created_with"}

    for scale in ("tiny", "small", "full"):
        frozen = load_manifest(PROTOCOLS / f"synthetic-{scale}" / "split_manifest.json")
        assert split_of(frozen.content) == split_of(synthetic_manifest(scale).content)
        assert frozen.content["sha256"] == synthetic_manifest(scale).content["sha256"]
    assert split_of(load_manifest(tiny_manifest_path).content) == split_of(
        load_manifest(PROTOCOLS / "synthetic-tiny" / "split_manifest.json").content)


def test_freezing_again_keeps_a_frozen_manifest_of_the_same_split(tmp_path: Path) -> None:
    from spvtp_bench.reference import freeze_manifest

    path = freeze_manifest("tiny", tmp_path)
    doc = json.loads(path.read_text())
    doc["created_with"] = "spvtp-bench 0.0.1"  # frozen by an older version: the same split
    path.write_text(json.dumps(doc))
    before = path.read_bytes()
    assert freeze_manifest("tiny", tmp_path) == path and path.read_bytes() == before
    from spvtp_bench.data.layout import EpisodeKey
    from spvtp_bench.protocol import build_manifest, write_manifest

    keys = [EpisodeKey.parse(k) for k in (*doc["train"]["episodes"], *doc["val"]["episodes"])]
    write_manifest(build_manifest(keys, seed=7, val_ratio=0.3), path)  # a valid manifest of another split
    assert load_manifest(path).sha256 != synthetic_manifest("tiny").sha256
    freeze_manifest("tiny", tmp_path)
    assert load_manifest(path).content == synthetic_manifest("tiny").content
    doc["val"]["episodes"] = doc["val"]["episodes"][1:]  # an edited manifest (its hash broken): written anew
    path.write_text(json.dumps(doc))
    freeze_manifest("tiny", tmp_path)
    assert load_manifest(path).content == synthetic_manifest("tiny").content


def test_split_cli(tiny_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    r = CliRunner().invoke(main, ["split", str(tiny_root), "--seed", "42", "--val-ratio", "0.1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert load_manifest(out).content["n_episodes"] == {"train": 12, "val": 6}
    r = CliRunner().invoke(main, ["split", str(tiny_root), "--val-ratio", "1.5", "--out", str(out)])
    assert r.exit_code == 2 and "val ratio" in r.output


def test_protocol_schemas_match_the_packaged_ones() -> None:
    """protocols/*.schema.json are the published copies of spvtp_bench/schemas/ (cp spvtp_bench/schemas/*.json protocols/)."""
    packaged = Path(__file__).resolve().parents[1] / "spvtp_bench" / "schemas"
    names = sorted(p.name for p in packaged.glob("*.schema.json"))
    assert names == ["annotations.schema.json", "paper-table.schema.json", "predictions-metadata.schema.json",
                     "submission.schema.json", "summary.schema.json"]
    for name in names:
        assert (PROTOCOLS / name).read_bytes() == (packaged / name).read_bytes(), name
