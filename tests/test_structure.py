"""The import graph of ``src/thetaplan`` has no cycle, function-level imports included (issue: a house without cycles).

Imports under ``if TYPE_CHECKING:`` are for annotations and never run, so they are not edges. The layers read
top-down: scenario → geometry/formation → kernels → cost → problem → optimizers → planner → apps.
"""

from __future__ import annotations

import ast
from pathlib import Path

import thetaplan

PACKAGE = Path(thetaplan.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:`` (annotations only: no import at run time)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            yield from (n for child in node.orelse for n in [child, *_runtime_nodes(child)])
            continue
        yield node
        yield from _runtime_nodes(node)


def import_graph() -> dict[str, set[str]]:
    """Each thetaplan module → the thetaplan modules it imports anywhere in its body (``from pkg import sub`` counts
    as importing ``pkg.sub`` when ``sub`` is a module)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: up ``level − 1`` packages from this module's own
                    parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parent + ([base] if base else []))
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
            else:
                continue
            graph[name] |= {t for t in targets if t in modules and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of modules (first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_planted_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_graph_sees_function_level_imports():
    graph = import_graph()
    assert "thetaplan.planner" in graph["thetaplan.cli"]  # cli imports the planner inside its commands
    assert "thetaplan.kernels.cost_numba" in graph["thetaplan.cost"]  # imported only when numba runs


def test_the_package_has_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " → ".join(cycle or [])


def test_the_bottom_layers_do_not_reach_up():
    graph = import_graph()
    upper = {"thetaplan.cost", "thetaplan.problem", "thetaplan.planner", "thetaplan.optimizers", "thetaplan.cli"}
    site = [name for name in graph if name.startswith("thetaplan.site")]
    for low in (*site, "thetaplan.formation", "thetaplan.kernels.table", "thetaplan.kernels.policy",
                "thetaplan.kernels.cost_numba", "thetaplan.kernels.updates_numba"):
        assert not graph[low] & upper, f"{low} imports {graph[low] & upper}"


def reached(graph: dict[str, set[str]], start: str) -> set[str]:
    """Every module ``start`` imports, directly or through others."""
    seen, todo = set(), [start]
    while todo:
        for nxt in graph[todo.pop()] - seen:
            seen.add(nxt)
            todo.append(nxt)
    return seen


def test_the_plan_and_its_consumers_do_not_import_the_optimisers():
    """Export, plots, the viewer and the simulator work on a :class:`thetaplan.plans.Plan`, not on the planner."""
    graph = import_graph()
    consumers = [name for name in graph if name.startswith(("thetaplan.export", "thetaplan.simulate"))]
    for name in ("thetaplan.plans", "thetaplan.plots", "thetaplan.viewer", *consumers):
        bad = {m for m in reached(graph, name) if m.startswith(("thetaplan.optimizers", "thetaplan.planner"))}
        assert not bad, f"{name} imports {sorted(bad)}"
