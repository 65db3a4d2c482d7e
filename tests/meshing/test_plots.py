import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from meshing import FrictionMesh
from meshing.examples import two_material_mug
from meshing.plots import drawable_faces, plot_friction_mesh


def test_png_is_written(tmp_path):
    path = tmp_path / "mug.png"
    plot_friction_mesh(two_material_mug(), str(path), title="mug")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    plot_friction_mesh(FrictionMesh.uniform(two_material_mug().mesh, 0.5), str(path),
                       show_std=False)
    assert path.stat().st_size > 1000


def test_big_meshes_are_decimated_keeping_face_values():
    m = trimesh.creation.icosphere(subdivisions=5, radius=0.05)      # 20480 faces
    mu = np.where(m.triangles_center[:, 2] > 0, 1.0, 0.2)
    fm = FrictionMesh(m, mu, np.zeros(len(mu)))
    tris, normals, vals = drawable_faces(fm, fm.face_mu, max_faces=2000)
    assert len(tris) <= 2000
    assert tris.shape[1:] == (3, 3)
    assert normals.shape == (len(tris), 3)
    assert set(np.unique(vals)) <= {0.2, 1.0}
    far = np.abs(tris.mean(axis=1)[:, 2]) > 0.01
    np.testing.assert_array_equal(vals[far], np.where(tris.mean(axis=1)[far, 2] > 0, 1.0, 0.2))


def test_unwritable_png_and_bad_values_are_named(tmp_path):
    from matplotlib.figure import Figure

    from meshing.plots import draw_friction_mesh

    with pytest.raises(InputError, match=r"cannot write PNG"):
        plot_friction_mesh(two_material_mug(), str(tmp_path / "no" / "x.png"))
    ax = Figure().add_subplot(projection="3d")
    with pytest.raises(InputError, match=r"values: expected \(5888,\) per-face values"):
        draw_friction_mesh(ax, two_material_mug(), np.ones(3))
