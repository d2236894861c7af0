"""``io.refuse_output_over_inputs``: an output that is an input under another name (a hard link) is refused."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from spvtp_bench.errors import OutputError
from spvtp_bench.io import refuse_output_over_inputs


def test_a_hard_link_to_an_input_is_refused_as_the_output(tmp_path: Path) -> None:
    """Two names, one file: writing the output would overwrite the input, whatever the paths say."""
    data = tmp_path / "in" / "predictions.parquet"
    data.parent.mkdir()
    data.write_bytes(b"input bytes")
    other = tmp_path / "out" / "report.json"
    other.parent.mkdir()
    os.link(data, other)
    assert other.resolve() != data.resolve() and other.samefile(data)  # the premise: not the same path
    with pytest.raises(OutputError, match="over its input"):
        refuse_output_over_inputs(other, [data], "report")
    with pytest.raises(OutputError, match="over its input"):
        refuse_output_over_inputs(data, [other], "report")


def test_a_symbolic_link_to_an_input_is_refused_as_the_output(tmp_path: Path) -> None:
    data = tmp_path / "predictions.parquet"
    data.write_bytes(b"input bytes")
    link = tmp_path / "report.json"
    link.symlink_to(data)
    with pytest.raises(OutputError, match="over its input"):
        refuse_output_over_inputs(link, [data], "report")


def test_a_copy_of_an_input_is_another_file(tmp_path: Path) -> None:
    data = tmp_path / "predictions.parquet"
    data.write_bytes(b"input bytes")
    copy = tmp_path / "report.json"
    copy.write_bytes(b"input bytes")
    refuse_output_over_inputs(copy, [data], "report")  # same bytes, another file: allowed
    refuse_output_over_inputs(tmp_path / "new.json", [data], "report")  # not there yet: allowed
