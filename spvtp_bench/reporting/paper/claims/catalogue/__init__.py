"""The catalogue of the paper's claims: data, one module per section of the paper, each a tuple ``CLAIMS``.

In the paper's order (``SECTIONS``): ``external``, ``prompting``, ``interventions``, ``phases``, ``boundary``,
``prompt_noise`` and ``prompt_metrics``, ``information_sources``, ``vla_inputs``, ``encoder_type`` and
``encoder_size``, ``figures``; then the paper against itself (``consistency``) and the dataset text against the
statistics (``dataset``). ``vocabulary`` holds the tables' labels and the rows and columns several sections share.

A new claim is a ``Claim`` in its section's tuple, written with the pieces of ``..forms``; an id is unique over
the catalogue and every ref names a cell of the paper's data (``tests/reporting/test_claims_catalogue.py``).
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

from .....errors import ConfigError
from ..model import Claim
from . import (
    boundary,
    consistency,
    dataset,
    encoder_size,
    encoder_type,
    external,
    figures,
    information_sources,
    interventions,
    phases,
    prompt_metrics,
    prompt_noise,
    prompting,
    vla_inputs,
)

#: the sections, in the paper's order: the sentences first, then the consistency checks and the dataset text
SECTIONS = (external, prompting, interventions, phases, boundary, prompt_noise, prompt_metrics, information_sources,
            vla_inputs, encoder_type, encoder_size, figures, consistency, dataset)
CLAIMS: tuple[Claim, ...] = tuple(c for section in SECTIONS for c in section.CLAIMS)


def claims() -> tuple[Claim, ...]:
    """Every claim, in the paper's order (sentences first, then the consistency checks and the dataset text)."""
    return CLAIMS


def select(ids: Sequence[str] | None) -> list[Claim]:
    """The claims of ``ids``, in that order (every claim when None or empty).

    Raises:
        ConfigError: an id is not a claim's (with the closest id, if any).
    """
    if not ids:
        return list(CLAIMS)
    by_id = {c.id: c for c in CLAIMS}
    out = []
    for i in ids:
        if i not in by_id:
            close = difflib.get_close_matches(i, list(by_id), n=1)
            raise ConfigError(f"unknown claim {i!r}", fix=(f"did you mean {close[0]!r}? " if close else "") +
                              "list them with `spvtp-bench claims --paper`")
        out.append(by_id[i])
    return out
