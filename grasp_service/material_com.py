"""Centre-of-mass and mass hypotheses from the object's materials.

The robot does not know the density inside what it picks up, but it does know
where its materials are: the estimator splits the object into colour-friction
components, and each face of the mesh carries the component of its nearest
cloud point (``FrictionMesh.face_material``). A hammer's grey head and yellow
shaft are two parts; the density of each is unknown, and may differ by a factor
of forty. So the hypotheses here are not a generic spread about the
uniform-density centre of mass (:func:`grasp_service.object_mass.com_offsets`),
but what the materials allow:

1. **Parts** (:func:`material_parts`): the reconstructed solid, closed by the
   support plane as in :func:`grasp_service.object_mass.estimate_mass`, is
   voxelised on a regular grid of about :data:`DEFAULT_VOXELS` cells in its
   bounding box. A cell is inside where the signed count of faces crossed by the
   vertical ray above its centre (+1 for a face whose normal points up, -1 down)
   is positive: the indicator whose integral is the divergence-theorem volume the
   mass estimate uses (``V = sum_f A_f n_z,f (z_f - z0)``). Each inside cell
   takes the material of the face whose centroid is nearest; each part's volume
   ``V_m`` and centroid ``c_m`` are its cells'.
2. **Densities** (:func:`density_draws`): each hypothesis draws one density per
   part, independently, log-uniform over :data:`DENSITY_PRIOR` =
   [200, 7900] kg/m^3, the range of solid household materials: cork (120-240
   kg/m^3) and softwoods such as pine (350-500) at the light end, carbon steel
   (7850 kg/m^3) at the heavy end (CRC Handbook of Chemistry and Physics,
   "Density of various solids"; the library's own objects cite the same
   handbook values in ``robot_bridge/objects/*.json``). Latin-hypercube draws
   (each part's densities stratified over the prior, the strata paired at
   random) so eight hypotheses cover the range. Chosen from physics, never
   fitted to any object (``benchmarks/tune_hold.py`` reports how they do on the
   tuning and held-out generated objects).
3. **Hypotheses** (:func:`material_hypotheses`): the centre of mass at draw
   ``k`` is ``sum_m rho_km V_m c_m / sum_m rho_km V_m``, a convex combination
   of the parts' centroids; the offset from the mass estimate's uniform centre
   is taken relative to the voxels' own uniform centroid (so equal densities give
   offset zero whatever the grid's discretisation). When neither the mass nor a
   density is given, the same draws give the mass, ``M_k = sum_m rho_km V_m``:
   the hypothesis's weight is scaled by ``M_k / M`` (``M`` the default
   density's mass, which ``hold`` itself uses).

The weight's wrench at a hypothesis, ``(M_k / M) [W ; (c + delta_k) x W]``, is
linear in the offset and in the scale, so :meth:`grasp_service.hold.HoldProblem.certificate`
still bounds every hypothesis from one dual, and p_hold stays exact.
A mesh with no labels, or with one material, gets today's hypotheses (the
generic spread), draw for draw.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fgrasp_core.checks import InputError

if TYPE_CHECKING:
    from meshing.friction_mesh import FrictionMesh

    from .object_mass import MassEstimate

__all__ = ["MaterialParts", "material_parts", "density_draws", "material_hypotheses",
           "check_density_range", "DENSITY_PRIOR", "DEFAULT_VOXELS"]

#: kg/m^3: the range of a part's unknown density, log-uniform (cork ~200 to steel ~7900;
#: the module's docstring cites the handbook values).
DENSITY_PRIOR = (200.0, 7900.0)
#: Cells of the voxel grid in the solid's bounding box (its pitch is the cube root of
#: the box's volume over this): about 2 mm on a hammer, 2.5 mm on a mug.
DEFAULT_VOXELS = 60_000
# The voxels' volume is trusted within this factor of the surface's (else: no parts).
_VOLUME_AGREEMENT = 0.5
# Fewest inside cells for the parts to be used.
_MIN_CELLS = 64
# Parts kept for the meshes planned most recently (a few hundred bytes each).
_PARTS_CACHE_ENTRIES = 64
_PARTS_CACHE: OrderedDict = OrderedDict()
# Column centres sit this fraction of a pitch off the box's corner (never on a vertex).
_GRID_SHIFT = 0.5 + 1.0 / 7.0


@dataclass(frozen=True, eq=False)
class MaterialParts:
    """The reconstructed solid split by material.

    Attributes
    ----------
    label : (M,) int
        Material label of each part (``FrictionMesh.face_material``).
    volume : (M,) float
        m^3.
    centroid : (M, 3) float
        m, mesh frame.
    pitch : float
        m, the voxel grid's.
    """

    label: np.ndarray
    volume: np.ndarray
    centroid: np.ndarray
    pitch: float

    @property
    def uniform_centroid(self) -> np.ndarray:
        """(3,) the parts' centroid at equal densities (m)."""
        return (self.volume @ self.centroid) / self.volume.sum()

    def to_dicts(self) -> list[dict]:
        return [{"material": int(m), "volume_m3": float(v), "centroid": [float(x) for x in c]}
                for m, v, c in zip(self.label, self.volume, self.centroid, strict=True)]


def _inside_cells(tri: np.ndarray, z0: float, lo: np.ndarray, pitch: float,
                  shape: tuple[int, int, int]) -> np.ndarray:
    """Return the ``(nx, ny, nz)`` bool grid of cells inside the solid closed by ``z = z0``."""
    nx, ny, nz = shape
    x0 = lo[0] + _GRID_SHIFT * pitch
    y0 = lo[1] + _GRID_SHIFT * pitch
    # each face's range of column indices under its xy bounding box
    ix0 = np.clip(np.ceil((tri[:, :, 0].min(axis=1) - x0) / pitch), 0, nx).astype(np.int64)
    ix1 = np.clip(np.floor((tri[:, :, 0].max(axis=1) - x0) / pitch), -1, nx - 1).astype(np.int64)
    iy0 = np.clip(np.ceil((tri[:, :, 1].min(axis=1) - y0) / pitch), 0, ny).astype(np.int64)
    iy1 = np.clip(np.floor((tri[:, :, 1].max(axis=1) - y0) / pitch), -1, ny - 1).astype(np.int64)
    cx, cy = np.maximum(ix1 - ix0 + 1, 0), np.maximum(iy1 - iy0 + 1, 0)
    count = cx * cy
    face = np.repeat(np.arange(len(tri)), count)
    start = np.cumsum(count) - count
    local = np.arange(int(count.sum())) - np.repeat(start, count)
    ix = ix0[face] + local // np.maximum(cy[face], 1)
    iy = iy0[face] + local % np.maximum(cy[face], 1)
    qx, qy = x0 + ix * pitch, y0 + iy * pitch
    t = tri[face]
    ax, ay = t[:, 0, 0], t[:, 0, 1]
    bx, by = t[:, 1, 0] - ax, t[:, 1, 1] - ay
    ex, ey = t[:, 2, 0] - ax, t[:, 2, 1] - ay
    det = bx * ey - ex * by                       # twice the signed xy area: > 0 faces up
    px, py = qx - ax, qy - ay
    flat = np.abs(det) <= 1e-18                   # a vertical face: no crossing
    safe = np.where(flat, 1.0, det)
    l1 = (px * ey - ex * py) / safe
    l2 = (bx * py - px * by) / safe
    hit = ~flat & (l1 >= 0) & (l2 >= 0) & (l1 + l2 <= 1)
    zf = t[:, 0, 2] + l1 * (t[:, 1, 2] - t[:, 0, 2]) + l2 * (t[:, 2, 2] - t[:, 0, 2])
    ix, iy, zf, sign = ix[hit], iy[hit], zf[hit], np.sign(det[hit])
    # a crossing at height zf counts for the cells whose centre lies below it
    k = np.clip(np.ceil((zf - z0) / pitch - 0.5), 0, nz).astype(np.int64)
    cnt = np.zeros((nx, ny, nz + 1))
    np.add.at(cnt, (ix, iy, k), sign)
    above = np.cumsum(cnt[..., ::-1], axis=-1)[..., ::-1]   # [i] = sum over k >= i
    return above[..., 1:] > 0.5


def trimesh_sample(tm, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``count`` points uniform by area on ``tm`` ``(count, 3)`` and their faces,
    seeded (the same points for the same mesh)."""
    area = np.asarray(tm.area_faces, dtype=np.float64)
    rng = np.random.default_rng([18, 3])
    face = np.searchsorted(np.cumsum(area) / area.sum(), rng.random(count), side="right")
    face = np.minimum(face, len(area) - 1)
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = np.asarray(tm.triangles, dtype=np.float64)[face]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0]), face


def material_parts(mesh: FrictionMesh, support_z: float, volume: float | None = None, *,
                   voxels: int = DEFAULT_VOXELS) -> MaterialParts | None:
    """Return the parts of the solid of ``mesh`` closed by ``z = support_z``, by material.

    Parameters
    ----------
    mesh : FrictionMesh
        With ``face_material``; metres, outward faces.
    support_z : float
        Height (m) of the closing plane (at or below the mesh's lowest point).
    volume : float, optional
        m^3 the surface encloses (:func:`grasp_service.object_mass.estimate_mass`'s); the
        parts are refused (None) when the voxels' volume is not within a factor 1.5 of it.
    voxels : int
        Cells of the grid in the bounding box (pitch = cube root of its volume / voxels).

    Returns
    -------
    MaterialParts or None
        None: no labels, fewer than :data:`_MIN_CELLS` inside cells, or a voxel volume
        far from ``volume`` (a surface the vertical-ray test cannot close).
    """
    if mesh.face_material is None:
        return None
    if isinstance(voxels, bool) or not isinstance(voxels, int | np.integer) \
            or not 1000 <= voxels <= 5_000_000:
        raise InputError(f"voxels: must be an integer in [1000, 5000000], got {voxels!r}",
                         field="voxels", code="range")
    from .planning_cache import mesh_key

    # a service plans one mesh many times (every ranking of a request, every request on a
    # stored object): the parts are computed once per geometry, labels, plane and grid
    key = (mesh_key(mesh.mesh.vertices, mesh.mesh.faces),
           hashlib.blake2b(mesh.face_material.tobytes(), digest_size=16).hexdigest(),
           float(support_z), None if volume is None else float(volume), int(voxels))
    if key in _PARTS_CACHE:
        _PARTS_CACHE.move_to_end(key)
        return _PARTS_CACHE[key]
    parts = _material_parts(mesh, support_z, volume, int(voxels))
    _PARTS_CACHE[key] = parts
    while len(_PARTS_CACHE) > _PARTS_CACHE_ENTRIES:
        _PARTS_CACHE.popitem(last=False)
    return parts


def _material_parts(mesh, support_z, volume, voxels):
    tm = mesh.mesh
    tri = np.asarray(tm.triangles, dtype=np.float64)
    lo = np.asarray(tm.bounds[0], dtype=np.float64).copy()
    hi = np.asarray(tm.bounds[1], dtype=np.float64)
    z0 = min(float(support_z), float(lo[2]))
    lo[2] = z0
    size = np.maximum(hi - lo, 1e-6)
    pitch = float(np.cbrt(np.prod(size) / int(voxels)))
    shape = tuple(int(max(1, math.ceil(s / pitch))) for s in size)
    inside = _inside_cells(tri, z0, lo, pitch, shape)
    n_in = int(inside.sum())
    v_cells = n_in * pitch ** 3
    if n_in < _MIN_CELLS or (volume is not None and volume > 0 and not
                             (1 - _VOLUME_AGREEMENT) * volume <= v_cells
                             <= volume / (1 - _VOLUME_AGREEMENT)):
        return None
    # each cell takes the material of the nearest surface cell: the cells that hold points
    # of a dense, seeded sample of the surface (about four a cell's face area, and every
    # face's centroid), labelled by their faces; nearest by the grid's Euclidean distance
    # transform (a face centroid alone would be far from much of a large face's area)
    from scipy.ndimage import distance_transform_edt

    n_sample = int(min(400_000, max(4 * len(tri), 4 * float(tm.area) / pitch ** 2)))
    where, face = trimesh_sample(tm, n_sample)
    where = np.concatenate([np.asarray(tm.triangles_center), where])
    face = np.concatenate([np.arange(len(tri)), face])
    origin = np.array([lo[0] + _GRID_SHIFT * pitch, lo[1] + _GRID_SHIFT * pitch,
                       z0 + 0.5 * pitch])
    cell = np.clip(np.rint((where - origin) / pitch).astype(np.int64), 0,
                   np.array(shape) - 1)
    surface_label = np.full(shape, -1, dtype=np.int64)
    surface_label[cell[:, 0], cell[:, 1], cell[:, 2]] = mesh.face_material[face]
    idx = distance_transform_edt(surface_label < 0, return_distances=False,
                                 return_indices=True)
    ii = np.argwhere(inside)
    centres = origin + ii * pitch
    lab = surface_label[tuple(idx[:, ii[:, 0], ii[:, 1], ii[:, 2]])]
    labels, inv, count = np.unique(lab, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    centroid = np.stack([np.bincount(inv, centres[:, a], len(labels)) for a in range(3)],
                        axis=1) / count[:, None]
    return MaterialParts(labels.astype(np.int64), count * pitch ** 3, centroid, pitch)


def check_density_range(density_range) -> tuple[float, float]:
    """Return ``(lo, hi)`` kg/m^3 with ``0 < lo <= hi <= MAX_DENSITY``, else raise InputError
    naming ``density_range``."""
    from .object_mass import MAX_DENSITY

    try:
        lo, hi = (float(v) for v in density_range)
    except (TypeError, ValueError):
        raise InputError(f"density_range: expected two densities (kg/m^3), got "
                         f"{density_range!r}", field="density_range", code="format") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0 or hi < lo or hi > MAX_DENSITY:
        raise InputError(f"density_range: must be 0 < low <= high <= {MAX_DENSITY:g} kg/m^3, "
                         f"got ({lo:g}, {hi:g})", field="density_range", code="range")
    return lo, hi


def density_draws(n_parts: int, n_com: int, density_range=DENSITY_PRIOR,
                  seed: int = 0) -> np.ndarray:
    """Return densities ``(n_com, n_parts)`` kg/m^3, log-uniform over ``density_range``:
    a Latin hypercube (each part's ``n_com`` draws one in each of ``n_com`` equal strata of
    ``log rho``, the strata paired across parts at random)."""
    lo, hi = check_density_range(density_range)
    rng = np.random.default_rng([int(seed), 18, 2])
    u = (np.argsort(rng.random((n_parts, n_com)), axis=1) + rng.random((n_parts, n_com)))
    u = (u / n_com).T                                                  # (n_com, n_parts)
    return np.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))


def material_hypotheses(mass: MassEstimate, n_com: int, seed: int = 0,
                        density_range=DENSITY_PRIOR) -> tuple[np.ndarray, np.ndarray]:
    """Return the centre-of-mass offsets ``(n_com, 3)`` (m, from ``mass.com``) and weight
    scales ``(n_com,)`` of the material hypotheses of ``mass.parts``.

    The scales are ``M_k / mass.mass`` when neither a mass nor a density was given
    (``mass.source == "default_density"``), else ones (a given mass is weighed; a given
    density is the object's mean, which the draws then only redistribute).

    Raises
    ------
    InputError
        ``mass`` carries no parts, or a bad ``density_range``.
    """
    parts = mass.parts
    if parts is None:
        raise InputError("material hypotheses need the mesh's material parts (a mesh with "
                         "face_material)", field="face_material", code="missing")
    rho = density_draws(len(parts.volume), int(n_com), density_range, seed)
    m_part = rho * parts.volume[None, :]                               # (K, M) kg
    total = m_part.sum(axis=1)
    com = (m_part @ parts.centroid) / total[:, None]
    offsets = com - parts.uniform_centroid[None, :]
    # the mass the draw implies, on the surface's volume (the voxels' differs a little)
    implied = total * (mass.volume / parts.volume.sum())
    scale = implied / mass.mass if mass.source == "default_density" else np.ones(len(total))
    return offsets, scale
