"""No import circles in iakt_cli: every ``import`` / ``from ... import`` of an ``iakt_cli``
module, at module level or inside a function, is an edge; the graph must be acyclic. Imports
under ``if TYPE_CHECKING:`` are not edges: they never run (annotations only)."""

from __future__ import annotations

import ast
from pathlib import Path

import iakt_cli

PACKAGE = Path(iakt_cli.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for p in PACKAGE.rglob("*.py"):
        parts = ("iakt_cli", *p.relative_to(PACKAGE).with_suffix("").parts)
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imported(tree: ast.AST, package: str) -> set[str]:
    """Every module name an import statement anywhere in ``tree`` names (relative ones resolved
    against ``package``), ``from a import b`` as both ``a`` and ``a.b``."""
    names: set[str] = set()
    todo = [tree]
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            todo += node.orelse
            continue
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parent, *([base] if base else [])])
            names |= {base, *(f"{base}.{a.name}" for a in node.names)}
        todo += ast.iter_child_nodes(node)
    return names


def import_graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for t in _imported(ast.parse(path.read_text(encoding="utf-8")), package):
            while t and t not in mods:  # iakt_cli.x.NAME -> the module iakt_cli.x
                t = t.rpartition(".")[0]
            if t and t != name:
                deps.add(t)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a path a -> ... -> a) per strongly connected group of modules."""
    found: list[list[str]] = []
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    stack: list[str] = []

    def visit(v: str) -> None:
        state[v] = 1
        stack.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                found.append([*stack[stack.index(w) :], w])
            elif w not in state:
                visit(w)
        stack.pop()
        state[v] = 2

    for v in sorted(graph):
        if v not in state:
            visit(v)
    return found


def test_the_graph_sees_module_and_function_level_imports():
    g = import_graph()
    assert "iakt_cli.errors" in g["iakt_cli.config"]  # module level
    assert "iakt_cli.tasks.registry" in g["iakt_cli.config"]  # inside check_task
    assert "iakt_cli.runner.analyses" in g["iakt_cli.runner.schema"]
    assert "iakt_cli.config" not in g["iakt_cli.procedures.learn"]  # under TYPE_CHECKING
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, "import cycle(s): " + "; ".join(" -> ".join(c) for c in found)
