"""The import graph of ``src/thetaplan`` has no cycle, function-level imports included, and keeps the layers of
docs/architecture.md (issue 23): each module imports only its own layer and those below.

Imports under ``if TYPE_CHECKING:`` are for annotations and never run, so they are not edges. The layers, bottom up:
base → site → model → cost → checks (problem, certificate, mission, corridors) → plans → optimizers → planner →
apps (export, plots, viewer, simulate, diagnose, studies) → cli.
"""

from __future__ import annotations

import ast
import functools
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


@functools.cache  # parsed once per test session: the tests only read it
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
    assert "thetaplan.kernels.cost_numba" in graph["thetaplan.kernels.policy"]  # imported only when numba runs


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


KIND_MODELS = {"Cylinder", "Prism", "GeoCircle", "GeoPrism", "Sphere"}


def kind_dispatches(source: str) -> list[int]:
    """Lines of ``source`` with an ``isinstance`` test against an obstacle kind's model."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "isinstance" and len(node.args) == 2:
            if {n.id for n in ast.walk(node.args[1]) if isinstance(n, ast.Name)} & KIND_MODELS:
                lines.append(node.lineno)
    return lines


def test_the_kind_check_sees_a_planted_dispatch():
    assert kind_dispatches("x = 1\nif isinstance(ob, (Cylinder, Prism)):\n    pass\n") == [2]
    assert kind_dispatches("isinstance(ob, dict)") == []


def test_no_module_outside_site_dispatches_on_obstacle_kinds():
    """Obstacle kinds answer for themselves (thetaplan.site.kinds): no ``isinstance(ob, Cylinder)`` elsewhere."""
    found = [f"{path.relative_to(PACKAGE)}:{line}" for path in PACKAGE.rglob("*.py")
             if path.relative_to(PACKAGE).parts[0] != "site"
             for line in kind_dispatches(path.read_text(encoding="utf-8"))]
    assert not found, f"isinstance on obstacle kinds outside site/: {found}"


def test_nothing_below_the_cli_imports_it():
    graph = import_graph()
    users = sorted(name for name, targets in graph.items() if "thetaplan.cli" in targets)
    assert users == ["thetaplan.__main__", "thetaplan.entry"], users


# docs/architecture.md, "Layers": module-name prefixes by layer, bottom up (a prefix covers a package's modules).
LAYERS = [
    ("base", ["errors", "atomic", "interrupts", "runtime", "version", "arrays", "encoding", "spherical", "separation", "names",
              "folders"]),
    ("site", ["site"]),
    ("model", ["formation", "kernels"]),
    ("cost", ["cost", "cost_spso"]),
    ("checks", ["problem", "certificate", "mission", "closedworld", "sweep", "firmware", "corridors"]),
    ("plans", ["plans"]),
    ("optimizers", ["optimizers"]),
    ("planner", ["planner", "pipelines"]),
    ("apps", ["export", "plots", "viewer", "simulate", "autopilot", "fly", "diagnose", "experiments", "benchmark", "suites", "report",
              "estimate"]),
    ("cli", ["cli", "cli_output", "entry", "__main__", ""]),  # "": the package's own __init__ (lazy names only)
]


def layer_of(module: str) -> int:
    """The layer index of ``thetaplan.<module>`` by the longest matching prefix of :data:`LAYERS`."""
    name = module.removeprefix("thetaplan").removeprefix(".")
    matches = [(len(prefix), i) for i, (_, prefixes) in enumerate(LAYERS) for prefix in prefixes
               if name == prefix or name.startswith(prefix + ".") and prefix]
    assert matches, f"{module} is in no layer of docs/architecture.md: add it to LAYERS and the document"
    return max(matches)[1]


def test_every_module_imports_only_its_layer_and_below():
    graph = import_graph()
    wrong = [f"{a} ({LAYERS[layer_of(a)][0]}) imports {b} ({LAYERS[layer_of(b)][0]})"
             for a, targets in sorted(graph.items()) for b in sorted(targets) if layer_of(b) > layer_of(a)]
    assert not wrong, "\n".join(wrong)


def test_the_layer_check_places_modules_by_prefix():
    assert LAYERS[layer_of("thetaplan.site.kinds.cylinder")][0] == "site"
    assert LAYERS[layer_of("thetaplan.cost_spso")][0] == "cost"
    assert LAYERS[layer_of("thetaplan")][0] == "cli"
