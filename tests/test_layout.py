"""The package's architecture, read from the modules' own import statements (the AST, every
import in a function included): no import circles, dependencies pointing one way
(model ← io ← collision ← engine ← planning ← viewer ← cli), the benchmarks imported by the
command line alone, no private name imported from another module, and the Python source the
package runs in child processes importing the package absolutely."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

PACKAGE = Path(__import__("cspace_planner").__file__).resolve().parent
# What each subpackage may import (besides itself and the top-level helpers errors and backend).
LAYERS = ["model", "io", "collision", "engine", "planning", "viewer", "cli"]
ALLOWED = {layer: set(LAYERS[:i]) for i, layer in enumerate(LAYERS)}
ALLOWED["viewer"] -= {"collision", "engine", "planning"}  # the viewer draws maps it is given, by duck type
ALLOWED["cli"] |= {"bench"}
ALLOWED["bench"] = set(LAYERS) - {"cli", "viewer"}
TOP_LEVEL_HELPERS = {"errors", "backend"}


def _module_name(path: Path) -> str:
    parts = ["cspace_planner", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").is_file() or (PACKAGE / rel / "__init__.py").is_file()


def _imports(path: Path) -> set[str]:
    """The cspace_planner modules ``path`` imports (``from pkg import module`` names the module)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "cspace_planner"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "cspace_planner":
                continue
            for alias in node.names:
                full = "%s.%s" % (target, alias.name)
                found.add(full if _is_module(full) else target)
    found.discard(name)
    return found


GRAPH = {_module_name(p): _imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def _part(module: str) -> str:
    return module.split(".")[1] if module.count(".") else "cspace_planner"


def test_the_graph_is_read():
    """The reader sees the known edges (a test of the test: an empty graph passes everything)."""
    assert "cspace_planner.model.chain" in GRAPH["cspace_planner.io.robot"]
    assert "cspace_planner.engine.cmap" in GRAPH["cspace_planner.planning.ompl_adapter"]
    assert "cspace_planner.bench.suite" in GRAPH["cspace_planner.cli.commands"]
    assert len(GRAPH) > 40


def test_no_import_circles():
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while not component or w != v:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
            if len(component) > 1:
                circles.append(sorted(component))

    for v in list(GRAPH):
        if v not in index:
            visit(v)
    assert not circles


def test_dependencies_point_one_way():
    wrong = []
    for module, targets in GRAPH.items():
        part = _part(module)
        if part in TOP_LEVEL_HELPERS:
            allowed = set()
        elif part == "cspace_planner":  # the package's __init__ re-exports the public API
            continue
        else:
            allowed = ALLOWED[part] | {part}
        wrong += [
            "%s -> %s" % (module, t)
            for t in sorted(targets)
            if _part(t) not in allowed | TOP_LEVEL_HELPERS and t != "cspace_planner"
        ]
        wrong += ["%s -> %s (the package's own __init__)" % (module, t) for t in targets if t == "cspace_planner"]
    assert not wrong


def test_only_the_command_line_imports_the_benchmarks():
    users = {m for m, targets in GRAPH.items() for t in targets if _part(t) == "bench" and _part(m) != "bench"}
    assert users == {"cspace_planner.cli.commands"}


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_private_name_crosses_a_module(path):
    """``from x import _name`` of another module's private name (``__future__`` aside)."""
    bad = [
        alias.name
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.ImportFrom) and node.module != "__future__"
        for alias in node.names
        if alias.name.startswith("_")
    ]
    assert not bad


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_source_run_in_children_imports_absolutely(path):
    """A string of Python source (run with ``python -c`` in a child process, or compiled) cannot
    use relative imports: it has no package."""
    bad = []
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if tok.type == tokenize.STRING and re.search(r"(^|\n)\s*from \.+\w* import ", tok.string):
            bad.append(tok.start[0])
    assert not bad


def test_no_test_module_imports_another():
    """What several test files share lives in a helper module (conftest, map_checks, scene_factory, ...)."""
    tests = Path(__file__).resolve().parent
    bad = []
    for path in sorted(tests.rglob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            bad += [
                "%s imports %s" % (path.relative_to(tests), n) for n in names if n.split(".")[0].startswith("test_")
            ]
    assert not bad


def _module_aliases(tree) -> set[str]:
    """Names a file binds to cspace_planner modules (``import cspace_planner.x as m``,
    ``from cspace_planner.x import module``)."""
    aliases = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            aliases |= {a.asname or a.name for a in node.names if a.name.startswith("cspace_planner")}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cspace_planner"):
            aliases |= {a.asname or a.name for a in node.names if _is_module("%s.%s" % (node.module, a.name))}
    return aliases


@pytest.mark.parametrize("path", sorted(Path(__file__).resolve().parent.rglob("*.py")), ids=lambda p: p.name)
def test_tests_use_no_private_name_of_the_package(path):
    """Neither ``module._name`` of a package module nor ``monkeypatch.setattr(x, "_name", ...)``:
    what a test needs to reach is public (a seam), not a private detail."""
    tree = ast.parse(path.read_text())
    aliases = _module_aliases(tree)
    bad = [
        node.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and node.attr.startswith("_")
        and not node.attr.startswith("__")
        and isinstance(node.value, ast.Name)
        and node.value.id in aliases
    ]
    bad += [
        node.args[1].value
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "setattr"
        and len(node.args) >= 2
        and isinstance(node.args[1], ast.Constant)
        and isinstance(node.args[1].value, str)
        and node.args[1].value.startswith("_")
        and not node.args[1].value.startswith("__")
    ]
    assert not bad
