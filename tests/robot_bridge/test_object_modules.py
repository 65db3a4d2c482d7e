"""The object library's modules: one job each, imported one way, no private names shared.

An AST scan of every ``from m import name`` (lazy ones inside functions included):
the modules of ``robot_bridge.objects`` import one another without a cycle, the
types import none of the parsing, loading or geometry, nothing there reaches
into the simulator, and no file in the tree imports a private name of theirs.
"""

from __future__ import annotations

import ast
import importlib.util
from graphlib import TopologicalSorter
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
OBJECTS = REPO / "robot_bridge" / "objects"


def _from_imports(path: Path) -> list[tuple[str, str]]:
    """Return ``(module, name)`` of each ``from module import name`` in the file at ``path``
    (relative modules resolved against its package), ``(module, "")`` of ``import module``."""
    package = ".".join(path.relative_to(REPO).parent.parts)
    pairs = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            module = (importlib.util.resolve_name("." * node.level + (node.module or ""),
                                                  package)
                      if node.level else node.module)
            pairs += [(module, alias.name) for alias in node.names]
        elif isinstance(node, ast.Import):
            pairs += [(alias.name, "") for alias in node.names]
    return pairs


def _object_module_graph() -> dict[str, set[str]]:
    """Return ``{module: modules of robot_bridge.objects it imports}`` over its files."""
    paths = {f"robot_bridge.objects.{p.stem}": p for p in OBJECTS.glob("*.py")
             if p.stem != "__init__"}
    graph = {}
    for name, path in paths.items():
        graph[name] = {candidate for module, imported in _from_imports(path)
                       for candidate in (module, f"{module}.{imported}")
                       if candidate in paths and candidate != name}
    return graph


def test_object_modules_import_one_another_without_a_cycle():
    graph = _object_module_graph()
    assert {"robot_bridge.objects.types", "robot_bridge.objects.parsing",
            "robot_bridge.objects.geometry", "robot_bridge.objects.library"} <= set(graph)
    order = list(TopologicalSorter(graph).static_order())   # CycleError on a cycle
    # the types come before what is built on them
    assert order.index("robot_bridge.objects.types") < order.index(
        "robot_bridge.objects.parsing") < order.index("robot_bridge.objects.library")
    assert graph["robot_bridge.objects.types"] <= {"robot_bridge.objects.mesh_parts"}


@pytest.mark.parametrize("path", sorted(OBJECTS.glob("*.py")), ids=lambda p: p.name)
def test_object_modules_do_not_reach_into_the_simulator(path):
    bad = [m for m, _ in _from_imports(path)
           if m == "pybullet" or m.startswith("robot_bridge.sim")]
    assert bad == []
    assert "vhacd(" not in path.read_text()


def test_no_file_imports_a_private_name_of_the_object_library():
    owned = ("robot_bridge.objects", "robot_bridge.sim.mesh_shapes")
    found = []
    for top in ("robot_bridge", "grasp_service", "friction_model", "meshing", "tests",
                "benchmarks"):
        for path in (REPO / top).rglob("*.py"):
            found += [f"{path.relative_to(REPO)}: {m}.{n}" for m, n in _from_imports(path)
                      if m.startswith(owned) and n.startswith("_")]
    assert found == []
