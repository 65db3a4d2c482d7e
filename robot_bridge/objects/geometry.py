"""Geometry of an object's primitives: signed distance, rays, surface samples, truth.

Boxes, cylinders and spheres are answered analytically, meshes by
``mesh_parts.py``; every query takes object-frame points, or world-frame ones
with ``world_from_object`` (4, 4). Ground truth for scoring:
:func:`true_friction` gives the friction of the part nearest to any point,
:func:`part_index` which part that is.
"""

from __future__ import annotations

import math

import numpy as np

from fgrasp_core.checks import check_points, check_pose

from .mesh_parts import mesh_raycast, mesh_sample, mesh_sdf
from .types import ObjectSpec, Primitive

__all__ = [
    "signed_distance",
    "part_index",
    "true_friction",
    "raycast",
    "sample_surface",
    "primitive_sdf",
    "union_sdf",
    "sample_primitive",
]


def _local(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return (points - T[:3, 3]) @ T[:3, :3]


def primitive_sdf(prim: Primitive, points: np.ndarray) -> np.ndarray:
    """Return the signed distance (n,) of object-frame ``points`` (n, 3) to one primitive's
    surface (m, negative inside; a material's share of a mesh takes its whole mesh's side)."""
    q = _local(points, prim.object_from_shape)
    if prim.kind == "mesh":
        return mesh_sdf(prim.mesh, q)
    s = prim.size
    if prim.kind == "box":
        d = np.abs(q) - s
    elif prim.kind == "cylinder":
        d = np.column_stack([np.hypot(q[:, 0], q[:, 1]) - s[0], np.abs(q[:, 2]) - s[1]])
    else:
        return np.linalg.norm(q, axis=1) - s[0]
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
    return outside + np.minimum(d.max(axis=1), 0.0)


def _prim_sdfs(prims: list[Primitive], points: np.ndarray) -> list[np.ndarray]:
    """Return each primitive's signed distance (n,); shares of one mesh take the side of
    their whole mesh, computed once."""
    sides: dict[int, np.ndarray] = {}
    out = []
    for p in prims:
        whole = p.mesh.whole if p.kind == "mesh" else None
        if whole is None:
            out.append(primitive_sdf(p, points))
            continue
        q = _local(points, p.object_from_shape)
        if id(whole) not in sides:
            sides[id(whole)] = mesh_sdf(whole, q) < 0
        out.append(mesh_sdf(p.mesh, q, inside=sides[id(whole)]))
    return out


def union_sdf(prims: list[Primitive], points: np.ndarray) -> np.ndarray:
    """Return the signed distance (n,) to the union of the primitives' solids.

    A material's share of a mesh is an open surface, not a solid: the shares
    of one mesh stand for their whole mesh here (the union of its shares).
    """
    cols, wholes = [], set()
    for p in prims:
        whole = p.mesh.whole if p.kind == "mesh" else None
        if whole is None:
            cols.append(primitive_sdf(p, points))
        elif id(whole) not in wholes:
            wholes.add(id(whole))
            cols.append(mesh_sdf(whole, _local(points, p.object_from_shape)))
    return np.min(np.stack(cols, axis=1), axis=1)


def _to_object(obj: ObjectSpec, points, world_from_object) -> np.ndarray:
    pts = check_points(points, "points", allow_empty=True)
    if world_from_object is not None:
        T = check_pose(world_from_object, "world_from_object")
        pts = _local(pts, T)
    return pts


def signed_distance(obj: ObjectSpec, points, *, world_from_object=None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(sd (n,), prim_part (n,) int)``: signed distance to the nearest primitive
    surface (m, negative inside) and the part owning that primitive.

    Parameters
    ----------
    points : (n, 3) float
        In the object frame, or in the world frame when ``world_from_object`` is given.
    """
    pts = _to_object(obj, points, world_from_object)
    owner, prims = obj.primitives()
    if len(pts) == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    sd = np.stack(_prim_sdfs(prims, pts), axis=1)                 # (n, m)
    k = np.argmin(np.abs(sd), axis=1)
    return sd[np.arange(len(pts)), k], owner[k]


def part_index(obj: ObjectSpec, points, *, world_from_object=None,
               max_distance: float = math.inf) -> np.ndarray:
    """Return (n,) int: the part whose surface is nearest each point, -1 beyond ``max_distance``."""
    sd, part = signed_distance(obj, points, world_from_object=world_from_object)
    return np.where(np.abs(sd) <= max_distance, part, -1)


def true_friction(obj: ObjectSpec, points, *, world_from_object=None,
                  max_distance: float = math.inf) -> np.ndarray:
    """Return the true friction (n,) of the part nearest each point (NaN beyond ``max_distance``).

    Parameters
    ----------
    obj : ObjectSpec
    points : (n, 3) float
        Surface points, m; in the object frame, or in the world frame when
        ``world_from_object`` (4, 4) is given (use the backend's ``object_pose()``).
    max_distance : float
        Points farther than this from every part (m) get NaN (e.g. table points).
    """
    idx = part_index(obj, points, world_from_object=world_from_object,
                     max_distance=max_distance)
    mu = np.append(obj.mu, np.nan)
    return mu[idx]


def _ray_prim(prim: Primitive, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Return the entry distance (n,) of rays into one primitive (inf when missed)."""
    T = prim.object_from_shape
    ol = _local(o, T)
    dl = d @ T[:3, :3]
    if prim.kind == "mesh":
        return mesh_raycast(prim.mesh, ol, dl)
    s = prim.size
    inf = np.full(len(o), np.inf)
    if prim.kind == "box" or prim.kind == "cylinder":
        h = s if prim.kind == "box" else np.array([np.inf, np.inf, s[1]])
        parallel = dl == 0
        safe = np.where(parallel, 1.0, dl)
        with np.errstate(invalid="ignore"):
            t1 = (-h - ol) / safe
            t2 = (h - ol) / safe
        lo = np.where(parallel, -np.inf, np.minimum(t1, t2))
        hi = np.where(parallel, np.inf, np.maximum(t1, t2))
        # a ray parallel to a slab enters it nowhere when outside, everywhere when inside
        # (on the boundary counts as inside: rays along a seam between boxes hit)
        outside = parallel & (np.abs(ol) > h)
        lo[outside], hi[outside] = np.inf, -np.inf
        t_in, t_out = lo.max(axis=1), hi.min(axis=1)
        if prim.kind == "cylinder":
            a = dl[:, 0] ** 2 + dl[:, 1] ** 2
            b = 2 * (ol[:, 0] * dl[:, 0] + ol[:, 1] * dl[:, 1])
            c = ol[:, 0] ** 2 + ol[:, 1] ** 2 - s[0] ** 2
            disc = b * b - 4 * a * c
            with np.errstate(divide="ignore", invalid="ignore"):
                sq = np.sqrt(np.maximum(disc, 0))
                r1, r2 = (-b - sq) / (2 * a), (-b + sq) / (2 * a)
            axial = a < 1e-15
            r1 = np.where(axial, np.where(c <= 0, -np.inf, np.inf), r1)
            r2 = np.where(axial, np.where(c <= 0, np.inf, -np.inf), r2)
            r1 = np.where(~axial & (disc < 0), np.inf, r1)
            r2 = np.where(~axial & (disc < 0), -np.inf, r2)
            t_in, t_out = np.maximum(t_in, r1), np.minimum(t_out, r2)
        hit = (t_in <= t_out) & (t_out >= 0) & (t_in >= 0)
        return np.where(hit, t_in, inf)
    b = np.einsum("ij,ij->i", ol, dl)
    c = np.einsum("ij,ij->i", ol, ol) - s[0] ** 2
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0))
    return np.where((disc >= 0) & (t >= 0), t, inf)


def raycast(obj: ObjectSpec, origins, directions, *, world_from_object=None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(t (n,), part (n,) int)``: distance to the first surface hit along each
    unit ray and the part hit (inf / -1 when missed). Rays starting inside a
    primitive do not see it.

    Parameters
    ----------
    origins, directions : (n, 3) float
        Object frame, or world frame with ``world_from_object``.
    """
    o = check_points(origins, "origins", allow_empty=True)
    d = check_points(directions, "directions", allow_empty=True)
    if world_from_object is not None:
        T = check_pose(world_from_object, "world_from_object")
        o, d = _local(o, T), d @ T[:3, :3]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    owner, prims = obj.primitives()
    t = np.stack([_ray_prim(p, o, d) for p in prims], axis=1)
    k = np.argmin(t, axis=1)
    tb = t[np.arange(len(o)), k]
    return tb, np.where(np.isfinite(tb), owner[k], -1)


def sample_primitive(prim: Primitive, n: int, rng: np.random.Generator
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(points (n, 3), outward normals (n, 3))`` drawn by area on one primitive's
    surface, object frame (hidden faces included)."""
    s = prim.size
    if prim.kind == "mesh":
        q, nrm = mesh_sample(prim.mesh, n, rng)
    elif prim.kind == "box":
        areas = np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]] * 2)
        face = rng.choice(6, size=n, p=areas / areas.sum())
        q = rng.uniform(-1, 1, size=(n, 3)) * s
        axis = face % 3
        sign = np.where(face < 3, 1.0, -1.0)
        q[np.arange(n), axis] = sign * s[axis]
        nrm = np.zeros((n, 3))
        nrm[np.arange(n), axis] = sign
    elif prim.kind == "cylinder":
        side, cap = 2 * math.pi * s[0] * 2 * s[1], math.pi * s[0] ** 2
        kind = rng.choice(3, size=n, p=np.array([side, cap, cap]) / (side + 2 * cap))
        th = rng.uniform(0, 2 * math.pi, n)
        r = np.where(kind == 0, s[0], s[0] * np.sqrt(rng.uniform(0, 1, n)))
        z = np.where(kind == 0, rng.uniform(-s[1], s[1], n), np.where(kind == 1, s[1], -s[1]))
        q = np.column_stack([r * np.cos(th), r * np.sin(th), z])
        nrm = np.where((kind == 0)[:, None],
                       np.column_stack([np.cos(th), np.sin(th), np.zeros(n)]),
                       np.column_stack([np.zeros(n), np.zeros(n), np.sign(z)]))
    else:
        nrm = rng.normal(size=(n, 3))
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        q = nrm * s[0]
    T = prim.object_from_shape
    return q @ T[:3, :3].T + T[:3, 3], nrm @ T[:3, :3].T


def sample_surface(obj: ObjectSpec, n: int, *, seed: int | np.random.Generator = 0,
                   world_from_object=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(points (k, 3), normals (k, 3), part (k,) int)`` on the outer surface.

    About ``n`` samples are drawn by area over all primitives; those inside
    another primitive (hidden faces) are dropped, so ``k <= n``. Object frame,
    or world frame with ``world_from_object``.
    """
    rng = np.random.default_rng(seed)
    owner, prims = obj.primitives()
    areas = np.array([p.area for p in prims])
    counts = rng.multinomial(n, areas / areas.sum())
    pts, nrms, part = [], [], []
    for i, (p, c) in enumerate(zip(prims, counts, strict=True)):
        if c:
            q, nn = sample_primitive(p, int(c), rng)
            pts.append(q)
            nrms.append(nn)
            part.append(np.full(int(c), owner[i]))
    pts, nrms, part = np.concatenate(pts), np.concatenate(nrms), np.concatenate(part)
    # a point just off the surface along its normal must be outside every primitive,
    # else the face is hidden (inside another primitive, or pressed against one)
    probe = pts + 1e-4 * nrms
    keep = union_sdf(prims, probe) > 0.0
    pts, nrms, part = pts[keep], nrms[keep], part[keep]
    if world_from_object is not None:
        T = check_pose(world_from_object, "world_from_object")
        pts, nrms = pts @ T[:3, :3].T + T[:3, 3], nrms @ T[:3, :3].T
    return pts, nrms, part
