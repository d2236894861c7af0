"""The file ``claims --out`` writes: whether an existing file is an earlier claims output it may replace
(``is_claims_output``), checked before any work (``check_claims_output``)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ....errors import OutputError
from ....io import check_output_path, refuse_output_over_inputs, refuse_protected_output


def is_claims_output(doc: Any) -> bool:
    """A JSON claims output: ``{"claims": [...], ...}`` (``--results``, the report's claims.json) or the list of
    rows of ``--paper``."""
    if isinstance(doc, dict):
        return isinstance(doc.get("claims"), list) and "notes" in doc
    return (isinstance(doc, list) and all(isinstance(r, dict) and "id" in r and "text" in r
                                          and ("agreement" in r or "verdict" in r) for r in doc))


def check_claims_output(out: str | Path, inputs: Sequence[str | Path | None] = ()) -> Path:
    """Check, before any work, that ``claims`` may write its report to the file ``out``.

    ``inputs``: the ``--results`` paths and the ``--gt`` bundle. An existing JSON or parquet file (by its name or
    its content) is replaced only when it is an earlier claims output; another existing file (an earlier text
    or Markdown report) is replaced.

    Raises:
        OutputError: ``out`` is an input or lies in an input folder, lies in a ground-truth bundle or a data
            root, is an existing JSON or parquet file that is not a claims output, or cannot be written.
    """
    refuse_protected_output(out, "claims report")
    refuse_output_over_inputs(out, inputs, "claims report")
    p = check_output_path(out, folder=False)
    if not p.exists():
        return p
    try:
        with open(p, "rb") as fh:
            data = fh.read()
    except OSError:
        data = b""
    if data[:4] == b"PAR1" or p.suffix.lower() == ".parquet":
        kind: str | None = "a parquet file"
    else:
        try:
            doc = json.loads(data.decode("utf-8"))
            kind = None if is_claims_output(doc) else "a JSON file that is not a claims output"
        except ValueError:
            kind = "a file named .json that is not JSON" if p.suffix.lower() == ".json" else None
    if kind is not None:
        raise OutputError(f"refusing to overwrite {kind}", where=str(p),
                          fix="choose another --out path (a new file, or an earlier claims output)")
    return p

