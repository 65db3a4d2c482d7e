import numpy as np
import pytest
import trimesh

from friction_model.checks import InputError
from grasp_service.object_mass import DEFAULT_DENSITY, estimate_mass
from meshing.friction_mesh import FrictionMesh

from .conftest import standing_box


def _fm(m):
    return FrictionMesh.uniform(m, 0.5)


def test_closed_box_volume_and_centre():
    m = standing_box((0.04, 0.06, 0.1))
    m.apply_translation([0.3, -0.1, 0.0])
    est = estimate_mass(_fm(m))
    assert est.volume == pytest.approx(0.04 * 0.06 * 0.1, rel=1e-9)
    np.testing.assert_allclose(est.com, [0.3, -0.1, 0.05], atol=1e-12)
    assert est.source == "default_density"
    assert est.density == DEFAULT_DENSITY
    assert est.mass == pytest.approx(DEFAULT_DENSITY * est.volume)
    assert est.com_source == "support_plane"


def test_a_mesh_open_underneath_is_closed_by_the_support_plane():
    # what a camera sees: every face but the bottom one; its volume is still the box's
    m = standing_box((0.04, 0.06, 0.1))
    keep = m.face_normals[:, 2] > -0.5
    open_box = trimesh.Trimesh(m.vertices, m.faces[keep], process=False)
    assert not open_box.is_watertight
    est = estimate_mass(_fm(open_box), density=500.0)
    assert est.volume == pytest.approx(0.04 * 0.06 * 0.1, rel=1e-9)
    np.testing.assert_allclose(est.com, [0.0, 0.0, 0.05], atol=1e-9)
    assert est.source == "density"
    assert est.mass == pytest.approx(500.0 * est.volume)


def test_inward_faces_fall_back_to_the_convex_hull():
    # an open mesh (no bottom, as a camera sees it) wound inward: FrictionMesh cannot tell
    # (no inside to test) and keeps it, so the plane-closed volume is negative
    m = standing_box()
    keep = m.face_normals[:, 2] > -0.5
    m = trimesh.Trimesh(m.vertices, m.faces[keep], process=False)
    m.invert()
    fm = _fm(m)
    assert not fm.reoriented
    est = estimate_mass(fm)
    assert est.com_source == "convex_hull"
    assert est.volume == pytest.approx(0.05 * 0.05 * 0.1, rel=1e-6)


def test_a_closed_inward_mesh_is_turned_outward_first():
    m = standing_box()
    m.invert()
    fm = _fm(m)  # FrictionMesh turns a closed, inward-wound mesh outward
    assert fm.reoriented
    est = estimate_mass(fm)
    assert est.com_source == "support_plane"
    assert est.volume == pytest.approx(0.05 * 0.05 * 0.1, rel=1e-9)


def test_a_given_mass_wins_and_is_reported():
    est = estimate_mass(_fm(standing_box()), object_mass=0.33, density=2000.0)
    d = est.to_dict()
    assert d["kg"] == 0.33
    assert d["source"] == "object_mass"
    assert d["density"] is None
    assert len(d["com"]) == 3


@pytest.mark.parametrize("field", ["object_mass", "density"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf"), 1e9, "heavy", True])
def test_bad_mass_or_density_names_its_field(field, value):
    with pytest.raises(InputError, match=field) as exc:
        estimate_mass(_fm(standing_box()), **{field: value})
    assert exc.value.field == field


def test_a_flat_sheet_has_no_volume():
    sheet = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]])
    with pytest.raises(InputError, match="no volume"):
        estimate_mass(_fm(sheet))
