"""Hold margin: how many times its own weight a grasp can carry along the rotate-and-hold test.

For a grasp with contacts ``p_i``, inward normals ``n_i`` and friction ``mu_i``,
a grip force ``F`` (N, the largest normal force a finger gives), the object's
mass ``m`` and centre of mass ``c``, and a gravity direction ``g_o`` (unit,
object frame), the margin at that orientation is the linear programme

    maximise  s
    subject   sum_ij x_ij w_ij + s [m g g_o ; 0] = 0        (6 rows: force, torque about c)
              sum_j  x_ij <= F       for each finger i     (normal force <= F)
              x >= 0, s >= 0

over the linearised soft-finger contact of :mod:`grasp_service.quality`:
per unit normal force, ``w_ij = [n_i + mu_i u_j ; (p_i - c) x (n_i + mu_i u_j)]``
for ``m`` cone edges ``u_j`` (``num_edges``), and the two torsion columns
``[n_i ; (p_i - c) x n_i +/- gamma_i n_i]`` with ``gamma_i = (2/3) mu_i r_i``: ``r_i =
r_c`` (``contact_radius``) at every contact, or each contact's lever from the patch its
pad gets on the mesh (``torsion_model="patch"``, :mod:`grasp_service.contact_patch`). So
a contact's tangential force ``f_t`` and torsion ``tau`` satisfy
``|f_t| / mu + |tau| / gamma <= f_n <= F`` (edge polygon inscribed in the
cone): the torsion a finger resists grows with its friction and its normal
force, and torque about the grasp axis can only be resisted by it.
``s >= 1`` means the contacts can carry the weight.

The orientations are those the rotate-and-hold trial
(``robot_bridge/sim/execution.py``) puts the hand through; the object turns with
the hand, so gravity in the object frame is ``R_grasp R_t^T (0, 0, -1)`` for a
hand orientation ``R_t`` (``world_from_gripper``; the mesh frame is the world
frame at grasp time):

- ``lift``: the hand lifts the object straight up at the grasp's orientation:
  ``g_o = (0, 0, -1)``;
- ``return``: the arm moves back to its start pose, where the hand points
  straight down (``start_rotation``): gravity turns from ``(0, 0, -1)`` to
  ``R_grasp R_start^T (0, 0, -1)``, sampled along the great circle at most
  ``path_step`` (15 degrees) apart (the arm moves in joint space; its exact
  path in between is not modelled);
- ``rotate``: the last joint turns by ``rotate_angle``, sampled every
  ``path_step``. The Panda's last joint is vertical at the start pose, so these
  samples all see the start pose's gravity (they are computed, and merge).

``hold = min`` over those samples (identical directions are solved once). The
LP is quasi-static: the rotation's inertial loads (about 2 % of the weight at
the trial's 1.5 rad/s) are not modelled. ``hold`` is exactly inversely
proportional to the mass: a 10 % heavier object has a 10 % smaller margin, and
ranking by ``hold`` on one object does not depend on the mass at all.

LPs are solved by the tableau simplex of :mod:`grasp_service.hold_simplex`, one
LP at a time in compiled loops that build the tableau from the contact columns, pivot,
and verify the answer optimal on the original data (the duals solved from the final
basis by LAPACK: ~2 us an LP, CPU); the rare LP it does not verify goes to
scipy's HiGHS (dual simplex, presolve off: ~0.15 ms a block) in block-diagonal
programmes of :data:`_CHUNK` blocks.
"""

from __future__ import annotations

import copy
import math
import sys

import numpy as np

from fgrasp_core.checks import InputError, check_array
from fgrasp_core.tolerances import DIVISION_FLOOR, NO_DIRECTION

from .contact_patch import check_levers
from .hold_params import (
    DEFAULT_COM_SPREAD,
    DEFAULT_GRIP_FORCE,
    DEFAULT_MU_MODEL_SD,
    DEFAULT_N_COM,
    DEFAULT_TORSION_MODEL,
    GRAVITY,
    MAX_GRIP_FORCE,
    PANDA_START_ROTATION,
    TORSION_MODELS,
    HoldParams,
)
from .object_mass import check_mass_value
from .quality import contact_wrenches

__all__ = ["HoldParams", "HoldProblem", "path_gravity", "hold_margin", "DEFAULT_GRIP_FORCE",
           "MAX_GRIP_FORCE", "GRAVITY", "PANDA_START_ROTATION", "STAGES", "DEFAULT_COM_SPREAD",
           "DEFAULT_MU_MODEL_SD", "DEFAULT_N_COM", "TORSION_MODELS", "DEFAULT_TORSION_MODEL"]

#: Stage labels of the sampled orientations.
STAGES = ("lift", "return", "rotate")
# Blocks per linprog call: 25-200 cost about the same per block (50 the least, measured).
_CHUNK = 50
# Blocks per batched-simplex call: its tableau then stays in cache (512-1000 were
# 1.5x faster per block than 5000 in one call, measured).
_SIMPLEX_CHUNK = 512
# Two gravity directions closer than this (rad) are one orientation.
_SAME_DIRECTION = 1e-4


def _rot_z(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(theta.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def _great_circle(a: np.ndarray, b: np.ndarray, t: np.ndarray, helper: np.ndarray) -> np.ndarray:
    """Return unit vectors ``(B, T, 3)`` at fractions ``t`` of the arc from ``a`` to ``b``.

    ``helper`` (B, 3) gives the plane of the arc where ``a`` and ``b`` are opposite.
    """
    cos = np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)
    omega = np.arccos(cos)                                          # (B,)
    perp = b - cos[:, None] * a
    norm = np.linalg.norm(perp, axis=-1)
    flat = norm < NO_DIRECTION
    if flat.any():  # a, b (anti)parallel: turn through the helper's direction
        h = helper[flat] - np.sum(helper[flat] * a[flat], axis=-1, keepdims=True) * a[flat]
        perp[flat] = h
        norm[flat] = np.linalg.norm(h, axis=-1)
    perp = perp / np.maximum(norm, DIVISION_FLOOR)[:, None]
    ang = omega[:, None] * t[None, :]
    return np.cos(ang)[..., None] * a[:, None, :] + np.sin(ang)[..., None] * perp[:, None, :]


def path_gravity(world_from_gripper, params: HoldParams = HoldParams()
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Return the gravity directions of the rotate-and-hold test in the object frame.

    Parameters
    ----------
    world_from_gripper : (b, 4, 4) or (b, 3, 3) float
        Grasp poses (the mesh's frame is the world frame at grasp time).
    params : HoldParams

    Returns
    -------
    directions : (b, n, 3) float
        Unit gravity direction at each sampled orientation, object frame.
    stage : (n,) int
        Index into :data:`STAGES` of each sample.
    """
    R = np.asarray(world_from_gripper, dtype=np.float64)[..., :3, :3]
    b = len(R)
    down = np.array([0.0, 0.0, -1.0])
    step = float(params.path_step)
    g_lift = np.broadcast_to(down, (b, 3))
    # at the start pose, the object-frame gravity is R_grasp R_t^T (0, 0, -1)
    n_rot = max(1, math.ceil(abs(params.rotate_angle) / step))
    thetas = np.linspace(0.0, params.rotate_angle, n_rot + 1)
    R_t = params.start_rotation[None] @ _rot_z(thetas)             # (T, 3, 3)
    g_rot = np.einsum("bij,tkj,k->bti", R, R_t, down)              # (b, T, 3)
    g_home = g_rot[:, 0]
    if b:
        arc = np.arccos(np.clip(np.sum(g_lift * g_home, axis=-1), -1.0, 1.0))
        n_ret = max(0, math.ceil(float(arc.max()) / step) - 1)
    else:
        n_ret = 0
    t = np.arange(1, n_ret + 1) / (n_ret + 1)
    g_ret = _great_circle(np.ascontiguousarray(g_lift), g_home, t, R[:, :, 0]) if b else \
        np.zeros((0, n_ret, 3))
    dirs = np.concatenate([g_lift[:, None, :], g_ret, g_rot], axis=1)
    stage = np.concatenate([[0], np.full(n_ret, 1), np.full(len(thetas), 2)]).astype(np.int64)
    return dirs / np.linalg.norm(dirs, axis=-1, keepdims=True), stage


def _distinct(dirs: np.ndarray) -> np.ndarray:
    """Return a ``(b, n)`` mask keeping the first of each group of equal directions."""
    b, n, _ = dirs.shape
    keep = np.ones((b, n), dtype=bool)
    cos_tol = math.cos(_SAME_DIRECTION)
    for k in range(1, n):
        same = np.einsum("bi,bji->bj", dirs[:, k], dirs[:, :k]) > cos_tol
        keep[:, k] = ~np.any(same & keep[:, :k], axis=1)
    return keep


def _solve_chunk(cols: np.ndarray, gw: np.ndarray, force: float, presolve: bool,
                 nf: int):
    """Solve the block-diagonal LP of ``B`` blocks; ``cols (B, 2k, 6)`` holds each contact's
    ``k`` columns, the first ``nf`` carrying unit normal force, the rest pad moments."""
    import scipy.sparse as sp
    from scipy.optimize import linprog

    B, kk, _ = cols.shape
    k = kk // 2
    nv = kk + 1
    blocks = np.concatenate([cols.transpose(0, 2, 1), gw[:, :, None]], axis=2)   # (B, 6, nv)
    rows = np.broadcast_to((np.arange(B)[:, None] * 6 + np.arange(6))[:, :, None], blocks.shape)
    cidx = np.broadcast_to((np.arange(B)[:, None] * nv + np.arange(nv))[:, None, :],
                           blocks.shape)
    A_eq = sp.csr_matrix((blocks.ravel(), (rows.ravel(), cidx.ravel())), shape=(6 * B, nv * B))
    # per block and finger: sum of normal-force columns <= F (row 2i), and, with a pad,
    # sum of moment columns <= that normal force (row 2i + 1 of the second group)
    first = np.arange(B)[:, None, None] * nv + np.arange(2)[None, :, None] * k
    fcol = (first + np.arange(nf)[None, None, :]).ravel()
    frow = np.repeat(np.arange(2 * B), nf)
    urow, ucol, uval = [frow], [fcol], [np.ones(len(fcol))]
    n_ub = 2 * B
    if k > nf:
        mcol = (first + np.arange(nf, k)[None, None, :]).ravel()
        urow += [2 * B + frow, 2 * B + np.repeat(np.arange(2 * B), k - nf)]
        ucol += [fcol, mcol]
        uval += [-np.ones(len(fcol)), np.ones(len(mcol))]
        n_ub = 4 * B
    A_ub = sp.csr_matrix((np.concatenate(uval), (np.concatenate(urow), np.concatenate(ucol))),
                         shape=(n_ub, nv * B))
    b_ub = np.zeros(n_ub)
    b_ub[:2 * B] = force
    c = np.zeros(nv * B)
    c[nv - 1::nv] = -1.0
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=np.zeros(6 * B),
                  bounds=(0.0, None), method="highs-ds", options={"presolve": presolve})
    if res.status != 0:
        return None
    s = res.x[nv - 1::nv].copy()
    u = np.asarray(res.eqlin.marginals, dtype=np.float64).reshape(B, 6)
    return s, u


def _solve(cols: np.ndarray, gw: np.ndarray, force: float, nf: int
           ) -> tuple[np.ndarray, np.ndarray]:
    """Return the LP value ``s (B,)`` and its dual ``u (B, 6)`` of every block.

    All blocks go to the batched simplex of :mod:`grasp_service.hold_simplex`
    first; the few it does not verify optimal are solved with HiGHS
    (:func:`_solve_rest`).
    """
    from .hold_simplex import solve_hold_blocks

    B = len(cols)
    s = np.zeros(B)
    u = np.full((B, 6), np.nan)
    if not B:
        return s, u
    ok = np.zeros(B, dtype=bool)
    for a in range(0, B, _SIMPLEX_CHUNK):
        sl = slice(a, min(B, a + _SIMPLEX_CHUNK))
        s[sl], u[sl], ok[sl] = solve_hold_blocks(cols[sl], gw[sl], force, nf)
    return _solve_rest(s, u, ok, lambda sl: cols[sl], gw, force, nf)


def _solve_rest(s, u, ok, columns, gw, force: float, nf: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Solve with HiGHS the blocks the simplex did not verify (``~ok``), in chunks of
    :data:`_CHUNK` blocks (``columns(index)`` gives their columns ``(len, 2k, 6)``), and
    return ``max(s, 0)`` and ``u``. A chunk HiGHS cannot solve is retried with presolve,
    then block by block; a block that still fails gets ``s = 0`` (no claim that it holds)
    and no dual."""
    u[~ok] = np.nan
    rest = np.flatnonzero(~ok)
    # serially: scipy's HiGHS wrapper holds the GIL for much of a solve, and two threads
    # took 1.7x as long as one here (812 blocks: 0.205 s vs 0.118 s)
    for a in range(0, len(rest), _CHUNK):
        sl = rest[a:a + _CHUNK]
        cols = columns(sl)
        out = (_solve_chunk(cols, gw[sl], force, False, nf)
               or _solve_chunk(cols, gw[sl], force, True, nf))
        if out is None:
            for n, i in enumerate(sl):
                single = _solve_chunk(cols[n:n + 1], gw[i:i + 1], force, True, nf)
                if single is not None:
                    s[i], u[i] = single[0][0], single[1][0]
            continue
        s[sl], u[sl] = out
    return np.maximum(s, 0.0), u


class HoldProblem:
    """The hold LPs of a batch of grasps, ready to be solved at any contact friction.

    The contact columns are linear in each contact's friction,
    ``w_ij(mu) = N_i + mu_i U_ij``, so they are built once; :meth:`solve`
    evaluates them at a given ``mu``.

    Parameters
    ----------
    points : (b, 2, 3) float
        Contacts, metres, object (mesh) frame.
    normals : (b, 2, 3) float
        Inward unit normals.
    world_from_gripper : (b, 4, 4) float
        Grasp poses.
    com : (3,) float
        Centre of mass, metres.
    mass : float
        kg.
    params : HoldParams
    scale : float
        Torque rows are divided by this length (m) for conditioning only.
    com_offsets : (K, 3) float, optional
        Centre-of-mass hypotheses, metres from ``com`` (default: ``com`` alone).
        Contact columns take torques about ``com``; a hypothesis only moves the
        weight's torque, ``delta x W``, which is linear in ``delta`` (so one LP's
        dual bounds the margin at every hypothesis).
    com_scale : (K,) float, optional
        Weight of each hypothesis as a multiple of ``mass`` (mass hypotheses; default
        ones). The weight's wrench ``r_k [W ; delta_k x W]`` is still linear, so the
        certificate covers every hypothesis.
    torsion_radii : (b, 2) float, optional
        Each contact's soft-finger lever ``r_i`` (m, in [0, 0.05]): its torsion
        columns get ``gamma_i = (2/3) mu_i r_i`` (default: ``params.contact_radius``
        for every contact, bit for bit the uniform model).
    patch_radii : (b, 2) float, optional
        Each contact's pad half-size ``a_i`` (m, in [0, 0.05]) for its pad-moment
        columns, when ``params.patch_radius > 0`` (default ``params.patch_radius``
        for every contact).

    Attributes
    ----------
    directions : (b, n, 3) float
        Gravity directions of the test (:func:`path_gravity`).
    stage : (n,) int
    distinct : (b, n) bool
        The directions solved (the first of each group of equal ones).
    """

    def __init__(self, points, normals, world_from_gripper, com, mass: float,
                 params: HoldParams = HoldParams(), *, scale: float = 0.1, com_offsets=None,
                 com_scale=None, torsion_radii=None, patch_radii=None):
        p = check_array(points, "points", (None, 2, 3), allow_empty=True)
        b = len(p)
        n = check_array(normals, "normals", (b, 2, 3), allow_empty=True)
        T = check_array(world_from_gripper, "world_from_gripper", (b, 4, 4), allow_empty=True)
        c = check_array(com, "com", (3,))
        self.mass = check_mass_value(mass, "object_mass", "kg", 1e6)
        self.params = params
        self.b = b
        self.directions, self.stage = path_gravity(T, params)
        self.distinct = _distinct(self.directions)
        ne = params.num_edges
        zeros = np.zeros((b, 2))
        radius = params.contact_radius if torsion_radii is None else \
            check_levers(torsion_radii, b)
        kw = dict(num_edges=ne, contact_radius=radius)
        cols0 = contact_wrenches(p, n, zeros, c, scale, **kw).reshape(b, 2, ne + 2, 6)
        cols1 = contact_wrenches(p, n, zeros + 1.0, c, scale, **kw).reshape(b, 2, ne + 2, 6)
        self._friction = ne + 2               # columns per contact that grow with mu
        if params.patch_radius > 0:
            a = params.patch_radius if patch_radii is None else \
                check_levers(patch_radii, b, "patch_radii")[:, :, None, None]
            patch = _patch_columns(p, n, c, a, scale)                           # (b, 2, 4, 6)
            cols0 = np.concatenate([cols0, patch], axis=2)
            cols1 = np.concatenate([cols1, patch], axis=2)
        self._k = cols0.shape[2]
        self._N = cols0.reshape(b, 2 * self._k, 6)     # (b, 2k, 6) at mu = 0
        self._U = (cols1 - cols0).reshape(b, 2 * self._k, 6)
        weight = self.mass * params.gravity
        self._gw = np.concatenate([weight * self.directions,
                                   np.zeros(self.directions.shape)], axis=-1)   # (b, n, 6)
        self.com_offsets = np.zeros((1, 3)) if com_offsets is None else \
            check_array(com_offsets, "com_offsets", (None, 3))
        K = len(self.com_offsets)
        self.com_scale = np.ones(K) if com_scale is None else \
            check_array(com_scale, "com_scale", (K,))
        if self.com_scale.size and not np.all(self.com_scale > 0):
            raise InputError("com_scale: weight scales must be > 0", field="com_scale",
                             code="range")
        self._scale = float(scale)

    def subset(self, grasps) -> HoldProblem:
        """Return the problem of some of the grasps (``grasps (g,)`` int), sharing the maths."""
        sub = copy.copy(self)
        g = np.asarray(grasps, dtype=np.int64)
        sub.b = len(g)
        sub.directions, sub.distinct = self.directions[g], self.distinct[g]
        sub._N, sub._U, sub._gw = self._N[g], self._U[g], self._gw[g]
        return sub

    def columns(self, mu: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        """Return the contact columns ``(len(grasps), 2k, 6)`` at friction ``mu (len, 2)``."""
        per_col = np.repeat(mu, self._k, axis=1)                        # (g, 2k)
        return self._N[grasps] + per_col[..., None] * self._U[grasps]

    def gravity_wrench(self, grasps: np.ndarray, orientations: np.ndarray,
                       com=None) -> np.ndarray:
        """Return the weight's wrench ``(m, 6)`` of ``grasps``/``orientations`` ``(m,)`` int,
        at centre-of-mass hypotheses ``com (m,)`` int (None: ``com`` itself)."""
        gw = self._gw[grasps, orientations]
        if com is None:
            return gw
        torque = np.cross(self.com_offsets[com], gw[:, :3]) / self._scale
        return np.concatenate([gw[:, :3], torque], axis=1) * self.com_scale[com][:, None]

    def solve(self, mu, grasps=None, com=None) -> tuple[np.ndarray, np.ndarray]:
        """Return the margin at every sampled orientation and the LP duals.

        Parameters
        ----------
        mu : (g, 2) float
            Friction of each contact of the grasps solved.
        grasps : (g,) int, optional
            Which grasps of the batch (default: all, in order).
        com : (g,) int, optional
            Centre-of-mass hypothesis (row of ``com_offsets``) of each LP (default:
            ``com`` itself).

        Returns
        -------
        s : (g, n) float
            LP value per orientation; ``+inf`` where a direction repeats an earlier one.
        u : (g, n, 6) float
            The dual of the wrench rows (NaN where not solved).
        """
        grasps = np.arange(self.b) if grasps is None else np.asarray(grasps, dtype=np.int64)
        mu = np.asarray(mu, dtype=np.float64).reshape(len(grasps), 2)
        n = self.directions.shape[1]
        s = np.full((len(grasps), n), np.inf)
        u = np.full((len(grasps), n, 6), np.nan)
        if not len(grasps):
            return s, u
        from .hold_simplex import solve_hold_lps

        gi, oi = np.nonzero(self.distinct[grasps])
        hyp = None if com is None else np.asarray(com, dtype=np.int64)[gi]
        gw = self.gravity_wrench(grasps[gi], oi, hyp)
        force, nf = self.params.grip_force, self._friction
        lp_grasp, lp_mu = grasps[gi], mu[gi]
        if len(gi):
            vals, duals, ok = solve_hold_lps(self._N, self._U, lp_grasp, lp_mu, gw, force, nf)
            vals, duals = _solve_rest(vals, duals, ok,
                                      lambda sl: self.columns(lp_mu[sl], lp_grasp[sl]), gw,
                                      force, nf)
            s[gi, oi], u[gi, oi] = vals, duals
        return s, u

    def certificate(self, u: np.ndarray, grasps: np.ndarray, *, every_com: bool = False
                    ) -> tuple[np.ndarray, ...]:
        """Return the terms of the upper bound each dual ``u`` proves, for any friction.

        A finger's wrenches are ``sum_j x_j w_j(mu) + sum_k y_k m_k`` with
        ``x, y >= 0``, ``sum x <= F`` (each ``w_j`` has unit normal force) and
        ``sum y <= sum x`` (pad moments ``m_k``), so its support function is
        ``F max(0, max_j u . w_j(mu) + max(0, max_k u . m_k))`` and, for any ``u``
        with ``-u . W > 0``, weak duality gives for every ``mu``
        ``s(mu) <= F sum_i max(0, a_i + mu_i b_i + c_i) / (-u . W)``, equal to ``s``
        at the LP's own ``mu``, with ``a_i = u . N_i`` (the friction columns share
        ``N_i``: ``w = N_i + mu_i U_ij``), ``b_i = max_j u . U_ij >= 0`` (the edges
        come in opposite pairs) and ``c_i = max(0, max_k u . m_k)``.

        Parameters
        ----------
        u : (g, n, 6) float
        grasps : (g,) int
        every_com : bool
            Give the denominator at every centre-of-mass hypothesis: the weight's
            wrench is linear in the offset ``delta``, ``W(delta) = W + [0; delta x W]``,
            so ``-u . W(delta) = -u . W - delta . (W_f x u_t)``, times the
            hypothesis's weight scale ``com_scale``; the bound holds for any ``u``
            wherever that is positive.

        Returns
        -------
        a, b, c : (g, n, 2) float
        denominator : (g, n) float, or (g, n, K) with ``every_com``
            ``-u . W / F``; NaN duals and non-positive values give ``+inf`` bounds.
        """
        if "grasp_service.hold_kernels" in sys.modules:
            # the same terms, bit for bit, with no (g, n, 2, k) temporaries
            from .hold_kernels import hold_certificates

            a, bb, c, den = hold_certificates(
                np.ascontiguousarray(u, dtype=np.float64), self._N, self._U,
                np.asarray(grasps, dtype=np.int64), self._gw, self._friction,
                float(self.params.grip_force), self.com_offsets, self.com_scale,
                self._scale, DIVISION_FLOOR, every_com)
            return a, bb, c, den if every_com else den[..., 0]
        k, nf = self._k, self._friction
        N = self._N[grasps].reshape(len(grasps), 2, k, 6)
        U = self._U[grasps].reshape(len(grasps), 2, k, 6)
        a = np.einsum("gnj,gij->gni", u, N[:, :, 0])
        bb = np.einsum("gnj,gimj->gnim", u, U[:, :, :nf]).max(axis=-1)
        if k > nf:
            c = np.maximum(0.0, np.einsum("gnj,gimj->gnim", u, N[:, :, nf:]).max(axis=-1))
        else:
            c = np.zeros(a.shape)
        gw = self._gw[grasps]
        den = -np.einsum("gnj,gnj->gn", u, gw) / self.params.grip_force
        if every_com:
            lever = np.cross(gw[..., :3], u[..., 3:]) / (self._scale * self.params.grip_force)
            den = (den[..., None] - np.einsum("gnj,kj->gnk", lever, self.com_offsets)) \
                * self.com_scale
            bad = (~np.isfinite(den) | (den <= DIVISION_FLOOR)
                   | ~np.isfinite(a).all(axis=-1)[..., None])
        else:
            bad = ~np.isfinite(den) | (den <= DIVISION_FLOOR) | ~np.isfinite(a).all(axis=-1)
        den = np.where(bad, np.inf, den)
        return np.nan_to_num(a), np.nan_to_num(np.maximum(bb, 0.0)), np.nan_to_num(c), den


def _patch_columns(points, normals, com, a, scale: float) -> np.ndarray:
    """Return the four pad-moment columns ``(b, 2, 4, 6)``: no force, moment ``a (t x n)``
    of the normal force moved ``a`` along each tangent ``+/- t1, t2`` (``a`` a length, or
    one per contact, ``(b, 2, 1, 1)``)."""
    from .quality import tangent_frames

    t1, t2 = tangent_frames(normals, points - com)
    shifts = np.stack([t1, -t1, t2, -t2], axis=2)                      # (b, 2, 4, 3)
    moment = a * np.cross(shifts, normals[:, :, None, :])
    return np.concatenate([np.zeros(moment.shape), moment / scale], axis=-1)


def hold_margin(points, normals, mu, world_from_gripper, com, mass: float,
                params: HoldParams = HoldParams(), *, torsion_radii=None, patch_radii=None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Return the hold margin of each grasp and the test stage that limits it.

    Parameters
    ----------
    points : (b, 2, 3) float
    normals : (b, 2, 3) float
    mu : (b, 2) float
        Friction at each contact (from the friction mode).
    world_from_gripper : (b, 4, 4) float
    com : (3,) float
    mass : float
        kg.
    params : HoldParams
    torsion_radii : (b, 2) float, optional
        Per-contact torsion levers (m); default ``params.contact_radius`` for all.
    patch_radii : (b, 2) float, optional
        Per-contact pad half-sizes (m); default ``params.patch_radius`` for all.

    Returns
    -------
    hold : (b,) float
        ``min`` over the test's orientations of the weight factor the grasp
        carries; ``>= 1``: predicted to hold.
    stage : (b,) int
        Index into :data:`STAGES` of the limiting orientation.
    """
    prob = HoldProblem(points, normals, world_from_gripper, com, mass, params,
                       torsion_radii=torsion_radii, patch_radii=patch_radii)
    mu = check_array(mu, "mu", (prob.b, 2), allow_empty=True)
    if mu.size and mu.min() < 0:
        raise InputError("mu: friction coefficients must be >= 0", field="mu", code="range")
    s, _ = prob.solve(mu)
    if not prob.b:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    worst = np.argmin(s, axis=1)
    return s[np.arange(prob.b), worst], prob.stage[worst]
