"""The hold stage's compiled loops give the values of the numpy code they replace, bit for bit.

``test_hold_and_p_hold_are_pinned`` scores 90 seeded grasps in four cases (two masses, the
uniform lever and per-contact levers; ranked by p_hold with 6 contenders, so the branch and
bound, its refinement and extra batches all run) with the compiled loops and with numpy
alone, in one process, and asks for the same hold, p_hold, full estimates and limiting
stages. The sum of hold and the number of full estimates are pinned to the values recorded
with the code before the compiled LP loop (commit 225525b). p_hold is not pinned across
machines: the first-order p_hold of the grasps that get no full estimate comes from the
LPs' duals, which a degenerate LP does not fix, and on an AMD EPYC (no AVX-512) the sum of
the 90 came out 35.9 against the 37.3 recorded on the machine the pins were taken on,
with the same hold and the same 12 full estimates. The full estimates are exact, one LP
per undecided draw (``tests/grasp_service/test_hold_probability.py``).
"""

import hashlib
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import grasp_service.hold_simplex as hold_simplex
from fgrasp_core.checks import InputError
from grasp_service.hold import HoldParams, HoldProblem
from grasp_service.hold_probability import (
    _Evidence,
    classify_draws,
    draw_com,
    friction_draws,
    hold_probability,
)
from grasp_service.hold_scores import score_contacts
from grasp_service.object_mass import MassEstimate, com_offsets
from tests.grasp_service.hold_grasps import random_grasps

# (mass kg, per-contact levers): (sum of hold, full estimates), recorded with commit 225525b
# (LAPACK duals, einsum certificates, numpy set-up) and re-recorded when p_hold's undecided
# draws got one LP each (the same holds)
PINNED = {
    (0.5, False): ("0x1.50097db0c7674p+6", 12),
    (2.0, False): ("0x1.50097db0c7674p+4", 13),
    (0.5, True): ("0x1.e58f79054afe0p+5", 12),
    (2.0, True): ("0x1.e58f79054afe0p+3", 12),
}


def _pinned_case(mass, lever, seed=11, b=90):
    rng = np.random.default_rng(seed)
    p, n, T = random_grasps(rng, b)
    mean = rng.uniform(0.15, 0.8, size=(b, 2))
    var = rng.uniform(0.0, 0.01, size=(b, 2))
    finger = None
    if lever:
        finger = np.stack([rng.uniform(0.0005, 0.005, size=(b, 2)), np.zeros((b, 2))], axis=-1)
    geo = MassEstimate(mass, "object_mass", None, 1e-3, np.array([0.0, 0.0, 0.01]),
                       "support_plane", np.eye(3), np.array([0.04, 0.03, 0.05]), None)
    return score_contacts(p, n, mean, mean, var, T, geo, HoldParams(), contenders=6,
                          finger=finger)


def _digest(scores) -> str:
    h = hashlib.sha256()
    for x in (scores.hold, scores.p_hold):
        h.update((np.asarray(x, dtype=np.float64) + 0.0).tobytes())   # (-0.0 as 0.0)
    h.update(np.asarray(scores.p_full, dtype=bool).tobytes())
    h.update(np.asarray(scores.stage, dtype=np.int64).tobytes())
    return h.hexdigest()[:32]


@pytest.mark.parametrize("case", list(PINNED))
def test_hold_and_p_hold_are_pinned(monkeypatch, case):
    with monkeypatch.context() as m:   # numpy alone, as before numba is loaded
        m.setattr(hold_simplex, "COMPILED_FROM", 10 ** 9)
        m.delitem(sys.modules, "grasp_service.hold_kernels", raising=False)
        in_numpy = _pinned_case(*case)
        assert "grasp_service.hold_kernels" not in sys.modules
    import grasp_service.hold_kernels  # noqa: F401

    compiled = _pinned_case(*case)
    assert _digest(compiled) == _digest(in_numpy)
    for scores in (compiled, in_numpy):
        hold_sum, n_full = PINNED[case]
        assert float(np.sum(scores.hold)).hex() == hold_sum
        assert int(scores.p_full.sum()) == n_full
        assert np.all((scores.p_hold >= 0) & (scores.p_hold <= 1))
        # the case is one that exercises the ranking: some hold, some do not, some
        # first-order
        assert 0 < (scores.hold >= 1).sum() < len(scores.hold)
        assert 6 < n_full < len(scores.hold)


def _problem(patch_radius=0.0, b=40, seed=4, mass=0.6):
    rng = np.random.default_rng(seed)
    p, n, T = random_grasps(rng, b)
    com = np.array([0.0, 0.0, 0.01])
    geo = MassEstimate(mass, "object_mass", None, 1e-3, com, "support_plane", np.eye(3),
                       np.array([0.04, 0.03, 0.05]), None)
    params = HoldParams(patch_radius=patch_radius)
    offsets = com_offsets(geo, params.com_spread, params.n_com, params.seed)
    scale = rng.uniform(0.5, 2.0, size=len(offsets))
    prob = HoldProblem(p, n, T, com, mass, params, com_offsets=offsets, com_scale=scale)
    return prob, rng


@pytest.mark.parametrize("patch_radius", [0.0, 0.008])
def test_compiled_lp_loop_is_solve_hold_blocks_bit_for_bit(patch_radius):
    import grasp_service.hold_kernels  # noqa: F401

    prob, rng = _problem(patch_radius)
    L = 600
    grasps = rng.integers(0, prob.b, size=L)
    orient = np.argmax(prob.distinct[grasps] * rng.random((L, prob.distinct.shape[1])), axis=1)
    mu = rng.uniform(0.0, 1.2, size=(L, 2))
    gw = prob.gravity_wrench(grasps, orient, rng.integers(0, len(prob.com_offsets), size=L))
    force, nf = prob.params.grip_force, prob._friction
    s, u, ok = hold_simplex.solve_hold_lps(prob._N, prob._U, grasps, mu, gw, force, nf)
    ref = hold_simplex.solve_hold_blocks(prob.columns(mu, grasps), gw, force, nf)
    for x, y in zip((s, u, ok), ref, strict=True):
        np.testing.assert_array_equal(x, y)
    assert ok.mean() > 0.99
    assert (s > 0.05).mean() > 0.5


@pytest.mark.parametrize("every_com", [True, False])
@pytest.mark.parametrize("patch_radius", [0.0, 0.008])
def test_compiled_certificate_is_the_einsum_terms_bit_for_bit(monkeypatch, every_com,
                                                              patch_radius):
    import grasp_service.hold_kernels  # noqa: F401

    prob, rng = _problem(patch_radius)
    mu = rng.uniform(0.1, 1.0, size=(prob.b, 2))
    s, u = prob.solve(mu)
    assert np.isnan(u).any()            # repeated directions have no dual
    assert np.isfinite(u).any()
    u[3, 0] = np.inf                                     # a dual that is not finite
    grasps = np.arange(prob.b)[::-1].copy()
    compiled = prob.certificate(u[grasps], grasps, every_com=every_com)
    monkeypatch.delitem(sys.modules, "grasp_service.hold_kernels")
    with np.errstate(invalid="ignore"):   # (the infinite dual's products)
        in_numpy = prob.certificate(u[grasps], grasps, every_com=every_com)
    for x, y in zip(compiled, in_numpy, strict=True):
        assert x.shape == y.shape
        np.testing.assert_array_equal(x, y)
    den = compiled[3]
    assert np.isinf(den[grasps == 3][0, 0]).all()
    assert np.isfinite(den).any()


def test_regularity_uses_lapack_only_near_the_threshold(monkeypatch):
    from grasp_service.hold_kernels import pivot_lps

    # the pivots' product is |det| of the final basis: LAPACK's, to rounding
    prob, rng = _problem(0.008)
    L = 300
    grasps = rng.integers(0, prob.b, size=L)
    mu = rng.uniform(0.0, 1.2, size=(L, 2))
    gw = prob.gravity_wrench(grasps, np.zeros(L, dtype=np.int64))
    *_, basic_t, _, finished, est = pivot_lps(prob._N, prob._U, grasps, mu, gw,
                                               prob.params.grip_force, prob._friction, 200,
                                               40, 1e-9)
    assert finished.all()
    np.testing.assert_allclose(est, np.abs(np.linalg.det(basic_t)), rtol=1e-9)
    # bases with |det| from 1e-16 to 1e-8 (one small column): the same duals and NaNs
    # with an estimate as with LAPACK's determinant everywhere, LAPACK asked only between
    # 1e-14 and 1e-10
    scale = 10.0 ** np.linspace(-16, -8, 200)
    B = np.tile(np.eye(8), (200, 1, 1)) + 0.1 * rng.normal(size=(200, 8, 8))
    B[:, :, 5] *= scale[:, None] / np.abs(np.linalg.det(B))[:, None]
    c = rng.normal(size=(200, 8))
    est = np.abs(np.linalg.det(B)) * (1.0 + 1e-9 * rng.normal(size=200))
    asked = []
    real_det = np.linalg.det
    monkeypatch.setattr(np.linalg, "det", lambda a: (asked.append(len(a)), real_det(a))[1])
    with_estimate = hold_simplex._duals(B, c, est)
    assert sum(asked) == int(((est >= 1e-14) & (est <= 1e-10)).sum()) > 0
    np.testing.assert_array_equal(with_estimate, hold_simplex._duals(B, c))
    assert np.isnan(with_estimate[scale < 1e-13]).all()
    assert np.isfinite(with_estimate[scale > 1e-11]).all()


def test_draw_test_skipping_known_draws_merges_to_the_same_evidence():
    import grasp_service.hold_kernels  # noqa: F401

    prob, rng = _problem(mass=1.5)
    params = prob.params
    mean = rng.uniform(0.2, 0.8, size=(prob.b, 2))
    var = rng.uniform(0.0, 0.01, size=(prob.b, 2))
    draws = friction_draws(mean, var, params.n_draws, params.seed, params.mu_model_sd)
    H = len(prob.com_offsets)
    com = draw_com(params.n_draws, H)
    every = np.arange(prob.b)
    merged = []
    for skip in (False, True):
        ev = _Evidence(draws, com)
        for pts, pcom in ((mean[:, None], np.full((prob.b, 1), -1)),
                          (draws[:, :H], com[None, :H].repeat(prob.b, 0)),
                          (draws[:, 40:40 + H], com[None, 40:40 + H].repeat(prob.b, 0))):
            K = pts.shape[1]
            gi = np.repeat(every, K)
            s, u = prob.solve(pts.reshape(-1, 2), gi, np.where(pcom < 0, 0, pcom).ravel())
            cert = prob.certificate(u, gi, every_com=True)
            n = cert[3].shape[1]
            cert = tuple(t.reshape((prob.b, K, n) + t.shape[2:]) for t in cert)
            margin = s.min(axis=1).reshape(prob.b, K) >= 1.0
            known = (ev.holds.copy(), ev.fails.copy()) if skip else None
            h, f = classify_draws(draws, cert, pts, margin, com=com, point_com=pcom,
                                  known=known)
            ev.holds |= h
            ev.fails = (ev.fails | f) & ~ev.holds
        merged.append((ev.holds, ev.fails))
    np.testing.assert_array_equal(merged[0][0], merged[1][0])
    np.testing.assert_array_equal(merged[0][1], merged[1][1])
    holds, fails = merged[0]
    assert holds.any()
    assert fails.any()
    assert (~(holds | fails)).any()


def test_hold_probability_takes_the_callers_draws():
    prob, rng = _problem(mass=1.0, b=12)
    params = prob.params
    mean = rng.uniform(0.2, 0.8, size=(prob.b, 2))
    var = rng.uniform(0.0, 0.01, size=(prob.b, 2))
    draws = friction_draws(mean, var, params.n_draws, params.seed, params.mu_model_sd)
    np.testing.assert_array_equal(hold_probability(prob, mean, var, draws=draws),
                                  hold_probability(prob, mean, var))
    with pytest.raises(InputError, match="draws"):
        hold_probability(prob, mean, var, draws=draws[:, :10])


def _patch_scene():
    """Pads on a sphere, a thin cylinder and a box's edges: hits, misses, curved and flat
    supports, and supports too small to fit."""
    import trimesh

    parts = [trimesh.creation.icosphere(subdivisions=3, radius=0.03),
             trimesh.creation.cylinder(radius=0.008, height=0.12, sections=64),
             trimesh.creation.box((0.02, 0.05, 0.04))]
    parts[1].apply_translation((0.1, 0.0, 0.0))
    parts[2].apply_translation((-0.1, 0.0, 0.0))
    mesh = trimesh.util.concatenate(parts)
    rng = np.random.default_rng(9)
    centres = np.repeat([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]], 50, axis=0)
    centres += rng.normal(scale=0.01, size=centres.shape)
    b = len(centres)
    R = Rotation.from_rotvec(rng.normal(scale=0.6, size=(b, 3))).as_matrix()
    T = np.tile(np.eye(4), (b, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = centres
    half = rng.uniform(0.005, 0.03, size=(b, 1))
    points = centres[:, None, :] + np.stack([-half, half], axis=1) * R[:, None, :, 1]
    return mesh, points, T


def test_compiled_pad_rays_and_moments_are_the_numpy_ones_bit_for_bit(monkeypatch):
    import grasp_service.contact_patch as contact_patch
    import grasp_service.hold_kernels  # noqa: F401

    mesh, points, T = _patch_scene()
    params = contact_patch.PatchParams()
    compiled = contact_patch.pad_depths(mesh, points, T, params.grid)
    widths = contact_patch.patch_widths(*compiled, params.grid, params.gap)
    monkeypatch.setattr(contact_patch, "_COMPILED_FROM", 10 ** 9)
    monkeypatch.delitem(sys.modules, "grasp_service.hold_kernels")
    in_numpy = contact_patch.pad_depths(mesh, points, T, params.grid)
    for x, y in zip(compiled, in_numpy, strict=True):
        np.testing.assert_array_equal(x, y)
    depth = compiled[0]
    assert np.isnan(depth).any()
    assert np.isfinite(depth).mean() > 0.3
    np.testing.assert_array_equal(widths[0], contact_patch.patch_widths(
        *in_numpy, params.grid, params.gap)[0])
    assert (widths[0] == 0).any()
    assert (widths[0] > 0).mean() > 0.5


def test_probe_candidates_are_the_numpy_ones():
    from grasp_service.hold_kernels import minimal_draws

    rng = np.random.default_rng(5)
    t, D, H = 6, 64, 4
    draws = np.round(rng.uniform(0.0, 1.0, size=(t, D, 2)), 1)      # many ties
    open_ = rng.random((t, D)) < 0.6
    com = draw_com(D, H)
    below = ((draws[:, None, :, 0] <= draws[:, :, None, 0])
             & (draws[:, None, :, 1] <= draws[:, :, None, 1])
             & (com[:, None] == com[None, :])[None])
    below = below & open_[:, None, :]
    np.einsum("gii->gi", below)[...] = False
    expected = open_ & ~below.any(axis=2)
    got = minimal_draws(draws, open_, com)
    np.testing.assert_array_equal(got, expected)
    assert 0 < got.sum() < open_.sum()
