import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError
from grasp_service.hold import (
    PANDA_START_ROTATION,
    STAGES,
    HoldParams,
    HoldProblem,
    hold_margin,
    path_gravity,
)

G = 9.81
# top-down, closing along world +x: x_g = y_world, y_g = x_world, z_g = -z_world
TOP_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _pose(R=TOP_DOWN, t=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def antipodal(w=0.04, mu=0.5, com=(0.0, 0.0, 0.0), mass=1.0, pose=None, params=None):
    """Contacts at (-w/2, 0, 0) and (+w/2, 0, 0), normals pointing into the object."""
    p = np.array([[[-w / 2, 0, 0], [w / 2, 0, 0]]])
    n = np.array([[[1.0, 0, 0], [-1.0, 0, 0]]])
    T = (_pose() if pose is None else pose)[None]
    return hold_margin(p, n, np.full((1, 2), mu), T, np.asarray(com, float), mass,
                       params or HoldParams())


def test_two_fingers_carry_twice_mu_f_of_weight():
    # vertical load split evenly (torque balance), one cone edge is vertical: s = 2 mu F / (m g)
    hold, stage = antipodal(mu=0.5, mass=1.0)
    assert hold[0] == pytest.approx(2 * 0.5 * 20.0 / G, rel=1e-6)
    assert STAGES[stage[0]] == "lift"


def test_torque_about_the_grasp_axis_is_carried_by_torsion_only():
    # centre of mass d off the grasp axis: each finger needs f_t = m g s / 2 and
    # tau = m g s d / 2 with f_t / mu + tau / gamma <= F, gamma = (2/3) mu r_c
    mu, d, r_c = 0.5, 0.01, 0.005
    gamma = 2 / 3 * mu * r_c
    hold, _ = antipodal(mu=mu, com=(0.0, d, 0.0))
    assert hold[0] == pytest.approx(2 * 20.0 / (G * (1 / mu + d / gamma)), rel=1e-6)
    hard, _ = antipodal(mu=mu, com=(0.0, d, 0.0), params=HoldParams(contact_radius=0.0))
    assert hard[0] == pytest.approx(0.0, abs=1e-9)  # point contacts cannot resist it


def test_hold_is_inversely_proportional_to_mass_and_grip_force_scales_it():
    rng = np.random.default_rng(5)
    for _ in range(5):
        com = rng.normal(scale=0.01, size=3)
        a, _ = antipodal(mu=0.4, com=com, mass=0.3)
        b, _ = antipodal(mu=0.4, com=com, mass=0.9)
        c, _ = antipodal(mu=0.4, com=com, mass=0.3, params=HoldParams(grip_force=10.0))
        assert a[0] == pytest.approx(3 * b[0], rel=1e-6)
        assert c[0] == pytest.approx(a[0] / 2, rel=1e-6)


def _random_grasps(rng, b):
    """Nearly antipodal contact pairs with random tilted top-down poses."""
    p = rng.normal(scale=0.005, size=(b, 2, 3))
    p[:, 0, 0] -= 0.02
    p[:, 1, 0] += 0.02
    n = np.stack([np.array([1.0, 0, 0]) + rng.normal(scale=0.15, size=(b, 3)),
                  np.array([-1.0, 0, 0]) + rng.normal(scale=0.15, size=(b, 3))], axis=1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    R = Rotation.from_rotvec(rng.normal(scale=0.3, size=(b, 3))).as_matrix() @ TOP_DOWN
    T = np.tile(np.eye(4), (b, 1, 1))
    T[:, :3, :3] = R
    return p, n, T


def test_hold_never_decreases_when_a_contact_gets_more_friction():
    rng = np.random.default_rng(11)
    p, n, T = _random_grasps(rng, 30)
    com = np.array([0.0, 0.004, -0.01])
    mu = rng.uniform(0.1, 0.8, size=(30, 2))
    base, _ = hold_margin(p, n, mu, T, com, 0.4)
    for i in range(2):
        more = mu.copy()
        more[:, i] *= rng.uniform(1.0, 2.0, size=30)
        up, _ = hold_margin(p, n, more, T, com, 0.4)
        assert np.all(up >= base - 1e-7)


def test_turning_the_scene_about_gravity_leaves_hold_unchanged():
    rng = np.random.default_rng(3)
    p, n, T = _random_grasps(rng, 12)
    com = np.array([0.003, -0.002, -0.015])
    mu = rng.uniform(0.2, 0.9, size=(12, 2))
    params = HoldParams(start_rotation=np.eye(3) @ PANDA_START_ROTATION)
    base, _ = hold_margin(p, n, mu, T, com, 0.5, params)
    # a rotation about the vertical and a shift move object and grasps together; the test's
    # start pose turns with them (the rotation about its vertical last joint is sampled)
    Rz = Rotation.from_euler("z", 1.1).as_matrix()
    moved = T.copy()
    moved[:, :3, :3] = Rz @ T[:, :3, :3]
    moved[:, :3, 3] = T[:, :3, 3] @ Rz.T + [0.3, -0.2, 0.1]
    p2 = p @ Rz.T + [0.3, -0.2, 0.1]
    out, _ = hold_margin(p2, n @ Rz.T, mu, moved, Rz @ com + [0.3, -0.2, 0.1], 0.5,
                         HoldParams(start_rotation=Rz @ PANDA_START_ROTATION))
    np.testing.assert_allclose(out, base, rtol=1e-5, atol=1e-7)


def test_certificate_bounds_hold_everywhere_and_is_tight_where_solved():
    rng = np.random.default_rng(8)
    p, n, T = _random_grasps(rng, 20)
    for params in (HoldParams(), HoldParams(patch_radius=0.01, contact_radius=0.015)):
        prob = HoldProblem(p, n, T, np.array([0.0, 0.0, -0.01]), 0.5, params)
        mu0 = rng.uniform(0.2, 0.9, size=(20, 2))
        s, u = prob.solve(mu0)
        a, b, c, den = prob.certificate(u, np.arange(20))

        def bound(mu, a=a, b=b, c=c, den=den):
            return np.maximum(0.0, a + mu[:, None, :] * b + c).sum(-1) / den

        ok = np.isfinite(s)
        np.testing.assert_allclose(bound(mu0)[ok], s[ok], rtol=1e-5, atol=1e-6)
        for _ in range(5):
            mu = rng.uniform(0.0, 1.2, size=(20, 2))
            s2, _ = prob.solve(mu)
            assert np.all(bound(mu)[ok] >= s2[ok] - 1e-6)


def test_the_pad_moment_carries_a_wall_pinch():
    # a 5 mm wall pinched, the centre of mass 3 cm along the closing axis: the weight's
    # moment about the contacts' tangent axis needs a pad (or a 5 mm friction couple)
    kw = dict(w=0.005, mu=0.6, com=(0.03, 0.0, 0.0), mass=0.4)
    point, _ = antipodal(**kw)
    pad, _ = antipodal(**kw, params=HoldParams(patch_radius=0.01))
    assert point[0] < 0.5 < 1.0 < pad[0]
    # moment m g s d <= friction couple + 2 a F: the pad adds at most 2 a F / (m g d)
    assert pad[0] - point[0] <= 2 * 0.01 * 20.0 / (0.4 * G * 0.03) + 1e-6


def test_path_samples_lift_return_and_rotation():
    tilt = math.radians(40)
    R = Rotation.from_euler("y", tilt).as_matrix() @ TOP_DOWN
    dirs, stage = path_gravity(np.stack([_pose(), _pose(R)]))
    assert [STAGES[s] for s in (stage[0], stage[-1])] == ["lift", "rotate"]
    np.testing.assert_allclose(dirs[:, 0], [[0, 0, -1], [0, 0, -1]], atol=1e-12)
    # at the start pose gravity is the approach direction in the object frame
    np.testing.assert_allclose(dirs[1, stage == 2], np.tile(R[:, 2], ((stage == 2).sum(), 1)),
                               atol=1e-12)
    steps = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", dirs[1, :-1], dirs[1, 1:]),
                                         -1, 1)))
    assert steps.max() <= 15.0 + 1e-9
    assert (stage == 2).sum() == 7  # 0, 15, ..., 90 degrees
    prob = HoldProblem(np.zeros((2, 2, 3)) + [[-0.02, 0, 0], [0.02, 0, 0]],
                       np.tile([[1.0, 0, 0], [-1.0, 0, 0]], (2, 1, 1)),
                       np.stack([_pose(), _pose(R)]), np.zeros(3), 1.0)
    # top-down: lift and start pose see the same gravity, the rotation about the vertical
    # last joint changes nothing; tilted by 40 degrees: lift, 2 on the way, start pose
    assert prob.distinct.sum(axis=1).tolist() == [1, 4]


@pytest.mark.parametrize(("kw", "field"), [
    ({"grip_force": 0.0}, "grip_force"), ({"grip_force": -5.0}, "grip_force"),
    ({"grip_force": float("nan")}, "grip_force"), ({"grip_force": float("inf")}, "grip_force"),
    ({"grip_force": 5000.0}, "grip_force"), ({"n_draws": 0}, "n_draws"),
    ({"patch_radius": -0.01}, "patch_radius"), ({"path_step": 0.0}, "path_step"),
    ({"start_rotation": np.diag([1.0, 1.0, -1.0])}, "start_rotation"),
])
def test_bad_parameters_name_their_field(kw, field):
    with pytest.raises(InputError, match=field) as exc:
        HoldParams(**kw)
    assert exc.value.field == field


def test_bad_mass_and_friction_are_refused():
    with pytest.raises(InputError, match="object_mass") as exc:
        antipodal(mass=0.0)
    assert exc.value.field == "object_mass"
    with pytest.raises(InputError, match="object_mass"):
        antipodal(mass=float("nan"))
    with pytest.raises(InputError, match="mu"):
        antipodal(mu=-0.1)


def test_no_grasps_give_empty_results():
    hold, stage = hold_margin(np.zeros((0, 2, 3)), np.zeros((0, 2, 3)), np.zeros((0, 2)),
                              np.zeros((0, 4, 4)), np.zeros(3), 1.0)
    assert hold.shape == (0,)
    assert stage.shape == (0,)


def test_a_centre_of_mass_offset_along_the_box_costs_what_the_torque_arm_predicts():
    """A box gripped across its width at the assumed centre of mass, the hand vertical (so
    every orientation of the test sees gravity along -z): with the true centre of mass
    ``x`` along the box, each finger carries half the weight tangentially and half the
    torque ``s m g x`` as torsion, and the linearised soft finger
    ``|f_t| / mu + |tau| / gamma <= F`` (an edge along z) gives
    ``s = 2 F / (m g (1 / mu + x / gamma))``, ``gamma = (2/3) mu r_c``."""
    T = np.eye(4)
    T[:3, :3] = PANDA_START_ROTATION
    T[:3, 3] = [0.0, 0.0, 0.03]
    points = np.array([[[0.0, -0.02, 0.03], [0.0, 0.02, 0.03]]])
    normals = np.array([[[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]])
    params = HoldParams(num_edges=8)
    xs = np.array([0.0, 0.005, 0.01, 0.02, 0.04])
    offsets = np.stack([xs, np.zeros(5), np.zeros(5)], axis=1)
    prob = HoldProblem(points, normals, T[None], [0.0, 0.0, 0.03], 0.4, params,
                       com_offsets=offsets)
    mu, F, m = 0.5, params.grip_force, 0.4 * params.gravity
    gamma = 2.0 / 3.0 * mu * params.contact_radius
    s, _ = prob.solve(np.full((5, 2), mu), np.zeros(5, dtype=int), np.arange(5))
    np.testing.assert_allclose(s.min(axis=1), 2 * F / (m * (1 / mu + xs / gamma)), rtol=1e-6)
    # the same as moving the centre of mass itself (contact torques about the new one)
    for x, v in zip(xs, s.min(axis=1), strict=True):
        h, _ = hold_margin(points, normals, np.full((1, 2), mu), T[None], [x, 0.0, 0.03], 0.4,
                           params)
        assert h[0] == pytest.approx(v, rel=1e-6)
    # and the dual of the LP at the assumed centre of mass bounds every offset
    s0, u0 = prob.solve(np.full((1, 2), mu))
    a, b, c, den = prob.certificate(u0, np.zeros(1, dtype=int), every_com=True)
    assert prob.distinct[0].sum() == 1      # every orientation sees the same gravity
    bound = np.maximum(0, a + mu * b + c).sum(-1)[0, 0] / den[0, 0]         # (5,)
    assert np.all(bound >= s.min(axis=1) - 1e-6)
    assert bound[0] == pytest.approx(s0.min(), rel=1e-6)


@pytest.mark.parametrize("field", ["com_spread", "mu_model_sd"])
@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf"), "0.2", True])
def test_bad_com_spread_or_model_error_is_refused_naming_the_field(field, value):
    with pytest.raises(InputError, match=field) as e:
        HoldParams(**{field: value})
    assert e.value.field == field


@pytest.mark.parametrize("value", [0, -1, 2.5, 10_000])
def test_bad_number_of_com_hypotheses_is_refused(value):
    with pytest.raises(InputError, match="n_com"):
        HoldParams(n_com=value)
