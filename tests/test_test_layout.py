"""The test suite's own layout: every test directory is a package and every test file
imports one way.

Shared factories live in helper modules (``tests/loopback.py``,
``tests/friction_model/friction_scenes.py``, ...) imported by their full name
(``from tests.x.helpers import name``); fixtures live in conftest.py files, which pytest
finds on its own. So no file under tests/ may import a test module (``test_*.py``) or a
conftest module, import relatively or by a bare name a tests/ module has, load a module
from a file path, or edit ``sys.path``.
"""

import ast
import re
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

#: Directories of data, not code (fuzz inputs).
DATA_DIRS = ("fuzz_corpus",)

#: The list methods that change ``sys.path``.
_MUTATORS = {"insert", "append", "extend", "remove", "pop", "clear", "reverse", "sort",
             "__setitem__", "__delitem__", "__iadd__"}

#: Calls that load a module from a file path instead of importing it by name.
_PATH_LOADERS = {"spec_from_file_location", "SourceFileLoader", "run_path"}


def _python_files() -> list[Path]:
    return sorted(p for p in TESTS.rglob("*.py")
                  if "__pycache__" not in p.parts
                  and not any(d in p.relative_to(TESTS).parts for d in DATA_DIRS))


def _local_module_names() -> set[str]:
    """Names a file or package under tests/ has (``friction_scenes``, ``test_service``,
    ``ros2``, ...): a bare import of one of them means sys.path was pointed inside
    tests/. The repository's own top-level modules (tests/meshing mirrors meshing) are
    not among them."""
    names = {p.stem for p in _python_files() if p.stem != "__init__"}
    names |= {p.parent.name for p in _python_files()
              if p.name == "__init__.py" and p.parent != TESTS}
    top_level = {p.stem for p in TESTS.parent.iterdir()
                 if p.suffix == ".py" or (p / "__init__.py").is_file()}
    return names - top_level


def _is_test_or_conftest(name: str) -> bool:
    return name.startswith("test_") or name == "conftest"


def _is_sys_path(node: ast.AST) -> bool:
    return (isinstance(node, ast.Attribute) and node.attr == "path"
            and isinstance(node.value, ast.Name) and node.value.id == "sys")


def layout_violations(source: str, local_names: set[str]) -> list[str]:
    """Return one message per import in ``source`` that breaks the suite's import rule.

    Parameters
    ----------
    source : str
        The text of a Python file under tests/.
    local_names : set of str
        The module names files and packages under tests/ have (bare imports of these
        are flagged).
    """
    found = []
    for node in ast.walk(ast.parse(source)):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            parts = module.split(".") if module else []
            if node.level:
                found.append(f"line {line}: relative import 'from {'.' * node.level}{module}'"
                             " (import by the full name: from tests.x.y import ...)")
            if any(_is_test_or_conftest(p) for p in parts) or any(
                    _is_test_or_conftest(a.name) for a in node.names):
                found.append(f"line {line}: imports a test module or conftest "
                             f"({module or '.'}); move the shared helper to a helper module")
            if not node.level and parts and parts[0] in local_names:
                found.append(f"line {line}: bare import of tests/ module '{module}' "
                             "(import it as tests....)")
            if module == "sys" and any(a.name == "path" for a in node.names):
                found.append(f"line {line}: imports sys.path (tests do not edit sys.path)")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if any(_is_test_or_conftest(p) for p in parts):
                    found.append(f"line {line}: imports a test module or conftest "
                                 f"({alias.name}); move the shared helper to a helper module")
                if parts[0] in local_names:
                    found.append(f"line {line}: bare import of tests/ module '{alias.name}' "
                                 "(import it as tests....)")
        elif isinstance(node, ast.Call):
            func = node.func
            if (isinstance(func, ast.Attribute) and func.attr in _MUTATORS
                    and _is_sys_path(func.value)):
                found.append(f"line {line}: sys.path.{func.attr}() edits sys.path")
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if name in _PATH_LOADERS:
                found.append(f"line {line}: {name}() loads a module from a file path "
                             "(import it by name)")
        elif isinstance(node, ast.Assign | ast.AugAssign | ast.AnnAssign | ast.Delete):
            targets = node.targets if isinstance(node, ast.Assign | ast.Delete) else [
                node.target]
            for t in targets:
                if _is_sys_path(t) or (isinstance(t, ast.Subscript) and _is_sys_path(t.value)):
                    found.append(f"line {line}: assigns to sys.path")
    return found


def test_every_test_directory_is_a_package():
    missing = sorted(str(d.relative_to(TESTS.parent)) for d in {p.parent for p in
                     _python_files()} if not (d / "__init__.py").is_file())
    assert not missing, f"no __init__.py in: {missing}"


def test_no_file_under_tests_breaks_the_import_rule():
    local = _local_module_names()
    broken = {}
    for path in _python_files():
        found = layout_violations(path.read_text(), local)
        if found:
            broken[str(path.relative_to(TESTS.parent))] = found
    assert not broken, broken


def test_the_tree_has_the_modules_the_rule_knows_of():
    # the bare-import check compares against these names: a wrong scan finds none
    local = _local_module_names()
    assert {"friction_scenes", "test_service", "conftest", "loopback", "ros2"} <= local
    assert not {"tests", "__init__", "meshing", "friction_model"} & local


GOOD = """
import os
import sys
import numpy as np
from fgrasp_core.checks import InputError
from tests.loopback import free_port
from tests.grasp_service.friction_meshes import mug_mesh
from tests.grasp_service.ros2 import rmw_client as rc
from meshing.friction_mesh import FrictionMesh
env = {"PYTHONPATH": os.pathsep.join(sys.path)}
"""


#: A breach of each kind (name: (source, what the message says)).
BREACHES = {
    "relative-test-module": ("from .test_hold import _random_grasps", "imports a test module"),
    "relative-import": ("from .test_hold import _random_grasps", "relative import"),
    "absolute-test-module": ("from tests.grasp_service.test_worker_pool import spin_forever",
                             "imports a test module"),
    "test-module-in-function": (
        "def f():\n    from tests.robot_bridge.test_pybullet_backend import top_grasp\n",
        "imports a test module"),
    "test-module-as-name": ("from tests.grasp_service import test_service",
                            "imports a test module"),
    "import-test-module": ("import tests.grasp_service.test_service as ts",
                           "imports a test module"),
    "relative-conftest": ("from .conftest import standing_box", "or conftest"),
    "absolute-conftest": ("from tests.grasp_service.conftest import standing_box",
                          "or conftest"),
    "relative-helper": ("from . import rmw_client as rc", "relative import"),
    "bare-helper": ("from friction_scenes import bands",
                    "bare import of tests/ module 'friction_scenes'"),
    "bare-test-module": ("import test_service", "bare import"),
    "sys-path-insert": ("import sys\nsys.path.insert(0, '/x')",
                        r"sys\.path\.insert\(\) edits sys\.path"),
    "sys-path-append": ("import sys\nsys.path.append('/x')", "edits sys.path"),
    "sys-path-assign": ("import sys\nsys.path = ['/x']", "assigns to sys.path"),
    "sys-path-slice": ("import sys\nsys.path[:0] = ['/x']", "assigns to sys.path"),
    "sys-path-iadd": ("import sys\nsys.path += ['/x']", "assigns to sys.path"),
    "from-sys-import-path": ("from sys import path", "imports sys.path"),
    "spec-from-file": ("import importlib.util\n"
                       "importlib.util.spec_from_file_location('m', 'test_x.py')",
                       "loads a module from a file path"),
    "run-path": ("import runpy\nrunpy.run_path('x.py')", "loads a module from a file path"),
}


@pytest.mark.parametrize(("source", "message"), list(BREACHES.values()), ids=list(BREACHES))
def test_the_rule_catches_each_kind_of_breach(source, message):
    found = layout_violations(source, {"friction_scenes", "test_service", "rmw_client"})
    assert any(re.search(message, f) for f in found), found


def test_the_rule_passes_full_name_imports_and_reading_sys_path():
    assert layout_violations(GOOD, _local_module_names()) == []
