import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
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


def test_com_offsets_follow_the_principal_axes_and_stay_in_the_hull():
    """A 20 x 4 x 4 cm box: the hypotheses spread along its long axis 5x as far as across,
    come in antithetic pairs (mean: the uniform centre of mass), and never leave the box."""
    import trimesh

    from grasp_service.object_mass import com_offsets
    from meshing.friction_mesh import FrictionMesh

    box = trimesh.creation.box(extents=(0.2, 0.04, 0.04))
    box.apply_translation([0.0, 0.0, 0.02])
    est = estimate_mass(FrictionMesh.uniform(box, 0.5), object_mass=0.3)
    np.testing.assert_allclose(sorted(est.half_extent), [0.02, 0.02, 0.1], atol=1e-9)
    d = com_offsets(est, 0.2, 64)
    assert d.shape == (64, 3)
    np.testing.assert_allclose(d.mean(axis=0), 0.0, atol=1e-12)
    sd = d.std(axis=0)
    assert sd[0] > 3 * max(sd[1], sd[2])
    big = com_offsets(est, 2.0, 64) + est.com
    assert np.all(np.abs(big[:, 0]) <= 0.1 + 1e-9)
    assert np.all(np.abs(big[:, 1]) <= 0.02 + 1e-9)
    assert np.all((big[:, 2] >= -1e-9) & (big[:, 2] <= 0.04 + 1e-9))
    assert np.abs(big[:, 0]).max() > 0.09          # pulled onto the hull, not dropped
    np.testing.assert_array_equal(com_offsets(est, 0.0, 8), np.zeros((1, 3)))
    np.testing.assert_array_equal(com_offsets(est, 0.2, 8, seed=1), com_offsets(est, 0.2, 8, 1))


@pytest.mark.parametrize("spread", [-0.1, float("nan"), "x"])
def test_com_offsets_refuse_a_bad_spread(spread):
    from grasp_service.object_mass import MassEstimate, com_offsets

    est = MassEstimate(1.0, "object_mass", None, 1e-3, np.zeros(3), "support_plane")
    with pytest.raises(InputError, match="com_spread"):
        com_offsets(est, spread, 8)


def test_com_offsets_need_the_objects_geometry():
    from grasp_service.object_mass import MassEstimate, com_offsets

    est = MassEstimate(1.0, "object_mass", None, 1e-3, np.zeros(3), "support_plane")
    with pytest.raises(InputError, match="no object geometry"):
        com_offsets(est, 0.1, 8)
