import numpy as np
import pytest

from fgrasp_core.checks import InputError
from grasp_service.hold import HoldParams, HoldProblem
from grasp_service.hold_probability import (
    _classify_in_numpy,
    classify_draws,
    friction_draws,
    hold_probability,
)
from tests.grasp_service.hold_grasps import random_grasps

COM = np.array([0.0, 0.003, -0.012])


def _problem(rng, b=24, mass=0.6, params=None):
    p, n, T = random_grasps(rng, b)
    return HoldProblem(p, n, T, COM, mass,
                       params or HoldParams(n_draws=128, com_spread=0.0, mu_model_sd=0.0))


def _exact(prob, mean, var):
    """One LP per draw: the fraction of draws that hold at every orientation."""
    d = friction_draws(mean, var, prob.params.n_draws, prob.params.seed,
                       prob.params.mu_model_sd)
    out = []
    for i in range(prob.b):
        s, _ = prob.solve(d[i], np.full(len(d[i]), i))
        out.append(np.mean(s.min(axis=1) >= 1.0))
    return np.array(out)


def test_without_uncertainty_p_hold_is_whether_it_holds():
    rng = np.random.default_rng(1)
    prob = _problem(rng)
    mean = rng.uniform(0.2, 1.0, size=(prob.b, 2))
    s, _ = prob.solve(mean)
    p = hold_probability(prob, mean, np.zeros_like(mean))
    np.testing.assert_array_equal(p, (s.min(axis=1) >= 1.0).astype(float))


@pytest.mark.parametrize("patch", [0.0, 0.01])
def test_is_one_lp_per_draw_and_within_its_proved_bracket(patch):
    rng = np.random.default_rng(7)
    params = HoldParams(n_draws=128, patch_radius=patch)
    prob = _problem(rng, b=16, mass=1.2, params=params)
    mean = rng.uniform(0.3, 0.9, size=(prob.b, 2))
    var = rng.uniform(0.005, 0.05, size=(prob.b, 2))
    p, lo, hi = hold_probability(prob, mean, var, bounds=True)
    exact = _exact(prob, mean, var)
    assert 0 < exact.mean() < 1
    assert np.any((exact > 0) & (exact < 1))
    assert np.all(lo <= exact + 1e-12)
    assert np.all(exact <= hi + 1e-12)
    assert np.all((lo <= p) & (p <= hi))
    np.testing.assert_array_equal(p, exact)
    # with no probe rounds many more draws are left undecided; each gets its own LP
    p0, lo0, hi0 = hold_probability(prob, mean, var, rounds=0, bounds=True)
    assert (hi0 - lo0).sum() > (hi - lo).sum() + 0.5
    np.testing.assert_array_equal(p0, exact)


def test_more_probe_rounds_never_widen_the_bracket():
    rng = np.random.default_rng(4)
    prob = _problem(rng, b=12, mass=1.0)
    mean = rng.uniform(0.3, 0.9, size=(prob.b, 2))
    var = np.full((prob.b, 2), 0.03)
    _, lo0, hi0 = hold_probability(prob, mean, var, rounds=0, bounds=True)
    _, lo3, hi3 = hold_probability(prob, mean, var, rounds=3, bounds=True)
    assert np.all(lo3 >= lo0)
    assert np.all(hi3 <= hi0)
    assert (hi3 - lo3).sum() < (hi0 - lo0).sum()
    # the bracket alone (no estimate of the undecided draws) is the same bracket
    p_none, lo_only, hi_only = hold_probability(prob, mean, var, rounds=0, bounds=True,
                                                estimate=False)
    assert p_none is None
    np.testing.assert_array_equal(lo_only, lo0)
    np.testing.assert_array_equal(hi_only, hi0)


def test_draws_are_shared_and_clipped_at_zero():
    d = friction_draws(np.array([[0.05, 0.5], [0.9, 0.9]]), np.full((2, 2), 0.04), 500, seed=3)
    assert d.shape == (2, 500, 2)
    assert d.min() == 0.0
    # the same standard-normal draw for every grasp (where no clipping happened)
    free = d[0, :, 1] > 0
    assert free.mean() > 0.9
    np.testing.assert_allclose(d[0, free, 1] - 0.5, d[1, free, 1] - 0.9, atol=1e-12)


def test_negative_variance_is_refused():
    rng = np.random.default_rng(0)
    prob = _problem(rng, b=2)
    with pytest.raises(InputError, match="mu_var"):
        hold_probability(prob, np.full((2, 2), 0.5), np.full((2, 2), -0.1))


def test_ranking_by_contenders_equals_ranking_every_grasp_fully():
    # branch and bound: a grasp left with the first-order estimate cannot be in the top 4
    from grasp_service.hold_scores import score_contacts
    from grasp_service.object_mass import MassEstimate

    rng = np.random.default_rng(11)
    p, n, T = random_grasps(rng, 40)
    mean = rng.uniform(0.15, 0.9, size=(40, 2))
    var = rng.uniform(0.0, 0.02, size=(40, 2))
    mass = MassEstimate(0.35, "object_mass", None, 1e-3, COM, "support_plane")
    params = HoldParams(n_draws=128, com_spread=0.0, mu_model_sd=0.0)
    every = score_contacts(p, n, mean, mean, var, T, mass, params)
    some = score_contacts(p, n, mean, mean, var, T, mass, params, contenders=4)
    strict = (every.p_hold > 0) & (every.p_hold < 1)
    assert strict.sum() >= 6                      # uncertain grasps, not all 0 or 1
    best = np.lexsort((-every.hold, -every.p_hold))[:4]
    np.testing.assert_array_equal(np.lexsort((-some.hold, -some.p_hold))[:4], best)
    np.testing.assert_array_equal(some.p_hold[best], every.p_hold[best])
    assert some.p_full[best].all()
    assert not some.p_full.all()


def _com_problem(rng, b, mass, spread, params=None, n_com=8):
    from grasp_service.object_mass import MassEstimate, com_offsets

    p, n, T = random_grasps(rng, b)
    geo = MassEstimate(mass, "object_mass", None, 1e-3, COM, "support_plane",
                       np.eye(3), np.array([0.06, 0.03, 0.02]), None)
    params = params or HoldParams(n_draws=128, com_spread=spread, mu_model_sd=0.0, n_com=n_com)
    offsets = com_offsets(geo, spread, params.n_com, params.seed)
    return HoldProblem(p, n, T, COM, mass, params, com_offsets=offsets)


def _exact_com(prob, mean, var):
    """One LP per (mu, centre of mass) draw."""
    from grasp_service.hold_probability import draw_com

    par = prob.params
    d = friction_draws(mean, var, par.n_draws, par.seed, par.mu_model_sd)
    com = draw_com(par.n_draws, len(prob.com_offsets))
    out = []
    for i in range(prob.b):
        s, _ = prob.solve(d[i], np.full(len(d[i]), i), com)
        out.append(np.mean(s.min(axis=1) >= 1.0))
    return np.array(out)


@pytest.mark.parametrize(("spread", "model_sd"), [(0.3, 0.0), (0.5, 0.1)])
def test_com_draws_match_one_lp_per_draw_within_the_bracket(spread, model_sd):
    rng = np.random.default_rng(11)
    params = HoldParams(n_draws=128, com_spread=spread, mu_model_sd=model_sd, n_com=8,
                        patch_radius=0.01)
    prob = _com_problem(rng, 16, 1.0, spread, params)
    assert np.ptp(prob.com_offsets, axis=0).max() > 0.005
    mean = rng.uniform(0.3, 0.9, size=(prob.b, 2))
    var = rng.uniform(0.005, 0.03, size=(prob.b, 2))
    p, lo, hi = hold_probability(prob, mean, var, bounds=True)
    exact = _exact_com(prob, mean, var)
    assert np.any((exact > 0) & (exact < 1))
    assert np.all(lo <= exact + 1e-12)
    assert np.all(exact <= hi + 1e-12)
    assert np.abs(p - exact).max() <= 0.08
    assert np.abs(p - exact).mean() <= 0.015


def test_com_spread_zero_is_the_uniform_centre_of_mass_p_hold():
    rng = np.random.default_rng(7)
    prob_old = _problem(np.random.default_rng(7), b=16, mass=1.2)
    prob_new = _com_problem(rng, 16, 1.2, 0.0)
    assert len(prob_new.com_offsets) == 1
    assert not prob_new.com_offsets.any()
    mean = np.random.default_rng(3).uniform(0.3, 0.9, size=(16, 2))
    var = np.full((16, 2), 0.02)
    np.testing.assert_array_equal(hold_probability(prob_old, mean, var),
                                  hold_probability(prob_new, mean, var))


def test_model_sd_is_added_in_quadrature_to_the_draws():
    m, v = np.array([[0.5, 0.4]]), np.array([[0.03, 0.0]])
    d0 = friction_draws(m, v + 0.1 ** 2, 400, seed=2)
    d1 = friction_draws(m, v, 400, seed=2, model_sd=0.1)
    np.testing.assert_allclose(d0, d1)


def test_p_hold_falls_as_the_com_spread_grows_for_a_grasp_off_the_com():
    """A box gripped 1 cm along its long axis from its centre of mass, where it holds
    (hold 1.27): each hypothesis moves out along its own ray as the spread grows, and the
    set of centres of mass the grasp carries is convex and contains the assumed one, so
    p_hold can only fall; at no spread it is 1."""
    from grasp_service.object_mass import MassEstimate, com_offsets

    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]
    T[:3, 3] = [0.01, 0.0, 0.03]
    points = np.array([[[0.01, -0.02, 0.03], [0.01, 0.02, 0.03]]])
    normals = np.array([[[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]])
    com = np.array([0.0, 0.0, 0.03])
    geo = MassEstimate(0.4, "object_mass", None, 1e-3, com, "support_plane", np.eye(3),
                       np.array([0.1, 0.02, 0.03]), None)
    mean, var = np.full((1, 2), 0.5), np.zeros((1, 2))
    ps = []
    for spread in (0.0, 0.05, 0.1, 0.2, 0.4, 0.8):
        par = HoldParams(n_draws=256, com_spread=spread, mu_model_sd=0.0, n_com=16)
        prob = HoldProblem(points, normals, T[None], com, 0.4, par,
                           com_offsets=com_offsets(geo, spread, 16))
        ps.append(float(hold_probability(prob, mean, var)[0]))
    assert ps[0] == 1.0
    assert all(a >= b for a, b in zip(ps, ps[1:], strict=False)), ps
    assert ps[-1] <= 0.5, ps


def _classify_by_arrays(draws, certificate, points, outcome, com=None, point_com=None):
    """classify_draws written as whole-array numpy (the compiled loop must agree exactly)."""
    a, bb, c, den = certificate
    thr = np.where(np.isfinite(den), (1.0 - 1e-7) * den, -np.inf)
    if com is None:
        thr = thr[..., None]
        com = np.zeros(draws.shape[1], dtype=np.int64)
    terms = (np.maximum(0.0, a[:, None, :, :, 0] + draws[:, :, None, None, 0] * bb[:, None, :, :, 0]
                        + c[:, None, :, :, 0])
             + np.maximum(0.0, a[:, None, :, :, 1] + draws[:, :, None, None, 1]
                          * bb[:, None, :, :, 1] + c[:, None, :, :, 1]))        # (g, D, K, n)
    t = np.moveaxis(thr[:, :, :, com], 3, 1)                                     # (g, D, K, n)
    fails = np.any(terms < t, axis=(2, 3))
    above = np.all(draws[:, :, None, :] >= points[:, None, :, :], axis=-1)       # (g, D, K)
    below = np.all(draws[:, :, None, :] <= points[:, None, :, :], axis=-1)
    if point_com is not None:
        same = com[None, :, None] == point_com[:, None, :]
        above, below = above & same, below & same
    holds = np.any(above & outcome[:, None, :], axis=2)
    fails |= np.any(below & ~outcome[:, None, :], axis=2)
    return holds, fails & ~holds


@pytest.mark.parametrize("hypotheses", [None, 3])
def test_classify_draws_agrees_with_the_whole_array_formula(hypotheses):
    rng = np.random.default_rng(11)
    g, D, K, n = 7, 60, 2, 5
    draws = rng.uniform(0.0, 1.2, size=(g, D, 2))
    a = rng.normal(0.0, 0.5, size=(g, K, n, 2))
    bb = rng.uniform(0.0, 1.0, size=(g, K, n, 2))
    c = rng.uniform(0.0, 0.2, size=(g, K, n, 2)) * (rng.random((g, K, n, 2)) < 0.5)
    shape = (g, K, n) if hypotheses is None else (g, K, n, hypotheses)
    den = rng.uniform(0.05, 0.8, size=shape)
    den[rng.random(shape) < 0.2] = np.inf          # no certificate there
    points = rng.uniform(0.0, 1.2, size=(g, K, 2))
    outcome = rng.random((g, K)) < 0.5
    com = point_com = None
    if hypotheses is not None:
        com = np.arange(D) % hypotheses
        point_com = rng.integers(0, hypotheses, size=(g, K))
    import grasp_service.hold_kernels  # noqa: F401  (classify_draws then runs compiled)

    got = classify_draws(draws, (a, bb, c, den), points, outcome, com=com, point_com=point_com)
    in_numpy = _classify_in_numpy(draws, (a, bb, c, den), points, outcome, com, point_com)
    want = _classify_by_arrays(draws, (a, bb, c, den), points, outcome, com, point_com)
    for x, y, z in zip(got, in_numpy, want, strict=True):
        np.testing.assert_array_equal(x, z)
        np.testing.assert_array_equal(y, z)
    # proved holds, proved fails and undecided draws all occur, so a wrong test shows
    assert got[0].any()
    assert got[1].any()
    assert not (got[0] | got[1]).all()
