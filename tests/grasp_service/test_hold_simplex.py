"""The batched simplex against HiGHS on random hold LPs, and its fallback."""

import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import grasp_service.hold_simplex as hold_simplex
from grasp_service.hold import HoldParams, HoldProblem, _solve, _solve_chunk
from grasp_service.hold_simplex import solve_hold_blocks


def _random_blocks(patch: float, b: int = 120, seed: int = 3):
    """Hold LP blocks of random two-finger grasps (roughly antipodal, random mu, COM, pose)."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(b, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = rng.uniform(0.01, 0.04, size=(b, 1))
    p = np.stack([-half * axis, half * axis], axis=1) + rng.normal(scale=0.005, size=(b, 2, 3))
    n = np.stack([axis, -axis], axis=1) + rng.normal(scale=0.2, size=(b, 2, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    T = np.tile(np.eye(4), (b, 1, 1))
    T[:, :3, :3] = Rotation.random(b, random_state=seed).as_matrix()
    prob = HoldProblem(p, n, T, rng.normal(scale=0.01, size=3), float(rng.uniform(0.1, 2.0)),
                       HoldParams(patch_radius=patch))
    mu = rng.uniform(0.05, 1.2, size=(b, 2))
    gi, oi = np.nonzero(prob.distinct)
    return prob.columns(mu[gi], gi), prob._gw[gi, oi], prob.params.grip_force, prob._friction


@pytest.mark.parametrize("patch", [0.0, 0.008])
def test_batched_simplex_matches_highs_and_its_dual_is_a_tight_certificate(patch):
    cols, gw, force, nf = _random_blocks(patch)
    s, u, ok = solve_hold_blocks(cols, gw, force, nf)
    assert ok.mean() > 0.99
    ref = np.concatenate([_solve_chunk(cols[a:a + 50], gw[a:a + 50], force, False, nf)[0]
                          for a in range(0, len(cols), 50)])
    assert np.abs(s[ok] - ref[ok]).max() <= 1e-8 * max(1.0, ref.max())
    assert (ref > 0.05).mean() > 0.5
    assert (ref < 2.0).any()
    # weak duality: s <= F sum_i max(0, max_j u.w_ij [+ pad]) / (-u.gw), equal at the optimum
    k = cols.shape[1] // 2
    uw = np.einsum("bj,bcj->bc", u, cols).reshape(len(cols), 2, k)
    support = np.maximum(0.0, uw[:, :, :nf].max(axis=2)
                         + (np.maximum(0.0, uw[:, :, nf:].max(axis=2)) if k > nf else 0.0))
    bound = force * support.sum(axis=1) / -np.einsum("bj,bj->b", u, gw)
    assert np.allclose(bound[ok], s[ok], rtol=1e-7, atol=1e-9)


def test_blocks_the_simplex_does_not_finish_go_to_highs(monkeypatch):
    cols, gw, force, nf = _random_blocks(0.0, b=40)
    full_s, full_u = _solve(cols, gw, force, nf)
    monkeypatch.setattr(hold_simplex, "_MAX_PIVOTS", 4)
    _, _, ok = solve_hold_blocks(cols, gw, force, nf)
    assert (~ok).sum() > len(ok) // 2               # most are unfinished after 4 pivots
    s, u = _solve(cols, gw, force, nf)              # ... and HiGHS solves them
    assert np.allclose(s, full_s, rtol=1e-8, atol=1e-10)
    assert np.isfinite(u).all()


@pytest.mark.parametrize("patch", [0.0, 0.008])
def test_compiled_pivots_are_the_numpy_pivots_bit_for_bit(monkeypatch, patch):
    cols, gw, force, nf = _random_blocks(patch, b=200, seed=5)
    monkeypatch.setattr(hold_simplex, "COMPILED_FROM", 10 ** 9)
    monkeypatch.delitem(sys.modules, "grasp_service.hold_kernels", raising=False)
    in_numpy = solve_hold_blocks(cols, gw, force, nf)
    assert "grasp_service.hold_kernels" not in sys.modules
    monkeypatch.setattr(hold_simplex, "COMPILED_FROM", 1)
    compiled = solve_hold_blocks(cols, gw, force, nf)
    assert "grasp_service.hold_kernels" in sys.modules
    for x, y in zip(in_numpy, compiled, strict=True):
        np.testing.assert_array_equal(x, y)
    assert compiled[2].mean() > 0.99
