"""Shared fixtures: one tiny synthetic EgoSPT root per test session, plus helpers to damage copies."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from spvtp_bench.protocol import manifest_for_root, write_manifest
from spvtp_bench.synth import generate


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny synthetic dataset (seed 0). Treat as read-only; use `tiny_copy` to modify."""
    return generate(tmp_path_factory.mktemp("synth") / "tiny", scale="tiny", seed=0)


@pytest.fixture(scope="session")
def tiny_manifest_path(tiny_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("manifest") / "split_manifest.json"
    write_manifest(manifest_for_root(tiny_root, seed=42, val_ratio=0.1), path)
    return path


@pytest.fixture()
def tiny_copy(tiny_root: Path, tmp_path: Path) -> Path:
    """A private copy of the tiny dataset that a test may damage."""
    dst = tmp_path / "copy"
    shutil.copytree(tiny_root, dst)
    return dst
