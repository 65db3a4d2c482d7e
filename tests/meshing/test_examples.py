import numpy as np
import pytest

from fgrasp_core.checks import InputError
from meshing.examples import MUG_BAND_Z, MUG_HEIGHT, MUG_RADIUS, two_material_mug


@pytest.fixture(scope="module")
def mug():
    return two_material_mug()


def test_mug_is_a_closed_outward_solid_on_the_table(mug):
    m = mug.mesh
    assert m.is_watertight
    assert m.is_winding_consistent
    assert m.volume > 0                                   # outward normals
    assert 3000 <= mug.n_faces <= 6000
    np.testing.assert_allclose(m.bounds, [[-MUG_RADIUS, -MUG_RADIUS, 0.0],
                                          [MUG_RADIUS, MUG_RADIUS, MUG_HEIGHT]], atol=1e-12)
    # A cup, not a cylinder: the volume is the wall and floor only.
    full = np.pi * MUG_RADIUS ** 2 * MUG_HEIGHT
    assert 0.1 * full < m.volume < 0.4 * full
    assert 0 < mug.center[2] < MUG_HEIGHT / 2            # heavy floor pulls it down
    assert np.isclose(mug.rho, np.linalg.norm(m.vertices - mug.center, axis=1).max())


def test_band_is_rubber_and_the_rest_ceramic(mug):
    c = mug.mesh.triangles_center
    r = np.hypot(c[:, 0], c[:, 1])
    band = (c[:, 2] > MUG_BAND_Z[0]) & (c[:, 2] < MUG_BAND_Z[1]) & (r > MUG_RADIUS - 1e-3)
    np.testing.assert_array_equal(mug.face_mu[band], 1.0)
    np.testing.assert_array_equal(mug.face_mu[~band], 0.1)
    np.testing.assert_array_equal(mug.face_mu_var, 0.0025)
    band_area = mug.mesh.area_faces[band].sum()
    # The band covers the outer wall between the limits (polygon: slightly under 2 pi r h).
    expect = 2 * np.pi * MUG_RADIUS * (MUG_BAND_Z[1] - MUG_BAND_Z[0])
    assert 0.99 * expect < band_area <= expect


def test_mug_is_deterministic_and_parameterised():
    a, b = two_material_mug(), two_material_mug(band_mu=0.8, body_mu=0.3, band_var=0.01,
                                                body_var=0.0)
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
    assert set(np.unique(b.face_mu)) == {0.3, 0.8}
    np.testing.assert_array_equal(b.face_mu_var[b.face_mu == 0.8], 0.01)
    np.testing.assert_array_equal(b.face_mu_var[b.face_mu == 0.3], 0.0)


def test_bad_friction_is_refused():
    with pytest.raises(InputError, match=r"band_mu: must be a finite number >= 0"):
        two_material_mug(band_mu=-1.0)
    with pytest.raises(InputError, match=r"body_var: must be a finite number >= 0"):
        two_material_mug(body_var=float("nan"))
