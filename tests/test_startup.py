"""Start-up of the ``fgrasp`` command line: what it imports, and the lazy package exports
(:mod:`fgrasp_core.lazy`) that keep ``import pkg`` cheap.

The import checks run in a fresh interpreter (a subprocess), since this one has
already imported everything the other tests use.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Modules no ``--help`` may load: each costs 0.1-1 s of start-up.
HEAVY = ("numpy", "scipy", "trimesh", "open3d", "pybullet", "zenoh", "matplotlib", "fcl",
         "rosbags", "jsonschema", "PIL")

PACKAGES = ("friction_model", "meshing", "grasp_service", "grasp_service.ros2", "robot_bridge",
            "fgrasp_app.experiment", "robot_bridge.objects", "robot_bridge.sim", "fgrasp_app")


def _imported_after(script: str) -> set[str]:
    """Run ``script`` in a fresh interpreter; return the top-level names of the modules it
    left in ``sys.modules``."""
    code = (f"{script}\nimport json, sys\n"
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return set(json.loads(proc.stdout.splitlines()[-1]))


def test_help_of_every_command_imports_nothing_heavy():
    script = """
import argparse, contextlib, io
from fgrasp_app.cli import build_parser

def walk(parser):
    parser.format_help()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                walk(sub)

walk(build_parser())
with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
    build_parser().parse_args(["--help"])
"""
    loaded = _imported_after(script)
    assert {"fgrasp_app", "robot_bridge"} <= loaded  # the script ran what it should
    assert not loaded & set(HEAVY), f"fgrasp --help imported {sorted(loaded & set(HEAVY))}"


def test_the_error_class_loads_without_numpy():
    loaded = _imported_after("from friction_model import InputError\n"
                             "from fgrasp_core.checks import InputError as Same\n"
                             "assert InputError is Same")
    assert "numpy" in loaded  # fgrasp_core.checks needs it; the next line does not
    assert not _imported_after("from friction_model import InputError") & set(HEAVY)


def test_the_check_can_see_a_heavy_import():
    # the same check on a script that does import numpy: it must be caught
    assert "numpy" in _imported_after("import fgrasp_core.checks")


@pytest.mark.parametrize("package", PACKAGES)
def test_importing_a_package_loads_none_of_its_modules(package):
    loaded = _imported_after(f"import {package}")
    assert not loaded & set(HEAVY), f"import {package} loaded {sorted(loaded & set(HEAVY))}"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves_to_its_defining_module(package):
    pkg = importlib.import_module(package)
    assert pkg.__all__
    assert len(set(pkg.__all__)) == len(pkg.__all__)
    assert set(pkg.__all__) <= set(dir(pkg))
    for name in pkg.__all__:
        value = getattr(pkg, name)
        where = pkg._lazy_where[name]
        assert getattr(importlib.import_module(where, package), name) is value, name
        namespace: dict = {}
        exec(f"from {package} import {name}", namespace)
        assert namespace[name] is value, name


def test_an_export_named_like_its_module_stays_the_export():
    # ``meshing.reconstruct`` (module) defines ``reconstruct`` (function): importing the
    # module must not replace the package's function, as with an eager __init__
    import meshing
    import meshing.reconstruct  # noqa: F401  (binds the submodule on the package)
    from friction_model import supervoxels

    assert callable(meshing.reconstruct)
    assert meshing.reconstruct.__name__ == "reconstruct"
    assert supervoxels.__name__ == "supervoxels"
    assert not hasattr(supervoxels, "__path__")
    assert sys.modules["meshing.reconstruct"].reconstruct is meshing.reconstruct


def test_submodules_and_unknown_names():
    import friction_model

    assert friction_model.pipeline is sys.modules["friction_model.pipeline"]
    with pytest.raises(AttributeError, match="module 'friction_model' has no attribute 'nope'"):
        friction_model.nope  # noqa: B018
    with pytest.raises(ImportError, match="cannot import name 'nope'"):
        exec("from meshing import nope", {})
