import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from fgrasp_core.ply import read_ply
from meshing import FrictionMesh
from meshing.examples import two_material_mug


def _random_fmesh(seed=0):
    rng = np.random.default_rng(seed)
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    F = len(m.faces)
    return FrictionMesh(m, rng.uniform(0, 1.5, F), rng.uniform(0, 0.05, F))


def test_face_properties_round_trip_at_float32(tmp_path):
    fm = _random_fmesh()
    path = tmp_path / "m.ply"
    fm.to_ply(str(path))
    back = FrictionMesh.from_ply(str(path))
    np.testing.assert_array_equal(back.mesh.vertices, fm.mesh.vertices)
    np.testing.assert_array_equal(back.mesh.faces, fm.mesh.faces)
    np.testing.assert_array_equal(back.face_mu, fm.face_mu.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(back.face_mu_var,
                                  fm.face_mu_var.astype(np.float32).astype(np.float64))
    # float32 is the storage precision: the error is below one float32 ulp.
    assert np.abs(back.face_mu - fm.face_mu).max() <= 1.5 * np.spacing(np.float32(1.5))
    again = FrictionMesh.from_ply(back.to_ply())
    np.testing.assert_array_equal(again.face_mu, back.face_mu)


def test_ply_is_standard_binary_with_vertex_indices():
    data = _random_fmesh().to_ply()
    header = data[:data.index(b"end_header")].decode("ascii")
    assert "format binary_little_endian 1.0" in header
    assert "property list uchar int vertex_indices" in header
    assert "property float mu" in header
    assert "property float mu_var" in header
    ply = read_ply(data)
    assert set(ply.face) == {"mu", "mu_var"}


@pytest.mark.parametrize("which", ["sphere", "mug"])
def test_open3d_reads_the_same_mesh(tmp_path, which):
    import open3d as o3d

    fm = _random_fmesh() if which == "sphere" else two_material_mug()
    path = tmp_path / f"{which}.ply"
    fm.to_ply(str(path))
    om = o3d.io.read_triangle_mesh(str(path))
    assert len(om.vertices) == len(fm.mesh.vertices)
    assert len(om.triangles) == len(fm.mesh.faces)
    np.testing.assert_allclose(np.asarray(om.vertices), fm.mesh.vertices, atol=0)
    np.testing.assert_array_equal(np.asarray(om.triangles), fm.mesh.faces)


def test_missing_mu_and_default_mu(tmp_path):
    m = trimesh.creation.box((0.05, 0.05, 0.05))
    path = tmp_path / "plain.ply"
    m.export(str(path))                     # trimesh's own PLY: no face mu
    with pytest.raises(InputError, match=r"no 'mu' property"):
        FrictionMesh.from_ply(str(path))
    fm = FrictionMesh.from_ply(str(path), default_mu=0.4)
    assert (fm.face_mu == 0.4).all()
    assert (fm.face_mu_var == 0.0).all()
