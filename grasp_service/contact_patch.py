"""The contact patch a finger pad gets on the mesh, and the torsion lever it gives.

The hold model's soft finger resists a torque about the contact normal up to
``gamma f_n`` with ``gamma = (2/3) mu r_c`` (:mod:`grasp_service.hold`). One
``r_c`` fits a pad lying flat on a face larger than the pad; on a cylinder the
pad touches along a line, on a face smaller than the pad over the face's part
of the pad, and both resist far less torsion. This module predicts, from the
robot's own mesh and the grasp pose only, the patch each pad gets, and from the
patch a per-contact lever ``r_i`` (``(b, 2)``) for the LP.

The patch of a contact
----------------------
The pad is the Panda finger's flat inner face (:data:`PAD_HALF_WIDTH`,
:data:`PAD_Z`, gripper frame). It is sampled on a ``grid x grid`` lattice; from
each sample a ray is cast along the finger's closing direction against the mesh
(the planner's embree scene, cached per mesh), from :data:`RAY_BACKOFF` behind
the contact's plane. A sample's depth is its hit's distance beyond that plane.
The samples hit within :data:`SUPPORT_WINDOW` of the most proud one are the
pad's *support* (a sample past the face's edge misses or lands deeper); each
stands for its lattice cell, so the support's covariance ``C`` (m^2, about its
centroid) gains the cell's ``h^2 / 12``. The surface's curvature under the pad
comes from the hit faces' outward normals: their components along the pad's
axes, regressed linearly on the sample positions over the support, give the
shape operator ``S`` (a convex surface's normal tilts towards where it
recedes), whose symmetric part has eigenvalues ``kappa_1 >= kappa_2`` along
unit directions ``e_1, e_2``. The face's tilt is not counted: two opposing
fingers turn the object until the pads seat.

- Flat (``kappa_1 <= flat_curvature``, :data:`FLAT_CURVATURE` by default): the patch is
  the support, with
  half-widths ``w_k = sqrt(3 lambda_k(C))`` along its principal axes.
- Curved: along each ``e_k`` with ``kappa_k > flat_curvature`` the pad carries
  load only where the surface lies within ``gap`` of its plane, a strip of
  half-width ``sqrt(2 gap / kappa_k)``: ``w_k = sqrt(3 min(e_k^T C e_k,
  2 gap / (3 kappa_k)))``; along the other direction ``w = sqrt(3 e^T C e)``.

The lever
---------
``r_i = clip(r_c sqrt(w_1 w_2) / E, floor, r_c)``, with ``E`` the full pad's
half-width computed the same way (the geometric mean of the patch's half-widths
relative to the full pad's). A pad flat on a face larger than itself gets
``r_c`` (the value identified on the flat bar); a face strip of half-height
``w`` across the pad, ``r_c sqrt(w / E)``; a cylinder of radius ``R``,
``r_c (2 gap R)^(1/4) / sqrt(E)``; a pad that touches nothing, ``floor``.
The pad's tilting moments (``HoldParams.patch_radius``, the normal force shifted
within the pad) scale the same way: ``a_i = a sqrt(w_1 w_2) / E``, no floor.
``gap`` and ``flat_curvature`` are the simulated finger's as the planner sees it,
identified together on the re-built meshes of generated strips and cylinders
(:func:`fgrasp_app.experiment.finger_check.patch_check`), ``floor`` Bullet's
spinning friction; the README's hold-margin section gives the values and what
they mean.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_array

__all__ = ["PatchParams", "PAD_HALF_WIDTH", "PAD_Z", "RAY_BACKOFF", "SUPPORT_WINDOW",
           "FLAT_CURVATURE", "IDENTIFIED_GAP", "POINT_LEVER", "FLAT_CURVATURES",
           "GAPS",
           "pad_depths", "pad_support", "patch_widths", "patch_scales", "pad_patches",
           "pad_friction", "torsion_levers", "check_levers"]

#: Half-width (m) of the Panda finger's flat inner face across the fingers (gripper x):
#: its collision hull's vertices within 1 mm of the inner plane span x = -8.73 .. 8.69 mm
#: (``franka_panda/meshes/collision/finger.obj``).
PAD_HALF_WIDTH = 0.0087
#: The inner face's extent along the approach (gripper z, m): from 10.0 mm behind the
#: grasp centre to the tip 7.4 mm past it (the same vertices; the tip is 7.5 mm past).
PAD_Z = (-0.0100, 0.0074)
#: Rays start this far (m) behind the contact's plane (inside the finger, which the
#: collision check keeps clear of the object).
RAY_BACKOFF = 0.01
#: Samples hit within this depth (m) of the most proud one form the pad's support: a
#: cylinder of 15 mm radius falls 2.7 mm away across the pad, a face's edge far more.
SUPPORT_WINDOW = 0.004
#: Curvature (1/m) below which the surface under the pad counts as flat, identified with
#: :data:`IDENTIFIED_GAP` (below): 10 /m, a 0.1 m radius, which departs 0.38 mm from a
#: plane across the pad. A re-built mesh is not flat where the object is: the re-built
#: faces of the generated bar come out curved near its top edge (and the library's 23 mm
#: toy blocks' at a median 23-34 /m), so the limit set beforehand, 5 /m, read the bar's
#: face strips as curved.
FLAT_CURVATURE = 10.0
#: The simulated finger's gap (m) on the meshes the planner has: identified by
#: ``finger_check.patch_check`` on the re-built meshes of the generated strips (the bar
#: grasped over a 4, 8 or 12 mm strip of its face) and cylinders (15, 25, 35 mm radius),
#: together with :data:`FLAT_CURVATURE`, by least squares in log critical offset over
#: every case, on the grid :data:`FLAT_CURVATURES` x :data:`GAPS`: 10 um at 10 /m (RMS log
#: error 1.12 over the six; the uniform lever 1.62; the gap of 0.32 um fitted before on
#: the exact meshes of the cylinders alone gives 1.47 on the re-built ones). Far below a
#: physical pad's compliance: Bullet resists torsion on a curved primitive with only a
#: few contact points near one place, so a line contact is nearly a point contact there
#: (see the README).
IDENTIFIED_GAP = 1e-5
#: The flatness limits (1/m) and gaps (m) the identification tries.
FLAT_CURVATURES = (5.0, 10.0, 20.0, 30.0, 40.0, 60.0, 80.0)
GAPS = tuple(float(g) for g in np.geomspace(1e-9, 1e-3, 25))
#: A single contact point's lever (m): Bullet's spinning friction, the Hertz lever of
#: the pad (0.32 mm, ``robot_bridge.sim.scene.FINGER_SPINNING_FRICTION``), as the soft
#: finger's ``(2/3) r``: 0.48 mm, rounded.
POINT_LEVER = 0.0005
#: Below this many support samples no patch is fitted: the pad touches a point.
_MIN_SUPPORT = 6
# Contacts from which the support's moments are summed in the compiled loop (numba's load
# is not paid for a plan's ten returned grasps).
_COMPILED_FROM = 256


@dataclass(frozen=True)
class PatchParams:
    """The patch model (see the module docstring).

    Attributes
    ----------
    gap : float
        Depth (m) below the pad's plane the surface may lie and still carry load.
    floor : float
        Lever (m) of a single contact point, the least ``r_i``.
    grid : int
        Samples per side of the pad (``grid**2`` rays per contact).
    flat_curvature : float
        Curvature (1/m) up to which the surface under the pad counts as flat.
    """

    gap: float = IDENTIFIED_GAP
    floor: float = POINT_LEVER
    grid: int = 9
    flat_curvature: float = FLAT_CURVATURE

    def __post_init__(self):
        v = self.flat_curvature
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                or not 0.0 <= v <= 1000.0:
            raise InputError(f"flat_curvature: must be a curvature in [0, 1000] 1/m, got "
                             f"{v!r}", field="flat_curvature", code="range")
        for name, lo, hi in (("gap", 0.0, 0.01), ("floor", 0.0, 0.05)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                    or not lo <= v <= hi:
                raise InputError(f"{name}: must be a length in [{lo:g}, {hi:g}] m, got {v!r}",
                                 field=name, code="range")
        if isinstance(self.grid, bool) or not isinstance(self.grid, int | np.integer) \
                or not 3 <= self.grid <= 21:
            raise InputError(f"grid: must be an integer in [3, 21], got {self.grid!r}",
                             field="grid", code="range")


def _pad_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the pad's sample offsets ``u`` (gripper x) and ``v`` (gripper z), ``(n*n,)``."""
    u = np.linspace(-PAD_HALF_WIDTH, PAD_HALF_WIDTH, n)
    v = np.linspace(PAD_Z[0], PAD_Z[1], n)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    return uu.ravel(), vv.ravel()


def pad_depths(tm, points, world_from_gripper, grid: int = PatchParams.grid,
               faces: bool = False) -> tuple[np.ndarray, ...]:
    """Return each pad sample's surface depth beyond its contact's plane, and the surface's
    slope there (and, with ``faces``, the face each sample's ray hit).

    Parameters
    ----------
    tm : trimesh.Trimesh
        The object's mesh (its ray scene is built once and kept with it).
    points : (b, 2, 3) float
        Contacts, metres; contact 0's finger closes along the pose's +y, contact 1's along -y.
    world_from_gripper : (b, 4, 4) float
    grid : int

    Returns
    -------
    depth : (b, 2, grid * grid) float
        Depth (m) of the first hit beyond the contact's plane (negative: proud of it);
        NaN where the ray misses or lands more than ``RAY_BACKOFF`` beyond.
    tilt : (b, 2, grid * grid, 2) float
        The hit face's outward unit normal along the pad's ``u`` (gripper x) and ``v``
        (gripper z) axes (0 where the pad's plane is parallel to the face; NaN: no hit).
    hit_faces : (b, 2, grid * grid) int
        Only with ``faces``: the index of the face each ray hit (-1 where ``depth`` is NaN).
    """
    p = np.asarray(points, dtype=np.float64)
    R = np.asarray(world_from_gripper, dtype=np.float64)[:, :3, :3]
    b = len(p)
    u, v = _pad_grid(grid)
    m = len(u)
    depth = np.full((b, 2, m), np.nan)
    tilt = np.full((b, 2, m, 2), np.nan)
    if not b:
        return (depth, tilt, np.full((b, 2, m), -1, dtype=np.int64)) if faces else (depth, tilt)
    close = np.stack([R[:, :, 1], -R[:, :, 1]], axis=1)                    # (b, 2, 3)
    offs = u[None, :, None] * R[:, None, :, 0] + v[None, :, None] * R[:, None, :, 2]
    origins = (p[:, :, None, :] + offs[:, None] - RAY_BACKOFF * close[:, :, None, :])
    dirs = np.broadcast_to(close[:, :, None, :], origins.shape)
    origins, dirs = origins.reshape(-1, 3), np.ascontiguousarray(dirs.reshape(-1, 3))
    # the first face each ray hits (half the cost of asking for the hit points), and the
    # hit's distance from that face's plane
    tri = np.asarray(tm.ray.intersects_first(origins, dirs))
    if 2 * b >= _COMPILED_FROM or "grasp_service.hold_kernels" in sys.modules:
        from .hold_kernels import ray_hits

        d, tl = ray_hits(tri.astype(np.int64), origins, dirs,
                         np.ascontiguousarray(tm.face_normals, dtype=np.float64),
                         np.ascontiguousarray(tm.vertices, dtype=np.float64),
                         np.ascontiguousarray(tm.faces, dtype=np.int64), np.ascontiguousarray(R),
                         2 * m, RAY_BACKOFF)
        depth, tilt = d.reshape(b, 2, m), tl.reshape(b, 2, m, 2)
        return (depth, tilt, _hit_faces(tri, depth)) if faces else (depth, tilt)
    ray = np.flatnonzero(tri >= 0)
    if len(ray):
        nrm = np.asarray(tm.face_normals)[tri[ray]]
        v0 = np.asarray(tm.triangles)[tri[ray], 0]
        den = np.einsum("ij,ij->i", dirs[ray], nrm)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.einsum("ij,ij->i", v0 - origins[ray], nrm) / den - RAY_BACKOFF
        ok = np.isfinite(t) & (t <= RAY_BACKOFF)
        ray, t, nrm = ray[ok], t[ok], nrm[ok]
        d = np.full(len(origins), np.nan)
        d[ray] = t
        depth = d.reshape(b, 2, m)
        axes = np.stack([R[:, :, 0], R[:, :, 2]], axis=1)                     # (b, 2, 3)
        owner = ray // (2 * m)                                                 # its grasp
        tl = np.full((len(origins), 2), np.nan)
        tl[ray] = np.einsum("nij,nj->ni", axes[owner], nrm)
        tilt = tl.reshape(b, 2, m, 2)
    return (depth, tilt, _hit_faces(tri, depth)) if faces else (depth, tilt)


def _hit_faces(tri: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Return the hit face of each sample of ``depth`` (its shape), -1 where it has none."""
    return np.where(np.isfinite(depth), tri.reshape(depth.shape), -1).astype(np.int64)


def pad_support(depths, tilt) -> np.ndarray:
    """Return which pad samples bear on the surface: hit within :data:`SUPPORT_WINDOW` of
    the most proud one, with a finite slope.

    Parameters
    ----------
    depths : (..., m) float
    tilt : (..., m, 2) float
        :func:`pad_depths`.

    Returns
    -------
    (..., m) bool
    """
    d = np.asarray(depths, dtype=np.float64)
    top = np.nanmin(np.where(np.isnan(d), np.inf, d), axis=-1)
    sup = np.isfinite(d) & (d <= top[..., None] + SUPPORT_WINDOW)
    return sup & np.isfinite(np.asarray(tilt, dtype=np.float64)).all(axis=-1)


def patch_widths(depths, tilt, grid: int, gap: float,
                 flat_curvature: float = FLAT_CURVATURE) -> tuple[np.ndarray, np.ndarray]:
    """Return the patch's half-widths along its two principal directions, and the full pad's.

    Parameters
    ----------
    depths : (..., grid * grid) float
    tilt : (..., grid * grid, 2) float
        :func:`pad_depths`.
    grid : int
    gap : float
        m.
    flat_curvature : float
        1/m: a surface no more curved than this counts as flat.

    Returns
    -------
    widths : (..., 2) float
        ``w_1, w_2`` (m) along the curved direction and across it; 0 where the
        support has fewer than six samples.
    full : float
        ``E`` of the full pad on this grid (m).
    """
    d = np.asarray(depths, dtype=np.float64)
    shape = d.shape[:-1]
    d = d.reshape(-1, d.shape[-1])
    nt = np.asarray(tilt, dtype=np.float64).reshape(len(d), -1, 2)
    u, v = _pad_grid(grid)
    cell = (2.0 * PAD_HALF_WIDTH / (grid - 1)) ** 2 / 12.0    # a sample stands for its cell
    full = float(np.sqrt(3.0 * (np.var(u) + cell)))
    sup = pad_support(d, nt)                                                 # (N, m)
    cnt = sup.sum(axis=1)
    w = np.zeros((len(d), 2))
    good = cnt >= _MIN_SUPPORT
    if good.any():
        wt = sup[good].astype(np.float64)
        # the surface's curvature from its normals: n_t = c + S dx over the support (least
        # squares); a convex surface's normal tilts towards where it recedes, S = Hessian
        n, cov, M, rhs = _support_moments(wt, u, v, np.nan_to_num(nt[good]))
        cov = cov / n[:, None, None] + cell * np.eye(2)
        M = M + 1e-12 * np.eye(3)
        coef = np.linalg.solve(M, rhs)                                       # (N, 3, 2)
        S = coef[:, 1:, :].transpose(0, 2, 1)                                # d n_t / d x
        kappa, vec = np.linalg.eigh(0.5 * (S + S.transpose(0, 2, 1)))
        # the patch: the support, capped along each curved direction at sqrt(2 gap / kappa)
        var = np.einsum("nik,nij,njk->nk", vec, cov, vec)                    # along vec
        with np.errstate(divide="ignore", invalid="ignore"):
            cap = np.where(kappa > flat_curvature,
                           2.0 * gap / np.maximum(kappa, 1e-300) / 3.0, np.inf)
        curved = (kappa > flat_curvature).any(axis=1)
        # a flat patch is the support itself, along its own principal axes
        var = np.where(curved[:, None], np.minimum(var, cap), np.linalg.eigvalsh(cov))
        w[good] = np.sqrt(3.0 * var)
    return w.reshape(shape + (2,)), full


def _support_moments(wt, u, v, tilt):
    """Return the support's size ``n (N,)`` and the sums ``cov (N, 2, 2)``, ``M (N, 3, 3)``,
    ``rhs (N, 3, 2)`` of :func:`patch_widths` (``wt (N, m)`` 0/1 weights, ``tilt (N, m, 2)``
    finite): in the compiled loop of :func:`grasp_service.hold_kernels.pad_moments` from
    :data:`_COMPILED_FROM` contacts or once it is loaded (the same bits), else in numpy."""
    if len(wt) >= _COMPILED_FROM or "grasp_service.hold_kernels" in sys.modules:
        from .hold_kernels import pad_moments

        n, _, cov, M, rhs = pad_moments(np.ascontiguousarray(wt), np.ascontiguousarray(u),
                                        np.ascontiguousarray(v), np.ascontiguousarray(tilt))
        return n, cov, M, rhs
    n = wt.sum(axis=1)
    x = np.stack(np.broadcast_arrays(u[None], v[None]), axis=-1)            # (1, m, 2)
    mean = (wt[..., None] * x).sum(axis=1) / n[:, None]
    dx = x - mean[:, None]                                                   # (N, m, 2)
    cov = np.einsum("nm,nmi,nmj->nij", wt, dx, dx)
    A = np.concatenate([np.ones(dx.shape[:2] + (1,)), dx], axis=-1)         # (N, m, 3)
    Aw = A * wt[..., None]
    return n, cov, np.einsum("nmi,nmj->nij", Aw, A), np.einsum("nmi,nmk->nik", Aw, tilt)


def patch_scales(tm, points, world_from_gripper, params: PatchParams = PatchParams()
                 ) -> np.ndarray:
    """Return each contact's patch size relative to the full pad's, ``sqrt(w_1 w_2) / E``.

    Parameters
    ----------
    tm : trimesh.Trimesh
    points : (b, 2, 3) float
    world_from_gripper : (b, 4, 4) float
    params : PatchParams

    Returns
    -------
    (b, 2) float
        In [0, 1]: 1 for the full pad flat on a large face, 0 where it touches nothing.
    """
    return pad_patches(tm, points, world_from_gripper, params)[0]


def pad_patches(tm, points, world_from_gripper, params: PatchParams = PatchParams()
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return each contact's :func:`patch_scales`, and the faces its pad bears on, from one
    cast of the pad's rays.

    Returns
    -------
    scales : (b, 2) float
    hit_faces : (b, 2, grid * grid) int
        The face under each pad sample (-1: none).
    support : (b, 2, grid * grid) bool
        The samples that bear (:func:`pad_support`).
    """
    depth, tilt, hit = pad_depths(tm, points, world_from_gripper, params.grid, faces=True)
    w, full = patch_widths(depth, tilt, params.grid, params.gap, params.flat_curvature)
    scales = np.minimum(np.sqrt(np.clip(w[..., 0] * w[..., 1], 0.0, None)) / full, 1.0)
    return scales, hit, pad_support(depth, tilt) & (hit >= 0)


def pad_friction(face_mu, face_mu_var, hit_faces, support, mu, mu_var
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Return each contact's friction under its pad: the mean and variance over the faces
    the pad bears on.

    A pad resists sliding with ``sum_j mu_j f_j`` over the points it presses; where
    on the support the normal force gathers is not known, so the friction is the
    support's mean ``mu_j`` and its variance the faces' mean variance (their
    estimates' error, shared within a material) plus the ``mu_j``'s own spread over
    the support (the force may sit on any of them). A pad on one material gets that
    material's mean and variance exactly; a pad across a boundary, a blend whose
    variance grows with the two materials' difference. Contacts whose support has
    fewer than six samples (the pad touches a point) keep ``mu, mu_var``.

    Parameters
    ----------
    face_mu, face_mu_var : (F,) float
        The mesh's per-face friction and variance.
    hit_faces, support : (b, 2, m)
        :func:`pad_patches`.
    mu, mu_var : (b, 2) float
        Each contact's own (nearest face's) friction and variance.

    Returns
    -------
    mean, var : (b, 2) float
    """
    face_mu = np.asarray(face_mu, dtype=np.float64)
    face_mu_var = np.asarray(face_mu_var, dtype=np.float64)
    sup = np.asarray(support, dtype=bool)
    idx = np.where(sup, hit_faces, 0)
    n = sup.sum(axis=-1)
    w = sup / np.maximum(n, 1)[..., None]
    m_j = face_mu[idx]
    mean = (w * m_j).sum(axis=-1)
    var = (w * face_mu_var[idx]).sum(axis=-1) + (w * (m_j - mean[..., None]) ** 2).sum(axis=-1)
    ok = n >= _MIN_SUPPORT
    return (np.where(ok, mean, np.asarray(mu, dtype=np.float64)),
            np.where(ok, var, np.asarray(mu_var, dtype=np.float64)))


def torsion_levers(tm, points, world_from_gripper, contact_radius: float,
                   params: PatchParams = PatchParams(), scales=None) -> np.ndarray:
    """Return the torsion lever ``r_i`` (m) of every contact from its predicted patch.

    Parameters
    ----------
    tm : trimesh.Trimesh
    points : (b, 2, 3) float
    world_from_gripper : (b, 4, 4) float
    contact_radius : float
        ``r_c`` of the full pad flat on a large face (m).
    params : PatchParams
    scales : (b, 2) float, optional
        :func:`patch_scales`, when already computed.

    Returns
    -------
    (b, 2) float
        ``clip(r_c sqrt(w_1 w_2) / E, floor, r_c)``.
    """
    rho = patch_scales(tm, points, world_from_gripper, params) if scales is None else scales
    return np.clip(contact_radius * rho, min(params.floor, contact_radius), contact_radius)


def check_levers(levers, b: int, name: str = "torsion_radii") -> np.ndarray:
    """Return per-contact lengths ``(b, 2)`` (torsion levers, pad half-sizes) checked:
    finite, in [0, 0.05] m."""
    r = check_array(levers, name, (b, 2), allow_empty=True)
    if r.size and (r.min() < 0.0 or r.max() > 0.05):
        raise InputError(f"{name}: each contact's value must be a length in [0, 0.05] m, got "
                         f"{r.min():.4g} .. {r.max():.4g}", field=name, code="range")
    return r
