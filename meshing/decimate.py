"""Quadric edge-collapse decimation of a triangle mesh to a target face count.

Garland and Heckbert's quadric error metric, through fast-simplification
(Fast-Quadric-Mesh-Simplification, MIT): ~10 ms for 20k -> 4k faces, with a
tiny import. Collapses go first where the surface is flat, so the faces that
remain sit where it bends; orientation is kept. Per-face values are not
carried through here: :func:`meshing.reconstruct.reconstruct` transfers friction
onto the decimated faces from the points afterwards, so decimation never blurs
a friction edge.
"""

from __future__ import annotations

import numpy as np

__all__ = ["decimate", "remove_degenerate"]

#: Faces with less area than this (m^2) are dropped after decimation.
MIN_FACE_AREA = 1e-16
# Decimation passes at most, and how far above the target a result may stay.
_MAX_PASSES = 3
_TOLERANCE = 1.05


def remove_degenerate(vertices: np.ndarray, faces: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Return the mesh without zero-area or repeated-index faces and unreferenced vertices."""
    tri = vertices[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    ok = (area2 > 2.0 * MIN_FACE_AREA) & (faces[:, 0] != faces[:, 1]) \
        & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    faces = faces[ok]
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces]


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(vertices (v, 3) float64, faces (f, 3) int64)`` decimated to about ``target``
    faces; the input unchanged when it has no more than ``target`` faces.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    target : int
        Faces wanted (>= 4). The result may have a few more (collapses that
        would fold a face over are refused) or fewer (degenerate faces dropped).
    """
    if len(faces) <= target:
        return vertices, faces
    import fast_simplification  # small C++ extension, loaded only to decimate

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    # one call stops short of reductions much beyond ~40x (its iteration limit):
    # a second pass from where it stopped gets there
    for _ in range(_MAX_PASSES):
        if len(f) <= _TOLERANCE * target:
            break
        v, f = fast_simplification.simplify(v, f, target_reduction=1.0 - target / len(f))
        v, f = remove_degenerate(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64))
    return v, f
