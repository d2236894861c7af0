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


@pytest.fixture(scope="session", autouse=True)
def private_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Keep the ground-truth registry and frame cache of the tests out of the user's home."""
    import os

    store = tmp_path_factory.mktemp("store")
    old = {k: os.environ.get(k) for k in ("SPVTP_HOME", "SPVTP_CACHE_DIR")}
    os.environ["SPVTP_HOME"] = str(store / "home")
    os.environ["SPVTP_CACHE_DIR"] = str(store / "cache")
    yield store
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="session")
def tiny_gt(tiny_root: Path, tiny_manifest_path: Path, tmp_path_factory: pytest.TempPathFactory, private_store: Path) -> Path:
    """The tiny protocol's ground-truth bundle (registered in the private store)."""
    from spvtp_bench.protocol import load_manifest
    from spvtp_bench.submission import build_gt

    out = tmp_path_factory.mktemp("gt") / "gt"
    build_gt(tiny_root, load_manifest(tiny_manifest_path), out)
    return out


@pytest.hookimpl(trylast=True)  # after -k and -m deselected what will not run
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Start the long sub-suites of the collected modules now, so they run beside the rest (a test module that
    defines ``start_in_background`` has one: ``tests/interop/test_python312.py``), and move their tests, which wait
    for them, to the end of the run."""
    if config.getoption("collectonly"):
        return
    started, waiting = [], []
    for item in items:
        module = getattr(item, "module", None)
        start = getattr(module, "start_in_background", None)
        if callable(start):
            waiting.append(item)
            if module not in started:
                started.append(module)
                start()
    if waiting:
        items[:] = [x for x in items if x not in waiting] + waiting
