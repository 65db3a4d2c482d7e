"""The contact patch a pad gets on a mesh, its torsion lever, and the per-contact levers
in the hold LP."""

import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from grasp_service.contact_patch import (
    PAD_HALF_WIDTH,
    PAD_Z,
    PatchParams,
    pad_depths,
    patch_widths,
    torsion_levers,
)
from grasp_service.hold import HoldParams, HoldProblem, hold_margin
from meshing.friction_mesh import FrictionMesh

G = 9.81
R_C = 0.0139
# top-down, closing along +y (the finger check's grasps)
DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])


def _grasp(center, half_width):
    T = np.eye(4)
    T[:3, :3] = DOWN
    T[:3, 3] = center
    c = np.asarray(center, dtype=float)
    p = np.array([c - [0, half_width, 0], c + [0, half_width, 0]])
    return p[None], T[None]


def _box(half, center=(0.0, 0.0, 0.0)):
    m = trimesh.creation.box(2 * np.asarray(half))
    m.apply_translation(center)
    return m


def _cylinder_along_x(radius, half_length=0.1):
    m = trimesh.creation.cylinder(radius=radius, height=2 * half_length, sections=512)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    return m


def _full_extent(grid):
    h = 2 * PAD_HALF_WIDTH / (grid - 1)
    u = np.linspace(-PAD_HALF_WIDTH, PAD_HALF_WIDTH, grid)
    return np.sqrt(3 * (np.var(u) + h * h / 12))


def test_a_pad_flat_on_a_large_face_gets_the_full_lever():
    box = _box((0.12, 0.011, 0.05))
    p, T = _grasp((0.0, 0.0, 0.0), 0.011)
    d, tilt = pad_depths(box, p, T)
    np.testing.assert_allclose(d, 0.0, atol=1e-9)           # every sample on the face
    np.testing.assert_allclose(tilt, 0.0, atol=1e-9)        # the face's normal along the pad's
    w, full = patch_widths(d, tilt, PatchParams.grid, 1e-6)
    np.testing.assert_allclose(w, full, rtol=1e-9)
    np.testing.assert_allclose(torsion_levers(box, p, T, R_C), R_C, rtol=1e-9)


@pytest.mark.parametrize("radius", [0.015, 0.03])
@pytest.mark.parametrize("gap", [2e-6, 5e-5])
def test_on_a_cylinder_the_patch_is_a_strip_of_half_width_sqrt_2_gap_r(radius, gap):
    cyl = _cylinder_along_x(radius)
    p, T = _grasp((0.0, 0.0, 0.0), radius)
    params = PatchParams(gap=gap, floor=0.0)
    w, full = patch_widths(*pad_depths(cyl, p, T, params.grid), params.grid, gap)
    w = np.sort(w, axis=-1)
    np.testing.assert_allclose(w[..., 1], full, rtol=1e-6)                  # along the axis
    # across: the quadric fitted over the pad sees a circle's x^4 term too (R = 15 mm falls
    # 2.8 mm across the pad), so its curvature is up to ~12 % above 1 / R
    np.testing.assert_allclose(w[..., 0], np.sqrt(2 * gap * radius), rtol=0.07)
    lever = torsion_levers(cyl, p, T, R_C, params)
    np.testing.assert_allclose(lever, R_C * np.sqrt(np.sqrt(2 * gap * radius) / full),
                               rtol=0.035)
    assert np.all(lever < 0.5 * R_C)


def test_a_wider_gap_or_a_flatter_cylinder_gives_a_longer_lever():
    p15, T15 = _grasp((0.0, 0.0, 0.0), 0.015)
    p30, T30 = _grasp((0.0, 0.0, 0.0), 0.03)
    c15, c30 = _cylinder_along_x(0.015), _cylinder_along_x(0.03)
    lo, hi = PatchParams(gap=1e-6, floor=0.0), PatchParams(gap=1e-4, floor=0.0)
    assert np.all(torsion_levers(c15, p15, T15, R_C, lo) < torsion_levers(c15, p15, T15, R_C, hi))
    assert np.all(torsion_levers(c15, p15, T15, R_C, lo) < torsion_levers(c30, p30, T30, R_C, lo))
    # the floor: what a single point keeps
    tiny = PatchParams(gap=0.0, floor=0.0005)
    np.testing.assert_allclose(torsion_levers(c15, p15, T15, R_C, tiny), 0.0005)


def test_a_surface_below_the_flatness_limit_seats_the_whole_pad():
    """A 0.15 m cylinder (6.7 /m) is flat for a limit of 10 /m (the full pad's lever) and
    curved for 5 /m (the strip of ``sqrt(2 gap R)``, a far shorter lever)."""
    radius, gap = 0.15, 1e-5
    cyl = _cylinder_along_x(radius)
    p, T = _grasp((0.0, 0.0, 0.0), radius)
    flat = PatchParams(gap=gap, floor=0.0, flat_curvature=10.0)
    curved = PatchParams(gap=gap, floor=0.0, flat_curvature=5.0)
    d, tilt = pad_depths(cyl, p, T, flat.grid)
    w_flat, full = patch_widths(d, tilt, flat.grid, gap, 10.0)
    np.testing.assert_allclose(np.sort(w_flat, axis=-1)[..., 1], full, rtol=1e-6)
    assert np.all(np.sort(w_flat, axis=-1)[..., 0] > 0.8 * full)   # the pad, not a strip
    w_curved, _ = patch_widths(d, tilt, flat.grid, gap, 5.0)
    np.testing.assert_allclose(np.sort(w_curved, axis=-1)[..., 0], np.sqrt(2 * gap * radius),
                               rtol=0.07)
    l_flat, l_curved = (torsion_levers(cyl, p, T, R_C, q) for q in (flat, curved))
    assert np.all(l_flat > 0.9 * R_C)
    assert np.all(l_curved < 0.6 * R_C)
    # the default is the identified limit
    assert PatchParams().flat_curvature == 10.0
    # the hold model's parameters carry it to the planner's patch model
    assert HoldParams(patch_flat_curvature=5.0).patch_params() == curved.__class__(
        gap=HoldParams().patch_gap, floor=HoldParams().patch_floor, flat_curvature=5.0)


@pytest.mark.parametrize("value", [-1.0, float("nan"), 2000.0, True, "5"])
def test_a_bad_flatness_limit_names_the_field(value):
    with pytest.raises(InputError, match="flat_curvature") as err:
        PatchParams(flat_curvature=value)
    assert err.value.field == "flat_curvature"


@pytest.mark.parametrize("rows", [2, 4, 6])
def test_a_face_narrower_than_the_pad_gives_the_clipped_patch(rows):
    """The pad overlaps only the top ``rows`` sample rows of a large face (the finger
    check's strip): the patch is that strip, ``sqrt(w1 w2) / E`` of the full lever."""
    grid = PatchParams.grid
    step = (PAD_Z[1] - PAD_Z[0]) / (grid - 1)
    height = (rows - 0.5) * step          # the face's top edge between two sample rows
    # face top at z = 0; gripper z points down, so the pad's lower edge (gripper z PAD_Z[1])
    # lies PAD_Z[1] below the grasp centre
    zc = PAD_Z[1] - height
    box = _box((0.12, 0.011, 0.05), (0.0, 0.0, -0.05))
    p, T = _grasp((0.0, 0.0, zc), 0.011)
    w, full = patch_widths(*pad_depths(box, p, T), grid, 1e-6)
    w = np.sort(w, axis=-1)
    np.testing.assert_allclose(w[..., 1], full, rtol=1e-6)
    np.testing.assert_allclose(w[..., 0], rows * step / 2, rtol=1e-6)
    lever = torsion_levers(box, p, T, R_C, PatchParams(floor=0.0))
    np.testing.assert_allclose(lever, R_C * np.sqrt(rows * step / 2 / full), rtol=1e-6)


def test_a_pad_that_touches_nothing_keeps_only_the_floor():
    box = _box((0.12, 0.011, 0.05))
    p, T = _grasp((0.0, 0.0, 0.5), 0.011)                 # half a metre above the box
    assert np.isnan(pad_depths(box, p, T)[0]).all()
    np.testing.assert_allclose(torsion_levers(box, p, T, R_C), PatchParams.floor)


def _antipodal(radii=None, mu=0.5, d=0.01, params=None):
    p = np.array([[[-0.02, 0, 0], [0.02, 0, 0]]])
    n = np.array([[[1.0, 0, 0], [-1.0, 0, 0]]])
    T = np.eye(4)
    T[:3, :3] = [[0, 1.0, 0], [1.0, 0, 0], [0, 0, -1.0]]   # closing +x, approach down
    return hold_margin(p, n, np.full((1, 2), mu), T[None], np.array([0.0, d, 0.0]), 1.0,
                       params or HoldParams(contact_radius=R_C), torsion_radii=radii)[0][0]


def test_per_contact_levers_enter_the_torsion_analytically():
    # f_t / mu + tau / gamma_i <= F per finger, gamma_i = (2/3) mu r_i, torque m g s d
    mu, d, F = 0.5, 0.01, 20.0
    for r in (0.002, 0.006, R_C):
        gamma = 2 / 3 * mu * r
        got = _antipodal(np.full((1, 2), r), mu, d)
        assert got == pytest.approx(2 * F / (G * (1 / mu + d / gamma)), rel=1e-6)
    # two levers: the torsion adds up, sum_i gamma_i (F - f_t/mu) = m g s d with f_t = m g s/2
    r0, r1 = 0.002, 0.01
    g0, g1 = 2 / 3 * mu * r0, 2 / 3 * mu * r1
    want = F * (g0 + g1) / (G * (d + (g0 + g1) / (2 * mu)))
    assert _antipodal(np.array([[r0, r1]]), mu, d) == pytest.approx(want, rel=1e-6)


def test_uniform_levers_are_bit_for_bit_the_scalar_model():
    rng = np.random.default_rng(3)
    b = 40
    p = rng.normal(scale=0.03, size=(b, 2, 3))
    n = rng.normal(size=(b, 2, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    T = np.tile(np.eye(4), (b, 1, 1))
    for params in (HoldParams(contact_radius=R_C), HoldParams(contact_radius=R_C,
                                                              patch_radius=0.01)):
        a = HoldProblem(p, n, T, np.zeros(3), 0.5, params)
        c = HoldProblem(p, n, T, np.zeros(3), 0.5, params,
                        torsion_radii=np.full((b, 2), params.contact_radius),
                        patch_radii=np.full((b, 2), params.patch_radius))
        assert np.array_equal(a._N, c._N)
        assert np.array_equal(a._U, c._U)
        mu = rng.uniform(0.2, 1.0, size=(b, 2))
        s1, u1 = a.solve(mu)
        s2, u2 = c.solve(mu)
        assert np.array_equal(s1, s2)
        assert np.array_equal(u1, u2, equal_nan=True)


@pytest.mark.parametrize(("radii", "match"), [
    (np.full((2, 2), 0.01), r"torsion_radii: expected \(1, 2\) array"),
    (np.full((1, 3), 0.01), r"torsion_radii: expected \(1, 2\) array"),
    (np.array([[-0.001, 0.01]]), r"torsion_radii.*\[0, 0.05\]"),
    (np.array([[0.2, 0.01]]), r"torsion_radii.*\[0, 0.05\]"),
    (np.array([[np.nan, 0.01]]), r"torsion_radii"),
])
def test_bad_torsion_levers_name_the_field(radii, match):
    with pytest.raises(InputError, match=match) as err:
        _antipodal(radii)
    assert err.value.field == "torsion_radii"


@pytest.mark.parametrize(("kw", "field"), [
    ({"torsion_model": "elliptic"}, "torsion_model"), ({"patch_gap": -1e-6}, "gap"),
    ({"patch_floor": 0.5}, "floor"), ({"patch_gap": float("nan")}, "gap"),
    ({"patch_flat_curvature": -1.0}, "flat_curvature")])
def test_bad_patch_parameters_name_the_field(kw, field):
    with pytest.raises(InputError, match=field) as err:
        HoldParams(**kw)
    assert err.value.field == field
    with pytest.raises(InputError, match="grid"):
        PatchParams(grid=2)


def test_scoring_on_a_cylinder_mesh_gives_it_less_torsion_than_the_uniform_lever():
    """score_grasps with the patch model: a grasp across a lying cylinder, off its centre
    of mass, holds by the uniform lever and not by the patch's."""
    from grasp_service.grasp import Grasp
    from grasp_service.hold_scores import score_grasps

    r = 0.03
    cyl = _cylinder_along_x(r)
    cyl.apply_translation((0.0, 0.0, r))
    mesh = FrictionMesh.uniform(cyl, 0.6)
    p, T = _grasp((0.02, 0.0, r), r)
    g = Grasp(T[0], 2 * r, p[0], np.array([[0, 1.0, 0], [0, -1.0, 0]]), np.full(2, 0.6),
              np.zeros(2), 0.0, "uniform:0.6")
    kw = dict(object_mass=0.4, support_z=0.0)
    uni, _ = score_grasps(mesh, [g], params=HoldParams(contact_radius=R_C,
                                                        torsion_model="uniform"), **kw)
    pat, _ = score_grasps(mesh, [g], params=HoldParams(contact_radius=R_C,
                                                        torsion_model="patch"), **kw)
    assert uni[0].hold > 1.0 > pat[0].hold
    assert pat[0].p_hold < uni[0].p_hold


def test_per_contact_pad_sizes_enter_the_tilt_columns():
    """A pad of half-size 0 at every contact is no pad; larger pads never hold less; a bad
    array names its field."""
    p = np.array([[[-0.02, 0, 0], [0.02, 0, 0]]])
    n = np.array([[[1.0, 0, 0], [-1.0, 0, 0]]])
    T = np.eye(4)[None]
    com = np.array([0.0, 0.0, -0.03])          # below the grasp axis: a tilting moment
    args = (p, n, np.full((1, 2), 0.5), T, com, 1.0)
    padded = HoldParams(contact_radius=R_C, patch_radius=0.01)
    point = HoldParams(contact_radius=R_C)
    none = hold_margin(*args, padded, patch_radii=np.zeros((1, 2)))[0][0]
    assert none == pytest.approx(hold_margin(*args, point)[0][0], rel=1e-9)
    holds = [hold_margin(*args, padded, patch_radii=np.full((1, 2), a))[0][0]
             for a in (0.0, 0.004, 0.01)]
    assert holds[0] < holds[1] < holds[2]
    assert holds[2] == pytest.approx(hold_margin(*args, padded)[0][0], rel=1e-12)
    with pytest.raises(InputError, match=r"patch_radii: expected \(1, 2\) array") as err:
        hold_margin(*args, padded, patch_radii=np.zeros((2, 2)))
    assert err.value.field == "patch_radii"
    with pytest.raises(InputError, match=r"patch_radii.*\[0, 0.05\]"):
        hold_margin(*args, padded, patch_radii=np.array([[-0.01, 0.0]]))
