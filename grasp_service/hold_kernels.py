"""Compiled inner loops of the hold stage (numba): the simplex's pivots and p_hold's draw test.

- :func:`pivot_blocks`: :func:`grasp_service.hold_simplex.solve_hold_blocks` builds
  the tableaux and checks the answers; this runs the tableau simplex on each
  block. In numpy every pivot was some twenty array operations over all the
  blocks of a batch (~40 us a block); compiled, a block's tableau (9 x 24) stays
  in cache (~1 us a block, measured on bench_hold's LPs; the check of the
  answers in numpy adds ~5 us).
- :func:`pivot_lps`, :func:`check_lps`: the same tableau simplex for
  :func:`grasp_service.hold_simplex.solve_hold_lps`, one LP at a time, its tableau built
  from a grasp's columns and the LP's friction and its answer checked on the data (the
  duals between the two are LAPACK's, in numpy).
- :func:`hold_certificates`: the certificate terms of
  :meth:`grasp_service.hold.HoldProblem.certificate`.
- :func:`classify_points`: the certificate and dominance tests of
  :func:`grasp_service.hold_probability.classify_draws`, draw by draw, with no
  ``(grasps, draws, orientations)`` temporaries.
- :func:`minimal_draws`: p_hold's probe candidates.
- :func:`ray_hits`, :func:`pad_moments`: the patch model's ray hits and support moments
  (:mod:`grasp_service.contact_patch`).

Each does the arithmetic of the numpy code it replaced in the same order, element
by element (IEEE division, ``a + mu * b + c`` and ``w - f * p`` with no fused
multiply-add: numba's default, no ``fastmath``; sums in the order numpy's einsum and
reductions take, two 128-bit lanes for a contiguous axis of 3 or 6, in order along
another axis), and takes its decisions with the same comparisons and first-index ties,
so the pivots, the values and duals, the certificates, the levers and the draws proved
to hold or fail are bit for bit those of the numpy code
(``tests/grasp_service/test_hold_speed.py`` checks each against it).

Imported by their callers when first used: numba and the compilation (cached on
disk after the first run) load only then.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["pivot_blocks", "classify_points", "pivot_lps", "check_lps",
           "hold_certificates", "minimal_draws", "ray_hits", "pad_moments"]


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _pivot(W, Wb, n_enter, n_cols, max_pivots, bland_after, tol, ratio, prow, fac
           ):  # pragma: no cover
    """Run the simplex on one tableau ``W (m + 1, n_enter + 1)`` and its basis ``Wb (m,)``
    in place (``ratio (m,)``, ``prow (n_enter + 1,)``, ``fac (m + 1,)``: scratch); return
    whether it stopped (optimal, or unbounded) within ``max_pivots`` pivots, and the
    product of the pivots' magnitudes: ``|det|`` of the final basis matrix (the first
    basis, unit columns, has ``|det| = 1``; a pivot multiplies it by the pivot element),
    to rounding."""
    m = W.shape[0] - 1
    width = W.shape[1]
    det = 1.0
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
            return True, det
        piv = W[leave, e]
        det *= abs(piv)
        for j in range(width):
            prow[j] = W[leave, j] / piv
        for i in range(m + 1):
            fac[i] = W[i, e]
        for i in range(m + 1):
            if i == leave:                  # (overwritten below)
                continue
            f = fac[i]
            for j in range(width):
                W[i, j] = W[i, j] - f * prow[j]
        for j in range(width):
            W[leave, j] = prow[j]
        Wb[leave] = e
    return False, det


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
    finished = np.zeros(B, dtype=np.bool_)
    ratio = np.empty(m)
    prow = np.empty(T.shape[2])
    fac = np.empty(m + 1)
    for blk in range(B):
        finished[blk] = _pivot(T[blk], basis[blk], n_enter, n_cols, max_pivots, bland_after,
                               tol, ratio, prow, fac)[0]
    return finished


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _fill_data(A, N, U, g, mu, gw, force, k):  # pragma: no cover
    """Write LP ``g``'s contact columns ``N[g] + mu U[g]`` (a contact's ``k`` columns share
    its ``mu (2,)``) and gravity column ``gw / force`` into rows 0-5 of ``A``."""
    kk = 2 * k
    for c in range(kk):
        mc = mu[c // k]
        for r in range(6):
            A[r, c] = N[g, c, r] + mc * U[g, c, r]
    for r in range(6):
        A[r, kk] = gw[r] / force


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _constant_data(kk, nf):  # pragma: no cover
    """Return the LP data that do not depend on the grasp ``A (m, n_cols)`` and ``rhs (m,)``:
    finger rows, slacks, artificials (:func:`grasp_service.hold_simplex.solve_hold_blocks`'s
    layout)."""
    k = kk // 2
    pad = k > nf
    n_ub = 4 if pad else 2
    m = 6 + n_ub
    n_x = kk + 1
    n_enter = n_x + n_ub
    A = np.zeros((m, n_enter + 6))
    for c in range(kk):
        f = c // k
        fr = (c % k) < nf
        if fr:
            A[6 + f, c] = 1.0
        if pad:
            A[8 + f, c] = -1.0 if fr else 1.0
    for i in range(n_ub):
        A[6 + i, n_x + i] = 1.0
    for i in range(6):
        A[i, n_enter + i] = 1.0
    rhs = np.zeros(m)
    rhs[6] = 1.0
    rhs[7] = 1.0
    return A, rhs


@numba.njit(cache=True, error_model="numpy", nogil=True)
def pivot_lps(N, U, grasp, mu, gw, force, nf, max_pivots, bland_after, tol
              ):  # pragma: no cover
    """Build and pivot hold LPs one at a time (:func:`grasp_service.hold_simplex.
    solve_hold_blocks`'s tableau and pivots, with no ``(L, rows, columns)`` arrays).

    ``N, U (b, 2k, 6)``: contact columns at mu 0 and their growth with mu; LP ``l`` is
    grasp ``grasp[l]``'s at friction ``mu (L, 2)`` and gravity wrench ``gw (L, 6)``.
    Returns the final basis ``(L, m)``, the basic values ``max(0, rhs) (L, m)``, the
    transposed basis matrices ``B^T (L, m, m)`` (``[l, i, r] = A[r, basis[i]]``), the basic
    costs ``c_B (L, m)``, ``finished (L,)`` and an estimate of ``|det B| (L,)`` (the
    product of the pivots, not LAPACK's: :func:`grasp_service.hold_simplex.solve_hold_lps`
    asks LAPACK where it is near the threshold): the inputs of the dual solve and of
    :func:`check_lps`.
    """
    L = len(grasp)
    kk = N.shape[1]
    k = kk // 2
    A, rhs = _constant_data(kk, nf)
    m = A.shape[0]
    n_enter = A.shape[1] - 6
    n_cols = A.shape[1]
    n_x = kk + 1
    W = np.empty((m + 1, n_enter + 1))
    ratio = np.empty(m)
    prow = np.empty(n_enter + 1)
    fac = np.empty(m + 1)
    basis = np.empty((L, m), dtype=np.int64)
    value = np.empty((L, m))
    basic_t = np.empty((L, m, m))
    c_basic = np.empty((L, m))
    finished = np.zeros(L, dtype=np.bool_)
    det = np.empty(L)
    for lp in range(L):
        _fill_data(A, N, U, grasp[lp], mu[lp], gw[lp], force, k)
        for i in range(m):
            for j in range(n_enter):
                W[i, j] = A[i, j]
            W[i, n_enter] = rhs[i]
        for j in range(n_enter):
            W[m, j] = 0.0
        W[m, kk] = -1.0
        W[m, n_enter] = 0.0
        Wb = basis[lp]
        for i in range(6):
            Wb[i] = n_enter + i
        for i in range(m - 6):
            Wb[6 + i] = n_x + i
        finished[lp], det[lp] = _pivot(W, Wb, n_enter, n_cols, max_pivots, bland_after, tol,
                                       ratio, prow, fac)
        for i in range(m):
            v = W[i, n_enter]
            value[lp, i] = v if (v >= 0.0 or v != v) else 0.0   # np.maximum(v, 0.0)
            c_basic[lp, i] = -1.0 if Wb[i] == kk else 0.0
            for r in range(m):
                basic_t[lp, i, r] = A[r, Wb[i]]
    return basis, value, basic_t, c_basic, finished, det


@numba.njit(cache=True, error_model="numpy", nogil=True)
def check_lps(N, U, grasp, mu, gw, force, nf, basis, value, y_all, finished, tol
              ):  # pragma: no cover
    """Return ``s (L,)`` and ``ok (L,)`` of :func:`pivot_lps`'s LPs: the value, and whether
    the basic solution and the duals ``y_all (L, m)`` are feasible with a zero gap on the
    data, all to ``10 tol`` (:func:`grasp_service.hold_simplex.solve_hold_blocks`'s check)."""
    L = len(grasp)
    kk = N.shape[1]
    k = kk // 2
    A, rhs = _constant_data(kk, nf)
    m = A.shape[0]
    n_cols = A.shape[1]
    n_enter = n_cols - 6
    tol10 = tol * 10
    x = np.empty(n_cols)
    s = np.empty(L)
    ok = np.zeros(L, dtype=np.bool_)
    for lp in range(L):
        for j in range(n_cols):
            x[j] = 0.0
        for i in range(m):
            x[basis[lp, i]] = value[lp, i]
        s[lp] = x[kk]
        if not finished[lp]:
            continue
        _fill_data(A, N, U, grasp[lp], mu[lp], gw[lp], force, k)
        good = True
        for r in range(m):
            acc = 0.0
            for j in range(n_enter):
                acc += A[r, j] * x[j]
            if not abs(acc - rhs[r]) <= tol10:
                good = False
        for j in range(n_enter):
            acc = 0.0
            for r in range(m):
                acc += A[r, j] * y_all[lp, r]
            if not (-1.0 if j == kk else 0.0) - acc >= -tol10:
                good = False
        for j in range(n_enter, n_cols):
            if not x[j] <= tol10:
                good = False
        gap = 0.0
        for r in range(m):
            gap += y_all[lp, r] * rhs[r]
        if not abs(-x[kk] - gap) <= tol10:
            good = False
        ok[lp] = good
    return s, ok


@numba.njit(cache=True, error_model="numpy", nogil=True)
def classify_points(draws, a, bb, c, thr, points, outcome, com, point_com, use_com, skip
                    ):  # pragma: no cover
    """Return ``holds, fails (g, D)`` bool of :func:`classify_draws` (``fails`` already
    ``& ~holds``).

    ``draws (g, D, 2)``; ``a, bb, c (g, K, n, 2)``; ``thr (g, K, n, H)``: ``(1 - tol) den``,
    ``-inf`` where ``den`` is not finite; ``points (g, K, 2)``; ``outcome (g, K)`` bool;
    ``com (D,)`` int (the column of ``thr`` of each draw); ``point_com (g, K)`` int;
    ``use_com``: a point proves by dominance only the draws of its own hypothesis;
    ``skip (g, D)`` int8: 2, a draw already known to hold (not tested), 1, one known to fail
    (tested only for holding).
    """
    g_n, D = draws.shape[0], draws.shape[1]
    K, n = a.shape[1], a.shape[2]
    holds = np.zeros((g_n, D), dtype=np.bool_)
    fails = np.zeros((g_n, D), dtype=np.bool_)
    for g in range(g_n):
        for d in range(D):
            known = skip[g, d]
            if known == 2:
                continue
            m0 = draws[g, d, 0]
            m1 = draws[g, d, 1]
            h = com[d]
            # dominance first: a draw proved to hold is not failed whatever the certificates
            # say (the caller keeps fails & ~holds), so their loop is skipped
            hold = False
            fail = False
            for k in range(K):
                if use_com and point_com[g, k] != h:
                    continue
                p0 = points[g, k, 0]
                p1 = points[g, k, 1]
                if outcome[g, k]:
                    if m0 >= p0 and m1 >= p1:
                        hold = True
                        break
                elif m0 <= p0 and m1 <= p1:
                    fail = True
            if hold:
                holds[g, d] = True
                continue
            if known == 1:
                continue
            for k in range(K):
                if fail:
                    break
                for o in range(n):
                    th = thr[g, k, o, h]
                    if th == -np.inf:       # no certificate (t0 + t1 < -inf never holds)
                        continue
                    t0 = a[g, k, o, 0] + m0 * bb[g, k, o, 0] + c[g, k, o, 0]
                    t1 = a[g, k, o, 1] + m1 * bb[g, k, o, 1] + c[g, k, o, 1]
                    # np.maximum(0.0, t): NaN passes through
                    if not (t0 >= 0.0 or t0 != t0):
                        t0 = 0.0
                    if not (t1 >= 0.0 or t1 != t1):
                        t1 = 0.0
                    if t0 + t1 < th:
                        fail = True
                        break
            fails[g, d] = fail
    return holds, fails


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _to_num(v):  # pragma: no cover
    """np.nan_to_num of a scalar: NaN to 0, +/-inf to the largest finite float."""
    if v != v:
        return 0.0
    if v == np.inf:
        return 1.7976931348623157e308
    if v == -np.inf:
        return -1.7976931348623157e308
    return v


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _dot6(v, w):  # pragma: no cover
    """``v . w`` of two 6-vectors in the order of numpy's ``einsum`` (two 128-bit lanes:
    ``((v0 w0 + v2 w2) + v4 w4) + ((v1 w1 + v3 w3) + v5 w5)``; the certificate's terms are
    those of :meth:`grasp_service.hold.HoldProblem.certificate` bit for bit, which
    ``tests/grasp_service/test_hold_kernels.py`` checks)."""
    return ((v[0] * w[0] + v[2] * w[2]) + v[4] * w[4]) \
        + ((v[1] * w[1] + v[3] * w[3]) + v[5] * w[5])


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _max_dot(v, cols, start, stop):  # pragma: no cover
    """``nan_to_num(max(0, max_m v . cols[m]))`` over ``m`` in ``[start, stop)`` (NaN: 0)."""
    best = 0.0
    for mm in range(start, stop):
        acc = _dot6(v, cols[mm])
        if acc != acc:
            return 0.0
        if acc > best:
            best = acc
    return _to_num(best)


@numba.njit(cache=True, error_model="numpy", nogil=True)
def hold_certificates(u, N, U, grasps, gw, nf, force, offsets, com_scale, scale, floor,
                      every_com):  # pragma: no cover
    """Return the certificate terms ``a, bb, c (g, n, 2)`` and ``den (g, n, K)`` of
    :meth:`grasp_service.hold.HoldProblem.certificate` (``K = 1`` without ``every_com``),
    its arithmetic element by element.

    ``u (g, n, 6)``; ``N, U (b, 2k, 6)``; ``grasps (g,)``; ``gw (b, n, 6)``;
    ``offsets (K, 3)``, ``com_scale (K,)``; ``scale``: the torque rows' length (m);
    ``floor``: denominators at or below it (and non-finite ones, and those of a dual with
    a non-finite ``a``) are ``+inf``.
    """
    g_n, n = u.shape[0], u.shape[1]
    k = N.shape[1] // 2
    K = offsets.shape[0] if every_com else 1
    a = np.empty((g_n, n, 2))
    bb = np.empty((g_n, n, 2))
    c = np.empty((g_n, n, 2))
    den = np.empty((g_n, n, K))
    sc = scale * force
    for q in range(g_n):
        g = grasps[q]
        for o in range(n):
            v = u[q, o]
            finite = True
            for i in range(2):
                base = i * k
                acc = _dot6(v, N[g, base])
                if not np.isfinite(acc):
                    finite = False
                a[q, o, i] = _to_num(acc)
                bb[q, o, i] = _max_dot(v, U[g], base, base + nf)
                c[q, o, i] = _max_dot(v, N[g], base + nf, base + k) if k > nf else 0.0
            w = gw[g, o]
            d0 = -_dot6(v, w) / force
            if every_com:
                # np.cross(W_f, u_t) / (scale F), then its einsum with the offsets
                l0 = (w[1] * v[5] - w[2] * v[4]) / sc
                l1 = (w[2] * v[3] - w[0] * v[5]) / sc
                l2 = (w[0] * v[4] - w[1] * v[3]) / sc
                for h in range(K):
                    d = (d0 - ((l0 * offsets[h, 0] + l2 * offsets[h, 2])
                               + l1 * offsets[h, 1])) * com_scale[h]
                    bad = (not np.isfinite(d)) or d <= floor or not finite
                    den[q, o, h] = np.inf if bad else d
            else:
                bad = (not np.isfinite(d0)) or d0 <= floor or not finite
                den[q, o, 0] = np.inf if bad else d0
    return a, bb, c, den


@numba.njit(cache=True, error_model="numpy", nogil=True)
def pad_moments(wt, u, v, tilt):  # pragma: no cover
    """Return the support moments of :func:`grasp_service.contact_patch.patch_widths`.

    ``wt (N, m)``: 1 on a contact's support samples, else 0; ``u, v (m,)``: the samples'
    pad coordinates; ``tilt (N, m, 2)``: the hit normals' components (finite). Returns
    the support's size ``n (N,)``, centroid ``mean (N, 2)``, and the sums over samples
    ``cov (N, 2, 2)`` of ``w dx_i dx_j``, ``M (N, 3, 3)`` of ``w A_i A_j`` and ``rhs (N, 3, 2)``
    of ``w A_i tilt_k`` (``dx`` about the centroid, ``A = (1, dx)``), each summed over the
    samples in order as numpy's reductions and einsums over that axis do (the same bits).
    """
    N, m = wt.shape
    n = np.empty(N)
    mean = np.empty((N, 2))
    cov = np.zeros((N, 2, 2))
    M = np.zeros((N, 3, 3))
    rhs = np.zeros((N, 3, 2))
    A = np.empty(3)
    for q in range(N):
        cnt = 0.0
        for k in range(m):
            cnt += wt[q, k]
        n[q] = cnt
        s0 = wt[q, 0] * u[0]
        s1 = wt[q, 0] * v[0]
        for k in range(1, m):
            s0 = s0 + wt[q, k] * u[k]
            s1 = s1 + wt[q, k] * v[k]
        m0 = s0 / cnt
        m1 = s1 / cnt
        mean[q, 0] = m0
        mean[q, 1] = m1
        for k in range(m):
            w = wt[q, k]
            A[0] = 1.0
            A[1] = u[k] - m0
            A[2] = v[k] - m1
            for i in range(2):
                wd = w * A[1 + i]
                for j in range(2):
                    cov[q, i, j] += wd * A[1 + j]
            for i in range(3):
                aw = A[i] * w
                for j in range(3):
                    M[q, i, j] += aw * A[j]
                for c in range(2):
                    rhs[q, i, c] += aw * tilt[q, k, c]
    return n, mean, cov, M, rhs


@numba.njit(cache=True, error_model="numpy", nogil=True)
def ray_hits(tri, origins, dirs, face_normals, vertices, faces, R, rays_per_grasp, backoff
             ):  # pragma: no cover
    """Return each pad ray's depth ``(L,)`` and hit-normal components ``(L, 2)`` of
    :func:`grasp_service.contact_patch.pad_depths` from the first faces ``tri (L,)`` the
    rays ``origins, dirs (L, 3)`` hit (-1: none): NaN where a ray misses or its hit is
    more than ``backoff`` beyond. ``R (b, 3, 3)``: grasp rotations, ``rays_per_grasp``
    consecutive rays each. The three-term dot products are summed as numpy's einsum
    sums them (``(x0 + x2) + x1``: the same bits)."""
    L = len(tri)
    depth = np.full(L, np.nan)
    tilt = np.full((L, 2), np.nan)
    for r in range(L):
        f = tri[r]
        if f < 0:
            continue
        n0 = face_normals[f, 0]
        n1 = face_normals[f, 1]
        n2 = face_normals[f, 2]
        v = faces[f, 0]
        den = (dirs[r, 0] * n0 + dirs[r, 2] * n2) + dirs[r, 1] * n1
        num = ((vertices[v, 0] - origins[r, 0]) * n0 + (vertices[v, 2] - origins[r, 2]) * n2) \
            + (vertices[v, 1] - origins[r, 1]) * n1
        t = num / den - backoff
        if not (np.isfinite(t) and t <= backoff):
            continue
        depth[r] = t
        g = r // rays_per_grasp
        for i in range(2):
            col = 2 * i                     # the pad's u (gripper x) and v (gripper z) axes
            tilt[r, i] = (R[g, 0, col] * n0 + R[g, 2, col] * n2) + R[g, 1, col] * n1
    return depth, tilt


@numba.njit(cache=True, error_model="numpy", nogil=True)
def minimal_draws(draws, open_, com):  # pragma: no cover
    """Return ``(t, D)`` bool: the undecided draws (``open_ (t, D)``) with no other undecided
    draw of their hypothesis (``com (D,)``) below them in both contacts (``draws (t, D,
    2)``), :func:`grasp_service.hold_probability._probe_points`'s candidates."""
    t, D = open_.shape
    out = np.zeros((t, D), dtype=np.bool_)
    for g in range(t):
        for i in range(D):
            if not open_[g, i]:
                continue
            x0 = draws[g, i, 0]
            x1 = draws[g, i, 1]
            h = com[i]
            low = True
            for j in range(D):
                if j != i and open_[g, j] and com[j] == h and draws[g, j, 0] <= x0 \
                        and draws[g, j, 1] <= x1:
                    low = False
                    break
            out[g, i] = low
    return out
