"""The layering of ``spvtp_bench/``, written once: every import (top level, inside a function, under
``TYPE_CHECKING``) points down the layers of ``LAYERS``, and no two modules import each other, even through others.

``LAYERS`` runs from the bottom up. Each entry is one layer: the units in it, each a top-level module or a
top-level package (folder) of ``spvtp_bench``, so every folder is one layer and the folder tree shows the layers.
A module may import modules of its own unit and of units in lower layers, never a unit of its own layer or above.
Inside a folder, ``WITHIN`` orders its modules and sub-folders the same way (bottom up), so a renderer never
imports another renderer above it. A new module lands in the unit of its folder; a new top-level module or
package has to be placed here first. The design behind the order is in ``../shared/DESIGN.md`` ("Layers point
down").
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = "spvtp_bench"
PACKAGE = Path(__file__).resolve().parents[1] / ROOT

#: bottom first; units in one layer are independent of each other
LAYERS: tuple[tuple[str, ...], ...] = (
    ("spvtp_bench", "spvtp_bench.errors", "spvtp_bench.types", "spvtp_bench.paths"),  # the root: __version__ only
    ("spvtp_bench.values", "spvtp_bench.io", "spvtp_bench.geometry", "spvtp_bench.provenance"),
    ("spvtp_bench.data", "spvtp_bench.metrics", "spvtp_bench.stats"),
    ("spvtp_bench.protocol",),
    ("spvtp_bench.synth", "spvtp_bench.submission"),
    ("spvtp_bench.wording",),  # metric columns, schema names, condition order, number formats: every renderer's words
    ("spvtp_bench.harness", "spvtp_bench.scoring"),
    ("spvtp_bench.interop",),  # other toolkits' dataset formats (LeRobot): data and harness frames, written out
    ("spvtp_bench.closed_loop",),  # the synthetic twin: a predictor's chunks executed, the scene rendered again
    ("spvtp_bench.analysis",),
    ("spvtp_bench.reporting",),
    ("spvtp_bench.demo",),
    ("spvtp_bench.reference",),  # regenerates reference_results/ and the README blocks: runs whole commands
    ("spvtp_bench.cli",),
    ("spvtp_bench.__main__",),
)
#: the order inside a folder of ``LAYERS``, bottom first: its modules and sub-folders as sub-units (the folder's
#: ``__init__`` is the sub-unit named after the folder); units in one sub-layer are independent of each other
WITHIN: dict[str, tuple[tuple[str, ...], ...]] = {
    "spvtp_bench.reporting": (
        ("spvtp_bench.reporting.text", "spvtp_bench.reporting.ranking", "spvtp_bench.reporting.submissions"),
        ("spvtp_bench.reporting.figures",),
        ("spvtp_bench.reporting", "spvtp_bench.reporting.leaderboard", "spvtp_bench.reporting.paper"),
    ),
    "spvtp_bench.reference": (
        ("spvtp_bench.reference.plan",),  # the plan engine: steps, runner, resume, timing, the reference folder
        ("spvtp_bench.reference",),  # the plans on it (SPOT, LeRobot, the closed loop) and the README blocks
    ),
}
#: the baselines (``spvtp_baselines``) stand above the harness: only the CLI imports them
BASELINES = "spvtp_baselines"
IMPORTS_BASELINES = ("spvtp_bench.cli",)


def modules() -> dict[str, Path]:
    """Dotted name -> file of every module of the package (a package's ``__init__.py`` is the package)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def imports(name: str, path: Path, known: dict[str, Path]) -> list[tuple[str, int]]:
    """(imported module, line) of every import statement of one module, wherever it stands in the file.

    ``from X import y`` imports the module ``X.y`` when that is a module, else ``X`` itself; a name outside
    ``spvtp_bench`` is kept whole (its first part says whose it is).
    """
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(_module(a.name, known), node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.append((sub if sub in known else _module(target, known), node.lineno))
    return sorted(out, key=lambda e: e[1])


def _module(target: str, known: dict[str, Path]) -> str:
    """The module that ``import target`` runs the code of: the longest known prefix (itself when outside)."""
    if not (target == ROOT or target.startswith(ROOT + ".")):
        return target
    name = target
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or target


def unit_of(module: str) -> str | None:
    """The unit of ``LAYERS`` that holds ``module`` (the longest unit naming it or a package above it)."""
    hits = [u for layer in LAYERS for u in layer
            if module == u or (u != ROOT and module.startswith(u + "."))]
    return max(hits, key=len) if hits else None


def layer_of(unit: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if unit in layer)


def sub_unit_of(module: str, unit: str) -> str | None:
    """The sub-unit of ``WITHIN[unit]`` that holds ``module`` (the longest naming it or a package above it)."""
    hits = [u for layer in WITHIN.get(unit, ()) for u in layer if module == u or module.startswith(u + ".")]
    return max(hits, key=len) if hits else None


def sub_layer_of(unit: str, sub: str) -> int:
    return next(i for i, layer in enumerate(WITHIN[unit]) if sub in layer)


def _direction(lower: int, upper: int) -> str:
    return "its own layer" if lower == upper else "a higher layer"


def graph() -> dict[str, list[tuple[str, int]]]:
    known = modules()
    return {name: imports(name, path, known) for name, path in known.items()}


def layering_problems(edges: dict[str, list[tuple[str, int]]]) -> list[str]:
    """Every import that points up or sideways in ``LAYERS``, and every module no unit holds."""
    problems = []
    for module, targets in sorted(edges.items()):
        unit = unit_of(module)
        if unit is None:
            problems.append(f"{module}: in no layer; add it (or its package) to LAYERS in tests/test_layering.py")
            continue
        for target, line in targets:
            if target.split(".")[0] == BASELINES:
                if not any(module == u or module.startswith(u + ".") for u in IMPORTS_BASELINES):
                    problems.append(f"{module}:{line} imports {target}: only {', '.join(IMPORTS_BASELINES)} may "
                                    f"import the baselines")
                continue
            if not target.startswith(ROOT) or target == module:
                continue
            other = unit_of(target)
            if other is None:
                continue
            if other != unit:
                if layer_of(other) >= layer_of(unit):
                    problems.append(f"{module}:{line} imports {target} ({other}, "
                                    f"{_direction(layer_of(other), layer_of(unit))})")
                continue
            mine, theirs = sub_unit_of(module, unit), sub_unit_of(target, unit)
            if unit in WITHIN and (mine is None or theirs is None):
                problems.append(f"{module}:{line}: in no sub-layer of {unit}; add it to WITHIN in tests/test_layering.py")
            elif mine is not None and theirs is not None and mine != theirs and \
                    sub_layer_of(unit, theirs) >= sub_layer_of(unit, mine):
                problems.append(f"{module}:{line} imports {target} ({theirs}, "
                                f"{_direction(sub_layer_of(unit, theirs), sub_layer_of(unit, mine))} of {unit})")
    return problems


def cycles(edges: dict[str, list[tuple[str, int]]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    succ = {m: sorted({t for t, _ in ts if t in edges and t != m}) for m, ts in edges.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(succ):
        if v not in index:
            visit(v)
    return sorted(found)


def test_every_import_points_down_the_layers() -> None:
    assert layering_problems(graph()) == []


def test_no_two_modules_import_each_other() -> None:
    assert cycles(graph()) == []


def test_the_layers_name_each_unit_once() -> None:
    units = [u for layer in LAYERS for u in layer]
    assert len(units) == len(set(units))
    known = modules()
    assert [u for u in units if u not in known] == []
    for unit, layers in WITHIN.items():
        subs = [u for layer in layers for u in layer]
        assert unit in units and len(subs) == len(set(subs))
        assert [u for u in subs if u not in known or not (u == unit or u.startswith(unit + "."))] == []


def test_every_folder_is_one_layer() -> None:
    """A unit of ``LAYERS`` is a top-level module or folder, never a module inside a folder, so no folder spans
    two layers; every module of a folder with a ``WITHIN`` order is in one of its sub-units."""
    assert [u for layer in LAYERS for u in layer if u != ROOT and u.count(".") != 1] == []
    for unit in WITHIN:
        assert [m for m in modules() if m.startswith(unit + ".") and sub_unit_of(m, unit) is None] == []


def test_wording_is_below_everything_that_speaks() -> None:
    """The shared wording sits under scoring, analysis and reporting (and imports none of them)."""
    below = layer_of("spvtp_bench.wording")
    assert all(below < layer_of(u) for u in ("spvtp_bench.scoring", "spvtp_bench.analysis", "spvtp_bench.reporting"))


@pytest.mark.parametrize(("module", "target", "expect"), [
    ("spvtp_bench.protocol", "spvtp_bench.synth", "a higher layer"),
    ("spvtp_bench.analysis.tables", "spvtp_bench.reporting.figures", "a higher layer"),
    ("spvtp_bench.scoring", "spvtp_bench.harness.runner", "its own layer"),
    ("spvtp_bench.reporting.figures", "spvtp_bench.reporting.leaderboard.build", "a higher layer"),
    ("spvtp_bench.data.dataset", "spvtp_bench.protocol", "a higher layer"),
    ("spvtp_bench.reporting.text", "spvtp_baselines.common", "only spvtp_bench.cli may import the baselines"),
    ("spvtp_bench.analysis.tables", "spvtp_bench.reporting.text", "a higher layer"),
    ("spvtp_bench.wording", "spvtp_bench.scoring", "a higher layer"),
    ("spvtp_bench.reporting.ranking", "spvtp_bench.reporting.submissions", "its own layer of spvtp_bench.reporting"),
], ids=["protocol->synth", "analysis->figures", "scoring->harness", "figures->leaderboard", "data->protocol",
        "text->baselines", "analysis->text", "wording->scoring", "ranking->submissions"])
def test_an_upward_import_is_caught(module: str, target: str, expect: str) -> None:
    """The check itself: a planted upward or sideways import is reported."""
    edges = graph()
    edges[module] = [*edges[module], (target, 1)]
    assert any(expect in p for p in layering_problems(edges) if p.startswith(f"{module}:1 "))


def test_a_circle_is_caught() -> None:
    edges = graph()
    edges["spvtp_bench.submission.contract"] = [*edges["spvtp_bench.submission.contract"],
                                                ("spvtp_bench.submission.validate", 1)]
    (circle,) = cycles(edges)  # validate imports the contract (and the bundle, which imports the contract too)
    assert {"spvtp_bench.submission.contract", "spvtp_bench.submission.validate"} <= set(circle)


def test_lazy_and_type_checking_imports_count(tmp_path: Path) -> None:
    """An import inside a function or under ``TYPE_CHECKING`` is an edge like any other."""
    known = modules()
    source = tmp_path / "probe.py"
    source.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..reporting import figures\n"
                      "def f():\n    from ..demo import run_demo\n    from . import manifest\n", encoding="utf-8")
    got = imports("spvtp_bench.data.probe", source, known)
    assert got == [("typing", 1), ("spvtp_bench.reporting.figures", 3), ("spvtp_bench.demo", 5),
                   ("spvtp_bench.data.manifest", 6)]


def test_every_package_is_in_the_wheel() -> None:
    """A package folder missing from pyproject's ``packages`` installs in editable mode and breaks a wheel install."""
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    root = Path(__file__).resolve().parents[1]
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(root).parts) for p in (root / "spvtp_bench").rglob("__init__.py")}
    found |= {"spvtp_baselines" + "".join(f".{x}" for x in p.parent.relative_to(root / "baselines").parts)
              for p in (root / "baselines").rglob("__init__.py")}
    assert found - listed == set(), f"add to [tool.setuptools] packages: {sorted(found - listed)}"
