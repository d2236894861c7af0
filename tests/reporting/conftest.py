"""Fixtures of the reporting tests: fake submissions (``fake_submissions``) and one site built from them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.reporting.fake_submissions import RESAMPLES, build_submissions


@pytest.fixture(scope="session")
def lb_submissions(tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The submissions folder described above (read-only)."""
    return build_submissions(tmp_path_factory.mktemp("lb") / "submissions", tiny_gt)


@pytest.fixture(scope="session")
def lb_built(lb_submissions: Path, tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    """The leaderboard of ``lb_submissions`` (figures on, no build time) and the folder its site is written to."""
    from spvtp_bench.reporting.leaderboard import build_leaderboard, write_site

    base = tmp_path_factory.mktemp("lbsite")
    board = build_leaderboard(lb_submissions, gt_dir=tiny_gt, resamples=RESAMPLES, cache_dir=base / "cache")
    write_site(board, base / "site")
    return board, base / "site"
