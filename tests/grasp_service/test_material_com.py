"""Centre-of-mass and mass hypotheses from the mesh's material parts."""

import math

import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from grasp_service.hold import HoldParams, HoldProblem
from grasp_service.hold_scores import hold_summary, score_contacts
from grasp_service.material_com import (
    DENSITY_PRIOR,
    density_draws,
    material_hypotheses,
    material_parts,
)
from grasp_service.object_mass import com_hypotheses, com_offsets, estimate_mass
from meshing.friction_mesh import FrictionMesh


def _two_part_bar(length_a=0.1, length_b=0.1, section=0.04, labels=(0, 1), subdivide=2):
    """Two boxes end to end along x, on z = 0, meeting at x = 0 (a closed solid each)."""
    a = trimesh.creation.box([length_a, section, section])
    a.apply_translation([-length_a / 2, 0, section / 2])
    b = trimesh.creation.box([length_b, section, section])
    b.apply_translation([length_b / 2, 0, section / 2])
    for _ in range(subdivide):
        a, b = a.subdivide(), b.subdivide()
    m = trimesh.util.concatenate([a, b])
    lab = np.r_[np.full(len(a.faces), labels[0]), np.full(len(b.faces), labels[1])]
    return m, lab


def _fmesh(m, lab=None, mu=0.5):
    F = len(m.faces)
    return FrictionMesh(m, np.full(F, mu), np.full(F, 0.002), lab)


def test_two_material_bar_parts_are_the_two_boxes():
    m, lab = _two_part_bar(0.12, 0.08)
    est = estimate_mass(_fmesh(m, lab), object_mass=0.4)
    parts = est.parts
    assert parts is not None
    np.testing.assert_array_equal(parts.label, [0, 1])
    # volumes 0.12 and 0.08 x 0.04^2, within the grid's pitch at the junction
    pitch = parts.pitch
    np.testing.assert_allclose(parts.volume, [0.12 * 0.04 ** 2, 0.08 * 0.04 ** 2],
                               atol=2 * pitch * 0.04 ** 2)
    np.testing.assert_allclose(parts.centroid[:, 0], [-0.06, 0.04], atol=pitch)
    np.testing.assert_allclose(parts.centroid[:, 1:], [[0, 0.02], [0, 0.02]], atol=pitch)


def test_two_material_bar_hypotheses_lie_between_the_centroids_with_the_prior_spread():
    m, lab = _two_part_bar()
    est = estimate_mass(_fmesh(m, lab), object_mass=0.4)
    parts = est.parts
    n = 64
    offsets, scale = material_hypotheses(est, n, seed=3)
    np.testing.assert_array_equal(scale, np.ones(n))           # the mass was given
    com = offsets + est.com
    # a convex combination of the two centroids, shifted by the voxels' discretisation
    c0, c1 = parts.centroid + (est.com - parts.uniform_centroid)
    t = (com - c0) @ (c1 - c0) / np.sum((c1 - c0) ** 2)
    off_line = com - (c0 + t[:, None] * (c1 - c0))
    assert np.abs(off_line).max() < 1e-12
    assert t.min() > 0
    assert t.max() < 1
    # at densities rho: t = rho1 V1 / (rho0 V0 + rho1 V1), exactly
    rho = density_draws(2, n, DENSITY_PRIOR, seed=3)
    w = rho * parts.volume
    np.testing.assert_allclose(t, w[:, 1] / w.sum(axis=1), rtol=1e-9, atol=1e-12)
    # the prior: each part's log-density one draw in each of n equal strata of
    # [log 200, log 7900]
    lo, hi = np.log(DENSITY_PRIOR)
    strata = np.floor((np.log(rho) - lo) / (hi - lo) * n).astype(int)
    for k in range(2):
        np.testing.assert_array_equal(np.sort(strata[:, k]), np.arange(n))
    # so the two halves' mass ratio spans up to the prior's 7900 / 200 either way
    ratio = w[:, 1] / w[:, 0] * parts.volume[0] / parts.volume[1]
    assert ratio.max() > 10
    assert ratio.min() < 0.1
    assert 1 / 39.5 <= ratio.min()
    assert ratio.max() <= 39.5


def test_without_a_mass_the_same_draws_give_the_mass():
    m, lab = _two_part_bar()
    est = estimate_mass(_fmesh(m, lab))
    assert est.source == "default_density"
    offsets, scale = material_hypotheses(est, 16, seed=0)
    rho = density_draws(2, 16, DENSITY_PRIOR, seed=0)
    implied = (rho @ est.parts.volume) * est.volume / est.parts.volume.sum()
    np.testing.assert_allclose(scale * est.mass, implied, rtol=1e-12)
    # a given density is the object's mean: the draws only move the centre of mass
    est_d = estimate_mass(_fmesh(m, lab), density=900.0)
    np.testing.assert_array_equal(material_hypotheses(est_d, 16)[1], np.ones(16))


def test_the_weight_scale_is_the_mass_of_the_hypothesis_in_the_lp_and_its_certificate():
    rng = np.random.default_rng(0)
    pts = np.array([[[0.0, -0.02, 0.03], [0.0, 0.02, 0.03]]] * 3)
    pts[:, :, 0] = rng.uniform(-0.03, 0.03, (3, 1))
    nrm = np.array([[[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]] * 3)
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, :3, :3] = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])
    com = np.array([0.0, 0.0, 0.03])
    offsets = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0]])
    scale = np.array([1.0, 2.5])
    params = HoldParams(contact_radius=0.01)
    prob = HoldProblem(pts, nrm, T, com, 0.3, params, com_offsets=offsets, com_scale=scale)
    mu = np.full((3, 2), 0.5)
    s, u = prob.solve(mu, com=np.ones(3, dtype=int))
    # the same LP: the heavier object with its centre of mass moved
    heavy = HoldProblem(pts, nrm, T, com + offsets[1], 0.3 * 2.5, params)
    s_ref, _ = heavy.solve(mu)
    finite = np.isfinite(s_ref)
    np.testing.assert_allclose(s[finite], s_ref[finite], rtol=1e-7, atol=1e-9)
    # the dual of the LP at hypothesis 0 bounds hypothesis 1 (scaled), tight at its own
    s0, u0 = prob.solve(mu, com=np.zeros(3, dtype=int))
    a, b, c, den = prob.certificate(u0, np.arange(3), every_com=True)
    bound = np.sum(np.maximum(0.0, a + mu[:, None, :] * b + c), axis=-1)[..., None] / den
    ok = np.isfinite(s0)
    np.testing.assert_allclose(bound[..., 0][ok], s0[ok], rtol=1e-6, atol=1e-8)
    certified = ok & np.isfinite(den[..., 1])          # +inf: no certificate there
    assert certified.any()
    assert np.all(s[certified] <= bound[..., 1][certified] * (1 + 1e-6) + 1e-9)


def test_a_one_material_mesh_gives_the_generic_spread_draw_for_draw():
    m, lab = _two_part_bar(labels=(4, 4))
    one = estimate_mass(_fmesh(m, lab), object_mass=0.3)
    none = estimate_mass(_fmesh(m), object_mass=0.3)
    assert one.parts is None
    assert none.parts is None
    params = HoldParams()
    off_one, sc_one = com_hypotheses(one, params)
    np.testing.assert_array_equal(off_one, com_offsets(none, params.com_spread, params.n_com,
                                                       params.seed))
    assert sc_one is None
    # and the scores of a batch of grasps are identical
    pts = np.array([[[x, -0.02, 0.03], [x, 0.02, 0.03]] for x in (-0.06, -0.01, 0.05)])
    nrm = np.array([[[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]] * 3)
    T = np.tile(np.eye(4), (3, 1, 1))
    mu, var = np.full((3, 2), 0.5), np.full((3, 2), 0.002)
    a = score_contacts(pts, nrm, mu, mu, var, T, one, params)
    b = score_contacts(pts, nrm, mu, mu, var, T, none, params)
    np.testing.assert_array_equal(a.hold, b.hold)
    np.testing.assert_array_equal(a.p_hold, b.p_hold)


def test_material_com_off_falls_back_to_the_generic_spread():
    m, lab = _two_part_bar()
    est = estimate_mass(_fmesh(m, lab), object_mass=0.3)
    params = HoldParams(material_com=False)
    off, sc = com_hypotheses(est, params)
    np.testing.assert_array_equal(off, com_offsets(est, params.com_spread, params.n_com,
                                                   params.seed))
    assert sc is None


def _hammer_like():
    """A head (material 0, 6 x 5 x 2.4 cm) on a 20 cm handle (material 1, 2.4 x 2.4 cm
    section) meeting it at x = -0.1, lying on z = 0 (closed solids, merged)."""
    head = trimesh.creation.box([0.06, 0.05, 0.024])
    head.apply_translation([-0.13, 0, 0.012])
    handle = trimesh.creation.box([0.2, 0.024, 0.024])
    handle.apply_translation([0.0, 0, 0.012])
    for _ in range(3):
        head, handle = head.subdivide(), handle.subdivide()
    m = trimesh.util.concatenate([head, handle])
    lab = np.r_[np.zeros(len(head.faces), int), np.ones(len(handle.faces), int)]
    return m, lab


def test_the_hammer_like_case_warns_or_picks_a_grasp_that_holds():
    from grasp_service.grasp import Grasp
    from grasp_service.hold import hold_margin

    m, lab = _hammer_like()
    params = HoldParams(contact_radius=0.007)
    xs = np.linspace(-0.09, 0.09, 19)                   # pinches along the handle
    pts = np.array([[[x, -0.012, 0.012], [x, 0.012, 0.012]] for x in xs])
    nrm = np.array([[[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]] * len(xs))
    T = np.tile(np.eye(4), (len(xs), 1, 1))
    T[:, :3, :3] = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])
    mu, var = np.full((len(xs), 2), 0.6), np.full((len(xs), 2), 0.002)
    mass = 0.7
    labelled = estimate_mass(_fmesh(m, lab), object_mass=mass)
    plain = estimate_mass(_fmesh(m), object_mass=mass)
    assert labelled.parts is not None
    # the truth: a steel head (7850 kg/m^3) on a fibreglass handle (1900)
    w = labelled.parts.volume * np.array([7850.0, 1900.0])
    true_com = w @ labelled.parts.centroid / w.sum()
    true_hold, _ = hold_margin(pts, nrm, mu, T, true_com, mass, params)
    assert true_hold.max() >= 1.0               # a pinch by the head holds
    p_plain = score_contacts(pts, nrm, mu, mu, var, T, plain, params).p_hold
    p_lab = score_contacts(pts, nrm, mu, mu, var, T, labelled, params).p_hold

    def summary(p):
        grasps = [Grasp(pose=T[i], width=0.024, contacts=pts[i], normals=nrm[i],
                        contact_mu=mu[i], contact_mu_var=var[i], quality=0.1,
                        friction_mode="estimated", hold=1.0, p_hold=float(p[i]))
                  for i in range(len(xs))]
        return hold_summary(grasps, "p_hold")

    # without labels: a confident pinch near the uniform centre of mass, which drops
    best_plain = int(np.argmax(p_plain))
    assert p_plain[best_plain] >= 0.5
    assert not summary(p_plain)["none_predicted_to_hold"]
    assert true_hold[best_plain] < 1.0
    # with them the head's unknown density is priced in: the reply warns that none is
    # predicted to hold, or its best pinch holds at the true centre of mass
    s = summary(p_lab)
    best = int(np.argmax(p_lab))
    assert s["none_predicted_to_hold"] or true_hold[best] >= 1.0
    if s["none_predicted_to_hold"]:
        assert s["warning"].startswith("none of the 19 grasps is predicted to hold")
    assert p_lab.max() < p_plain.max()


@pytest.mark.parametrize(("bad", "match"), [
    (np.zeros(5, dtype=np.int32), r"face_material: expected one label per face"),
    (np.full(12, 0.5), r"face_material: expected integer labels"),
    (np.full(12, -1), r"face_material: labels must be integers >= 0"),
    (np.zeros((12, 1), dtype=np.int64), r"face_material: expected one label per face"),
    (np.zeros(12, dtype=bool), r"face_material: expected integer labels"),
])
def test_a_bad_label_array_is_refused_naming_the_field(bad, match):
    m = trimesh.creation.box([0.05, 0.05, 0.05])
    with pytest.raises(InputError, match=match) as info:
        FrictionMesh(m, np.full(12, 0.5), np.zeros(12), bad)
    assert info.value.field == "face_material"


@pytest.mark.parametrize("bad", [(-200.0, 7900.0), (0.0, 100.0), (500.0, 400.0),
                                 (200.0, math.inf), (200.0, 1e6), "heavy", (1.0,)])
def test_bad_density_bounds_are_refused_naming_the_field(bad):
    with pytest.raises(InputError, match="density_range") as info:
        HoldParams(density_range=bad)
    assert info.value.field == "density_range"
    with pytest.raises(InputError, match="density_range"):
        density_draws(2, 8, bad)


def test_material_com_must_be_a_flag():
    with pytest.raises(InputError, match="material_com"):
        HoldParams(material_com="yes")


def test_parts_are_refused_when_the_voxels_disagree_with_the_volume():
    m, lab = _two_part_bar()
    fm = _fmesh(m, lab)
    assert material_parts(fm, 0.0, 0.00032) is not None
    assert material_parts(fm, 0.0, 0.00032 * 10) is None
    assert material_parts(_fmesh(m), 0.0) is None
    with pytest.raises(InputError, match="voxels"):
        material_parts(fm, 0.0, voxels=10)


def test_parts_are_computed_once_per_geometry_and_labels():
    m, lab = _two_part_bar()
    first = material_parts(_fmesh(m, lab), 0.0, 0.00032)
    assert material_parts(_fmesh(m.copy(), lab.copy()), 0.0, 0.00032) is first
    swapped = material_parts(_fmesh(m, 1 - lab), 0.0, 0.00032)
    assert swapped is not first
    np.testing.assert_allclose(swapped.centroid[::-1], first.centroid)
