"""Fixtures of the harness tests (on top of the session fixtures in tests/conftest.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from spvtp_bench.harness.runner import RunSpec
from spvtp_bench.protocol import load_manifest


@pytest.fixture()
def small_parts(monkeypatch: pytest.MonkeyPatch) -> None:
    """Parts of 16 samples, so the tiny protocol has several."""
    import spvtp_bench.harness.runner as runner

    monkeypatch.setattr(runner, "PART_SIZE", 16)


@pytest.fixture()
def spec(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> RunSpec:
    return RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), cache_dir=str(tmp_path / "cache"),
                   batch_size=8)
