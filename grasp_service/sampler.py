"""Antipodal contact sampling on a FrictionMesh with per-contact friction cones.

Stage by stage, each counting what it rejects:

1. ``n`` surface points, area-weighted, each with its face's outward normal.
2. From each point a ray into the object, drawn uniformly over the solid angle
   of that contact's own friction cone (half-angle ``atan(mu_1)``).
3. The second contact is where the ray leaves the object (embree; hits on
   the starting face are filtered by face index): its first exit (a finger
   reaching into a cavity, as in a rim pinch) and, as a second candidate,
   its outermost exit within the hand's reach (fingers closing from outside
   across the whole object). Rays that leave through no face (holes in a
   non-watertight mesh) are rejected: ``ray_escaped``.
4. Both contacts must hold the closing line inside their own cones:
   ``outside_cone``.
5. The distance between them must fit the hand: ``width``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgrasp_core.tolerances import COMPARISON_SLACK, DIVISION_FLOOR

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
        Candidates rejected at each stage.
    n_candidates : int
        Contact pairs considered: one per sample, plus one per distinct
        outermost exit; ``n_candidates == sum(rejections) + len(width)``.
    """

    points: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    mu: np.ndarray
    width: np.ndarray
    rejections: dict[str, int]
    n_candidates: int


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


def _exits(mesh, origins, directions, start_faces, reach: float):
    """Return, per ray, its first exit and its outermost exit within ``reach``.

    Hits on the ray's own starting face are filtered by face index. An exit is
    a hit whose face normal points along the ray. The first exit is where a
    finger reaching into a cavity would touch (a rim or wall pinch); the
    outermost exit within ``reach`` is where a finger closing from outside
    would touch (a pinch across the whole object).

    Returns
    -------
    first_face, outer_face : (n,) int
        -1 where there is none; ``outer_face`` is -1 also where it is the first exit.
    first_loc, outer_loc : (n, 3) float
    """
    n = len(origins)
    first_face = np.full(n, -1, dtype=np.int64)
    outer_face = np.full(n, -1, dtype=np.int64)
    first_loc = np.zeros((n, 3))
    outer_loc = np.zeros((n, 3))
    tri, ray, loc = mesh.ray.intersects_id(origins, directions, multiple_hits=True,
                                           max_hits=8, return_locations=True)
    if len(tri) == 0:
        return first_face, first_loc, outer_face, outer_loc
    dist = np.einsum("ij,ij->i", loc - origins[ray], directions[ray])
    exiting = np.einsum("ij,ij->i", mesh.face_normals[tri], directions[ray]) > 0
    keep = (tri != start_faces[ray]) & (dist > _SELF_HIT_DISTANCE) & exiting
    tri, ray, loc, dist = tri[keep], ray[keep], loc[keep], dist[keep]
    if len(tri) == 0:
        return first_face, first_loc, outer_face, outer_loc
    order = np.lexsort((dist, ray))
    tri, ray, loc, dist = tri[order], ray[order], loc[order], dist[order]
    starts = np.r_[True, ray[1:] != ray[:-1]]
    first_face[ray[starts]] = tri[starts]
    first_loc[ray[starts]] = loc[starts]
    # outermost exit within reach: the last in sorted order with dist <= reach
    inside = dist <= reach
    r_in, t_in, l_in = ray[inside], tri[inside], loc[inside]
    if len(r_in):
        ends = np.r_[r_in[1:] != r_in[:-1], True]
        outer_face[r_in[ends]] = t_in[ends]
        outer_loc[r_in[ends]] = l_in[ends]
    same = outer_face == first_face
    outer_face[same] = -1
    return first_face, first_loc, outer_face, outer_loc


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
    first_f, first_p, outer_f, outer_p = _exits(mesh, p1 + _RAY_START_OFFSET * d, d, f1,
                                                max_width)
    rejections["ray_escaped"] = int((first_f < 0).sum())
    # One candidate per first exit, one more per distinct outermost exit.
    src = np.r_[np.flatnonzero(first_f >= 0), np.flatnonzero(outer_f >= 0)]
    f2 = np.r_[first_f[first_f >= 0], outer_f[outer_f >= 0]]
    p2 = np.concatenate([first_p[first_f >= 0], outer_p[outer_f >= 0]])
    p1, f1, n1_in, mu1 = p1[src], f1[src], n1_in[src], mu1[src]

    n2_in = -outward[f2]
    mu2 = contact_mu_of_faces[f2]
    axis = p2 - p1
    width = np.linalg.norm(axis, axis=1)
    u = axis / np.maximum(width, DIVISION_FLOOR)[:, None]
    # Finger 1 pushes along +u at p1, finger 2 along -u at p2.
    cos1 = np.einsum("ij,ij->i", u, n1_in)
    cos2 = np.einsum("ij,ij->i", -u, n2_in)
    in_cone = ((cos1 >= np.cos(np.arctan(mu1)) - COMPARISON_SLACK)
               & (cos2 >= np.cos(np.arctan(mu2)) - COMPARISON_SLACK))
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
        n_candidates=int(n_samples + (outer_f >= 0).sum()),
    )
