"""Antipodal contact sampling on a FrictionMesh with per-contact friction cones.

Stage by stage, each counting what it rejects:

1. ``n`` surface points, area-weighted, each with its face's outward normal.
2. From each point a ray into the object, drawn uniformly over the solid angle
   of that contact's own friction cone (half-angle ``atan(mu_1)``).
3. The second contact is the ray's first exit through the surface (embree);
   hits on the starting face are filtered by face index. Rays that leave
   through no face (holes in a non-watertight mesh) are rejected:
   ``ray_escaped``.
4. Both contacts must hold the closing line inside their own cones:
   ``outside_cone``.
5. The distance between them must fit the hand: ``width``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .quality import tangent_frames

__all__ = ["ContactPairs", "sample_surface", "sample_antipodal_pairs"]

# Rays start this far inside the surface so the starting face is behind them.
_RAY_START_OFFSET = 1e-6
# Hits closer than this to the start (m) are self-hits of the starting face.
_SELF_HIT_DISTANCE = 1e-5


@dataclass(frozen=True, eq=False)
class ContactPairs:
    """Antipodal contact pairs that passed the cone and width tests.

    Attributes
    ----------
    points : (b, 2, 3) float
        Contact points, metres.
    normals : (b, 2, 3) float
        Inward unit normals at the contacts.
    faces : (b, 2) int
        Mesh face of each contact.
    mu : (b, 2) float
        Friction used at each contact (after the friction mode).
    width : (b,) float
        Distance between the contacts, metres.
    rejections : dict of str -> int
        Samples rejected at each stage.
    """

    points: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    mu: np.ndarray
    width: np.ndarray
    rejections: dict[str, int]


def sample_surface(mesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Return ``n`` area-weighted points on ``mesh`` and their faces.

    Returns
    -------
    points : (n, 3) float
    faces : (n,) int
    """
    area = mesh.area_faces
    cdf = np.cumsum(area)
    faces = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right")
    faces = np.minimum(faces, len(area) - 1)
    tri = mesh.triangles[faces]
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    points = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
    return points, faces


def _directions_in_cone(axis: np.ndarray, half_angle: np.ndarray,
                        rng: np.random.Generator) -> np.ndarray:
    """Return unit directions uniform over the solid angle of cones about ``axis`` (n, 3)."""
    n = len(axis)
    cos_max = np.cos(half_angle)
    cos_t = 1.0 - rng.random(n) * (1.0 - cos_max)
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t**2))
    phi = rng.random(n) * 2.0 * np.pi
    t1, t2 = tangent_frames(axis)
    return (cos_t[:, None] * axis
            + sin_t[:, None] * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2))


def _first_exit(mesh, origins, directions, start_faces):
    """Return the first hit of each ray that is not its own starting face.

    Returns
    -------
    face : (n,) int
        -1 where the ray hit nothing else.
    location : (n, 3) float
    """
    n = len(origins)
    tri, ray, loc = mesh.ray.intersects_id(origins, directions, multiple_hits=True,
                                           max_hits=8, return_locations=True)
    face = np.full(n, -1, dtype=np.int64)
    location = np.zeros((n, 3))
    if len(tri) == 0:
        return face, location
    dist = np.einsum("ij,ij->i", loc - origins[ray], directions[ray])
    keep = (tri != start_faces[ray]) & (dist > _SELF_HIT_DISTANCE)
    tri, ray, loc, dist = tri[keep], ray[keep], loc[keep], dist[keep]
    order = np.lexsort((dist, ray))
    ray_sorted = ray[order]
    first = order[np.r_[True, ray_sorted[1:] != ray_sorted[:-1]]] if len(order) else order
    face[ray[first]] = tri[first]
    location[ray[first]] = loc[first]
    return face, location


def sample_antipodal_pairs(mesh, contact_mu_of_faces: np.ndarray, n_samples: int,
                           rng: np.random.Generator, *, min_width: float,
                           max_width: float) -> ContactPairs:
    """Return antipodal contact pairs whose closing line lies in both friction cones.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        With consistent outward face normals.
    contact_mu_of_faces : (F,) float
        Friction to use at each face (the friction mode already applied).
    n_samples : int
        Surface points to start from.
    rng : numpy.random.Generator
    min_width, max_width : float
        Accepted distance between the contacts, metres.
    """
    rejections = {"ray_escaped": 0, "outside_cone": 0, "width": 0}
    p1, f1 = sample_surface(mesh, n_samples, rng)
    outward = mesh.face_normals
    n1_in = -outward[f1]
    mu1 = contact_mu_of_faces[f1]
    d = _directions_in_cone(n1_in, np.arctan(mu1), rng)
    f2, p2 = _first_exit(mesh, p1 + _RAY_START_OFFSET * d, d, f1)
    hit = f2 >= 0
    rejections["ray_escaped"] = int((~hit).sum())
    p1, f1, n1_in, mu1, d, f2, p2 = p1[hit], f1[hit], n1_in[hit], mu1[hit], d[hit], f2[hit], p2[hit]

    n2_in = -outward[f2]
    mu2 = contact_mu_of_faces[f2]
    axis = p2 - p1
    width = np.linalg.norm(axis, axis=1)
    u = axis / np.maximum(width, 1e-12)[:, None]
    # Finger 1 pushes along +u at p1, finger 2 along -u at p2.
    cos1 = np.einsum("ij,ij->i", u, n1_in)
    cos2 = np.einsum("ij,ij->i", -u, n2_in)
    in_cone = (cos1 >= np.cos(np.arctan(mu1)) - 1e-12) & (cos2 >= np.cos(np.arctan(mu2)) - 1e-12)
    rejections["outside_cone"] = int((~in_cone).sum())
    ok_width = (width >= min_width) & (width <= max_width)
    rejections["width"] = int((in_cone & ~ok_width).sum())
    keep = in_cone & ok_width
    return ContactPairs(
        points=np.stack([p1[keep], p2[keep]], axis=1),
        normals=np.stack([n1_in[keep], n2_in[keep]], axis=1),
        faces=np.stack([f1[keep], f2[keep]], axis=1),
        mu=np.stack([mu1[keep], mu2[keep]], axis=1),
        width=width[keep],
        rejections=rejections,
    )
