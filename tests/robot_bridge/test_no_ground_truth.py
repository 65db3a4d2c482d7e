"""The estimator and planner see only what a real robot would have.

- Import graph (AST, every import anywhere in a module, lazy ones included):
  friction_model, meshing and grasp_service import nothing from robot_bridge, so
  nothing from its object library (true friction, part geometry, poses).
- The robot-side loops (robot_bridge.active_exploration) never touch an object model.
- The pybullet backend's outputs carry no truth: a capture has ``extra["view"]``
  only, aims at the workspace whatever the object's pose, and a trace is the four
  measured arrays, unchanged when the model's face normal is falsified.
- The finger's torsional friction is a physical (Hertz) value, not the planner's r_c.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
TRUTH_NAMES = {"true_friction", "part_index", "load_object", "choose_stroke", "check_stroke",
               "surface_normal", "hand_press_direction", "hand_placed_stroke",
               "signed_distance", "raycast", "ObjectSpec", "object_pose", "spec"}


def _imports(path: Path, source: str | None = None) -> list[str]:
    """Return the absolute module names the module at ``path`` (in the repository)
    imports, relative ones resolved, each ``from m import a`` also as ``m.a``, and the
    string arguments of import_module; ``source`` replaces the file's text."""
    package = ".".join(path.relative_to(REPO).with_suffix("").parts[:-1])
    out = []
    text = path.read_text() if source is None else source
    for node in ast.walk(ast.parse(text, str(path))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            out.append(base)
            out += [f"{base}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(
                node.func, "id", "")) in ("import_module", "__import__"):
            out += [a.value for a in node.args if isinstance(a, ast.Constant)
                    and isinstance(a.value, str)]
    return out


def test_import_scanner_sees_relative_lazy_and_dynamic_imports():
    found = _imports(REPO / "grasp_service" / "probe.py", (
        "def f():\n    from ..robot_bridge.objects import library\n"
        "    import importlib\n    importlib.import_module('robot_bridge.x')\n"
        "    from .quality import ferrari_canny\n"))
    assert "robot_bridge.objects.library" in found
    assert "robot_bridge.x" in found
    assert "grasp_service.quality" in found


@pytest.mark.parametrize("package", ["friction_model", "meshing", "grasp_service"])
def test_estimator_mesher_and_planner_import_nothing_from_the_robot_side(package):
    files = sorted((REPO / package).rglob("*.py"))
    assert len(files) >= 5
    bad = {f.name: [m for m in _imports(f) if m.split(".")[0] == "robot_bridge"]
           for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


@pytest.mark.parametrize("module", ["active_exploration.py", "exploration_results.py"])
def test_active_loops_use_no_object_model(module):
    """The robot-side loops plan from the cloud (friction_model.stroke_planning): they
    import nothing of the object library and never use a model, a pose or true
    friction."""
    path = REPO / "robot_bridge" / module
    assert [m for m in _imports(path) if m.startswith("robot_bridge.objects")] == []
    names = {n.id for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(ast.parse(path.read_text()))
              if isinstance(n, ast.Attribute)}
    assert names & TRUTH_NAMES == set()


def test_finger_torsion_is_the_hertz_lever_not_the_planner_contact_radius():
    from grasp_service.params import METRIC
    from robot_bridge.sim import scene

    # a = (3 P R / 4 E*)^(1/3), E* = E / (1 - nu^2); lever = 3 pi a / 16
    e_star = 2.5e9 / (1 - 0.35**2)
    a = (3 * 20.0 * 0.03 / (4 * e_star)) ** (1 / 3)
    assert a == pytest.approx(5.405e-4, rel=1e-3)
    assert scene.FINGER_SPINNING_FRICTION == pytest.approx(3 * np.pi / 16 * a, rel=1e-12)
    assert scene.FINGER_SPINNING_FRICTION == pytest.approx(3.184e-4, rel=1e-3)
    # the patch grows as P^(1/3) and R^(1/3)
    lever = scene.hertz_torsion_lever
    assert lever(160.0, 0.03, 2.5e9, 0.35) == pytest.approx(2 * lever(20.0, 0.03, 2.5e9, 0.35))
    assert lever(20.0, 0.24, 2.5e9, 0.35) == pytest.approx(2 * lever(20.0, 0.03, 2.5e9, 0.35))
    # not derived from the planner's soft-finger radius, which stays a planner parameter
    assert abs(scene.FINGER_SPINNING_FRICTION - 2 / 3 * METRIC.contact_radius) > 1e-3
    src = (REPO / "robot_bridge" / "sim" / "scene.py")
    assert not [m for m in _imports(src) if m.startswith("grasp_service")]


# ---------------------------------------------------------------------- the simulator
def test_pybullet_fingers_carry_the_physical_spinning_friction():
    import pybullet as pb

    from robot_bridge.sim.pybullet_backend import PybulletBackend
    from robot_bridge.sim.scene import FINGER_SPINNING_FRICTION

    with PybulletBackend("book", seed=0) as b:
        for j in (9, 10):
            info = pb.getDynamicsInfo(b.scene.robot, j, physicsClientId=b.scene.client)
            assert info[7] == pytest.approx(FINGER_SPINNING_FRICTION, rel=1e-6)


def test_capture_carries_no_truth_and_never_reads_the_object_pose(monkeypatch, tmp_path):
    import pybullet as pb

    from friction_model.pointcloud import read_cloud
    from robot_bridge.sim.pybullet_backend import PybulletBackend
    from robot_bridge.sim.scene import WORKSPACE_BOX

    moved = None
    with PybulletBackend("book", seed=0) as b:
        T = b.object_pose()
        poses = b.camera_poses(3)
        moved = T.copy()
        moved[:2, 3] += [0.06, -0.05]
        with monkeypatch.context() as m:
            def no_pose(*args, **kwargs):
                raise AssertionError("the capture read the object's pose")

            m.setattr(pb, "getBasePositionAndOrientation", no_pose)
            cloud = b.capture(2)
        assert set(cloud.extra) == {"view"}
        lo, hi = np.asarray(WORKSPACE_BOX)
        assert np.all((cloud.xyz >= lo) & (cloud.xyz <= hi))
        cloud.to_ply(str(tmp_path / "c.ply"))
        assert set(read_cloud(str(tmp_path / "c.ply")).extra) == {"view"}
    with PybulletBackend("book", seed=0, world_from_object=moved) as b:
        # the cameras stay where the workspace is, wherever the object lies
        for P, Q in zip(poses, b.camera_poses(3), strict=True):
            np.testing.assert_array_equal(P, Q)
        shifted = b.capture(2)
    top = shifted.xyz[shifted.xyz[:, 2] > 0.03]             # the book's top face
    np.testing.assert_allclose(np.median(top[:, :2], axis=0), moved[:2, 3], atol=0.01)


@pytest.mark.slow
def test_trace_is_the_same_when_the_model_normal_is_falsified(monkeypatch):
    """The model's face normal enters nowhere: with check_stroke returning a normal
    tilted 30 degrees, the trace is bit-identical."""
    from dataclasses import replace

    from robot_bridge.sim import exploration
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    start, end = np.array([0.45, 0.0, 0.013]), np.array([0.53, 0.0, 0.013])
    with PybulletBackend("sandpaper_board", seed=3) as b:
        honest = b.explore(start, end)
    real = exploration.check_stroke

    def lying(*args, **kwargs):
        chk = real(*args, **kwargs)
        return replace(chk, normal=np.array([0.5, 0.0, np.sqrt(0.75)]))

    monkeypatch.setattr(exploration, "check_stroke", lying)
    with PybulletBackend("sandpaper_board", seed=3) as b:
        lied = b.explore(start, end)
    # what the wrist measures, nothing of the model: the force vector is the sensor's
    # the commanded press and the fingertip's ridge (forward kinematics): what the robot knows
    assert set(lied.to_dict()) == {"contact_xyz", "f_tangential", "f_normal", "t", "force",
                                   "press", "tip_axis"}
    np.testing.assert_array_equal(lied.force, honest.force)
    np.testing.assert_array_equal(lied.press, honest.press)
    np.testing.assert_array_equal(lied.tip_axis, honest.tip_axis)
    np.testing.assert_allclose(lied.press, np.tile([0.0, 0.0, -1.0], (len(lied.press), 1)))
    np.testing.assert_array_equal(lied.contact_xyz, honest.contact_xyz)
    np.testing.assert_array_equal(lied.f_tangential, honest.f_tangential)
    np.testing.assert_array_equal(lied.f_normal, honest.f_normal)
