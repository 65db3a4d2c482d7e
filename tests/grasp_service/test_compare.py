"""compare_modes: three friction modes side by side, overlap and landing statistics."""

import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from grasp_service.compare import compare_modes, contact_faces, friction_split, match_grasps
from meshing.friction_mesh import FrictionMesh

try:
    from meshing.examples import two_material_mug
except ImportError:  # pragma: no cover - the bundled mug lands with meshing
    two_material_mug = None


@pytest.fixture(scope="module")
def mug():
    if two_material_mug is not None:
        return two_material_mug()
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    mu = np.where(m.triangles_center[:, 2] > 0, 1.0, 0.1)
    return FrictionMesh(m, mu, np.full(len(mu), 0.0025))


@pytest.fixture(scope="module")
def result(mug):
    return compare_modes(mug, uniform_mu=0.5, lcb_k=2.0, n_samples=400, top_k=5, seed=3)


def test_match_grasps_is_one_to_one_and_order_free():
    a = np.array([[[0, 0, 0], [0, 0.05, 0]], [[1, 0, 0], [1, 0.05, 0]]], float)
    b = np.array([[[1, 0.05, 0.001], [1, 0, 0]],  # a[1] with the contacts swapped
                  [[0, 0, 0.002], [0, 0.05, 0]],  # a[0], 2 mm away
                  [[0, 0, 0.001], [0, 0.05, 0]]])  # a[0], 1 mm away: the better match
    pairs = match_grasps(a, b, tol=0.003)
    assert sorted(map(tuple, pairs.tolist())) == [(0, 2), (1, 0)]
    assert len(match_grasps(a, b, tol=0.0005)) == 0
    assert match_grasps(a[:0], b, 0.01).shape == (0, 2)


def test_contact_faces_finds_the_face_under_a_point():
    m = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    fm = FrictionMesh.uniform(m, 0.3)
    centers = m.triangles_center
    assert (contact_faces(fm, centers) == np.arange(len(centers))).all()


def test_friction_split_separates_two_materials():
    mu = np.r_[np.full(70, 0.1), np.full(30, 1.0)]
    s = friction_split(mu)
    assert 0.1 < s < 1.0


def test_three_modes_side_by_side(result):
    assert result["order"] == ["uniform:0.5", "estimated", "lcb:2"]
    assert set(result["overlap"]) == {"uniform:0.5|estimated", "uniform:0.5|lcb:2",
                                      "estimated|lcb:2"}
    for name in result["order"]:
        m = result["modes"][name]
        assert len(m["grasps"]) == len(m["qualities"]) <= 5
        assert m["qualities"] == sorted(m["qualities"], reverse=True)
        assert all(g["friction_mode"] == name for g in m["grasps"])
        land = m["landing"]
        assert land["n_contacts"] == 2 * len(m["grasps"])
        if land["n_contacts"]:
            assert land["high_fraction"] + land["low_fraction"] == pytest.approx(1.0)
    for key, ov in result["overlap"].items():
        a, b = key.split("|")
        shorter = min(len(result["modes"][a]["grasps"]), len(result["modes"][b]["grasps"]))
        assert ov["matched"] == len(ov["pairs"]) <= shorter
        assert ov["fraction"] == (ov["matched"] / shorter if shorter else 0.0)


def test_uniform_contacts_use_the_uniform_mu(result):
    for g in result["modes"]["uniform:0.5"]["grasps"]:
        assert g["contact_mu"] == pytest.approx([0.5, 0.5])


def test_landing_agrees_with_the_face_map(mug, result):
    est = result["modes"]["estimated"]
    pts = np.array([g["contacts"] for g in est["grasps"]]).reshape(-1, 3)
    if len(pts):
        faces = contact_faces(mug, pts)
        assert est["landing"]["face_mu_mean"] == pytest.approx(mug.face_mu[faces].mean())


def test_same_mode_overlaps_fully(mug):
    # planning twice with the same friction must give the same grasps: full overlap
    r = compare_modes(mug, uniform_mu=0.5, lcb_k=0.0, n_samples=300, top_k=4, seed=1)
    ov = r["overlap"]["estimated|lcb:0"]
    n = len(r["modes"]["estimated"]["grasps"])
    assert ov["matched"] == n
    assert (n == 0 or ov["fraction"] == 1.0)


def test_bad_arguments(mug):
    with pytest.raises(InputError, match="friction mode"):
        compare_modes(mug, uniform_mu=-1.0)
    with pytest.raises(InputError, match="friction mode"):
        compare_modes(mug, uniform_mu=float("nan"))
    with pytest.raises(InputError, match="match_tol"):
        compare_modes(mug, uniform_mu=0.5, match_tol=0)
    with pytest.raises(InputError, match="expected FrictionMesh"):
        compare_modes("mesh.ply", uniform_mu=0.5)
