"""The uav_sim modules import one way: no import cycle, counting imports inside functions too, and a
function-level import of a sibling only to defer a heavy optional dependency (pybullet)."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

PKG_DIR = Path(__file__).resolve().parents[1] / "uav_sim"
PACKAGE = "uav_sim"
LAZY_OK = {"uav_sim.scene"}  # pybullet: imported only when the pybullet renderer is asked for


def _module_name(path: Path) -> str:
    return PACKAGE if path.stem == "__init__" else f"{PACKAGE}.{path.stem}"


def _imports(path: Path) -> tuple[set[str], set[str]]:
    """(module-level, function-level) sibling modules imported by the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    top: set[str] = set()
    nested: set[str] = set()

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            targets: list[str] = []
            if isinstance(child, ast.Import):
                targets = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                targets = [child.module] + [f"{child.module}.{a.name}" for a in child.names]
            for t in targets:
                if t.startswith(PACKAGE + ".") and (PKG_DIR / f"{t.split('.')[1]}.py").exists():
                    (nested if inner else top).add(f"{PACKAGE}.{t.split('.')[1]}")
            visit(child, inner)

    visit(tree, False)
    me = _module_name(path)
    return top - {me}, nested - {me}


def _graph() -> dict[str, tuple[set[str], set[str]]]:
    return {_module_name(p): _imports(p) for p in sorted(PKG_DIR.glob("*.py"))}


def test_no_import_cycle_even_through_function_level_imports() -> None:
    graph = {m: top | nested for m, (top, nested) in _graph().items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def walk(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                cycle = [*stack[stack.index(n):], n]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if n not in state:
                walk(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            walk(m)


def test_function_level_sibling_imports_only_defer_pybullet() -> None:
    offenders = {m: sorted(nested - LAZY_OK) for m, (_top, nested) in _graph().items() if nested - LAZY_OK}
    assert not offenders, f"function-level imports of siblings (import at the top instead): {offenders}"


def test_world_modules_import_one_way() -> None:
    graph = _graph()
    order = ["uav_sim.model", "uav_sim.geometry", "uav_sim.worldfile", "uav_sim.paths", "uav_sim.generator",
             "uav_sim.world", "uav_sim.camera"]
    assert graph["uav_sim.model"] == (set(), set()) and graph["uav_sim.camera"] == (set(), set())
    for i, m in enumerate(order[:-1]):
        later = set(order[i + 1:])
        assert not (graph[m][0] | graph[m][1]) & later, f"{m} imports a module above it"


def test_every_module_imports_on_its_own() -> None:
    for p in sorted(PKG_DIR.glob("*.py")):
        name = _module_name(p)
        if name.endswith(("sim_node", "ros_io")):
            continue  # the ROS adapters: tests/test_workspace.py imports them with rclpy
        importlib.import_module(name)
