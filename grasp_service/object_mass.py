"""The object's mass and centre of mass as the robot knows them: from the mesh it built.

A robot that planned on a reconstructed mesh does not know how the mass is
spread inside the object; it knows the mesh, and perhaps the mass (weighed, or
from a catalogue). So the centre of mass is that of a **uniform density over
the reconstructed volume**, never the simulator's truth, and the mass is, in
this order of preference:

1. ``object_mass`` (kg), when the caller gives it (``source = "object_mass"``);
2. the volume times ``density`` (kg/m^3) when the caller gives a density
   (``source = "density"``);
3. the volume times :data:`DEFAULT_DENSITY`, 1000 kg/m^3 (water; also the
   default density of MuJoCo bodies), ``source = "default_density"``.

The volume. A mesh reconstructed from a camera view is open underneath (the
camera never sees the face the object stands on). Closed by the support plane
``z = support_z`` - the volume between the surface and the table, under
vertical walls from its open rim - the divergence theorem gives volume and
first moments from the surface alone:
``V = sum_f A_f n_z,f (z_f - z0)``, ``int x dV = sum_f A_f n_z,f <x (z - z0)>_f``
(``<.>_f`` the face average; exact for these quadratics by the edge-midpoint
rule). A closed mesh gives its true volume whatever ``z0`` is. When the faces'
orientation makes that volume implausible (not positive, or outside
``[0.02, 1.05]`` times the convex hull's), the convex hull's volume and
centroid are used instead (``com_source = "convex_hull"``).

Centre-of-mass uncertainty (:func:`com_offsets`). The uniform-density centre
of mass is a guess: p_hold marginalises over hypotheses
``delta = A diag(spread h) z`` about it, ``A`` the principal axes of the
reconstructed solid (its convex hull's inertia), ``h`` its half extents along
them, ``z`` standard normal in antithetic pairs (``z``, ``-z``: the hypotheses'
mean is the uniform centre of mass), each pulled back towards the centre onto
the convex hull when it falls outside (a centre of mass lies in the hull of its
body, whatever the density).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fgrasp_core.checks import InputError

if TYPE_CHECKING:  # trimesh loads with the mesh, not with the limits the CLI checks
    from meshing.friction_mesh import FrictionMesh

    from .material_com import MaterialParts

__all__ = ["MassEstimate", "estimate_mass", "check_mass_value", "com_offsets", "com_hypotheses",
           "DEFAULT_DENSITY", "MAX_MASS", "MAX_DENSITY"]

#: Density (kg/m^3) used when neither a mass nor a density is given: water, as MuJoCo.
DEFAULT_DENSITY = 1000.0
#: Largest mass (kg) accepted for a graspable object (a Panda lifts 3 kg).
MAX_MASS = 100.0
#: Largest density (kg/m^3): osmium is 22 590.
MAX_DENSITY = 25_000.0
# The support-plane-closed volume is trusted within this range of the hull's volume.
_HULL_FRACTION = (0.02, 1.05)


@dataclass(frozen=True, eq=False)
class MassEstimate:
    """The mass and centre of mass the hold margin uses.

    Attributes
    ----------
    mass : float
        kg.
    source : str
        ``"object_mass"`` (given), ``"density"`` (given density x volume) or
        ``"default_density"`` (:data:`DEFAULT_DENSITY` x volume).
    density : float or None
        kg/m^3 used for the mass (None when the mass was given).
    volume : float
        m^3 of the reconstructed solid.
    com : (3,) float
        Centre of mass, metres, in the mesh's frame (uniform density).
    com_source : str
        ``"support_plane"`` (surface closed by the support plane or a closed
        mesh) or ``"convex_hull"``.
    axes : (3, 3) float or None
        Principal axes (columns) of the solid, for :func:`com_offsets`.
    half_extent : (3,) float or None
        Half extents (m) of the solid along ``axes``.
    hull_planes : (P, 4) float or None
        The convex hull's facets ``n . x + d <= 0`` inside (None: no hull).
    parts : MaterialParts or None
        The solid split by the mesh's material labels
        (:func:`grasp_service.material_com.material_parts`), when the mesh carries labels
        of at least two materials and the voxels agree with the volume; the
        centre-of-mass hypotheses are then the materials' (else the generic spread).
    """

    mass: float
    source: str
    density: float | None
    volume: float
    com: np.ndarray
    com_source: str
    axes: np.ndarray | None = None
    half_extent: np.ndarray | None = None
    hull_planes: np.ndarray | None = None
    parts: MaterialParts | None = None

    def to_dict(self) -> dict:
        """Return the ``object_mass`` block of a plan reply (``materials``: the parts the
        centre-of-mass hypotheses are drawn over, empty when they are the generic spread)."""
        return {"kg": float(self.mass), "source": self.source,
                "density": None if self.density is None else float(self.density),
                "volume_m3": float(self.volume), "com": [float(v) for v in self.com],
                "com_source": self.com_source,
                "materials": [] if self.parts is None else self.parts.to_dicts()}


def check_mass_value(value, field: str, unit: str, upper: float) -> float:
    """Return ``value`` as a float in (0, upper]; raise InputError naming ``field`` else."""
    if isinstance(value, bool):
        raise InputError(f"{field}: expected a number of {unit}, got {value!r}", field=field,
                         code="format")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected a number of {unit}, got {value!r}", field=field,
                         code="format") from None
    if not np.isfinite(v) or v <= 0.0:
        raise InputError(f"{field}: must be a finite number > 0 {unit}, got {value!r}",
                         field=field, code="range")
    if v > upper:
        raise InputError(f"{field}: {v:g} {unit} is above the largest accepted, {upper:g} "
                         f"{unit} (check the units)", field=field, code="range")
    return v


def _plane_closed(tri: np.ndarray, z0: float) -> tuple[float, np.ndarray]:
    """Return volume and centroid of the solid between triangles ``(F, 3, 3)`` and ``z = z0``."""
    area_nz = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    mid = 0.5 * (tri + np.roll(tri, -1, axis=1))                # (F, 3 edge midpoints, 3)
    h = mid[..., 2] - z0
    volume = float(np.sum(area_nz * h.mean(axis=1)))
    if volume <= 0.0:
        return volume, np.full(3, np.nan)
    moments = np.array([np.sum(area_nz * (mid[..., 0] * h).mean(axis=1)),
                        np.sum(area_nz * (mid[..., 1] * h).mean(axis=1)),
                        np.sum(area_nz * (0.5 * h * h).mean(axis=1))])
    com = moments / volume
    com[2] += z0
    return volume, com


def estimate_mass(mesh: FrictionMesh, *, object_mass: float | None = None,
                  density: float | None = None, support_z: float | None = 0.0
                  ) -> MassEstimate:
    """Return the MassEstimate of ``mesh`` (see the module's docstring for the rules).

    Parameters
    ----------
    mesh : FrictionMesh
        Metres; outward-facing faces.
    object_mass : float, optional
        kg, in (0, :data:`MAX_MASS`].
    density : float, optional
        kg/m^3, in (0, :data:`MAX_DENSITY`]; ignored when ``object_mass`` is given.
    support_z : float or None
        Height (m) of the plane the object stands on; ``None``: the mesh's lowest point.

    Raises
    ------
    InputError
        ``object_mass`` or ``density`` not a finite positive number (field named), or
        a mesh that encloses no volume.
    """
    if object_mass is not None:
        object_mass = check_mass_value(object_mass, "object_mass", "kg", MAX_MASS)
    if density is not None:
        density = check_mass_value(density, "density", "kg/m^3", MAX_DENSITY)
    tm = mesh.mesh
    z0 = float(tm.bounds[0, 2]) if support_z is None else min(float(support_z),
                                                              float(tm.bounds[0, 2]))
    volume, com = _plane_closed(np.asarray(tm.triangles, dtype=np.float64), z0)
    com_source = "support_plane"
    hull = None
    try:
        hull = tm.convex_hull
        hull_volume = float(hull.volume)
    except Exception:  # qhull fails on a flat mesh: no hull to compare with
        hull_volume = 0.0
    lo, hi = _HULL_FRACTION
    plausible = volume > 0.0 and (hull_volume <= 0.0 or
                                  lo * hull_volume <= volume <= hi * hull_volume)
    if not plausible:
        if hull_volume <= 0.0:
            raise InputError("the mesh encloses no volume (a flat sheet), so neither its mass "
                             "nor its centre of mass can be estimated from it",
                             field="mesh", code="range")
        volume, com = hull_volume, np.asarray(hull.center_mass, dtype=np.float64)
        com_source = "convex_hull"
    geometry = _principal_geometry(np.asarray(tm.vertices, dtype=np.float64), hull)
    parts = None
    if (mesh.face_material is not None and com_source == "support_plane"
            and len(np.unique(mesh.face_material)) > 1):
        from .material_com import material_parts

        parts = material_parts(mesh, z0, volume)
        if parts is not None and len(parts.label) < 2:
            parts = None
    if object_mass is not None:
        return MassEstimate(object_mass, "object_mass", None, volume, com, com_source,
                            *geometry, parts=parts)
    source = "density" if density is not None else "default_density"
    rho = DEFAULT_DENSITY if density is None else density
    return MassEstimate(rho * volume, source, rho, volume, com, com_source, *geometry,
                        parts=parts)


def _principal_geometry(vertices: np.ndarray, hull):
    """Return ``(axes (3, 3), half_extent (3,), hull_planes (P, 4) or None)`` of the solid:
    the axes of the hull's inertia (of the vertices' covariance without a hull)."""
    planes = None
    axes = None
    if hull is not None:
        try:
            axes = np.asarray(hull.principal_inertia_vectors, dtype=np.float64).T
            n = np.asarray(hull.face_normals, dtype=np.float64)
            d = -np.einsum("fi,fi->f", n, np.asarray(hull.triangles)[:, 0])
            planes = np.concatenate([n, d[:, None]], axis=1)
            pts = np.asarray(hull.vertices, dtype=np.float64)
        except Exception:  # a degenerate hull: the vertices' own axes, no clipping
            axes, planes = None, None
    if axes is None or not np.all(np.isfinite(axes)):
        pts = vertices
        _, _, vt = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)
        axes = vt.T
    proj = pts @ axes
    return axes, 0.5 * (proj.max(axis=0) - proj.min(axis=0)), planes


def com_offsets(mass: MassEstimate, spread: float, n_com: int, seed: int = 0) -> np.ndarray:
    """Return centre-of-mass hypotheses ``(n_com, 3)``, metres from ``mass.com``.

    ``delta = axes diag(spread * half_extent) z`` for standard-normal ``z`` in antithetic
    pairs, each shrunk towards ``mass.com`` onto the convex hull when outside it. One
    zero offset when ``spread`` is 0.

    Raises
    ------
    InputError
        ``spread`` not a finite number >= 0 (field ``com_spread``), or a spread with
        a MassEstimate that carries no geometry.
    """
    if isinstance(spread, bool) or not isinstance(spread, int | float | np.floating) \
            or not np.isfinite(spread) or spread < 0:
        raise InputError(f"com_spread: must be a finite number >= 0, got {spread!r}",
                         field="com_spread", code="range")
    if spread == 0:
        return np.zeros((1, 3))
    if mass.axes is None or mass.half_extent is None:
        raise InputError("com_spread: this mass estimate carries no object geometry to scale "
                         "the centre of mass's spread by; use estimate_mass or com_spread 0",
                         field="com_spread", code="missing")
    n_com = int(n_com)
    z = np.random.default_rng([int(seed), 18]).standard_normal(((n_com + 1) // 2, 3))
    z = np.concatenate([z, -z])[:n_com]
    delta = (z * (spread * mass.half_extent)) @ mass.axes.T
    if mass.hull_planes is not None:
        n, d = mass.hull_planes[:, :3], mass.hull_planes[:, 3]
        room = -(n @ mass.com + d)                                    # (P,) >= 0 inside
        toward = delta @ n.T                                          # (K, P)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(toward > 1e-15, np.maximum(room, 0.0)[None] / toward, np.inf)
        delta *= np.minimum(1.0, t.min(axis=1))[:, None]
    return delta


def com_hypotheses(mass: MassEstimate, params) -> tuple[np.ndarray, np.ndarray | None]:
    """Return p_hold's centre-of-mass offsets ``(K, 3)`` (m from ``mass.com``) and weight
    scales ``(K,)`` (None: all ones) under ``params`` (a HoldParams).

    The materials' hypotheses (:func:`grasp_service.material_com.material_hypotheses`)
    when ``mass`` carries material parts and ``params.material_com``; else the generic
    spread (:func:`com_offsets`), exactly as for a mesh without labels.
    """
    if mass.parts is not None and params.material_com:
        from .material_com import material_hypotheses

        offsets, scale = material_hypotheses(mass, params.n_com, params.seed,
                                             params.density_range)
        return offsets, (None if np.all(scale == 1.0) else scale)
    return com_offsets(mass, params.com_spread, params.n_com, params.seed), None
