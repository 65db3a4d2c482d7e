"""Point cloud with per-point friction -> FrictionMesh (screened Poisson + nearest transfer).

The stages, each timed:

1. ``normals``: keep the cloud's normals (validated) or estimate and orient them
   (:func:`meshing.normals.estimate_normals`).
2. ``poisson``: screened Poisson reconstruction (open3d, Kazhdan & Hoppe 2013),
   which returns a closed surface plus the sampling density at each vertex.
3. ``trim``: drop vertices whose density is below a quantile; Poisson invents
   surface where it saw no points (the unseen bottom of an object on a table)
   and those vertices have the lowest density.
4. ``crop``: drop vertices outside the cloud's axis-aligned bounds grown by a
   margin, which removes what Poisson extrapolated past the data.
5. ``clean``: degenerate, duplicated and unreferenced elements, and connected
   pieces far smaller than the main surface.
6. ``transfer``: each face takes ``mu`` / ``mu_var`` of the cloud point nearest
   its centroid (:func:`meshing.transfer.nearest_transfer`).

The result is usually open (not watertight); :class:`FrictionMesh` then uses
the area-weighted surface centroid as its torque reference.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import trimesh

from friction_model.checks import InputError, check_friction, check_points

from .friction_mesh import FrictionMesh, check_mesh_scale
from .normals import ORIENT_MODES, estimate_normals
from .transfer import nearest_transfer

__all__ = ["reconstruct", "reconstruct_with_report", "ReconstructReport", "cloud_friction",
           "MIN_POINTS", "MAX_DEPTH"]

log = logging.getLogger(__name__)

#: Fewest points screened Poisson is given; below this the surface is guesswork.
MIN_POINTS = 100
#: Deepest octree accepted (2^12 cells a side already needs gigabytes).
MAX_DEPTH = 12
#: Faces smaller than this (m^2) count as degenerate.
_MIN_FACE_AREA = 1e-16


@dataclass(frozen=True)
class ReconstructReport:
    """What :func:`reconstruct_with_report` did, stage by stage.

    Attributes
    ----------
    n_points : int
        Points in the input cloud.
    normals_estimated : bool
        False when the cloud's own normals were used.
    mu_source : str
        ``"argument"``, ``"cloud"`` (the ``mu`` property) or ``"default"``.
    n_faces_poisson : int
        Faces of the raw Poisson surface.
    n_faces_trimmed, n_faces_cropped, n_faces_cleaned : int
        Faces removed by the density trim, the bounds crop and the clean-up.
    density_threshold : float
        Poisson density below which vertices were trimmed.
    n_vertices, n_faces : int
        Size of the result.
    timing : dict of str -> float
        Seconds per stage: normals, poisson, trim, crop, clean, transfer.
    """

    n_points: int
    normals_estimated: bool
    mu_source: str
    n_faces_poisson: int
    n_faces_trimmed: int
    n_faces_cropped: int
    n_faces_cleaned: int
    density_threshold: float
    n_vertices: int
    n_faces: int
    timing: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Return the report as JSON-ready builtins."""
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


def cloud_friction(cloud, n: int, *, mu=None, mu_var=None,
                   default_mu: float | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """Return per-point ``(mu (n,), mu_var (n,), source)`` for a cloud.

    Explicit ``mu`` / ``mu_var`` win; then ``cloud.mu`` / ``cloud.mu_var``
    attributes (an EstimatedCloud) or ``cloud.extra['mu']`` / ``['mu_var']``
    (a PointCloud read from an estimated PLY); then ``default_mu`` with zero
    variance. A ``mu`` without a variance gets zero variance (and a warning).

    Raises
    ------
    InputError
        No friction anywhere; wrong length; NaN; negative values.
    """
    extra = getattr(_points_of(cloud), "extra", None) or {}
    source = "argument"
    if mu is None:
        mu, source = getattr(cloud, "mu", None), "cloud"
        if mu is None:
            mu = extra.get("mu")
    if mu is None:
        if default_mu is None:
            raise InputError(
                "cloud: has no per-point 'mu' property (friction coefficient); "
                "'fgrasp estimate' produces an estimated cloud with 'mu' and 'mu_var', "
                "or give default_mu (--default-mu MU) to use one value for every face",
                field="mu", code="missing")
        dmu = check_friction([default_mu], "default_mu")[0]
        return np.full(n, dmu), np.zeros(n), "default"
    mu = check_friction(mu, "mu", n)
    if mu_var is None:
        mu_var = getattr(cloud, "mu_var", None) if source == "cloud" else None
        if mu_var is None and source == "cloud":
            mu_var = extra.get("mu_var")
    if mu_var is None:
        log.warning("'mu' without 'mu_var': face variances set to 0")
        mu_var = np.zeros(n)
    return mu, check_friction(mu_var, "mu_var", n), source


def _check_options(depth, density_quantile, crop_margin, min_component) -> None:
    if isinstance(depth, bool) or not isinstance(depth, int | np.integer) \
            or not 1 <= depth <= MAX_DEPTH:
        raise InputError(f"depth: expected an integer octree depth in 1..{MAX_DEPTH}, "
                         f"got {depth!r}", field="depth", code="range")
    if not (np.isfinite(density_quantile) and 0.0 <= density_quantile < 1.0):
        raise InputError(f"density_quantile (--trim): expected a fraction in [0, 1), got "
                         f"{density_quantile!r}", field="density_quantile", code="range")
    if not (np.isfinite(crop_margin) and crop_margin >= 0.0):
        raise InputError(f"crop_margin: expected a distance >= 0 m, got {crop_margin!r}",
                         field="crop_margin", code="range")
    if not (np.isfinite(min_component) and 0.0 <= min_component < 1.0):
        raise InputError(f"min_component: expected a fraction in [0, 1), got "
                         f"{min_component!r}", field="min_component", code="range")


def _points_of(cloud):
    """Return the object holding the positions: the cloud itself, or the
    ``.cloud`` of an EstimatedCloud (which keeps ``mu`` / ``mu_var`` beside it)."""
    inner = getattr(cloud, "cloud", None)
    if getattr(cloud, "xyz", None) is None and getattr(inner, "xyz", None) is not None:
        return inner
    return cloud


def _cloud_points(cloud) -> np.ndarray:
    xyz = getattr(cloud, "xyz", None)
    if xyz is None:
        raise InputError(f"cloud: expected a PointCloud, got {type(cloud).__name__}",
                         field="cloud", code="format")
    arr = np.asarray(xyz)
    if arr.ndim == 2 and arr.shape[0] == 0:
        raise InputError("cloud: is empty (0 points)", field="xyz", code="empty")
    xyz = check_points(arr, "xyz")
    if len(xyz) < MIN_POINTS:
        raise InputError(f"cloud: Poisson reconstruction needs at least {MIN_POINTS} points, "
                         f"got {len(xyz)}", field="xyz", code="empty")
    extent = float(np.linalg.norm(np.ptp(xyz, axis=0)))
    try:
        check_mesh_scale(extent, where="cloud")
    except InputError as exc:
        raise InputError(str(exc), field="xyz", code=exc.code) from None
    return xyz


def _faces(o3d_mesh) -> int:
    return len(o3d_mesh.triangles)


def reconstruct_with_report(cloud, *, depth: int = 8, density_quantile: float = 0.05,
                            crop_margin: float = 0.005, mu=None, mu_var=None,
                            default_mu: float | None = None, k_normals: int = 30,
                            orient: str = "outward", viewpoints=None,
                            use_cloud_normals: bool = True,
                            min_component: float = 0.01, seed: int = 0, n_threads: int = 1,
                            ) -> tuple[FrictionMesh, ReconstructReport]:
    """Return the friction mesh of :func:`reconstruct` and a :class:`ReconstructReport`.

    Parameters are those of :func:`reconstruct`.
    """
    timing: dict[str, float] = {}
    _check_options(depth, density_quantile, crop_margin, min_component)
    if isinstance(n_threads, bool) or not isinstance(n_threads, int | np.integer) \
            or not (n_threads == -1 or n_threads >= 1):
        raise InputError(f"n_threads: expected -1 (all cores) or an integer >= 1, got "
                         f"{n_threads!r}", field="n_threads", code="range")
    if orient not in ORIENT_MODES:
        raise InputError(f"orient: expected one of {ORIENT_MODES}, got {orient!r}",
                         field="orient", code="format")
    points = _points_of(cloud)
    xyz = _cloud_points(points)
    n = len(xyz)
    point_mu, point_var, mu_source = cloud_friction(cloud, n, mu=mu, mu_var=mu_var,
                                                    default_mu=default_mu)
    import open3d as o3d  # heavy: loaded only when a mesh is built

    t0 = time.perf_counter()
    given = getattr(points, "normals", None) if use_cloud_normals else None
    normals = estimate_normals(xyz, k=k_normals, orient=orient, viewpoints=viewpoints,
                               normals=given, seed=seed)
    timing["normals"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    pcd.normals = o3d.utility.Vector3dVector(normals)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            pcd, depth=int(depth), n_threads=int(n_threads))
    density = np.asarray(density)
    n_poisson = _faces(mesh)
    timing["poisson"] = time.perf_counter() - t0
    if n_poisson == 0:
        raise InputError(f"cloud: reconstruction produced no faces (screened Poisson at depth "
                         f"{depth} found no surface in {n} points)", field="faces",
                         code="empty")

    t0 = time.perf_counter()
    threshold = float(np.quantile(density, density_quantile)) if density_quantile > 0 else -np.inf
    if density_quantile > 0:
        mesh.remove_vertices_by_mask(density < threshold)
    n_trimmed = n_poisson - _faces(mesh)
    timing["trim"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    lo, hi = xyz.min(axis=0) - crop_margin, xyz.max(axis=0) + crop_margin
    v = np.asarray(mesh.vertices)
    mesh.remove_vertices_by_mask(((v < lo) | (v > hi)).any(axis=1))
    n_cropped = n_poisson - n_trimmed - _faces(mesh)
    timing["crop"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    before_clean = _faces(mesh)
    mesh.remove_degenerate_triangles()
    mesh.remove_duplicated_triangles()
    mesh.remove_duplicated_vertices()
    mesh.remove_unreferenced_vertices()
    if _faces(mesh) and min_component > 0:
        labels, _, areas = mesh.cluster_connected_triangles()
        areas = np.asarray(areas)
        small = areas < min_component * areas.max()
        if small.any():
            mesh.remove_triangles_by_mask(small[np.asarray(labels)])
            mesh.remove_unreferenced_vertices()
    tm = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=np.float64),
                         np.asarray(mesh.triangles, dtype=np.int64), process=False)
    if len(tm.faces):
        keep = tm.area_faces > _MIN_FACE_AREA
        if not keep.all():
            tm.update_faces(keep)
            tm.remove_unreferenced_vertices()
    n_cleaned = before_clean - len(tm.faces)
    timing["clean"] = time.perf_counter() - t0
    if len(tm.faces) == 0:
        raise InputError(
            f"cloud: reconstruction produced no faces after trimming and cropping "
            f"({n_poisson} Poisson faces: {n_trimmed} below the {density_quantile:g} density "
            f"quantile, {n_cropped} outside the bounds + {crop_margin:g} m, {n_cleaned} "
            f"degenerate or in small pieces); lower --trim or check the normals",
            field="faces", code="empty")

    t0 = time.perf_counter()
    values = nearest_transfer(tm.triangles_center, xyz, np.column_stack([point_mu, point_var]))
    timing["transfer"] = time.perf_counter() - t0
    fmesh = FrictionMesh(tm, values[:, 0], values[:, 1])
    report = ReconstructReport(
        n_points=n, normals_estimated=given is None, mu_source=mu_source,
        n_faces_poisson=n_poisson, n_faces_trimmed=n_trimmed, n_faces_cropped=n_cropped,
        n_faces_cleaned=n_cleaned, density_threshold=threshold,
        n_vertices=len(tm.vertices), n_faces=len(tm.faces), timing=timing)
    return fmesh, report


def reconstruct(cloud, *, depth: int = 8, density_quantile: float = 0.05,
                crop_margin: float = 0.005, mu=None, mu_var=None,
                default_mu: float | None = None, k_normals: int = 30,
                orient: str = "outward", viewpoints=None, use_cloud_normals: bool = True,
                min_component: float = 0.01, seed: int = 0,
                n_threads: int = 1) -> FrictionMesh:
    """Return a FrictionMesh reconstructed from a point cloud with per-point friction.

    Parameters
    ----------
    cloud : PointCloud or EstimatedCloud
        ``xyz (n, 3)`` in metres, n >= :data:`MIN_POINTS`; optional unit
        ``normals`` pointing out of the object; friction in ``extra['mu']`` and
        ``extra['mu_var']`` (what ``friction_model.read_cloud`` gives for an
        estimated cloud), or the ``mu`` / ``mu_var`` of an EstimatedCloud
        (whose points are its ``.cloud``).
    depth : int
        Poisson octree depth (grid of at most 2^depth cells a side over 1.1x
        the cloud's bounding cube).
    density_quantile : float
        Fraction in [0, 1): vertices whose Poisson density is below this
        quantile are removed (0 keeps everything).
    crop_margin : float
        Metres added to each side of the cloud's axis-aligned bounds; vertices
        outside are removed, so the mesh never leaves ``bounds +/- margin``.
    mu, mu_var : (n,) float, optional
        Per-point friction and variance overriding the cloud's properties.
    default_mu : float, optional
        One friction for every face (variance 0) when the cloud has no ``mu``.
    k_normals : int
        Neighbours for normal estimation and orientation.
    orient : {"outward", "tangent_plane"}
        See :func:`meshing.normals.estimate_normals`.
    viewpoints : (m, 3) float, optional
        Camera centres, used to orient estimated normals towards the cameras.
    use_cloud_normals : bool
        Use the cloud's own normals when it has them (validated: finite, unit
        length); False estimates them regardless.
    min_component : float
        Connected pieces with less than this fraction of the largest piece's
        area are removed.
    seed : int
        Seeds the only random step (a sub-micron jitter used when Qhull
        rejects degenerate input during normal orientation).
    n_threads : int
        Threads for Poisson. The default 1 gives bit-identical meshes run to
        run; -1 (all cores) is faster on big machines but its vertex order and
        last-bit positions vary between runs.

    Returns
    -------
    FrictionMesh
        ``trimesh.Trimesh`` (``process=False``) and per-face ``face_mu``,
        ``face_mu_var`` copied from the point nearest each face centroid.

    Raises
    ------
    InputError
        An empty cloud, fewer than :data:`MIN_POINTS` points, NaN coordinates,
        a cloud in millimetres (extent > 2 m or < 5 mm), no ``mu`` and no
        ``default_mu``, negative or NaN friction, bad options, or a
        reconstruction left with no faces.
    """
    fmesh, _ = reconstruct_with_report(
        cloud, depth=depth, density_quantile=density_quantile, crop_margin=crop_margin,
        mu=mu, mu_var=mu_var, default_mu=default_mu, k_normals=k_normals, orient=orient,
        viewpoints=viewpoints, use_cloud_normals=use_cloud_normals,
        min_component=min_component, seed=seed, n_threads=n_threads)
    return fmesh
