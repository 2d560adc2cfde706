"""The package's floors (docs/architecture.md), from the modules' own imports.

Every ``import`` and ``from ... import`` statement of every module under ``admc/`` and
``solvers/`` counts — at module level, inside functions and under ``TYPE_CHECKING`` alike —
resolved to the module it names (``from .pkg import name`` names ``pkg.name`` when that is a
module). The independent reference is the table of layers below, written by hand from the
architecture document: a module may import its own layer and the layers beneath it, never one
above, and the module graph has no cycle. The package facade ``admc/__init__.py`` (it imports
every public name lazily) counts as an application: only the applications may import it.
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Bottom up; a module's layer is the longest prefix of its dotted name listed here.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("qp layer", ("solvers",)),
    ("foundation", ("admc.exceptions", "admc._validate")),
    ("generated C", ("admc.codegen",)),
    ("dmc core", ("admc.dmc",)),
    ("models", ("admc.models",)),
    ("estimation", ("admc.estimation",)),
    ("adaptive", ("admc.adaptive",)),
    ("simulation", ("admc.sim",)),
    ("applications", ("admc.apps", "admc.__main__")),
)
#: The package facade (``admc/__init__.py``): the applications may import it (``__version__``,
#: the public names), nothing beneath them may.
FACADE = "admc"


def _layer(module: str) -> int:
    if module == FACADE:
        return len(LAYERS) - 1
    best, rank = -1, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    if rank < 0:
        raise AssertionError(f"{module}: in no layer of the table")
    return rank


def _modules() -> dict[str, tuple[Path, bool]]:
    found = {}
    for top in ("admc", "solvers"):
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            is_package = parts[-1] == "__init__"
            name = ".".join(parts[:-1] if is_package else parts)
            found[name] = (path, is_package)
    return found


def _imports(name: str, path: Path, is_package: bool, known: set[str]) -> set[str]:
    package = name if is_package else name.rpartition(".")[0]
    targets: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            subs = [f"{module}.{a.name}" for a in node.names if f"{module}.{a.name}" in known]
            targets.update(subs)
            if len(subs) < len(node.names):
                targets.add(module)
    return {t for t in targets if t.split(".")[0] in ("admc", "solvers") and t != name}


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules)
    graph = {name: _imports(name, *where, known) for name, where in modules.items()}
    unknown = {(m, t) for m, ts in graph.items() for t in ts if t not in known}
    assert not unknown, f"imports of modules that do not exist: {sorted(unknown)}"
    return graph


GRAPH = _graph()


def test_every_module_is_in_a_layer() -> None:
    for module in GRAPH:
        _layer(module)


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_import_from_a_higher_layer(module: str) -> None:
    mine = _layer(module)
    upward = sorted(t for t in GRAPH[module] if _layer(t) > mine)
    assert not upward, f"{module} ({LAYERS[mine][0]}) imports from above: " + ", ".join(
        f"{t} ({LAYERS[_layer(t)][0]})" for t in upward
    )


def test_the_qp_layer_never_imports_admc() -> None:
    bad = {m: sorted(t for t in ts if t.startswith("admc")) for m, ts in GRAPH.items()}
    assert not {m: ts for m, ts in bad.items() if m.startswith("solvers") and ts}


def test_no_import_cycle() -> None:
    # the facade imports every public name (lazily, by design) and is imported only by the
    # applications, which it re-exports nothing of at run time: it is left out of the cycle check
    graph = {m: {t for t in ts if t != FACADE} for m, ts in GRAPH.items() if m != FACADE}
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as err:
        raise AssertionError(f"import cycle: {' -> '.join(err.args[1])}") from None


def test_the_checks_can_fail() -> None:
    """The checker itself, on a graph with a planted upward arrow and a planted cycle."""
    assert _layer("admc.dmc.controller") < _layer("admc.sim.loops")
    assert _layer("admc.apps.report.html") == _layer("admc") == len(LAYERS) - 1
    assert _layer("admc.dmc") < _layer("admc")
    planted = {"a": {"b"}, "b": {"a"}}
    with pytest.raises(graphlib.CycleError):
        tuple(graphlib.TopologicalSorter(planted).static_order())
    with pytest.raises(AssertionError, match="in no layer"):
        _layer("numpy")
