"""The package's import graph, read from the source with ast: every import (top-level or inside a
function) goes down the floors of docs/architecture.md, or stays inside its own subpackage or
module, and no modules import each other in a circle. A new subpackage or top-level module must be
given its floor here (and in the doc) before this passes."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = "pa_bicoop_ros"
ROOT = Path(__file__).resolve().parents[2] / PACKAGE

# Bottom first. A unit is a subpackage or a module directly in the package; it imports only units
# of lower floors. Units sharing a floor import none of each other.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("errors",),
    ("resources", "configuration"),
    ("geometry",),
    ("cell",),
    ("keyframe", "kinematics"),
    ("perception",),
    ("messages", "control", "model"),
    ("hardware", "data", "policy"),
    ("sim", "training", "inference", "policy_benchmark"),
    ("calibration", "evaluation"),
    ("nodes",),
    ("orchestration",),
    ("cli",),
)
FLOOR = {unit: level for level, units in enumerate(FLOORS) for unit in units}

def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    path = ROOT.parent.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def imported_modules(path: Path) -> set[str]:
    """The package's modules that `path` imports anywhere in its body (`from a import b`: a.b if
    b is a module, else a)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            submodules = {f"{node.module}.{alias.name}" for alias in node.names}
            names |= {name for name in submodules if is_module(name)} or {node.module}
    return {name for name in names if name.startswith(f"{PACKAGE}.")}


def unit(module: str) -> str:
    return module.split(".")[1]


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    """Every module's imports of the package (read in the worker that runs these tests, not at
    collection: each xdist worker collects every test module)."""
    return {module_name(path): imported_modules(path) for path in sorted(ROOT.rglob("*.py"))}


def test_every_unit_has_a_floor(graph):
    units = {unit(module) for module in graph if module != PACKAGE}
    assert units - FLOOR.keys() == set(), "give these a floor in FLOORS and docs/architecture.md"
    assert FLOOR.keys() - units == set(), "these units no longer exist"


def test_imports_only_go_down(graph):
    upward = sorted(
        f"{module} imports {target} (floor {FLOOR[unit(module)]} -> {FLOOR[unit(target)]})"
        for module, targets in graph.items() if module != PACKAGE
        for target in targets
        if unit(target) != unit(module) and FLOOR[unit(target)] >= FLOOR[unit(module)]
    )
    assert upward == []


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm: the components of more than one module (the import cycles)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph.get(node, ()):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return cycles


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert strongly_connected(graph) == [["a", "b", "c"]]


def test_no_modules_import_each_other_in_a_circle(graph):
    assert strongly_connected(graph) == []


@pytest.mark.parametrize("source, expected", [
    ("from pa_bicoop_ros.sim.tasks import base", {"pa_bicoop_ros.sim.tasks.base"}),
    ("from pa_bicoop_ros.sim.tasks.base import Task", {"pa_bicoop_ros.sim.tasks.base"}),
    ("def f():\n    import pa_bicoop_ros.nodes.ros_io", {"pa_bicoop_ros.nodes.ros_io"}),
])
def test_the_walk_sees_every_kind_of_import(tmp_path, source, expected):
    path = tmp_path / "module.py"
    path.write_text(source)
    assert imported_modules(path) == expected
