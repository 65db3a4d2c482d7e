import numpy as np
import pytest

from fgrasp_app.experiment.finger_check import (
    _critical,
    _fit,
    _tub_com,
    bar_object,
    top_down_grasp,
    tub_object,
)
from grasp_service.hold import PANDA_START_ROTATION, HoldParams, hold_margin, path_gravity
from robot_bridge.objects.library import list_objects, load_object


def test_start_rotation_is_the_simulated_pandas_at_home():
    """The hold model's test path starts where the trial's arm does (HOME_Q)."""
    import pybullet as pb
    import pybullet_data

    from robot_bridge.sim.panda import GRIPPER_LINK, HOME_Q
    from robot_bridge.sim.scene import pose_from_pb

    cid = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        robot = pb.loadURDF("franka_panda/panda.urdf", useFixedBase=True, physicsClientId=cid)
        for turn in (0.0, np.pi / 2):  # and the last joint turns about the vertical
            q = HOME_Q.copy()
            q[6] += turn
            for j, v in enumerate(q):
                pb.resetJointState(robot, j, float(v), physicsClientId=cid)
            s = pb.getLinkState(robot, GRIPPER_LINK, computeForwardKinematics=True,
                                physicsClientId=cid)
            R = pose_from_pb(s[4], s[5])[:3, :3]
            c, sn = np.cos(turn), np.sin(turn)
            Rz = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1.0]])
            np.testing.assert_allclose(R, PANDA_START_ROTATION @ Rz, atol=2e-3)
    finally:
        pb.disconnect(cid)


def test_generated_objects_and_their_grasps():
    bar = load_object(bar_object(0.3))
    assert bar.mass == pytest.approx(0.4)
    tub = load_object(tub_object(0.5))
    assert tub.mass == pytest.approx(0.5)
    com = _tub_com()
    assert com[1] == pytest.approx(0.0, abs=1e-12)
    assert 0 < com[2] < 0.04
    T = bar.world_from_object()
    g = top_down_grasp(T, (0.02, 0.0, 0.018), 0.022, 0.3)
    np.testing.assert_allclose(g.contacts[1] - g.contacts[0], [0, 0.022, 0], atol=1e-12)
    np.testing.assert_allclose(g.pose[:3, 1], [0, 1, 0], atol=1e-12)   # closes along +y
    np.testing.assert_allclose(g.pose[:3, 2], [0, 0, -1], atol=1e-12)  # approaches down
    assert np.all(np.einsum("ij,ij->i", g.normals, g.contacts[::-1] - g.contacts) > 0)
    # top-down: the whole test sees one gravity direction
    dirs, _ = path_gravity(g.pose[None])
    np.testing.assert_allclose(dirs[0], np.tile([0, 0, -1.0], (len(dirs[0]), 1)), atol=1e-12)


def test_critical_value_and_fit():
    assert _critical([0, 1, 2, 3], [True, True, False, False]) == 1.5
    assert _critical([0, 1, 2], [False, False, False]) == 0
    assert _critical([0, 1], [True, True]) is None
    # the fitted torsion radius makes the model's margin 1 at the given offset
    bar = load_object(bar_object(0.3))
    T = bar.world_from_object()
    g = top_down_grasp(T, (0.02, 0.0, 0.018), 0.022, 0.3)
    com = T[:3, 3] + [0, 0, 0.015]

    def hold(r):
        return hold_margin(g.contacts[None], g.normals[None], np.full((1, 2), 0.3), g.pose[None],
                           com, 0.4, HoldParams(contact_radius=r))[0][0]

    r = _fit(hold, 1e-4, 0.05)
    assert hold(r) == pytest.approx(1.0, abs=1e-4)
    assert hold(0.005) < 1.0 < hold(0.05)


def test_every_library_mass_and_friction_cites_its_source():
    for name in list_objects():
        spec = load_object(name)
        for p in spec.parts:
            assert p.mu_source, (name, p.name)
            assert p.mass_source, (name, p.name)
            assert p.mass > 0
        assert all("mass_source" in part for part in spec.summary()["parts"])


def test_the_cylinder_and_its_mesh():
    from fgrasp_app.experiment.finger_check import cylinder_object, shape_mesh

    spec = cylinder_object(0.025, 0.6)
    obj = load_object(spec)
    assert obj.mass == pytest.approx(0.4)
    T = obj.world_from_object()
    mesh = shape_mesh(spec, T)
    lo, hi = mesh.bounds
    np.testing.assert_allclose(hi - lo, [0.216, 0.05, 0.05], atol=1e-4)   # plates 8 mm each
    # the mesh agrees with the object's own signed distance on its surface
    from robot_bridge.objects.geometry import signed_distance

    pts = mesh.sample(200, seed=0) if "seed" in mesh.sample.__code__.co_varnames else \
        mesh.sample(200)
    assert np.abs(signed_distance(obj, pts, world_from_object=T)).max() < 2e-4


def test_the_simulated_pad_resists_little_torsion_on_a_cylinder_as_the_patch_model_says():
    """Ground truth from the simulator: a lying cylinder grasped across 16 mm from its
    centre of mass drops, while the same grasp at its centre holds; the uniform lever of a
    flat pad predicts both hold, the patch model on the re-built mesh (the planner's view,
    with the identified gap and flatness limit) predicts the drop."""
    from dataclasses import replace

    from fgrasp_app.experiment.finger_check import _trials, cylinder_object, rebuilt_mesh
    from grasp_service.contact_patch import torsion_levers

    r, mu = 0.015, 0.6
    spec = cylinder_object(r, mu)
    mesh = rebuilt_mesh(spec)
    uniform = HoldParams(contact_radius=0.0139, patch_radius=0.014)
    patch = replace(uniform, torsion_model="patch")
    for d, holds in ((0.0, True), (0.016, False)):
        T, g, res = _trials(spec, lambda T, d=d: top_down_grasp(T, (d, 0.0, r), 2 * r, mu), 20.0)
        assert res.success is holds, (d, res.reason)
        com = T[:3, 3] + T[:3, :3] @ [0.0, 0.0, r]
        args = (g.contacts[None], g.normals[None], np.full((1, 2), mu), g.pose[None], com, 0.4)
        assert hold_margin(*args, uniform)[0][0] > 1.0
        levers = torsion_levers(mesh, g.contacts[None], g.pose[None], 0.0139)
        assert np.all(levers < 0.35 * 0.0139)   # about 3 mm: a strip, not the pad
        assert bool(hold_margin(*args, patch, torsion_radii=levers)[0][0] >= 1.0) is holds


def test_the_patch_check_predicts_patches_on_the_mesh_the_planner_would_have():
    """The re-built mesh of a generated cylinder is the planner's view: close to the exact
    shape (within the reconstruction's few mm) but not it; a bad geometry names the field."""
    from fgrasp_app.experiment.finger_check import (
        cylinder_object,
        patch_check,
        rebuilt_mesh,
        shape_mesh,
    )
    from fgrasp_core.errors import InputError

    spec = cylinder_object(0.025, 0.6)
    T = load_object(spec).world_from_object()
    exact, rebuilt = shape_mesh(spec, T), rebuilt_mesh(spec)
    np.testing.assert_allclose(rebuilt.bounds[1], exact.bounds[1], atol=0.004)
    # its lower rim is cut at the table, its surface within a few mm of the exact one
    from robot_bridge.objects.geometry import signed_distance

    pts = rebuilt.vertices[rebuilt.vertices[:, 2] > 0.01]
    dist = np.abs(signed_distance(load_object(spec), pts, world_from_object=T))
    assert np.median(dist) < 0.0015
    assert dist.max() < 0.006
    assert len(rebuilt.faces) != len(exact.faces)
    with pytest.raises(InputError, match="geometry") as err:
        patch_check(HoldParams(), geometry="perfect")
    assert err.value.field == "geometry"
