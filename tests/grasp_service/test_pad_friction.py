"""The friction a finger pad gets: the mean and spread of the faces it bears on."""

import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from grasp_service.contact_patch import PAD_HALF_WIDTH, pad_friction, pad_patches
from grasp_service.grasp import Grasp
from grasp_service.hold import HoldParams
from grasp_service.hold_scores import pad_model, score_grasps
from grasp_service.planner import plan
from meshing.friction_mesh import FrictionMesh

LOW, HIGH, VAR = 0.2, 0.8, 0.01


def _two_material_box() -> FrictionMesh:
    """A 6 cm cube, mu 0.2 where x < 0 and 0.8 where x > 0 (faces of 0.94 mm, none across
    x = 0), variance 0.01 everywhere."""
    tm = trimesh.creation.box(extents=(0.06, 0.06, 0.06))
    for _ in range(6):
        tm = tm.subdivide()
    mu = np.where(tm.triangles_center[:, 0] < 0.0, LOW, HIGH)
    return FrictionMesh(tm, mu, np.full(len(mu), VAR))


def _pinch(x: float) -> tuple[np.ndarray, np.ndarray]:
    """Contacts on the -y and +y faces at height 0 and ``x`` (m), the hand closing along y."""
    pts = np.array([[[x, -0.03, 0.0], [x, 0.03, 0.0]]])
    pose = np.eye(4)[None].copy()
    pose[0, :3, 3] = [x, 0.0, 0.0]
    return pts, pose


def test_a_pad_on_one_material_gets_that_material_exactly():
    mesh = _two_material_box()
    pts, pose = _pinch(0.02)                     # the whole 17 mm pad lies in x > 0
    _, hit, support = pad_patches(mesh.mesh, pts, pose)
    assert support.all()                         # a flat face bears the whole pad
    mean, var = pad_friction(mesh.face_mu, mesh.face_mu_var, hit, support,
                             np.zeros((1, 2)), np.zeros((1, 2)))
    np.testing.assert_allclose(mean, HIGH, rtol=0, atol=1e-12)
    np.testing.assert_allclose(var, VAR, rtol=0, atol=1e-12)


def test_a_pad_across_a_boundary_gets_the_blend_and_its_spread():
    mesh = _two_material_box()
    x = 0.001
    pts, pose = _pinch(x)
    _, hit, support = pad_patches(mesh.mesh, pts, pose)
    mean, var = pad_friction(mesh.face_mu, mesh.face_mu_var, hit, support,
                             np.zeros((1, 2)), np.zeros((1, 2)))
    # the pad's 9 sample columns, 2.175 mm apart, centred on x: those left of 0 are low
    u = np.linspace(-PAD_HALF_WIDTH, PAD_HALF_WIDTH, 9)
    low = np.mean(x + u < 0.0)
    assert low == pytest.approx(4 / 9)
    want_mean = low * LOW + (1 - low) * HIGH
    want_var = VAR + low * (1 - low) * (HIGH - LOW) ** 2
    np.testing.assert_allclose(mean, want_mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(var, want_var, rtol=0, atol=1e-12)


def test_a_pad_touching_a_point_keeps_the_contact_s_own_friction():
    hit = np.zeros((1, 2, 81), dtype=np.int64)
    support = np.zeros((1, 2, 81), dtype=bool)
    support[0, 0, :5] = True                     # five samples: below the six needed
    support[0, 1, :6] = True
    mean, var = pad_friction(np.array([0.9]), np.array([0.04]), hit, support,
                             np.array([[0.3, 0.3]]), np.array([[0.02, 0.02]]))
    np.testing.assert_allclose(mean, [[0.3, 0.9]], rtol=1e-12)
    np.testing.assert_allclose(var, [[0.02, 0.04]], rtol=1e-12)


def test_pad_friction_off_or_the_uniform_model_use_the_contact_s_own_friction():
    mesh = _two_material_box()
    pts, pose = _pinch(0.001)
    own_mu, own_var = np.array([[0.5, 0.6]]), np.array([[0.03, 0.04]])
    patch = HoldParams(torsion_model="patch", pad_friction=False)
    pad = pad_model(mesh, pts, pose, patch, own_mu, own_var)
    np.testing.assert_array_equal(pad.mu, own_mu)
    np.testing.assert_array_equal(pad.mu_var, own_var)
    assert pad_model(mesh, pts, pose, HoldParams(torsion_model="uniform"),
                     own_mu, own_var) is None


def test_a_pad_across_a_slippery_boundary_holds_less_than_its_contact_point_says():
    mesh = _two_material_box()
    pts, pose = _pinch(0.001)                    # the contact points lie on the 0.8 side
    g = Grasp(pose=pose[0], width=0.06, contacts=pts[0],
              normals=np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]),
              contact_mu=np.full(2, HIGH), contact_mu_var=np.full(2, VAR), quality=0.1,
              friction_mode="estimated")
    kw = dict(torsion_model="patch", contact_radius=0.01, patch_radius=0.01)
    point, _ = score_grasps(mesh, [g], object_mass=0.5, params=HoldParams(**kw,
                                                                          pad_friction=False))
    pad, _ = score_grasps(mesh, [g], object_mass=0.5, params=HoldParams(**kw))
    # the hold margin scales with the friction here: the pad's is 0.533, the point's 0.8
    assert pad[0].hold < point[0].hold
    assert pad[0].hold == pytest.approx(point[0].hold * (4.8 / 9) / HIGH, rel=0.05)


def test_the_planner_scores_with_the_pad_s_friction_as_score_grasps_does():
    mesh = _two_material_box()
    params = HoldParams(torsion_model="patch", contact_radius=0.01, patch_radius=0.01)
    res = plan(mesh, friction="estimated", n_samples=200, top_k=5, seed=3, rank="hold",
               object_mass=0.5, torsion_radius=0.01, patch_radius=0.01,
               torsion_model="patch", support_z=None)
    assert res.grasps
    again, _ = score_grasps(mesh, res.grasps, object_mass=0.5, params=params, support_z=None)
    np.testing.assert_allclose([g.hold for g in res.grasps], [g.hold for g in again],
                               rtol=1e-9)


def test_pad_friction_must_be_a_boolean():
    with pytest.raises(InputError, match="pad_friction: expected true or false"):
        HoldParams(pad_friction="yes")
