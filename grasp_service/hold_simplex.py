"""A batched dense simplex for the hold LPs: thousands of tiny LPs, pivoted in a compiled loop.

Each hold LP (:mod:`grasp_service.hold`) has 6 equality rows (the wrench
balance), one row per finger bounding its normal force by ``F`` (and, with a
flat pad, one more bounding its pad moments by its normal force), and about 20
columns. HiGHS through ``scipy.optimize.linprog`` spends ~0.15 ms on each (60 %
of it input checks and set-up, measured); here every LP of a batch is one slice
of a ``(B, rows, columns)`` tableau built and checked in numpy, and the pivots
run block by block in the compiled loop of :mod:`grasp_service.hold_kernels`
(~7 pivots on bench_hold's LPs; ~1 us a block, ~6 us with the set-up and the check,
CPU). :func:`solve_hold_lps`, the hold problems' entry, builds, pivots and checks each
LP in compiled loops instead, from the grasps' columns and each LP's friction (~2 us an
LP with the duals, which LAPACK still solves, in numpy, as here). Calls
of fewer than :data:`COMPILED_FROM` blocks, until that loop is loaded, pivot
in numpy (all blocks in lockstep, a few array operations a pivot, ~40 us a
block): the same arithmetic and choices, so the same answers bit for bit
(``tests/grasp_service/test_hold_simplex.py``), without numba's ~0.4 s load for
a plan that only scores its ten returned grasps.

The method is the textbook tableau simplex (Dantzig's rule, then Bland's rule
against cycling): the origin is feasible (``x = 0, s = 0``), so there is no
phase one; artificial variables on the equality rows start in the basis at zero
and leave it by degenerate pivots, never to re-enter (their columns are not
carried: the duals are solved from the final basis, ``B^T y = c_B``). Nothing is taken on
trust: every block's answer is checked against the original data (primal
feasibility, dual feasibility and a zero duality gap, all to :data:`_TOL`);
a block that fails the check, or is not finished after :data:`_MAX_PIVOTS`
pivots, is reported as not solved and the caller solves it with HiGHS. So
the value and the dual are those of an optimal basis, as HiGHS's are (the
value is unique; the dual may be another optimal one where the LP is
degenerate, and any optimal dual is a valid certificate).
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["solve_hold_blocks", "solve_hold_lps", "COMPILED_FROM"]

# Pivot, optimality and verification tolerance (the data are O(1): unit normal force
# columns, torque rows scaled by a length of the object's size, gravity wrenches
# divided by the grip force).
_TOL = 1e-9
# Pivots after which the entering rule turns from Dantzig's to Bland's (no cycling).
_BLAND_AFTER = 40
_MAX_PIVOTS = 200
# A determinant estimate above (below) this is surely above (below) the 1e-12 of the
# regularity test (see _duals).
_SURELY_REGULAR = 1e-10
_SURELY_SINGULAR = 1e-14
#: Blocks from which a call pivots in the compiled loop (:mod:`grasp_service.hold_kernels`);
#: smaller calls use the same loop in numpy until that is loaded, so scoring a plan's ten
#: returned grasps does not pay numba's import and the compiled code's load (~0.4 s once a
#: process, ~4 s the first time on a machine, when it is compiled and cached).
COMPILED_FROM = 512


def solve_hold_blocks(cols: np.ndarray, gw: np.ndarray, force: float, nf: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve ``B`` hold LPs ``max s : sum x_j w_j + s gw = 0, finger limits, x >= 0``.

    Parameters
    ----------
    cols : (B, 2k, 6) float
        Each contact's ``k`` columns (contact 1's, then contact 2's); the first
        ``nf`` of a contact carry unit normal force, the rest are pad moments.
    gw : (B, 6) float
        The gravity wrench of each LP.
    force : float
        Grip force ``F`` (N).
    nf : int

    Returns
    -------
    s : (B,) float
        LP value (where ``ok``).
    u : (B, 6) float
        The equality rows' duals, in ``scipy.optimize.linprog``'s sign (``eqlin.marginals``
        of the minimisation of ``-s``), where ``ok``.
    ok : (B,) bool
        Solved and verified optimal.
    """
    cols = np.asarray(cols, dtype=np.float64)
    B, kk, _ = cols.shape
    k = kk // 2
    pad = k > nf
    n_ub = 4 if pad else 2
    m = 6 + n_ub
    n_x = kk + 1                        # contact columns, then s
    n_cols = n_x + n_ub + 6             # then slacks, then artificials
    # the LP in the unit of the grip force: x' = x / F, s' = s (gw / F)
    A = np.zeros((B, m, n_cols))
    A[:, :6, :kk] = cols.transpose(0, 2, 1)
    A[:, :6, kk] = gw / force
    finger = np.repeat(np.arange(2), k)
    friction = np.tile(np.arange(k) < nf, 2)
    for f in range(2):
        A[:, 6 + f, :kk] = (finger == f) & friction
        if pad:
            A[:, 8 + f, :kk] = np.where(finger == f, np.where(friction, -1.0, 1.0), 0.0)
    A[:, 6:, n_x:n_x + n_ub] = np.eye(n_ub)
    A[:, :6, n_x + n_ub:] = np.eye(6)
    rhs = np.zeros(m)
    rhs[6:8] = 1.0
    cost = np.zeros(n_cols)
    cost[kk] = -1.0

    # the tableau carries the columns that may enter (not the artificials: the duals are
    # recovered from the final basis) and the right-hand side
    n_enter = n_x + n_ub                # artificials never enter
    T = np.empty((B, m + 1, n_enter + 1))
    T[:, :m, :n_enter] = A[:, :, :n_enter]
    T[:, :m, n_enter] = rhs
    T[:, m, :n_enter] = cost[:n_enter]
    T[:, m, n_enter] = 0.0
    basis = np.broadcast_to(np.r_[np.arange(n_x + n_ub, n_cols), np.arange(n_x, n_x + n_ub)],
                            (B, m)).copy()
    if B >= COMPILED_FROM or "grasp_service.hold_kernels" in sys.modules:
        from .hold_kernels import pivot_blocks

        finished = pivot_blocks(T, basis, n_enter, n_cols, _MAX_PIVOTS, _BLAND_AFTER, _TOL)
    else:
        finished = _pivot_in_numpy(T, basis, n_enter, n_cols)

    # read the basic solution, solve B^T y = c_B for the duals, check both on the data
    x = np.zeros((B, n_cols))
    np.put_along_axis(x, basis, np.maximum(T[:, :m, n_enter], 0.0), axis=1)
    basic = np.take_along_axis(A, basis[:, None, :], axis=2)             # (B, m, m)
    y_all = _duals(basic.transpose(0, 2, 1), cost[basis])
    y = y_all[:, :6]
    primal = np.abs(np.einsum("bmn,bn->bm", A[:, :, :n_x + n_ub], x[:, :n_x + n_ub])
                    - rhs).max(axis=1)
    reduced = cost[None, :n_enter] - np.einsum("bmn,bm->bn", A[:, :, :n_enter], y_all)
    obj = -x[:, kk]
    gap = np.abs(obj - y_all @ rhs)
    ok = (finished & (primal <= _TOL * 10) & (reduced.min(axis=1) >= -_TOL * 10)
          & (x[:, n_enter:].max(axis=1) <= _TOL * 10) & (gap <= _TOL * 10))
    # back to the caller's units: s is unchanged, and the equality rows were divided by F
    return x[:, kk], y / force, ok


def _pivot_in_numpy(T: np.ndarray, basis: np.ndarray, n_enter: int, n_cols: int) -> np.ndarray:
    """The pivots of :func:`grasp_service.hold_kernels.pivot_blocks` as array operations over
    all blocks at once (the same arithmetic and choices, bit for bit; ~40 us a block against
    ~1 us compiled, but no numba to load): ``T``, ``basis`` updated in place; returns
    ``finished (B,)``."""
    B = len(T)
    m = T.shape[1] - 1
    active = np.arange(B)               # blocks still pivoting; W, Wb: their tableaux, bases
    W, Wb = T.copy(), basis.copy()
    for it in range(_MAX_PIVOTS):
        if not len(active):
            break
        a = np.arange(len(active))
        red = W[:, m, :n_enter]
        e = np.argmin(red, axis=1) if it < _BLAND_AFTER else np.argmax(red < -_TOL, axis=1)
        improving = red[a, e] < -_TOL
        col = W[a, :m, e]                                              # (a, m)
        val = np.maximum(W[:, :m, n_enter], 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(col > _TOL, val / col, np.inf)
        # an artificial still in the basis (at zero) leaves first, whatever the sign
        ratio = np.where((Wb >= n_enter) & (np.abs(col) > _TOL), -1.0, ratio)
        if it >= _BLAND_AFTER:  # ties to the smallest basic index
            best = ratio.min(axis=1, keepdims=True)
            tie = ratio <= best + _TOL * np.maximum(1.0, np.abs(best))
            leave = np.argmin(np.where(tie, Wb, n_cols), axis=1)
        else:
            leave = np.argmin(ratio, axis=1)
        go = improving & np.isfinite(ratio[a, leave])   # improving and unbounded: not ours
        if not go.all():  # store the finished blocks, carry on with the rest
            stop = ~go
            T[active[stop]], basis[active[stop]] = W[stop], Wb[stop]
            W, Wb, active = W[go], Wb[go], active[go]
            e, leave = e[go], leave[go]
            a = np.arange(len(active))
        prow = W[a, leave] / W[a, leave, e][:, None]                  # (a, n + 1)
        W -= W[a, :, e][:, :, None] * prow[:, None, :]
        W[a, leave] = prow
        Wb[a, leave] = e
    finished = np.ones(B, dtype=bool)
    finished[active] = False
    if len(active):
        T[active], basis[active] = W, Wb
    return finished


def solve_hold_lps(N: np.ndarray, U: np.ndarray, grasps: np.ndarray, mu: np.ndarray,
                   gw: np.ndarray, force: float, nf: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`solve_hold_blocks` of the LPs with columns ``N[grasps] + mu U[grasps]``.

    Parameters
    ----------
    N, U : (b, 2k, 6) float
        Each grasp's contact columns at zero friction and their growth with it.
    grasps : (L,) int
        The grasp of each LP.
    mu : (L, 2) float
        Each LP's contact friction (a contact's ``k`` columns share its ``mu``).
    gw : (L, 6) float
    force : float
    nf : int

    Returns
    -------
    s, u, ok
        As :func:`solve_hold_blocks` on ``cols = N[grasps] + mu U[grasps]``, bit for bit.
        From :data:`COMPILED_FROM` LPs (or once :mod:`grasp_service.hold_kernels` is
        loaded) each LP's tableau is built, pivoted and checked in the compiled loops
        (:func:`~grasp_service.hold_kernels.pivot_lps`,
        :func:`~grasp_service.hold_kernels.check_lps`), with no ``(L, 2k, 6)`` columns or
        ``(L, rows, columns)`` tableaux in memory; the duals are solved from the final
        bases in numpy as :func:`solve_hold_blocks` solves them (LAPACK, the same bits).
    """
    grasps = np.asarray(grasps, dtype=np.int64)
    mu = np.ascontiguousarray(mu, dtype=np.float64).reshape(len(grasps), 2)
    if len(grasps) < COMPILED_FROM and "grasp_service.hold_kernels" not in sys.modules:
        k = N.shape[1] // 2
        cols = N[grasps] + np.repeat(mu, k, axis=1)[..., None] * U[grasps]
        return solve_hold_blocks(cols, gw, force, nf)
    from .hold_kernels import check_lps, pivot_lps

    N = np.ascontiguousarray(N, dtype=np.float64)
    U = np.ascontiguousarray(U, dtype=np.float64)
    gw = np.ascontiguousarray(gw, dtype=np.float64)
    basis, value, basic_t, c_basic, finished, det = pivot_lps(
        N, U, grasps, mu, gw, float(force), int(nf), _MAX_PIVOTS, _BLAND_AFTER, _TOL)
    y_all = _duals(basic_t, c_basic, det)
    s, ok = check_lps(N, U, grasps, mu, gw, float(force), int(nf), basis, value, y_all,
                      finished, _TOL)
    return s, y_all[:, :6] / force, ok


def _duals(basic_t: np.ndarray, c_basic: np.ndarray, det_estimate=None) -> np.ndarray:
    """Return ``y (B, m)`` solving ``B^T y = c_B`` from the transposed basis matrices
    ``basic_t (B, m, m)``; NaN where ``|det B| <= 1e-12`` (LAPACK's determinant).

    ``det_estimate (B,)``: ``|det B|`` computed otherwise (the product of the simplex's
    pivots, :func:`grasp_service.hold_kernels.pivot_lps`). Where it is above ``1e-10`` or
    below ``1e-14`` LAPACK's is on the same side of ``1e-12`` (the two differ by
    rounding, ``~1e-16`` relative to the data a pivot; a factor 100 needs a basis that
    loses all precision), so LAPACK factorises only the blocks in between twice."""
    B, m = c_basic.shape
    y_all = np.full((B, m), np.nan)
    if det_estimate is None:
        regular = np.abs(np.linalg.det(basic_t.transpose(0, 2, 1))) > 1e-12
    else:
        regular = det_estimate > _SURELY_REGULAR
        near = ~(regular | (det_estimate < _SURELY_SINGULAR))
        if near.any():
            regular[near] = np.abs(np.linalg.det(basic_t[near].transpose(0, 2, 1))) > 1e-12
    if regular.all():   # (each block is solved on its own: the same bits as a subset's)
        return np.linalg.solve(basic_t, c_basic[:, :, None])[:, :, 0]
    if regular.any():
        y_all[regular] = np.linalg.solve(basic_t[regular], c_basic[regular][:, :, None])[:, :, 0]
    return y_all
