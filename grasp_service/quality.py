"""Ferrari-Canny L1 grasp quality with per-contact friction and soft-finger torsion.

The metric (DESIGN.md, "The grasp quality"): contact ``i`` at ``p_i`` with
inward unit normal ``n_i`` and friction ``mu_i`` is approximated by ``m``
friction-cone edges ``f_ij = n_i + mu_i (cos(2 pi j/m) t1 + sin(2 pi j/m) t2)``
with wrenches ``[f_ij ; (p_i - c) x f_ij / rho]``, plus two soft-finger
wrenches ``[n_i ; ((p_i - c) x n_i +/- gamma_i n_i) / rho]`` with
``gamma_i = (2/3) mu_i r_c``. The quality is the distance from the origin to
the nearest facet of the convex hull of all wrenches when the origin lies
strictly inside, else 0. Where qhull fails on a hull even with joggled input
(a degenerate set the rank test let through), the quality is unknown: NaN, never
a silent 0 (the planner counts such candidates as ``qhull_failed``).

The hull's facet offsets from one qhull call give the distances directly: for
a facet with outward unit normal ``a`` and offset ``b`` (``a.x + b <= 0``
inside), the origin's distance to the facet's plane is ``-b``. This equals
Dex-Net's one-QP-per-facet value (see :func:`ferrari_canny_l1_reference`)
because the nearest boundary point of a convex polytope from an interior point
always lies on the facet whose plane is nearest.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from fgrasp_core.checks import InputError, check_array, check_friction, check_points
from fgrasp_core.tolerances import DIVISION_FLOOR

from .params import METRIC, MetricParams

__all__ = [
    "QualityParams",
    "THREADS_ENV",
    "set_threads",
    "contact_wrenches",
    "ferrari_canny_l1",
    "ferrari_canny_l1_batch",
    "ferrari_canny_l1_reference",
    "tangent_frames",
]

@dataclass(frozen=True)
class QualityParams(MetricParams):
    """Parameters of the Ferrari-Canny L1 metric, checked: the fields and defaults of
    :class:`grasp_service.params.MetricParams` (:data:`grasp_service.params.METRIC`).

    Attributes
    ----------
    num_edges : int
        Friction-cone edges per contact (>= 3).
    contact_radius : float
        Contact-patch radius ``r_c`` in metres for the soft-finger torsion
        ``gamma = (2/3) mu r_c``; 0 gives hard point contacts.
    """

    def __post_init__(self):
        if int(self.num_edges) != self.num_edges or self.num_edges < 3:
            raise InputError(f"num_edges must be an integer >= 3, got {self.num_edges}",
                             field="num_edges", code="range")
        if not np.isfinite(self.contact_radius) or not 0.0 <= self.contact_radius <= 0.05:
            raise InputError(f"contact_radius must lie in [0, 0.05] m, got "
                             f"{self.contact_radius}", field="contact_radius", code="range")


def tangent_frames(normals: np.ndarray, reference: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Return two unit tangents orthonormal to each normal.

    Parameters
    ----------
    normals : (..., 3) float
        Unit normals.
    reference : (..., 3) float, optional
        A vector per normal whose tangential part gives ``t1`` (the contact's
        lever arm ``p - c``): a frame tied to the grasp's own geometry, so a
        rigid motion turns the discretised cone with the object. Where it is
        missing or (nearly) parallel to the normal, a world axis is used.

    Returns
    -------
    t1, t2 : (..., 3) float
        ``t1 x t2 = n`` for each normal.
    """
    n = np.asarray(normals, dtype=np.float64)
    # Cross with the world axis least aligned with n: never degenerate.
    axis = np.zeros_like(n)
    idx = np.argmin(np.abs(n), axis=-1)
    np.put_along_axis(axis, idx[..., None], 1.0, axis=-1)
    t1 = np.cross(n, axis)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    if reference is not None:
        r = np.asarray(reference, dtype=np.float64)
        tang = r - np.sum(r * n, axis=-1, keepdims=True) * n
        size = np.linalg.norm(tang, axis=-1, keepdims=True)
        scale = np.linalg.norm(r, axis=-1, keepdims=True)
        ok = size > 1e-6 * np.maximum(scale, DIVISION_FLOOR)
        t1 = np.where(ok, tang / np.where(ok, size, 1.0), t1)
    t2 = np.cross(n, t1)
    return t1, t2


def contact_wrenches(points, normals, mu, center, rho, *, num_edges=METRIC.num_edges,
                     contact_radius=METRIC.contact_radius) -> np.ndarray:
    """Return the primitive wrenches of every contact, batched over grasps.

    Parameters
    ----------
    points : (b, k, 3) float
        Contact points, metres.
    normals : (b, k, 3) float
        Inward unit normals.
    mu : (b, k) float
        Friction coefficient of each contact.
    center : (3,) float
        Torque reference point, metres.
    rho : float
        Torque scale, metres.
    num_edges : int
    contact_radius : float or (b, k) float
        The soft finger's ``r_c`` (m): one for every contact, or one per contact
        (the per-contact torsion levers of :mod:`grasp_service.contact_patch`).

    Returns
    -------
    (b, k * (num_edges + 2), 6) float
        Force (N-normalised) and scaled torque of each primitive wrench.
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    mu = np.asarray(mu, dtype=np.float64)
    b, k = p.shape[:2]
    r = p - np.asarray(center, dtype=np.float64)
    t1, t2 = tangent_frames(n, r)
    ang = 2.0 * np.pi * np.arange(num_edges) / num_edges
    # (b, k, m, 3) cone edges
    f = (n[:, :, None, :]
         + mu[:, :, None, None] * (np.cos(ang)[None, None, :, None] * t1[:, :, None, :]
                                   + np.sin(ang)[None, None, :, None]
                                   * t2[:, :, None, :]))
    tau = np.cross(r[:, :, None, :], f) / rho
    cone = np.concatenate([f, tau], axis=-1)                       # (b, k, m, 6)
    gamma = (2.0 / 3.0) * mu * np.asarray(contact_radius, dtype=np.float64)     # (b, k)
    rn = np.cross(r, n)                                            # (b, k, 3)
    soft_plus = np.concatenate([n, (rn + gamma[..., None] * n) / rho], axis=-1)
    soft_minus = np.concatenate([n, (rn - gamma[..., None] * n) / rho], axis=-1)
    w = np.concatenate([cone, soft_plus[:, :, None, :], soft_minus[:, :, None, :]], axis=2)
    return w.reshape(b, k * (num_edges + 2), 6)


# Hulls of fewer than 7 affinely independent points are flat in 6-D: skip qhull.
_RANK_TOL = 1e-9
# Interior margin: the origin must be inside by more than this to count as force closure.
_INTERIOR_TOL = 1e-9


def _epsilon_of_wrenches(w: np.ndarray) -> float:
    """Return the origin's distance to the hull boundary of wrenches ``w`` (n, 6), 0 if
    outside, NaN when qhull fails both joggled and exact."""
    centred = w - w.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s.size < 6 or s[5] <= _RANK_TOL * max(s[0], 1.0):
        return 0.0
    try:
        # Joggled input ("QJ") gives simplicial facets without exact merging:
        # twice as fast as the default, and offsets agree to ~1e-10.
        hull = ConvexHull(w, qhull_options="QJ")
    except QhullError:
        try:
            hull = ConvexHull(w)
        except QhullError:
            return float("nan")
    offsets = hull.equations[:, -1]
    worst = offsets.max()
    if worst >= -_INTERIOR_TOL:
        return 0.0
    return float(-worst)


def _check_contacts(points, normals, mu, center, rho):
    p = check_points(points, "points")
    n = check_array(normals, "normals", (len(p), 3))
    lens = np.linalg.norm(n, axis=1)
    if np.any(np.abs(lens - 1.0) > 1e-3):
        raise InputError("normals: must be unit vectors (some have length "
                         f"{lens[np.argmax(np.abs(lens - 1))]:.3g})", field="normals",
                         code="range")
    m = check_friction(mu, "mu", len(p))
    c = check_array(center, "center", (3,))
    if not np.isfinite(rho) or rho <= 0:
        raise InputError(f"rho must be a positive length in metres, got {rho}", field="rho",
                         code="range")
    return p, n, m, c


def ferrari_canny_l1(points, normals, mu, center, rho, *, num_edges: int = METRIC.num_edges,
                     contact_radius: float = METRIC.contact_radius) -> float:
    """Return the Ferrari-Canny L1 quality of one grasp.

    Parameters
    ----------
    points : (k, 3) float
        Contact points in metres.
    normals : (k, 3) float
        Inward unit surface normals.
    mu : (k,) float
        Friction coefficient at each contact (>= 0).
    center : (3,) float
        Torque reference point (the object's centre of mass), metres.
    rho : float
        Torque scale: largest distance from ``center`` to the object, metres.
    num_edges : int
        Friction-cone edges per contact.
    contact_radius : float
        Soft-finger contact-patch radius, metres.

    Returns
    -------
    float
        Smallest distance from the origin to the wrench-hull boundary; 0 when
        the grasp is not in force closure; NaN when qhull failed on the hull
        (joggled and exact), so closure is unknown.
    """
    QualityParams(num_edges, contact_radius)
    p, n, m, c = _check_contacts(points, normals, mu, center, rho)
    w = contact_wrenches(p[None], n[None], m[None], c, rho, num_edges=num_edges,
                         contact_radius=contact_radius)[0]
    return _epsilon_of_wrenches(w)


def ferrari_canny_l1_batch(points, normals, mu, center, rho, *,
                           num_edges: int = METRIC.num_edges,
                           contact_radius: float = METRIC.contact_radius) -> np.ndarray:
    """Return the Ferrari-Canny L1 quality of many grasps.

    Parameters
    ----------
    points : (b, k, 3) float
    normals : (b, k, 3) float
        Inward unit normals.
    mu : (b, k) float
    center : (3,) float
    rho : float

    Returns
    -------
    (b,) float
        One quality per grasp (0 where not in force closure, NaN where qhull
        failed on the hull).

    Notes
    -----
    The wrenches of all grasps are built in one vectorised pass; each hull is
    then one qhull call (~0.3-1 ms for 20 points in 6-D).
    """
    w = contact_wrenches(points, normals, mu, center, rho, num_edges=num_edges,
                         contact_radius=contact_radius)
    if len(w) < _PARALLEL_MIN_BATCH:
        return np.fromiter((_epsilon_of_wrenches(wi) for wi in w), dtype=np.float64,
                           count=len(w))
    # qhull releases the GIL: hulls of a batch run on every core.
    return np.fromiter(_pool().map(_epsilon_of_wrenches, w), dtype=np.float64,
                       count=len(w))


_PARALLEL_MIN_BATCH = 32
_POOL = None
_POOL_THREADS: int | None = None
#: Environment variable bounding the hull threads (e.g. set by a service worker).
THREADS_ENV = "FGRASP_THREADS"


def set_threads(n: int | None) -> None:
    """Set how many threads batched hulls use (``None``: ``$FGRASP_THREADS`` or the cores).

    A service running several worker processes gives each its share of the cores.
    """
    global _POOL, _POOL_THREADS
    if n is not None and (int(n) != n or n < 1):
        raise InputError(f"threads must be an integer >= 1, got {n!r}", field="threads",
                         code="range")
    if _POOL is not None:
        _POOL.shutdown(wait=False)
    _POOL, _POOL_THREADS = None, None if n is None else int(n)


def _pool():
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor
        n = _POOL_THREADS
        if n is None:
            env = os.environ.get(THREADS_ENV, "")
            n = int(env) if env.isdigit() and int(env) > 0 else min(4, os.cpu_count() or 1)
        _POOL = ThreadPoolExecutor(max_workers=n, thread_name_prefix="fgrasp-hull")
    return _POOL


def ferrari_canny_l1_reference(points, normals, mu, center, rho, *,
                               num_edges: int = METRIC.num_edges,
                               contact_radius: float = METRIC.contact_radius) -> float:
    """Return the same quality by Dex-Net's method: one QP per hull facet.

    For every facet, the nearest point of the facet (a simplex) to the origin
    is found by a small quadratic programme (non-negative barycentric weights
    summing to one); the quality is the smallest of those distances, 0 when the
    origin is not strictly inside the (exact) hull. Slow (tens to hundreds of ms a
    grasp): the benchmark's baseline for speed. It shares
    :func:`contact_wrenches` with the fast path, so it is no independent check of
    the wrench construction; the tests carry one of their own.
    """
    from scipy.optimize import minimize

    p, n, m, c = _check_contacts(points, normals, mu, center, rho)
    w = contact_wrenches(p[None], n[None], m[None], c, rho, num_edges=num_edges,
                         contact_radius=contact_radius)[0]
    s = np.linalg.svd(w - w.mean(axis=0), compute_uv=False)
    if s[5] <= _RANK_TOL * max(s[0], 1.0):
        return 0.0                      # flat in 6-D: no interior, no closure
    hull = ConvexHull(w)
    if hull.equations[:, -1].max() >= -_INTERIOR_TOL:
        return 0.0
    best = np.inf
    for simplex in hull.simplices:
        V = w[simplex]                       # (6, 6) facet vertices
        G = V @ V.T
        k = len(simplex)
        res = minimize(lambda a, G=G: a @ G @ a, np.full(k, 1.0 / k),
                       jac=lambda a, G=G: 2.0 * G @ a, method="SLSQP",
                       bounds=[(0.0, 1.0)] * k,
                       constraints=({"type": "eq", "fun": lambda a: a.sum() - 1.0,
                                     "jac": lambda a: np.ones_like(a)},),
                       options={"ftol": 1e-14, "maxiter": 200})
        best = min(best, float(np.sqrt(max(res.fun, 0.0))))
    return best
