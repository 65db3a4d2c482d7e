"""The zero level set of a grid function as a triangle mesh (naive surface nets, numpy).

Surface nets (Gibson 1998) put one vertex in every grid cell the surface
crosses, at the mean of the points where the surface cuts the cell's edges
(linear interpolation along each edge), and one quad for every grid edge the
surface cuts, joining the four cells around that edge. Compared with marching
cubes it needs no case table, gives about half the faces for the same grid,
and its faces are better shaped; every edge of the result is shared by two
faces except at the grid's border. Quads are split along their shorter
diagonal, and oriented so that face normals point from the inside
(``values > 0``) to the outside.
"""

from __future__ import annotations

import numpy as np

from .grid_poisson import PoissonGrid

__all__ = ["surface_nets"]


def surface_nets(grid: PoissonGrid) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(vertices (v, 3) float64 m, faces (f, 3) int64)`` of ``grid``'s zero level set.

    Faces wind counter-clockwise seen from outside (``values <= 0``), so
    their right-hand normals point out of the solid. Empty arrays when the
    grid has no sign change.
    """
    F = grid.values
    inside = F > 0.0
    dims = np.array(F.shape, dtype=np.int64)
    cdims = dims - 1                                   # cells per axis
    n_cells = int(np.prod(cdims))
    touch_cell, touch_point, edges = [], [], []
    for axis in range(3):
        lo_sl = [slice(None)] * 3
        hi_sl = [slice(None)] * 3
        lo_sl[axis], hi_sl[axis] = slice(0, -1), slice(1, None)
        a, b = F[tuple(lo_sl)], F[tuple(hi_sl)]
        cut = inside[tuple(lo_sl)] != inside[tuple(hi_sl)]
        node = np.argwhere(cut)                        # start node of each cut edge
        fa, fb = a[cut], b[cut]
        t = fa / (fa - fb)
        point = node.astype(np.float64)
        point[:, axis] += t
        o1, o2 = (axis + 1) % 3, (axis + 2) % 3        # o1 x o2 = axis
        quad = np.empty((len(node), 4), dtype=np.int64)
        valid = np.ones(len(node), dtype=bool)
        # the four cells around the edge, counter-clockwise seen from +axis
        for c, (d1, d2) in enumerate(((1, 1), (0, 1), (0, 0), (1, 0))):
            cell = node.copy()
            cell[:, o1] -= d1
            cell[:, o2] -= d2
            ok = ((cell >= 0) & (cell < cdims)).all(axis=1)
            lin = (cell[:, 0] * cdims[1] + cell[:, 1]) * cdims[2] + cell[:, 2]
            lin[~ok] = 0
            quad[:, c] = lin
            valid &= ok
            touch_cell.append(lin[ok])
            touch_point.append(point[ok])
        # inside at the start node: the surface's outward normal is +axis
        flip = ~inside[tuple(lo_sl)][cut]
        quad[flip] = quad[flip][:, ::-1]
        edges.append(quad[valid])
    cells = np.concatenate(touch_cell)
    if len(cells) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    points = np.concatenate(touch_point)
    used, vid_of_touch = np.unique(cells, return_inverse=True)
    cnt = np.bincount(vid_of_touch)
    mean = np.stack([np.bincount(vid_of_touch, points[:, j]) for j in range(3)], axis=1)
    vid = np.full(n_cells, -1, dtype=np.int64)
    vid[used] = np.arange(len(used))
    vertices = grid.origin + grid.cell * (mean / cnt[:, None])
    quads = vid[np.concatenate(edges)]
    # split each quad along its shorter diagonal
    p = vertices[quads]
    d02 = np.einsum("ij,ij->i", p[:, 0] - p[:, 2], p[:, 0] - p[:, 2])
    d13 = np.einsum("ij,ij->i", p[:, 1] - p[:, 3], p[:, 1] - p[:, 3])
    short02 = d02 <= d13
    tri_a = np.where(short02[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
    tri_b = np.where(short02[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
    return vertices, np.concatenate([tri_a, tri_b])
