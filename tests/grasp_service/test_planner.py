import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError
from grasp_service.gripper import PandaHand
from grasp_service.planner import REJECTION_STAGES, plan
from grasp_service.quality import ferrari_canny_l1
from meshing.friction_mesh import FrictionMesh
from tests.grasp_service.friction_meshes import mug_mesh, standing_box, two_material_box


def test_counts_account_for_every_sample(box_mesh):
    r = plan(box_mesh, friction="estimated", n_samples=400, top_k=5, seed=1)
    assert set(r.rejections) == set(REJECTION_STAGES)
    assert r.n_samples == 400
    assert r.n_candidates >= 400
    assert sum(r.rejections.values()) + r.n_valid == r.n_candidates
    assert 1 <= len(r.grasps) <= 5
    assert r.n_valid >= len(r.grasps)
    assert "valid grasps" in r.explain()


def test_ranked_best_first_and_reproducible(box_mesh):
    a = plan(box_mesh, friction="estimated", n_samples=300, top_k=8, seed=3)
    b = plan(box_mesh, friction="estimated", n_samples=300, top_k=8, seed=3)
    qa = [g.quality for g in a.grasps]
    assert qa == sorted(qa, reverse=True)
    assert qa == [g.quality for g in b.grasps]
    assert all(np.array_equal(g.pose, h.pose) for g, h in zip(a.grasps, b.grasps, strict=True))


def test_contacts_on_surface_and_inside_their_cones(box_mesh):
    r = plan(box_mesh, friction="estimated", n_samples=500, top_k=20, seed=0)
    assert r.grasps
    pts = np.concatenate([g.contacts for g in r.grasps])
    # on the surface of the 0.05 x 0.05 x 0.1 box standing on z = 0
    half = np.array([0.025, 0.025, 0.05])
    scaled = np.abs(pts - [0, 0, 0.05]) / half
    np.testing.assert_allclose(scaled.max(axis=1), 1.0, atol=1e-6)
    for g in r.grasps:
        axis = (g.contacts[1] - g.contacts[0]) / g.width
        assert g.width == pytest.approx(np.linalg.norm(g.contacts[1] - g.contacts[0]))
        for i, along in ((0, axis), (1, -axis)):
            angle = np.arccos(np.clip(along @ g.normals[i], -1, 1))
            assert angle <= np.arctan(g.contact_mu[i]) + 1e-9
        # the pose: closing axis +y through the contacts' midpoint
        np.testing.assert_allclose(g.pose[:3, 1], axis, atol=1e-9)
        np.testing.assert_allclose(g.pose[:3, 3], g.contacts.mean(axis=0), atol=1e-12)
        assert 0 < g.width <= PandaHand().max_width


def _hand_box_contains(g, hand, vertices):
    """Whether any vertex lies strictly inside a hand box at the pre-grasp opening."""
    opening = min(g.width + 2 * hand.clearance, hand.max_width)
    centers, half = hand.boxes(np.array([opening]))
    local = (vertices - g.pose[:3, 3]) @ g.pose[:3, :3]
    for c, h in zip(centers[0], half, strict=True):
        if np.all(np.abs(local - c) < h - 1e-6, axis=1).any():
            return True
    return False


def test_returned_poses_do_not_collide_with_object_or_table():
    hand = PandaHand()
    mesh = two_material_box()
    r = plan(mesh, friction="estimated", n_samples=600, top_k=30, seed=5)
    assert r.rejections["collision"] > 0
    dense = mesh.mesh.sample(20000, seed=0) if hasattr(mesh.mesh, "sample") else None
    for g in r.grasps:
        assert not _hand_box_contains(g, hand, dense)
    low = hand.lowest_point(np.stack([g.pose for g in r.grasps]),
                            np.array([min(g.width + 2 * hand.clearance, 0.08)
                                      for g in r.grasps]))
    assert low.min() >= 0.0


def _palm_clearance(g, hand, points):
    """Smallest distance (m) along the approach from the palm's face to the points in
    front of it within the palm's width and height."""
    local = (points - g.pose[:3, 3]) @ g.pose[:3, :3]
    inside = ((np.abs(local[:, 0]) < hand.palm_size[0] / 2)
              & (np.abs(local[:, 1]) < hand.palm_size[1] / 2))
    return float(local[inside, 2].min() - hand.palm_face_z) if inside.any() else np.inf


def test_grasps_keep_the_palm_clear_of_a_cups_rim():
    mug = mug_mesh()
    # The rim of a mug is where a palm lands: with no margin some top-down grasps bring
    # the palm's face within 6 mm of it; with the default none does, and the
    # candidates that were only too close are counted as palm_margin.
    points = mug.mesh.sample(40000, seed=0)
    kw = dict(friction="uniform:0.6", n_samples=800, top_k=200, seed=2)
    loose = plan(mug, hand=PandaHand(palm_margin=0.0), **kw)
    margin = PandaHand().palm_margin
    assert margin == pytest.approx(0.006)
    assert loose.rejections["palm_margin"] == 0
    near = [g for g in loose.grasps if _palm_clearance(g, PandaHand(), points) < margin]
    assert near
    kept = plan(mug, **kw)
    assert kept.rejections["palm_margin"] > 0
    assert sum(kept.rejections.values()) + kept.n_valid == kept.n_candidates
    assert kept.grasps
    # the slab is checked against the triangles, the points are a sample of them
    clear = [_palm_clearance(g, PandaHand(), points) for g in kept.grasps]
    assert min(clear) >= margin - 1e-3


def test_estimated_mode_prefers_high_friction_faces():
    mesh = two_material_box(top_mu=1.0, bottom_mu=0.1)
    r = plan(mesh, friction="estimated", n_samples=800, top_k=10, seed=2)
    on_high = np.mean([np.all(g.contacts[:, 2] > 0.05) for g in r.grasps])
    assert on_high >= 0.9
    uni = plan(mesh, friction="uniform:0.5", n_samples=800, top_k=10, seed=2)
    assert all(np.allclose(g.contact_mu, 0.5) for g in uni.grasps)


def test_zero_friction_gives_no_grasp_and_says_why(box_mesh):
    r = plan(box_mesh, friction="uniform:0", n_samples=200, seed=0)
    assert r.grasps == ()
    assert r.n_valid == 0
    # frictionless contacts: rays leave along the normal, opposite faces are
    # parallel, and two contacts without friction never reach force closure
    assert r.rejections["no_force_closure"] > 0
    assert "no force closure" in r.explain()


def _failing_hull(fail_joggled_only: bool):
    """A ConvexHull stand-in that raises QhullError (always, or only for "QJ" input)."""
    from scipy.spatial import ConvexHull, QhullError

    def hull(points, *args, qhull_options=None, **kwargs):
        if qhull_options == "QJ" or not fail_joggled_only:
            raise QhullError("QH6154 qhull precision error: initial simplex is flat")
        return ConvexHull(points, *args, qhull_options=qhull_options, **kwargs)
    return hull


def test_qhull_failure_is_its_own_stage_logged_once_with_the_count(box_mesh, monkeypatch,
                                                                   caplog):
    from grasp_service import quality

    honest = plan(box_mesh, friction="estimated", n_samples=500, top_k=5, seed=1)
    scored = (honest.rejections["no_force_closure"] + honest.rejections["duplicate"]
              + honest.n_valid)           # the candidates that reached the quality stage
    assert scored > 50
    monkeypatch.setattr(quality, "ConvexHull", _failing_hull(fail_joggled_only=False))
    with caplog.at_level("WARNING", logger="grasp_service.planner"):
        r = plan(box_mesh, friction="estimated", n_samples=500, top_k=5, seed=1)
    assert r.rejections["qhull_failed"] == scored
    assert r.rejections["no_force_closure"] == 0      # unknown is not "no closure"
    assert r.grasps == ()
    assert r.n_valid == 0
    assert sum(r.rejections.values()) == r.n_candidates
    assert "qhull failed" in r.explain()
    warned = [rec for rec in caplog.records if "qhull failed" in rec.getMessage()]
    assert len(warned) == 1
    assert f"{scored} of {scored} candidates" in warned[0].getMessage()
    # one grasp's quality is NaN (unknown), never a silent 0
    g = honest.grasps[0]
    assert np.isnan(ferrari_canny_l1(g.contacts, g.normals, g.contact_mu, box_mesh.center,
                                     box_mesh.rho))


def test_joggled_failure_retried_exactly_gives_the_same_grasps(box_mesh, monkeypatch):
    from grasp_service import quality

    honest = plan(box_mesh, friction="estimated", n_samples=200, top_k=5, seed=2)
    monkeypatch.setattr(quality, "ConvexHull", _failing_hull(fail_joggled_only=True))
    retried = plan(box_mesh, friction="estimated", n_samples=200, top_k=5, seed=2)
    assert retried.rejections == honest.rejections
    assert retried.rejections["qhull_failed"] == 0
    np.testing.assert_allclose([g.quality for g in retried.grasps],
                               [g.quality for g in honest.grasps], rtol=1e-7)


def test_lcb_quality_never_exceeds_estimated(box_mesh):
    est = plan(box_mesh, friction="estimated", n_samples=300, top_k=10, seed=4)
    for g in est.grasps:
        lcb_mu = np.maximum(0, g.contact_mu - 2 * np.sqrt(g.contact_mu_var))
        q_lcb = ferrari_canny_l1(g.contacts, g.normals, lcb_mu, box_mesh.center, box_mesh.rho)
        assert q_lcb <= g.quality + 1e-12
    lcb = plan(box_mesh, friction="lcb:2", n_samples=300, top_k=10, seed=4)
    assert lcb.grasps
    assert lcb.grasps[0].quality <= est.grasps[0].quality + 1e-12


def test_rigid_motion_of_mesh_and_grasps_leaves_quality_unchanged(box_mesh):
    r = plan(box_mesh, friction="estimated", n_samples=300, top_k=5, seed=0, support_z=None)
    rng = np.random.default_rng(2235)
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = [0.3, -0.2, 0.5]
    moved = box_mesh.transformed(T)
    assert moved.rho == pytest.approx(box_mesh.rho)
    for g in r.grasps:
        p = g.contacts @ T[:3, :3].T + T[:3, 3]
        n = g.normals @ T[:3, :3].T
        q = ferrari_canny_l1(p, n, g.contact_mu, moved.center, moved.rho)
        assert q == pytest.approx(g.quality, rel=1e-7)


def test_open_mesh_still_plans_and_counts_escaped_rays():
    m = standing_box()
    keep = ~((m.triangles_center[:, 0] > 0.0249) & (m.triangles_center[:, 2] > 0.05))
    m = trimesh.Trimesh(m.vertices, m.faces[keep], process=False)
    assert not m.is_watertight
    r = plan(FrictionMesh.uniform(m, 0.6), friction="estimated", n_samples=400, seed=0)
    assert r.rejections["ray_escaped"] > 0
    assert r.grasps


def test_support_plane_rejects_approaches_from_below():
    flat = trimesh.creation.box((0.04, 0.04, 0.01))
    flat.apply_translation([0, 0, 0.005])
    mesh = FrictionMesh.uniform(flat.subdivide_to_size(0.004), 0.8)
    r = plan(mesh, friction="estimated", n_samples=300, seed=0)
    assert r.rejections["support_plane"] > 0
    for g in r.grasps:
        assert g.pose[2, 2] < 0.5  # never approaching upwards out of the table


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"n_samples": 0}, "n_samples must be an integer"),
    ({"n_samples": 1.5}, "n_samples must be an integer"),
    ({"top_k": 0}, "top_k"),
    ({"n_approaches": 100}, "n_approaches"),
    ({"friction": "slippery"}, "friction mode 'slippery'"),
    ({"friction": "uniform:-1"}, ">= 0"),
    ({"friction": "uniform:abc"}, "friction mode"),
    ({"num_edges": 1}, "num_edges"),
    ({"support_z": 0.05}, "below the support plane"),
    ({"support_z": float("nan")}, "support_z must be finite"),
])
def test_bad_arguments_are_named(box_mesh, kwargs, match):
    with pytest.raises(InputError, match=match):
        plan(box_mesh, **kwargs)


def test_millimetre_and_broken_meshes_are_refused():
    m = standing_box()
    mm = m.copy()
    mm.apply_scale(1000.0)
    with pytest.raises(InputError, match="millimetres"):
        FrictionMesh.uniform(mm, 0.5)
    with pytest.raises(InputError, match="face_mu: friction coefficients must be >= 0"):
        FrictionMesh(m, np.full(len(m.faces), -0.1), np.zeros(len(m.faces)))
    with pytest.raises(InputError, match=r"face_mu: expected \("):
        FrictionMesh(m, np.zeros(3), np.zeros(3))
    bad = m.copy()
    bad.vertices[0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        FrictionMesh.uniform(bad, 0.5)
    with pytest.raises(InputError, match="no faces"):
        FrictionMesh.uniform(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)), 0.5)


def test_hollow_cup_gets_rim_and_across_body_grasps():
    from meshing.examples import MUG_RADIUS, MUG_WALL, two_material_mug

    mesh = two_material_mug()
    r = plan(mesh, friction="uniform:0.8", n_samples=1500, top_k=200, seed=0)
    assert r.n_candidates > r.n_samples  # rays that cross the cavity give a second candidate
    widths = np.array([g.width for g in r.grasps])
    # wall pinches (one finger in the cavity) and pinches across the whole cup
    assert np.any(widths < 2 * MUG_WALL)
    assert np.any(widths > 2 * MUG_RADIUS - 0.01)


def test_max_tilt_keeps_approaches_near_vertical(box_mesh):
    tilt = np.radians(30)
    r = plan(box_mesh, friction="estimated", n_samples=500, top_k=20, seed=0, max_tilt=tilt)
    assert r.grasps
    for g in r.grasps:
        assert -g.pose[2, 2] >= np.cos(tilt) - 1e-9
    free = plan(box_mesh, friction="estimated", n_samples=500, top_k=20, seed=0)
    assert r.rejections["approach_tilt"] > free.rejections["approach_tilt"] == 0
    with pytest.raises(InputError, match="max_tilt"):
        plan(box_mesh, max_tilt=-0.1)
