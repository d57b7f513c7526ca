"""The packages depend one way: data_schema at the bottom, simulator and scalingrheo on it; no module cycles."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imported_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


@pytest.mark.parametrize("statement, forbidden", [
    ("import data_schema", {"scalingrheo", "simulator"}),
    ("import simulator, simulator.sweep", {"scalingrheo"}),
    ("import scalingrheo.importers, scalingrheo.targeting, scalingrheo.importers.collect, scalingrheo.flags", {"simulator"}),
])
def test_no_upward_imports(statement, forbidden):
    assert not (_imported_after(statement) & forbidden)


def _modules(package: str) -> dict[str, Path]:
    out = {}
    for path in (ROOT / package).rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def import_graph(package: str) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its file (function-level imports included).

    ``from a import b`` counts as importing ``a`` and, where ``a.b`` is a module, ``a.b``; relative
    imports are resolved against the importing module. A package's ``__init__`` is left out as a
    target when the name imported from it is a submodule (importing ``a.b`` runs ``a/__init__``,
    which is not a dependency on the code of ``a.b``'s siblings).
    """
    modules = _modules(package)
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[:len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                submodules = {f"{target}.{a.name}" for a in node.names} & modules.keys()
                deps.update(submodules)
                if len(submodules) < len(node.names):
                    deps.add(target)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle as a list of modules (first == last), or [] when there is none."""
    state: dict[str, int] = {}          # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        path.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return path[path.index(dep):] + [dep]
            if dep not in state:
                cycle = visit(dep)
                if cycle:
                    return cycle
        state[node] = 2
        path.pop()
        return []

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return []


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("package", ["scalingrheo", "simulator", "data_schema"])
def test_no_import_cycle_among_modules(package):
    graph = import_graph(package)
    assert "scalingrheo.plotting" in graph or package != "scalingrheo"
    assert not find_cycle(graph), f"import cycle: {' -> '.join(find_cycle(graph))}"


def test_plotting_reads_results_without_importing_them():
    deps = import_graph("scalingrheo")["scalingrheo.plotting"]
    assert not deps & {"scalingrheo.cardy", "scalingrheo.phase", "scalingrheo.collapse", "scalingrheo.steady",
                       "scalingrheo.jamming"}
