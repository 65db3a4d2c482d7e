"""Synthetic point clouds with known surfaces and two-material friction, for meshing tests.

Each builder returns ``(PointCloud, truth)`` where ``truth`` has the exact
signed-distance function of the sampled solid, the material boundary height
and the per-material values, so reconstructions can be scored against it.
Points carry a little Gaussian noise (real sensors do, and Qhull rejects
exactly co-spherical input).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from friction_model.pointcloud import PointCloud

TOP = (1.0, 0.01)      # (mu, mu_var) above the boundary: rubber
BOTTOM = (0.2, 0.04)   # below: smooth plastic


@dataclass(frozen=True)
class Truth:
    sdf: object            # callable (m, 3) -> (m,) signed distance (m), < 0 inside
    boundary_z: float      # material boundary height (m)
    lo: np.ndarray         # true solid's bounds (m)
    hi: np.ndarray
    center: np.ndarray


def _friction(xyz: np.ndarray, boundary_z: float) -> tuple[np.ndarray, np.ndarray]:
    top = xyz[:, 2] > boundary_z
    return np.where(top, TOP[0], BOTTOM[0]), np.where(top, TOP[1], BOTTOM[1])


def _cloud(xyz: np.ndarray, boundary_z: float, rng, noise: float,
           normals: np.ndarray | None = None) -> PointCloud:
    mu, var = _friction(xyz, boundary_z)
    xyz = xyz + rng.normal(scale=noise, size=xyz.shape)
    return PointCloud(xyz, np.full((len(xyz), 3), 0.5), normals,
                      extra={"mu": mu, "mu_var": var})


def sphere_cloud(n: int = 3000, *, radius: float = 0.05, seed: int = 0, noise: float = 1e-4,
                 with_normals: bool = False, visible_above: float | None = None):
    """Sphere of ``radius`` resting on z = 0; top half rubber, bottom half plastic.

    ``visible_above`` keeps only points above that height (a camera's view of
    an object on a table).
    """
    rng = np.random.default_rng(seed)
    c = np.array([0.0, 0.0, radius])
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    xyz = c + radius * u
    keep = np.ones(n, bool) if visible_above is None else xyz[:, 2] > visible_above
    xyz, u = xyz[keep], u[keep]
    cloud = _cloud(xyz, radius, rng, noise, u if with_normals else None)
    truth = Truth(lambda p: np.linalg.norm(p - c, axis=1) - radius, radius,
                  c - radius, c + radius, c)
    return cloud, truth


def _box_sdf(size: np.ndarray, c: np.ndarray):
    half = size / 2

    def sdf(p):
        q = np.abs(p - c) - half
        return (np.linalg.norm(np.maximum(q, 0.0), axis=1)
                + np.minimum(q.max(axis=1), 0.0))
    return sdf


def box_cloud(n: int = 4000, *, size=(0.06, 0.04, 0.08), seed: int = 0, noise: float = 1e-4,
              bottom_seen: bool = False):
    """Box standing on z = 0, sampled on its faces (not the bottom unless
    ``bottom_seen``); material boundary at half height."""
    rng = np.random.default_rng(seed)
    a = np.asarray(size, float)
    faces = [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1)] + ([(2, -1)] if bottom_seen else [])
    areas = np.array([np.prod(np.delete(a, ax)) for ax, _ in faces])
    counts = rng.multinomial(n, areas / areas.sum())
    parts = []
    for (ax, s), k in zip(faces, counts, strict=True):
        p = rng.uniform(-0.5, 0.5, (k, 3)) * a
        p[:, ax] = s * a[ax] / 2
        parts.append(p)
    c = np.array([0.0, 0.0, a[2] / 2])
    xyz = np.vstack(parts) + c
    cloud = _cloud(xyz, a[2] / 2, rng, noise)
    return cloud, Truth(_box_sdf(a, c), a[2] / 2, c - a / 2, c + a / 2, c)


def cylinder_cloud(n: int = 4000, *, radius: float = 0.03, height: float = 0.09, seed: int = 0,
                   noise: float = 1e-4):
    """Closed cylinder standing on z = 0 (axis z), all surfaces sampled by area."""
    rng = np.random.default_rng(seed)
    side, cap = 2 * np.pi * radius * height, np.pi * radius ** 2
    k_side, k_top, k_bot = rng.multinomial(n, np.array([side, cap, cap]) / (side + 2 * cap))
    th = rng.uniform(0, 2 * np.pi, k_side)
    p_side = np.column_stack([radius * np.cos(th), radius * np.sin(th),
                              rng.uniform(0, height, k_side)])

    def disc(k, z):
        r = radius * np.sqrt(rng.uniform(0, 1, k))
        t = rng.uniform(0, 2 * np.pi, k)
        return np.column_stack([r * np.cos(t), r * np.sin(t), np.full(k, z)])

    xyz = np.vstack([p_side, disc(k_top, height), disc(k_bot, 0.0)])
    c = np.array([0.0, 0.0, height / 2])

    def sdf(p):
        d_r = np.hypot(p[:, 0], p[:, 1]) - radius
        d_z = np.abs(p[:, 2] - c[2]) - height / 2
        out = np.hypot(np.maximum(d_r, 0), np.maximum(d_z, 0))
        return out + np.minimum(np.maximum(d_r, d_z), 0.0)

    cloud = _cloud(xyz, height / 2, rng, noise)
    lo = np.array([-radius, -radius, 0.0])
    return cloud, Truth(sdf, height / 2, lo, np.array([radius, radius, height]), c)


def camera_view_of(fmesh, cameras, n: int = 30000, *, seed: int = 0, noise: float = 2e-4,
                   with_truth: bool = False):
    """Points of a FrictionMesh's surface that some camera sees, with the face mu/var.

    Samples ``n`` surface points, keeps those facing a camera and not hidden
    from it (embree ray test), adds noise. Returns a PointCloud with
    ``extra['mu']``, ``extra['mu_var']``, ``extra['view']`` (the first camera
    that sees each point) and the cameras as its ``viewpoints``; with
    ``with_truth`` also the true outward normal of each point.
    """
    import trimesh

    rng = np.random.default_rng(seed)
    m = fmesh.mesh
    pts, fid = trimesh.sample.sample_surface(m, n, seed=seed)
    cameras = np.atleast_2d(np.asarray(cameras, dtype=np.float64))
    seen = np.zeros(len(pts), bool)
    view = np.full(len(pts), -1, dtype=np.int32)
    for k, cam in enumerate(cameras):
        d = cam - pts
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        facing = np.einsum("ij,ij->i", m.face_normals[fid], d) > 0.05
        _, ray_idx, _ = m.ray.intersects_location(pts + 1e-5 * d, d, multiple_hits=False)
        hidden = np.zeros(len(pts), bool)
        hidden[ray_idx] = True
        view[(facing & ~hidden) & ~seen] = k
        seen |= facing & ~hidden
    xyz = pts[seen] + rng.normal(scale=noise, size=(int(seen.sum()), 3))
    cloud = PointCloud(xyz, np.full((len(xyz), 3), 0.5),
                       extra={"mu": fmesh.face_mu[fid[seen]],
                              "mu_var": fmesh.face_mu_var[fid[seen]], "view": view[seen]},
                       viewpoints=cameras)
    return (cloud, m.face_normals[fid[seen]]) if with_truth else cloud
