"""Supervoxel over-segmentation in the spirit of VCCS (Papon et al., 2013).

The cloud is voxelised at ``voxel_resolution``; voxels are joined by 26-
neighbour adjacency; seeds are taken on a ``seed_resolution`` grid; regions grow
by flow through the adjacency graph. Instead of VCCS's iterative breadth-first
expansion (whose result in PCL depends on hash-map order, a known source of
non-determinism), every voxel goes to the seed with the smallest *path* cost
through the graph, the cost of an edge being the VCCS distance between the two
voxels

    D = sqrt(wc Dc^2 / m^2 + ws Ds^2 / (3 Rseed^2) + wn Dn^2)

(Dc: RGB distance, Ds: centroid distance in m, Dn: angle between the
normals over pi/2). VCCS uses ``1 - |cos|`` against the supervoxel centre; for a
cost summed along a path, an angle adds up to the same total however blurred
the edge is, whereas ``1 - cos`` of small steps nearly vanishes. One
multi-source Dijkstra run does this for all voxels at once. Because each
voxel inherits the seed of its predecessor on a shortest path, every region is
connected in the voxel graph, every point belongs to exactly one region (the
paper's partition constraints, eq. 8) and the result depends only on the input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_colors, check_points
from fgrasp_core.tolerances import DIVISION_FLOOR

from .params import SUPERVOXELS

if TYPE_CHECKING:
    from scipy import sparse

__all__ = ["Supervoxels", "supervoxels", "voxel_adjacency"]

# The 26 neighbour offsets of a voxel (all of {-1, 0, 1}^3 except the centre).
_OFFSETS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                     if (i, j, k) != (0, 0, 0)], dtype=np.int64)
# Keeps zero-cost edges (identical neighbouring voxels) from reading as "no edge".
_EDGE_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class Supervoxels:
    """A partition of a cloud into connected regions.

    Attributes
    ----------
    labels : (n,) int64
        Region of every point, ``0 .. n_regions - 1``.
    point_voxel : (n,) int64
        Voxel of every point.
    voxel_labels : (v,) int64
        Region of every voxel.
    voxel_xyz : (v, 3) float64
        Voxel centroids (m).
    voxel_rgb : (v, 3) float64
        Mean voxel colours in [0, 1].
    voxel_normals : (v, 3) float64
        Unit voxel normals (sign arbitrary).
    adjacency : (v, v) scipy.sparse.csr_matrix
        26-neighbour voxel graph weighted by the VCCS distance.
    seeds : (n_regions,) int64
        Seed voxel of each region.
    """

    labels: np.ndarray
    point_voxel: np.ndarray
    voxel_labels: np.ndarray
    voxel_xyz: np.ndarray
    voxel_rgb: np.ndarray
    voxel_normals: np.ndarray
    adjacency: sparse.csr_matrix
    seeds: np.ndarray

    @property
    def n_regions(self) -> int:
        """Number of regions."""
        return len(self.seeds)


def _voxelise(xyz: np.ndarray, resolution: float):
    """Return (sorted linear voxel keys, point->voxel inverse, grid dims)."""
    ijk = np.floor((xyz - xyz.min(axis=0)) / resolution).astype(np.int64) + 1
    dims = ijk.max(axis=0) + 2  # one empty layer each side: offsets never wrap
    lin = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    keys, inverse = np.unique(lin, return_inverse=True)
    return keys, inverse.ravel(), dims


def voxel_adjacency(keys: np.ndarray, dims: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the 26-neighbour voxel pairs ``(i, j)`` (both directions).

    Parameters
    ----------
    keys : (v,) int64
        Sorted linear voxel keys of a grid of shape ``dims`` padded by one.
    dims : (3,) int64

    Returns
    -------
    i, j : (e,) int64
        Voxel indices of each directed edge, sorted by ``i`` then ``j`` (the
        order of a CSR matrix, so one can be built without sorting).
    """
    steps = np.sort((_OFFSETS[:, 0] * dims[1] + _OFFSETS[:, 1]) * dims[2] + _OFFSETS[:, 2])
    nb = keys[:, None] + steps[None, :]                       # (v, 26), ascending per row
    pos = np.minimum(np.searchsorted(keys, nb), len(keys) - 1)
    found = keys[pos] == nb
    src = np.broadcast_to(np.arange(len(keys))[:, None], nb.shape)
    return src[found], pos[found]


def _csr(i: np.ndarray, j: np.ndarray, data: np.ndarray, v: int):
    """Build a (v, v) CSR matrix from edges already in CSR order."""
    from scipy import sparse

    indptr = np.zeros(v + 1, np.int64)
    np.cumsum(np.bincount(i, minlength=v), out=indptr[1:])
    return sparse.csr_matrix((data, j, indptr), shape=(v, v))


def _voxel_normals(rel: np.ndarray, inverse: np.ndarray, counts: np.ndarray,
                   i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Return (v, 3) unit normals from PCA of each voxel and its 26 neighbours."""
    v = len(counts)
    iu, ju = np.triu_indices(3)
    s1 = np.stack([np.bincount(inverse, rel[:, a], v) for a in range(3)], axis=1)
    s2 = np.stack([np.bincount(inverse, rel[:, a] * rel[:, b], v) for a, b in zip(iu, ju,
                                                                                 strict=True)],
                  axis=1)
    nbr = _csr(i, j, np.ones(len(i)), v)
    n1, n2 = s1 + nbr @ s1, s2 + nbr @ s2
    cnt = counts + nbr @ counts.astype(np.float64)
    mean = n1 / cnt[:, None]
    cov = np.empty((v, 3, 3))
    cov[:, iu, ju] = n2 / cnt[:, None] - mean[:, iu] * mean[:, ju]
    cov[:, ju, iu] = cov[:, iu, ju]
    _, vecs = np.linalg.eigh(cov)
    return vecs[:, :, 0]


def supervoxels(xyz, rgb, normals=None, *,
                voxel_resolution: float = SUPERVOXELS.voxel_resolution,
                seed_resolution: float = SUPERVOXELS.seed_resolution,
                color_importance: float = SUPERVOXELS.color_importance,
                spatial_importance: float = SUPERVOXELS.spatial_importance,
                normal_importance: float = SUPERVOXELS.normal_importance,
                color_scale: float = SUPERVOXELS.color_scale,
                min_seed_voxels: int = SUPERVOXELS.min_seed_voxels) -> Supervoxels:
    """Return a VCCS-style supervoxel partition of a coloured cloud.

    Parameters
    ----------
    xyz : (n, 3) float
        Points in metres.
    rgb : (n, 3) float
        Colours in [0, 1].
    normals : (n, 3) float or None
        Point normals; estimated per voxel by PCA over its 26-neighbourhood
        when None.
    voxel_resolution : float
        Voxel edge in m (paper: 0.005-0.008).
    seed_resolution : float
        Seed grid edge ``Rseed`` in m (paper: 0.03-0.1).
    color_importance, spatial_importance, normal_importance : float
        ``wc, ws, wn`` of the VCCS distance.
    color_scale : float
        ``m``, the RGB distance counted as one unit of colour difference.
    min_seed_voxels : int
        A seed cell with fewer occupied voxels gets no seed (as VCCS drops
        seeds in sparse, noisy places); each connected piece of the voxel graph
        still gets at least one seed.

    Returns
    -------
    Supervoxels
    """
    from scipy.sparse import csgraph

    xyz = check_points(xyz, "xyz")
    rgb = check_colors(rgb, "rgb", n=len(xyz))
    if not (voxel_resolution > 0 and seed_resolution >= voxel_resolution):
        raise InputError(f"need 0 < voxel_resolution <= seed_resolution, got "
                         f"{voxel_resolution}, {seed_resolution}", field="voxel_resolution",
                         code="range")
    if min(color_importance, spatial_importance, normal_importance) < 0 or color_scale <= 0:
        raise InputError("importances must be >= 0 and color_scale > 0",
                         field="color_importance", code="range")
    keys, inverse, dims = _voxelise(xyz, voxel_resolution)
    v = len(keys)
    counts = np.bincount(inverse, minlength=v)
    rel = xyz - xyz.mean(axis=0)
    vox_rel = np.stack([np.bincount(inverse, rel[:, a], v) for a in range(3)], axis=1)
    vox_rel /= counts[:, None]
    vox_rgb = np.stack([np.bincount(inverse, rgb[:, a], v) for a in range(3)], axis=1)
    vox_rgb /= counts[:, None]
    i, j = voxel_adjacency(keys, dims)
    if normals is None:
        vox_n = _voxel_normals(rel, inverse, counts, i, j)
    else:
        nrm = check_array(normals, "normals", (len(xyz), 3))
        vox_n = np.stack([np.bincount(inverse, nrm[:, a], v) for a in range(3)], axis=1)
    vox_n /= np.maximum(np.linalg.norm(vox_n, axis=1), DIVISION_FLOOR)[:, None]

    # einsum row dot products: numpy's .sum(axis=1) over 3 columns is much slower
    d = vox_rgb[i] - vox_rgb[j]
    dc2 = np.einsum("ij,ij->i", d, d)
    d = vox_rel[i] - vox_rel[j]
    ds2 = np.einsum("ij,ij->i", d, d)
    cos = np.abs(np.einsum("ij,ij->i", vox_n[i], vox_n[j]))
    dn = np.arccos(np.minimum(cos, 1.0)) / (np.pi / 2)
    w = np.sqrt(color_importance * dc2 / color_scale**2
                + spatial_importance * ds2 / (3.0 * seed_resolution**2)
                + normal_importance * dn**2) + _EDGE_EPS
    graph = _csr(i, j, w, v)

    seeds = _seeds(vox_rel, seed_resolution, min_seed_voxels)
    n_comp, comp = csgraph.connected_components(graph, directed=False)
    has_seed = np.zeros(n_comp, bool)
    has_seed[comp[seeds]] = True
    if not has_seed.all():
        # The first voxel (in key order) of each unseeded piece seeds it.
        first = np.unique(comp, return_index=True)[1]
        seeds = np.sort(np.concatenate([seeds, first[~has_seed]]))
    _, _, sources = csgraph.dijkstra(graph, directed=False, indices=seeds, min_only=True,
                                     return_predecessors=True)
    region_of_seed = np.full(v, -1, np.int64)
    region_of_seed[seeds] = np.arange(len(seeds))
    vox_labels = region_of_seed[sources]
    return Supervoxels(labels=vox_labels[inverse], point_voxel=inverse.astype(np.int64),
                       voxel_labels=vox_labels, voxel_xyz=vox_rel + xyz.mean(axis=0),
                       voxel_rgb=vox_rgb, voxel_normals=vox_n, adjacency=graph,
                       seeds=seeds.astype(np.int64))


def _seeds(vox_xyz: np.ndarray, seed_resolution: float, min_voxels: int) -> np.ndarray:
    """Return seed voxels (sorted): per occupied seed cell the voxel nearest its centre.

    Cells with fewer than ``min_voxels`` voxels get none. A surface lying along
    a cell boundary would get two seeds a hair apart (one per side), so seeds
    closer than ``seed_resolution / 2`` are thinned, the seed of the fuller cell
    winning (ties: lower voxel index).
    """
    from scipy.spatial import cKDTree

    cell = np.floor(vox_xyz / seed_resolution)
    centre = (cell + 0.5) * seed_resolution
    d2 = ((vox_xyz - centre) ** 2).sum(axis=1)
    c = (cell - cell.min(axis=0)).astype(np.int64)
    cdims = c.max(axis=0) + 1
    _, cell_id, cell_count = np.unique((c[:, 0] * cdims[1] + c[:, 1]) * cdims[2] + c[:, 2],
                                       return_inverse=True, return_counts=True)
    cell_id = cell_id.ravel()
    order = np.lexsort((np.arange(len(d2)), d2, cell_id))
    first = order[np.r_[True, cell_id[order][1:] != cell_id[order][:-1]]]
    count = cell_count[cell_id[first]]
    keep = count >= min_voxels
    cand, count = first[keep], count[keep]
    if len(cand) < 2:
        return np.sort(cand)
    rank = np.lexsort((cand, -count))          # fullest cell first
    cand = cand[rank]
    near = cKDTree(vox_xyz[cand]).query_ball_point(vox_xyz[cand], r=0.5 * seed_resolution)
    suppressed = np.zeros(len(cand), bool)
    kept = np.zeros(len(cand), bool)
    for i in range(len(cand)):  # one pass over seeds (hundreds), not over points
        if not suppressed[i]:
            kept[i] = True
            suppressed[near[i]] = True
    return np.sort(cand[kept])
