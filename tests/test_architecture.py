"""The import rule of docs/architecture.md, checked on every module of the tree.

The packages form one chain, each importing only those before it:

    fgrasp_core <- friction_model <- meshing <- grasp_service <- robot_bridge <- fgrasp_app

Every ``import`` counts, at module level or inside a function (a lazy import is still a
dependency), absolute or relative. A module may not import a private name (``_x``) from
another module either: what is used elsewhere is public where it is defined.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The packages, lowest first: each may import only the ones before it.
LAYERS = ("fgrasp_core", "friction_model", "meshing", "grasp_service", "robot_bridge",
          "fgrasp_app")


def _modules(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        yield path, ".".join(parts[:-1] if path.name == "__init__.py" else parts)


def _imports(path: Path, module: str):
    """Yield ``(line, imported module, names)`` of every import in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module.rsplit(".", 1)[0] if path.name != "__init__.py" else module
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield node.lineno, target, tuple(a.name for a in node.names)


def _layer(target: str) -> str | None:
    top = target.split(".", 1)[0]
    return top if top in LAYERS else None


def _violations(package: str) -> list[str]:
    allowed = set(LAYERS[:LAYERS.index(package) + 1])
    out = []
    for path, module in _modules(package):
        for line, target, _ in _imports(path, module):
            layer = _layer(target)
            if layer is not None and layer not in allowed:
                out.append(f"{path.relative_to(ROOT)}:{line}: imports {target} "
                           f"({layer} is above {package})")
    return out


@pytest.mark.parametrize("package", LAYERS)
def test_each_package_imports_only_those_below_it(package):
    assert (ROOT / package / "__init__.py").is_file(), f"{package} is not a package"
    assert _violations(package) == []


def test_no_module_imports_a_private_name_from_another():
    found = []
    for package in LAYERS:
        for path, module in _modules(package):
            for line, target, names in _imports(path, module):
                private = [n for n in names if n.startswith("_") and not n.startswith("__")]
                if private and _layer(target):
                    found.append(f"{path.relative_to(ROOT)}:{line}: from {target} import "
                                 f"{', '.join(private)}")
    assert found == []


def test_the_rule_catches_an_upward_import(tmp_path, monkeypatch):
    # the checker itself: a core module importing robot_bridge is reported
    fake = tmp_path / "fgrasp_core"
    fake.mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "bad.py").write_text("def f():\n    from robot_bridge.wire import SCHEMA\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert _violations("fgrasp_core") == [
        "fgrasp_core/bad.py:2: imports robot_bridge.wire (robot_bridge is above fgrasp_core)"]


def test_the_architecture_page_states_the_same_chain():
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert " <- ".join(LAYERS) in page
