"""The package's import graph: no circle, and every arrow points down the layers of
docs/architecture.md.

The graph is read from the source with ``ast``: every ``import`` and ``from ... import`` at any
depth (functions and methods included, so a deferred import is an arrow like any other) and
every ``importlib.import_module`` / ``__import__`` call with a literal module name. Imports
under ``if TYPE_CHECKING:`` are left out: they never run. The layers come from the table under
"## Layers" in docs/architecture.md, so the document and this test cannot drift apart.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from conftest import REPO

PACKAGE = REPO / "flightlab"
ARCHITECTURE = REPO / "docs" / "architecture.md"
PURE_MATH = ("flightlab.control", "flightlab.vehicle", "flightlab.mission", "flightlab.estimator",
             "flightlab.sim", "flightlab.campaign")
"""Rooms of pure math: they never import reading, analysis, reports or the command line."""
NOT_FROM_PURE_MATH = ("flightlab.io", "flightlab.analysis", "flightlab.report", "flightlab.cli")


def module_files(root: Path = PACKAGE) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the package under ``root``."""
    modules = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


def _type_checking_only(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _walk(node: ast.AST):
    """Every node below ``node``, skipping the bodies of ``if TYPE_CHECKING:``."""
    for child in ast.iter_child_nodes(node):
        if _type_checking_only(child):
            yield from (n for c in child.orelse for n in [c, *_walk(c)])
            continue
        yield child
        yield from _walk(child)


def imported_names(module: str, path: Path) -> set[str]:
    """Every module name ``module`` (the file ``path``) imports, absolute, at any depth."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    names = set()
    for node in _walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if called in ("import_module", "__import__"):
                names.add(node.args[0].value)
    return names


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (a ``from package import name`` names the
    module ``package.name`` when that is one, else ``package``)."""
    files = module_files(root)

    def resolve(name: str) -> str | None:
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for module, path in files.items():
        targets = {resolve(n) for n in imported_names(module, path) if n.split(".")[0] == root.name}
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def layer_table(text: str) -> dict[str, int]:
    """Module or package -> layer number, from the rows ``| N name | `module`, ... |`` of the table
    under "## Layers"."""
    section = text.split("\n## Layers", 1)[1].split("\n## ", 1)[0]
    table = {}
    for line in section.splitlines():
        row = re.match(r"\|\s*(\d+)\s+[^|]*\|([^|]*)\|", line)
        if row:
            for name in re.findall(r"`(flightlab[\w.]*)`", row.group(2)):
                table[name] = int(row.group(1))
    return table


def layer_of(module: str, table: dict[str, int]) -> int | None:
    """The layer of ``module``: its own entry, else its nearest listed package's (the root
    package ``flightlab`` stands for its ``__init__`` only)."""
    name = module
    while name:
        if name in table and (name == module or "." in name):
            return table[name]
        name = name.rpartition(".")[0]
    return None


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


@pytest.fixture(scope="module")
def layers() -> dict[str, int]:
    return layer_table(ARCHITECTURE.read_text(encoding="utf-8"))


def test_the_walk_sees_deferred_type_only_and_dynamic_imports(tmp_path):
    pkg = tmp_path / "flightlab"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from . import low\n")
    (pkg / "sub" / "low.py").write_text("import importlib\n\ndef f():\n    importlib.import_module('flightlab.top')\n")
    (pkg / "top.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import flightlab.mid\n"
                                "def g():\n    from flightlab.sub.low import f\n    __import__('flightlab.mid')\n")
    (pkg / "mid.py").write_text("import os\n")
    found = import_graph(pkg)
    assert found == {"flightlab": set(), "flightlab.sub": {"flightlab.sub.low"},
                     "flightlab.sub.low": {"flightlab.top"}, "flightlab.top": {"flightlab.sub.low", "flightlab.mid"},
                     "flightlab.mid": set()}
    assert circles(found) == [["flightlab.sub.low", "flightlab.top"]]


def test_the_package_has_no_import_circle(graph):
    assert "flightlab.notebook" in graph["flightlab.flight"]   # a deferred import is an arrow
    assert circles(graph) == []


def test_every_module_has_a_layer(graph, layers):
    assert [m for m in sorted(graph) if layer_of(m, layers) is None] == []


def test_no_module_imports_a_higher_layer(graph, layers):
    upward = [f"{m} ({layer_of(m, layers)}) -> {t} ({layer_of(t, layers)})"
              for m in sorted(graph) for t in sorted(graph[m]) if layer_of(t, layers) > layer_of(m, layers)]
    assert upward == []


def test_pure_math_imports_no_reading_analysis_report_or_command_line(graph):
    def inside(module, rooms):
        return any(module == r or module.startswith(r + ".") for r in rooms)

    arrows = [f"{m} -> {t}" for m in sorted(graph) if inside(m, PURE_MATH)
              for t in sorted(graph[m]) if inside(t, NOT_FROM_PURE_MATH)]
    assert arrows == []


def test_the_paper_constants_and_the_registry_import_nothing_above_the_errors(graph):
    assert graph["flightlab.paper"] == set()
    assert graph["flightlab.registry"] == {"flightlab.errors"}
    assert graph["flightlab.samples"] == set()
