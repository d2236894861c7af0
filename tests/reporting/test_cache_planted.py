"""The leaderboard cache's ``verify_entry`` on hand-made entries: a verdict that contradicts itself and a symbolic
link anywhere in an entry are misses with a reason, never a served verdict."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from spvtp_bench.io import sha256_file
from spvtp_bench.reporting.leaderboard.cache import CACHE_VERSION, ENTRY_FILE, verify_entry

ISSUE = {"code": "missing_ids", "message": "m", "fix": "f", "file": "p.parquet", "count": 1, "examples": []}


def _entry(root: Path, ok: bool, issues: list[dict[str, Any]], files: dict[str, bytes] | None = None) -> Path:
    """An entry folder holding ``files`` and a verdict whose content hashes match them."""
    entry = root / "entry"
    for rel, data in (files or {}).items():
        (entry / rel).parent.mkdir(parents=True, exist_ok=True)
        (entry / rel).write_bytes(data)
    entry.mkdir(parents=True, exist_ok=True)
    content = {rel: sha256_file(entry / rel) for rel in (files or {})}
    (entry / ENTRY_FILE).write_text(json.dumps({"cache": CACHE_VERSION, "ok": ok, "issues": issues, "files": [],
                                                "content": content}))
    return entry


SUMMARY = {"all/summary.json": b"{}", "per_sample.parquet": b"rows"}


@pytest.mark.parametrize(("ok", "issues", "files"), [
    (True, [], SUMMARY),  # scored
    (False, [ISSUE], {}),  # refused
], ids=["scored", "refused"])
def test_a_consistent_entry_is_served(tmp_path: Path, ok: bool, issues: list, files: dict) -> None:
    v, problem = verify_entry(_entry(tmp_path, ok, issues, files))
    assert problem is None and v is not None and v["ok"] is ok


@pytest.mark.parametrize(("ok", "issues", "files"), [
    (True, [ISSUE], SUMMARY),  # "ok" with a refusal
    (False, [], SUMMARY),  # "not ok" with nothing wrong
    (False, [], {}),
], ids=["ok-with-issues", "not-ok-without-issues", "not-ok-empty"])
def test_a_verdict_that_contradicts_itself_is_a_miss(tmp_path: Path, ok: bool, issues: list, files: dict) -> None:
    v, problem = verify_entry(_entry(tmp_path, ok, issues, files))
    assert v is None and problem is not None and "contradicts itself" in problem


def test_a_file_that_is_a_link_is_a_miss_even_with_the_right_hash(tmp_path: Path) -> None:
    """The link points at a file with the recorded bytes: its hash matches, the entry is still refused."""
    entry = _entry(tmp_path, True, [], SUMMARY)
    outside = tmp_path / "outside.json"
    outside.write_bytes(b"{}")
    (entry / "all" / "summary.json").unlink()
    os.symlink(outside, entry / "all" / "summary.json")
    v, problem = verify_entry(entry)
    assert v is None and problem is not None and "all/summary.json is not a plain file" in problem


def test_a_folder_that_is_a_link_is_a_miss(tmp_path: Path) -> None:
    """A linked folder is not walked (its files would be outside the hashes): the link itself is refused."""
    entry = _entry(tmp_path, False, [ISSUE], {})
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "x.csv").write_text("1\n")
    os.symlink(tmp_path / "elsewhere", entry / "extra", target_is_directory=True)
    v, problem = verify_entry(entry)
    assert v is None and problem is not None and "extra is a symbolic link" in problem


def test_a_verdict_that_is_a_link_is_a_miss(tmp_path: Path) -> None:
    entry = _entry(tmp_path, True, [], SUMMARY)
    real = tmp_path / "verdict.json"
    (entry / ENTRY_FILE).rename(real)
    os.symlink(real, entry / ENTRY_FILE)
    v, problem = verify_entry(entry)
    assert v is None and problem is not None and f"{ENTRY_FILE} is a symbolic link" in problem
