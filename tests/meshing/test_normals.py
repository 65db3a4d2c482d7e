import logging

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from meshing import estimate_normals
from meshing.normals import check_normals, flip_outward, orient_to_viewpoints, pca_normals
from tests.meshing.meshing_clouds import box_cloud, sphere_cloud


def test_sphere_normals_are_radial_and_outward():
    cloud, truth = sphere_cloud(2000, seed=0)
    n = estimate_normals(cloud.xyz, k=20)
    radial = cloud.xyz - truth.center
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    cos = np.einsum("ij,ij->i", n, radial)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert cos.min() > 0.9


def test_box_normals_point_out_of_each_face():
    cloud, truth = box_cloud(3000, seed=1)
    n = estimate_normals(cloud.xyz)
    eps = 1e-3
    outward = truth.sdf(cloud.xyz + eps * n) > truth.sdf(cloud.xyz - eps * n)
    assert outward.mean() > 0.99


def test_exact_sphere_needs_the_jitter_retry(caplog):
    # Exactly co-spherical input makes Qhull fail inside open3d; the jittered
    # retry must still give radial, outward normals.
    rng = np.random.default_rng(0)
    u = rng.normal(size=(1000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    with caplog.at_level(logging.DEBUG, logger="meshing.normals"):
        n = estimate_normals(0.05 * u + [0.0, 0.0, 0.05])
    assert "retrying jittered" in caplog.text
    assert np.einsum("ij,ij->i", n, u).min() > 0.9


def test_viewpoint_decides_the_sign_of_a_flat_patch(caplog):
    rng = np.random.default_rng(2)
    xyz = np.column_stack([rng.uniform(-0.03, 0.03, (800, 2)), np.full(800, 0.02)])
    with caplog.at_level(logging.DEBUG, logger="meshing.normals"):
        up = estimate_normals(xyz, viewpoints=[[0.0, 0.0, 0.5]], orient="outward")
    assert "retrying jittered" in caplog.text           # co-planar: Qhull refuses
    down = estimate_normals(xyz, viewpoints=[[0.1, 0.0, -0.5]], orient="outward")
    assert (up[:, 2] > 0.99).all()
    assert (down[:, 2] < -0.99).all()
    # the default with viewpoints: each normal towards the camera, no propagation
    caplog.clear()
    with caplog.at_level(logging.DEBUG, logger="meshing.normals"):
        up_view = estimate_normals(xyz, viewpoints=[[0.0, 0.0, 0.5]])
    assert "retrying" not in caplog.text
    assert (up_view[:, 2] > 0.99).all()
    assert (estimate_normals(xyz, viewpoints=[[0.1, 0.0, -0.5]])[:, 2] < -0.99).all()


def test_view_orientation_is_right_inside_and_outside_a_mug():
    # A cup seen from two cameras above its rim: inside and outside walls both face a
    # camera, so every point's own camera gives the outward sign, concavity or not.
    from meshing.examples import two_material_mug
    from tests.meshing.meshing_clouds import camera_view_of

    mug = two_material_mug()
    cams = np.array([[0.35, 0.0, 0.3], [-0.2, 0.3, 0.3]])
    cloud, true_n = camera_view_of(mug, cams, 20000, with_truth=True)
    n = estimate_normals(cloud.xyz, viewpoints=cams, view=cloud.extra["view"])
    cos = np.einsum("ij,ij->i", n, true_n)
    # about 1 % flipped, all on the outer wall near the rim seen at a grazing angle,
    # where the 30 neighbours reach over the rim (tangent-plane propagation gets ~20 %
    # of this cup wrong: the inside of a concave object is where a global sign fails)
    assert (cos > -0.5).mean() > 0.985
    assert (cos > 0).mean() > 0.97
    assert np.median(cos) > 0.99
    # which of two cameras saw a point is not a question of geometry: without the
    # index "view" is refused and "auto" falls back to propagation
    with pytest.raises(InputError, match=r"view: with 2 viewpoints each point needs the "
                                         r"index of the camera that saw it"):
        estimate_normals(cloud.xyz, viewpoints=cams, orient="view")


def test_pca_normals_and_spacing_of_a_plane():
    rng = np.random.default_rng(4)
    xyz = np.column_stack([rng.uniform(-0.05, 0.05, (2000, 2)), np.zeros(2000)])
    n, r = pca_normals(xyz, 16)
    np.testing.assert_allclose(np.abs(n[:, 2]), 1.0, atol=1e-9)
    # 2000 points on 0.01 m^2: pi r^2 / 16 ~ the area per point, 5e-6 m^2
    area = np.median(np.pi * r ** 2 / 16)
    assert 3e-6 < area < 8e-6
    flipped = orient_to_viewpoints(xyz, -np.abs(n), np.array([[0.0, 0.0, 1.0]]))
    assert (flipped[:, 2] > 0).all()


def test_tangent_plane_mode_is_consistent_up_to_one_sign():
    cloud, truth = sphere_cloud(1500, seed=3)
    n = estimate_normals(cloud.xyz, orient="tangent_plane")
    cos = np.einsum("ij,ij->i", n, cloud.xyz - truth.center)
    assert (cos > 0).all() or (cos < 0).all()


def test_flip_outward_reverses_inward_normals():
    cloud, truth = sphere_cloud(500, seed=4)
    radial = cloud.xyz - truth.center
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    np.testing.assert_array_equal(flip_outward(cloud.xyz, -radial), radial)
    np.testing.assert_array_equal(flip_outward(cloud.xyz, radial), radial)
    cam = truth.center + [0.0, 0.0, 1.0]
    top = cloud.xyz[:, 2] > truth.center[2]
    np.testing.assert_array_equal(flip_outward(cloud.xyz[top], -radial[top], cam[None]),
                                  radial[top])


def test_existing_normals_are_kept():
    cloud, truth = sphere_cloud(300, seed=5, with_normals=True)
    given = cloud.normals * (1 + 1e-5)                  # float32-ish length error
    out = estimate_normals(cloud.xyz, normals=given)
    np.testing.assert_allclose(out, cloud.normals, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)


def test_bad_input_is_named():
    xyz = np.random.default_rng(0).uniform(0, 0.05, (50, 3))
    bad = np.tile([0.0, 0.0, 2.0], (50, 1))
    with pytest.raises(InputError, match=r"normals: 50 of 50 vectors are not unit length"):
        estimate_normals(xyz, normals=bad)
    nan = np.tile([0.0, 0.0, 1.0], (50, 1))
    nan[3] = np.nan
    with pytest.raises(InputError, match=r"normals: 1 entries are NaN"):
        check_normals(nan, 50)
    with pytest.raises(InputError, match=r"normals: expected \(50, 3\) array"):
        estimate_normals(xyz, normals=np.ones((49, 3)))
    with pytest.raises(InputError, match=r"orient: expected one of"):
        estimate_normals(xyz, orient="inward")
    with pytest.raises(InputError, match=r"k: expected an integer >= 3"):
        estimate_normals(xyz, k=2)
    with pytest.raises(InputError, match=r"normals need at least 3 points, got 2"):
        estimate_normals(xyz[:2])
    with pytest.raises(InputError, match=r"viewpoints: expected \(n, 3\) array"):
        estimate_normals(xyz, viewpoints=[1.0, 2.0])
    with pytest.raises(InputError, match=r"orient 'view': needs the camera viewpoints"):
        estimate_normals(xyz, orient="view")
    with pytest.raises(InputError, match=r"view: expected integer indices into the 1 "
                                         r"viewpoints, got 0\.\.1"):
        estimate_normals(xyz, viewpoints=[[0.0, 0.0, 1.0]], view=np.arange(50) % 2)
    with pytest.raises(InputError, match=r"view: expected \(50,\) array"):
        estimate_normals(xyz, viewpoints=[[0.0, 0.0, 1.0]], view=np.zeros(3))


def test_per_point_fallback_when_propagation_fails(monkeypatch, caplog):
    import open3d as o3d

    def refuse(self, k):
        raise RuntimeError("QH6154 Qhull precision error")

    monkeypatch.setattr(o3d.geometry.PointCloud, "orient_normals_consistent_tangent_plane",
                        refuse)
    cloud, truth = sphere_cloud(800, seed=6)
    with caplog.at_level(logging.WARNING, logger="meshing.normals"):
        n = estimate_normals(cloud.xyz)
    assert "orienting each normal on its own" in caplog.text
    radial = cloud.xyz - truth.center
    assert (np.einsum("ij,ij->i", n, radial) > 0).all()
    cam = np.array([[0.0, 0.0, 1.0]])
    nv = estimate_normals(cloud.xyz, viewpoints=cam)
    assert (np.einsum("ij,ij->i", nv, cam - cloud.xyz) > 0).all()
