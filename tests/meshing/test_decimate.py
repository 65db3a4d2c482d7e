import numpy as np
import trimesh

from meshing import reconstruct_with_report
from meshing.decimate import decimate, remove_degenerate
from meshing.sizing import target_faces
from tests.meshing.meshing_clouds import sphere_cloud


def test_decimation_reaches_the_target_and_keeps_a_closed_outward_sphere():
    s = trimesh.creation.icosphere(subdivisions=5, radius=0.05)     # 20480 faces
    v, f = decimate(s.vertices, s.faces, 2000)
    m = trimesh.Trimesh(v, f, process=False)
    assert 1900 <= len(f) <= 2100
    assert m.is_watertight
    assert m.volume > 0
    np.testing.assert_allclose(m.volume, s.volume, rtol=0.01)
    assert np.abs(np.linalg.norm(v, axis=1) - 0.05).max() < 1e-3


def test_small_meshes_are_left_alone():
    s = trimesh.creation.icosphere(subdivisions=2)
    v, f = decimate(s.vertices, s.faces, 10_000)
    assert v is s.vertices
    assert f is s.faces


def test_degenerate_faces_and_unused_vertices_go():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [5, 5, 5.0]])
    f = np.array([[0, 1, 2], [0, 1, 3], [1, 1, 2]])       # collinear, repeated index
    v2, f2 = remove_degenerate(v, f)
    np.testing.assert_array_equal(f2, [[0, 1, 2]])
    np.testing.assert_array_equal(v2, v[:3])


def test_reconstruction_decimates_to_the_task_and_transfers_from_the_points():
    from scipy.spatial import cKDTree

    cloud, _ = sphere_cloud(6000, seed=3)
    full, rep_full = reconstruct_with_report(cloud, depth=7, max_faces=None)
    fm, rep = reconstruct_with_report(cloud, depth=7)
    assert rep_full.n_faces_decimated == 0
    assert rep.n_faces_decimated > 0
    assert fm.n_faces <= 1.05 * target_faces(full.mesh.area)
    assert fm.n_faces < full.n_faces
    # friction comes from the cloud point nearest each decimated face, never blended
    idx = cKDTree(cloud.xyz).query(fm.mesh.triangles_center)[1]
    np.testing.assert_array_equal(fm.face_mu, cloud.extra["mu"][idx])
    np.testing.assert_array_equal(fm.face_mu_var, cloud.extra["mu_var"][idx])
    fixed, rep_fixed = reconstruct_with_report(cloud, depth=7, max_faces=1500)
    assert abs(fixed.n_faces - 1500) < 100
