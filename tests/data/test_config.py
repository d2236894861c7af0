"""Sample options are range-checked before anything is decoded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.data.config import LIMITS, SampleConfig
from spvtp_bench.data.video import DECODE_PASSES
from spvtp_bench.errors import ConfigError

OUT_OF_RANGE = [("image_size", 100_000), ("image_size", 7), ("horizon", 0), ("horizon", 10**20), ("history", -1),
                ("stride", 0), ("stride", 5000)]


@pytest.mark.parametrize("field, value", OUT_OF_RANGE, ids=[f"{f}={v}" for f, v in OUT_OF_RANGE])
def test_out_of_range_values_are_refused(field: str, value: int) -> None:
    lo, hi, option, _ = LIMITS[field]
    with pytest.raises(ConfigError) as err:
        SampleConfig(**{field: value})
    assert "out of range" in str(err.value) and f"[{lo}, {hi}]" in str(err.value) and option in str(err.value)


@pytest.mark.parametrize("value", [True, 3.0, "3", None], ids=["bool", "float", "str", "none"])
def test_non_integers_are_refused(value: object) -> None:
    with pytest.raises(ConfigError, match="must be an integer"):
        SampleConfig(stride=value)  # type: ignore[arg-type]


def test_limits_are_inclusive_and_numpy_integers_become_ints() -> None:
    for field, (lo, hi, _, default) in LIMITS.items():
        assert SampleConfig(**{field: lo}).to_dict()[field] == lo
        assert SampleConfig(**{field: hi}).to_dict()[field] == hi
        value = SampleConfig(**{field: np.int64(default)}).to_dict()[field]
        assert type(value) is int and value == default


def test_a_huge_image_size_is_a_range_error_not_a_corrupt_video(tiny_root: Path, tiny_manifest_path: Path,
                                                               tmp_path: Path) -> None:
    """It used to be decoded and reported as "video is corrupt ... re-copy camera_1.mp4"."""
    DECODE_PASSES.clear()
    for args in (["stats", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", str(tmp_path / "s")],
                 ["check", str(tiny_root), "--deep"],
                 ["gt", str(tiny_root), "--manifest", str(tiny_manifest_path), "--out", str(tmp_path / "g")]):
        r = CliRunner().invoke(main, [*args, "--image-size", "100000"])
        assert r.exit_code == 2, r.output
        assert "image_size 100000 is out of range [8, 2048]" in r.output and "--image-size" in r.output
        assert "corrupt" not in r.output and "re-copy" not in r.output and "Traceback" not in r.output
    assert not DECODE_PASSES and not (tmp_path / "s").exists() and not (tmp_path / "g").exists()
