"""Compiled inner loops of the hold stage (numba): the simplex's pivots and p_hold's draw test.

- :func:`pivot_blocks`: :func:`grasp_service.hold_simplex.solve_hold_blocks` builds
  the tableaux and checks the answers; this runs the tableau simplex on each
  block. In numpy every pivot was some twenty array operations over all the
  blocks of a batch (~40 us a block); compiled, a block's tableau (9 x 24) stays
  in cache (~1 us a block, measured on bench_hold's LPs; the check of the
  answers in numpy adds ~5 us).
- :func:`classify_points`: the certificate and dominance tests of
  :func:`grasp_service.hold_probability.classify_draws`, draw by draw, with no
  ``(grasps, draws, orientations)`` temporaries.

Each does the arithmetic of the numpy code it replaced in the same order, element
by element (IEEE division, ``a + mu * b + c`` and ``w - f * p`` with no fused
multiply-add: numba's default, no ``fastmath``), and takes its decisions with
the same comparisons and first-index ties, so the pivots, the values and duals,
and the draws proved to hold or fail are bit for bit those of the numpy code.

Imported by their callers when first used: numba and the compilation (cached on
disk after the first run) load only then.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["pivot_blocks", "classify_points"]


@numba.njit(cache=True, error_model="numpy", nogil=True)
def pivot_blocks(T, basis, n_enter, n_cols, max_pivots, bland_after, tol):  # pragma: no cover
    """Run the simplex on every block of ``T (B, m + 1, n_enter + 1)`` in place.

    Row ``m`` is the reduced cost, column ``n_enter`` the right-hand side;
    ``basis (B, m)`` int64 is updated with it. Dantzig's entering rule for the
    first ``bland_after`` pivots, then Bland's (first improving column; ties of
    the ratio test to the smallest basic index); an artificial still in the
    basis (index ``>= n_enter``) leaves first. Returns ``finished (B,)`` bool:
    the block stopped (optimal, or unbounded) within ``max_pivots`` pivots.
    """
    B = T.shape[0]
    m = T.shape[1] - 1
    width = T.shape[2]
    finished = np.zeros(B, dtype=np.bool_)
    ratio = np.empty(m)
    prow = np.empty(width)
    fac = np.empty(m + 1)
    for blk in range(B):
        W = T[blk]
        Wb = basis[blk]
        for it in range(max_pivots):
            # entering column
            e = 0
            if it < bland_after:
                best = W[m, 0]
                for j in range(1, n_enter):
                    if W[m, j] < best:
                        best = W[m, j]
                        e = j
            else:
                for j in range(n_enter):
                    if W[m, j] < -tol:
                        e = j
                        break
            improving = W[m, e] < -tol
            # ratio test on max(0, rhs) (np.maximum: -0.0 and NaN pass through)
            for i in range(m):
                c = W[i, e]
                v = W[i, n_enter]
                if not (v >= 0.0 or v != v):
                    v = 0.0
                if Wb[i] >= n_enter and abs(c) > tol:
                    ratio[i] = -1.0
                elif c > tol:
                    ratio[i] = v / c
                else:
                    ratio[i] = np.inf
            leave = 0
            if it >= bland_after:
                best = ratio[0]
                for i in range(1, m):
                    if ratio[i] < best:
                        best = ratio[i]
                limit = best + tol * max(1.0, abs(best))
                low = n_cols
                for i in range(m):
                    key = Wb[i] if ratio[i] <= limit else n_cols
                    if key < low:
                        low = key
                        leave = i
            else:
                best = ratio[0]
                for i in range(1, m):
                    if ratio[i] < best:
                        best = ratio[i]
                        leave = i
            if not (improving and np.isfinite(ratio[leave])):
                finished[blk] = True
                break
            piv = W[leave, e]
            for j in range(width):
                prow[j] = W[leave, j] / piv
            for i in range(m + 1):
                fac[i] = W[i, e]
            for i in range(m + 1):
                f = fac[i]
                for j in range(width):
                    W[i, j] = W[i, j] - f * prow[j]
            for j in range(width):
                W[leave, j] = prow[j]
            Wb[leave] = e
    return finished


@numba.njit(cache=True, error_model="numpy", nogil=True)
def classify_points(draws, a, bb, c, thr, points, outcome, com, point_com, use_com
                    ):  # pragma: no cover
    """Return ``holds, fails (g, D)`` bool of :func:`classify_draws` (before ``fails & ~holds``).

    ``draws (g, D, 2)``; ``a, bb, c (g, K, n, 2)``; ``thr (g, K, n, H)``: ``(1 - tol) den``,
    ``-inf`` where ``den`` is not finite; ``points (g, K, 2)``; ``outcome (g, K)`` bool;
    ``com (D,)`` int (the column of ``thr`` of each draw); ``point_com (g, K)`` int;
    ``use_com``: a point proves by dominance only the draws of its own hypothesis.
    """
    g_n, D = draws.shape[0], draws.shape[1]
    K, n = a.shape[1], a.shape[2]
    holds = np.zeros((g_n, D), dtype=np.bool_)
    fails = np.zeros((g_n, D), dtype=np.bool_)
    for g in range(g_n):
        for d in range(D):
            m0 = draws[g, d, 0]
            m1 = draws[g, d, 1]
            h = com[d]
            fail = False
            hold = False
            for k in range(K):
                if not fail:
                    for o in range(n):
                        t0 = a[g, k, o, 0] + m0 * bb[g, k, o, 0] + c[g, k, o, 0]
                        t1 = a[g, k, o, 1] + m1 * bb[g, k, o, 1] + c[g, k, o, 1]
                        # np.maximum(0.0, t): NaN passes through
                        if not (t0 >= 0.0 or t0 != t0):
                            t0 = 0.0
                        if not (t1 >= 0.0 or t1 != t1):
                            t1 = 0.0
                        if t0 + t1 < thr[g, k, o, h]:
                            fail = True
                            break
                if use_com and point_com[g, k] != h:
                    continue
                p0 = points[g, k, 0]
                p1 = points[g, k, 1]
                if outcome[g, k]:
                    if m0 >= p0 and m1 >= p1:
                        hold = True
                elif m0 <= p0 and m1 <= p1:
                    fail = True
            holds[g, d] = hold
            fails[g, d] = fail
    return holds, fails
