"""The committed reference results and the README passages quoting them come from the code under test."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from spvtp_bench import reference
from spvtp_bench.metrics.core import METRIC_KEYS
from tests.helpers import protocol_change_note

REFERENCE = Path(__file__).resolve().parents[1] / "reference_results"
README = Path(__file__).resolve().parents[1] / "README.md"
IGNORED = {"tool_version"}  # bumps with every release; everything else must regenerate identically


def assert_same(got: Any, ref: Any, where: str) -> None:
    if isinstance(ref, dict):
        assert isinstance(got, dict) and set(got) - IGNORED == set(ref) - IGNORED, where
        for k in ref:
            if k not in IGNORED:
                assert_same(got[k], ref[k], f"{where}.{k}")
    elif isinstance(ref, list):
        assert isinstance(got, list) and len(got) == len(ref), where
        for i, (g, r) in enumerate(zip(got, ref)):
            assert_same(g, r, f"{where}[{i}]")
    elif isinstance(ref, float) or isinstance(got, float):
        assert math.isclose(got, ref, rel_tol=1e-9, abs_tol=1e-12), (where, got, ref)
    else:
        assert got == ref, (where, got, ref)


def test_tiny_reference_regenerates_from_the_code(tiny_root: Path, tmp_path: Path) -> None:
    """Regenerate with: spvtp-bench reference --scale tiny --work /tmp/ref-tiny"""
    work = tmp_path / "work"
    work.mkdir()
    (work / "egospt-tiny").symlink_to(tiny_root)  # the session's synthetic data (same seed, same bytes)
    lines: list[str] = []
    dest = reference.regenerate("tiny", work, reference_root=tmp_path / "ref", protocols_root=None, echo=lines.append)
    assert any("reusing synthetic EgoSPT" in line for line in lines)
    committed = sorted(p.relative_to(REFERENCE / "synthetic-tiny") for p in (REFERENCE / "synthetic-tiny").rglob("*.json"))
    produced = sorted(p.relative_to(dest) for p in dest.rglob("*.json"))
    assert committed == produced
    for rel in committed:
        if rel.name == "timing.json":
            continue  # wall-clock, for the record only
        got_id = json.loads((dest / rel).read_text()).get("protocol_id")
        assert got_id == json.loads((REFERENCE / "synthetic-tiny" / rel).read_text()).get("protocol_id"), protocol_change_note()
        assert_same(json.loads((dest / rel).read_text()), json.loads((REFERENCE / "synthetic-tiny" / rel).read_text()),
                    str(rel))


def test_readme_blocks_are_the_rendering_of_the_committed_results() -> None:
    """Regenerate with: spvtp-bench reference --scale small --work /tmp/ref-small --readme-only --readme README.md"""
    in_readme = reference.read_blocks(README.read_text(encoding="utf-8"))
    expected = reference.readme_blocks(REFERENCE)
    assert {"reference-small", "interventions-small", "stats-small", "spot-small", "spot-finding-small"} <= set(expected)
    assert set(in_readme) == set(expected)
    for name, text in expected.items():
        assert in_readme[name] == text, f"README block {name!r} is stale"


def test_update_readme_rewrites_only_generated_blocks(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- generated:reference-small -->\nold table\n<!-- /generated -->\noutro\n"
                      "<!-- generated:unknown-block -->\nkeep me\n<!-- /generated -->\n")
    assert reference.update_readme(readme, REFERENCE) == ["reference-small"]
    text = readme.read_text()
    assert text.startswith("intro\n") and "outro\n" in text and "old table" not in text and "keep me" in text
    assert reference.read_blocks(text)["reference-small"] == reference.reference_table(REFERENCE / "synthetic-small")


@pytest.mark.parametrize("scale", ["small", "full"])
def test_committed_scales_are_complete(scale: str) -> None:
    folder = REFERENCE / f"synthetic-{scale}"
    files = sorted(p.stem for p in folder.glob("*.json"))
    assert files == sorted([*reference.TABLE_LABELS, "stats", "timing"])
    n_val = json.loads((folder / "stats.json").read_text())["samples"]["val"]
    for name in reference.TABLE_LABELS:
        s = json.loads((folder / f"{name}.json").read_text())
        assert set(s["metrics"]) == set(METRIC_KEYS) and s["metrics"]["n_samples"] == n_val


def test_small_intervention_reference_shows_prompt_dependence() -> None:
    s = json.loads((REFERENCE / "synthetic-small" / "interventions" / "prompt-retrieval.json").read_text())
    fde = {c: v["metrics"]["fde_cm"] for c, v in s["per_condition"].items()}
    assert len(fde) == 14
    assert fde["correct"] < fde["shuffle-object"] < fde["swap"] and fde["correct"] < fde["shuffle-target"] < fde["swap"]
    assert fde["jitter-0.02"] < fde["jitter-0.05"] < fde["jitter-0.10"] < fde["jitter-0.20"]
    assert fde["missing-object"] < fde["missing-target"]
