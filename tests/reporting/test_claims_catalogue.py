"""The claims catalogue as data: ids unique, every ref a printed cell of the paper's data (a real table, row,
column and value), every difference between refs of its claim, and the catalogue modules free of the engine."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from spvtp_bench.metrics.core import VALUE_KEYS
from spvtp_bench.reporting.paper import claims as cl
from spvtp_bench.reporting.paper.claims import catalogue
from spvtp_bench.reporting.paper.claims.catalogue.figures import FIGURE_ROLES
from spvtp_bench.reporting.paper.tables import TABLE_LABELS, load_paper_table

CLAIMS = cl.claims()
CATALOGUE = Path(catalogue.__file__).parent


def test_claim_ids_are_unique() -> None:
    ids = [c.id for c in CLAIMS]
    assert sorted({i for i in ids if ids.count(i) > 1}) == []
    assert len(ids) == len(set(ids)) > 100


def test_the_sections_are_in_the_papers_order() -> None:
    """The catalogue is its sections' tuples in order; a module's claims are of its section (the abstract's and
    the conclusion's sentences on baseline-results sit with the prompting baselines)."""
    assert CLAIMS == tuple(c for s in catalogue.SECTIONS for c in s.CLAIMS)
    for s in catalogue.SECTIONS:
        assert isinstance(s.CLAIMS, tuple) and s.CLAIMS, s.__name__
        assert {c.section for c in s.CLAIMS} <= {s.SECTION, getattr(s, "APPENDIX", None), "Abstract", "Conclusion"}


@pytest.mark.parametrize("claim", CLAIMS, ids=[c.id for c in CLAIMS])
def test_every_ref_names_a_printed_cell_of_the_paper(claim: cl.Claim) -> None:
    """Each ref's table, row (in its group), column, value index and statistic exist in
    ``reference_results/paper/<table>.json`` and the cell is printed; a figure's ref names a role and a metric,
    a dataset ref one of the dataset numbers."""
    assert claim.table is None or claim.table in TABLE_LABELS
    for name, ref in claim.refs.items():
        if ref.table is None:
            assert claim.figure is not None and ref.row in FIGURE_ROLES and ref.column in VALUE_KEYS, name
            continue
        if ref.table == cl.DATASET_SOURCE:
            assert claim.kind == cl.Kind.DATASET and ref.column in cl.DATASET, name
            continue
        assert ref.table in TABLE_LABELS, name
        t = load_paper_table(ref.table)  # raises (no such column, row or group) where a ref names none
        part = t.part_with_column(ref.column)
        _, _, row = t.find(ref.row, ref.group, part.name)
        cell = row.cells[part.column_index(ref.column)]
        assert 0 <= ref.index < len(cell), f"{name}: {ref.label()} has {len(cell)} value(s)"
        printed = cell[ref.index]
        assert printed is not None, f"{name}: {ref.label()} is empty in the paper"
        stat = {"value": printed.value, "std": printed.std, "ci_low": printed.ci_low, "ci_high": printed.ci_high}
        assert stat[ref.stat] is not None, f"{name}: the paper prints no {ref.stat} at {ref.label()}"


@pytest.mark.parametrize("claim", CLAIMS, ids=[c.id for c in CLAIMS])
def test_every_difference_and_printed_place_is_a_ref_of_its_claim(claim: cl.Claim) -> None:
    assert {n for d in claim.diffs for n in (d.a, d.b)} <= set(claim.refs)
    assert set(claim.printed) | set(claim.rescale) <= set(claim.refs)
    assert bool(claim.printed) == (claim.kind == cl.Kind.CONSISTENCY)  # a consistency check compares cells
    assert not claim.stated or not claim.printed
    if claim.kind != cl.Kind.SENTENCE:
        assert claim.paper_only and not claim.diffs


def test_a_typo_in_a_claim_is_refused_where_it_is_written() -> None:
    with pytest.raises(ValueError, match="names cells it has no ref for: b"):
        cl.Claim("x", None, "s", "t", "f", {"a": cl.Ref(None, "flow", "fde_cm")}, diffs=(cl.Diff("a", "b", cl.Expect.LOWER),))


#: what a catalogue module may import: the claims' records and forms, its siblings, the paper's table labels
ALLOWED = {"__future__", "re", "collections.abc", "numpy", "spvtp_bench.reporting.paper.claims.model",
           "spvtp_bench.reporting.paper.claims.forms", "spvtp_bench.reporting.paper.tables", "spvtp_bench.errors",
           "difflib"}


@pytest.mark.parametrize("path", sorted(CATALOGUE.glob("*.py")), ids=lambda p: p.name)
def test_the_catalogue_is_data_apart_from_the_engine(path: Path) -> None:
    """A catalogue module imports the records and predicates it writes claims with, never the code that checks
    them (``on_paper``, ``matching``, ``on_results``, ``render``)."""
    package = "spvtp_bench.reporting.paper.claims.catalogue"
    imported = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - (node.level - 1)] if node.level else []
            imported.add(".".join([*base, node.module] if node.module else base))
    assert {m for m in imported if not m.startswith(package)} - ALLOWED == set()
