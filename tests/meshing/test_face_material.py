"""The optional per-face material label of a FrictionMesh: PLY, transforms, reconstruction."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from fgrasp_core.checks import InputError
from fgrasp_core.ply import read_ply
from friction_model.pointcloud import PointCloud
from meshing import FrictionMesh, reconstruct
from tests.meshing.meshing_clouds import sphere_cloud


def _box(labels=True):
    m = trimesh.creation.box([0.05, 0.04, 0.03])
    F = len(m.faces)
    lab = (np.arange(F) % 3).astype(np.int32) if labels else None
    return FrictionMesh(m, np.linspace(0.2, 0.8, F), np.full(F, 0.01), lab)


def test_the_label_round_trips_through_ply_as_an_int_face_property():
    fm = _box()
    data = fm.to_ply()
    ply = read_ply(data)
    assert "material" in ply.face
    assert np.issubdtype(ply.face["material"].dtype, np.integer)
    back = FrictionMesh.from_ply(data)
    np.testing.assert_array_equal(back.face_material, fm.face_material)
    assert back.face_material.dtype == np.int32
    np.testing.assert_allclose(back.face_mu, fm.face_mu, rtol=1e-6)


def test_a_mesh_without_labels_writes_none_and_loads_with_none():
    fm = _box(labels=False)
    data = fm.to_ply()
    assert "material" not in read_ply(data).face
    assert FrictionMesh.from_ply(data).face_material is None


def test_labels_follow_their_faces_through_a_transform():
    fm = _box()
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.2, 0.05]
    moved = fm.transformed(T)
    np.testing.assert_array_equal(moved.face_material, fm.face_material)
    assert moved.face_material is not fm.face_material


def test_a_ply_with_a_bad_label_is_refused_naming_the_file_and_field():
    fm = _box()
    m = fm.mesh
    from fgrasp_core.ply import write_ply

    v = np.asarray(m.vertices)
    data = write_ply({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}, m.faces,
                     {"mu": fm.face_mu.astype(np.float32),
                      "material": np.full(len(m.faces), -2, dtype=np.int32)})
    with pytest.raises(InputError, match="material") as info:
        FrictionMesh.from_ply(data)
    assert info.value.field == "face_material"


def test_reconstruction_gives_each_face_the_label_of_its_nearest_point():
    cloud, _ = sphere_cloud(3000)
    label = (cloud.xyz[:, 0] > 0).astype(np.int32) + 2 * (cloud.xyz[:, 2] > 0.05)
    labelled = PointCloud(cloud.xyz, cloud.rgb, cloud.normals,
                          {**cloud.extra, "material": label}, cloud.viewpoints)
    fm = reconstruct(labelled, depth=6)
    idx = cKDTree(cloud.xyz).query(fm.mesh.triangles_center)[1]
    np.testing.assert_array_equal(fm.face_material, label[idx])
    np.testing.assert_array_equal(fm.face_mu, cloud.extra["mu"][idx])
    assert set(np.unique(fm.face_material)) == {0, 1, 2, 3}
    # a cloud without labels gives a mesh without them
    assert reconstruct(cloud, depth=6).face_material is None


def test_a_cloud_with_bad_labels_is_refused():
    cloud, _ = sphere_cloud(3000)
    bad = PointCloud(cloud.xyz, cloud.rgb, cloud.normals,
                     {**cloud.extra, "material": np.full(len(cloud.xyz), -1)}, cloud.viewpoints)
    with pytest.raises(InputError, match="material") as info:
        reconstruct(bad, depth=6)
    assert info.value.field == "material"
