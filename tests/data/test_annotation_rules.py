"""The annotation rules hold in every command, not only in `check`.

A conflicting duplicate entry and a `video` field naming another episode make their episode unusable in the
loader itself, so `check`, `split`, `stats` and `gt` (and the dataset) all skip or refuse it for the same
reason; identical duplicates count once; a schema-rejected entry reports its schema error only.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.check import check_data_root
from spvtp_bench.data.episodes import scan_data_root
from spvtp_bench.data.layout import EpisodeKey
from spvtp_bench.protocol import load_manifest, manifest_for_root


def _edit(root: Path, fn: Callable[[dict], None]) -> None:
    p = root / "annotations_merged.json"
    data = json.loads(p.read_text())
    fn(data)
    p.write_text(json.dumps(data))


def _raw_key(root: Path, key: str) -> str:
    """The synthetic generator keys entries by the relative video path, as the annotation tool does."""
    raw = EpisodeKey.parse(key).rel_video
    assert raw in json.loads((root / "annotations_merged.json").read_text())
    return raw


def conflicting_duplicate(root: Path, key: str) -> None:
    """A second entry for the episode, under its plain episode key, with another object box."""
    raw = _raw_key(root, key)

    def f(d: dict) -> None:
        e = json.loads(json.dumps(d[raw]))
        x1, y1, x2, y2 = e["object"]
        e["object"] = e["boxes"][0] = [x1 + 1.0, y1, x2, y2]
        d[key] = e

    _edit(root, f)


def video_names_another_episode(root: Path, key: str) -> None:
    raw = _raw_key(root, key)
    other = EpisodeKey.parse(key)
    other = EpisodeKey(other.scene, other.task, other.episode + "9")
    _edit(root, lambda d: d[raw].__setitem__("video", other.rel_video))


DEFECTS = [(conflicting_duplicate, "annotation_conflict"), (video_names_another_episode, "name_mismatch")]
IDS = [d.__name__ for d, _ in DEFECTS]


def _a_val_key(manifest_path: Path) -> str:
    return load_manifest(manifest_path).keys("val")[0]


@pytest.mark.parametrize("defect, code", DEFECTS, ids=IDS)
def test_check_reports_it_against_the_episode(tiny_copy: Path, tiny_manifest_path: Path,
                                              defect: Callable[[Path, str], None], code: str) -> None:
    key = _a_val_key(tiny_manifest_path)
    defect(tiny_copy, key)
    report = check_data_root(tiny_copy)
    assert [(p.key, p.code) for p in report.problems] == [(key, code)], [p.line() for p in report.problems]
    assert report.n_usable == 17
    r = CliRunner().invoke(main, ["check", str(tiny_copy)])
    assert r.exit_code == 1 and f"{key}: [{code}]" in r.output


@pytest.mark.parametrize("defect, code", DEFECTS, ids=IDS)
def test_split_leaves_the_episode_out_and_says_why(tiny_copy: Path, tiny_manifest_path: Path, tmp_path: Path,
                                                   defect: Callable[[Path, str], None], code: str,
                                                   caplog: pytest.LogCaptureFixture) -> None:
    key = _a_val_key(tiny_manifest_path)
    defect(tiny_copy, key)
    with caplog.at_level(logging.WARNING, logger="spvtp_bench.data"):
        m = manifest_for_root(tiny_copy, seed=42, val_ratio=0.1)
    assert key not in m.keys("all") and len(m.keys("all")) == 17
    assert f"{key}: [{code}]" in caplog.text
    out = tmp_path / "m.json"
    r = CliRunner().invoke(main, ["split", str(tiny_copy), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert key not in load_manifest(out).keys("all")


@pytest.mark.parametrize("defect, code", DEFECTS, ids=IDS)
def test_stats_skip_the_episode(tiny_copy: Path, tiny_manifest_path: Path, tmp_path: Path,
                                defect: Callable[[Path, str], None], code: str) -> None:
    key = _a_val_key(tiny_manifest_path)
    defect(tiny_copy, key)
    out = tmp_path / "stats"
    r = CliRunner().invoke(main, ["stats", str(tiny_copy), "--manifest", str(tiny_manifest_path), "--out", str(out),
                                  "--no-images"])
    assert r.exit_code == 0, r.output
    eps = pd.read_csv(out / "episode_stats.csv")
    assert key not in set(eps.episode_key) and len(eps) == 17
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"]["total"] == 17 and summary["episodes"]["skipped_or_problems"] == 1


@pytest.mark.parametrize("defect, code", DEFECTS, ids=IDS)
def test_gt_refuses_an_unusable_validation_episode(tiny_copy: Path, tiny_manifest_path: Path, tmp_path: Path,
                                                   defect: Callable[[Path, str], None], code: str) -> None:
    key = _a_val_key(tiny_manifest_path)
    defect(tiny_copy, key)
    r = CliRunner().invoke(main, ["gt", str(tiny_copy), "--manifest", str(tiny_manifest_path),
                                  "--out", str(tmp_path / "gt"), "--no-register"])
    assert r.exit_code == 2, r.output
    assert "validation episode(s) are unusable" in r.output and f"[{code}]" in r.output
    assert "Traceback" not in r.output and not (tmp_path / "gt" / "protocol.json").exists()


def test_identical_duplicates_count_once(tiny_copy: Path, tiny_root: Path) -> None:
    """The same entry under the video path and the episode key names one episode, with one prompt."""
    key = scan_data_root(tiny_root).episodes[0].key
    raw = _raw_key(tiny_copy, str(key))
    _edit(tiny_copy, lambda d: d.__setitem__(str(key), dict(d[raw])))
    report = check_data_root(tiny_copy)
    assert report.ok, [p.line() for p in report.problems]
    assert report.n_usable == 18


def test_schema_error_is_the_only_problem_reported(tiny_copy: Path, tiny_root: Path) -> None:
    """No extra `[prompt_missing] no entry` for an episode whose entry the schema rejected."""
    key = str(scan_data_root(tiny_root).episodes[0].key)
    raw = _raw_key(tiny_copy, key)
    _edit(tiny_copy, lambda d: d[raw].__setitem__("boxes", [[1, 2, 3, 4]]))
    report = check_data_root(tiny_copy)
    assert [(p.key, p.code) for p in report.problems] == [(key, "annotation_invalid")], \
        [p.line() for p in report.problems]
    assert "boxes" in report.problems[0].what


def test_schema_message_quotes_at_most_a_few_hundred_characters(tiny_copy: Path, tiny_root: Path) -> None:
    key = str(scan_data_root(tiny_root).episodes[0].key)
    raw = _raw_key(tiny_copy, key)
    _edit(tiny_copy, lambda d: d[raw].__setitem__("object", "x" * 100_000))
    (p,) = check_data_root(tiny_copy).problems
    assert p.code == "annotation_invalid" and len(p.line()) < 1000
