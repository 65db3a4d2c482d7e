"""Point cloud with per-point friction -> FrictionMesh (Poisson, decimation, nearest transfer).

The stages, each timed (``ReconstructReport.timing``):

1. ``normals``: keep the cloud's normals (validated) or estimate them; with the
   capture's camera viewpoints each is oriented towards the camera that saw
   its point (:func:`meshing.normals.estimate_normals`, ``orient="view"``), else
   by open3d's tangent-plane propagation.
2. ``poisson``: a closed implicit surface from the oriented points, at an
   octree depth chosen from the object's size and the finger pad's size
   (:func:`meshing.sizing.choose_depth`) unless given. ``method="grid"`` (the
   default) solves Poisson's equation on a regular grid by FFT
   (:mod:`meshing.grid_poisson`) and extracts the surface with surface nets;
   ``method="screened"`` is open3d's screened octree Poisson
   (:mod:`meshing.screened`).
3. ``trim``: remove what Poisson invented where it saw no points (the unseen
   bottom of an object on a table): ``grid`` drops faces farther than
   ``max_gap`` from every point, ``screened`` the vertices below a density
   quantile.
4. ``crop``: drop what lies outside the cloud's bounds grown by a margin.
5. ``clean``: degenerate elements, and connected pieces far smaller than the
   main surface.
6. ``decimate``: quadric decimation to the faces the planner needs
   (:func:`meshing.sizing.target_faces`: a few thousand on a mug).
7. ``transfer``: each face of the final mesh takes ``mu`` / ``mu_var`` of the
   cloud point nearest its centroid (:func:`meshing.transfer.nearest_index`),
   so decimation never mixes two points' friction; and its ``material`` label
   too, when the cloud carries one (an estimated cloud's per-point
   colour-friction component, ``extra['material']``).

The result is usually open (not watertight); :class:`FrictionMesh` then uses
the area-weighted surface centroid as its torque reference.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import trimesh

from fgrasp_core.checks import InputError, check_friction, check_points

from .decimate import decimate, remove_degenerate
from .friction_mesh import FrictionMesh, check_mesh_scale
from .normals import (
    ORIENT_MODES,
    check_view,
    estimate_normals,
    orient_to_viewpoints,
    pca_normals,
)
from .params import MESHING
from .sizing import cell_size, check_feature_size, choose_depth, target_faces
from .transfer import nearest_index

__all__ = ["reconstruct", "reconstruct_with_report", "ReconstructReport", "cloud_friction",
           "MIN_POINTS", "MAX_DEPTH", "METHODS", "LEGACY_OPTIONS"]

log = logging.getLogger(__name__)

#: Fewest points Poisson is given; below this the surface is guesswork.
MIN_POINTS = 100
#: Deepest octree accepted (2^12 cells a side already needs gigabytes).
MAX_DEPTH = 12
#: Surface builders of :func:`reconstruct`.
METHODS = ("grid", "screened")
#: The settings of the first release (open3d screened Poisson at depth 8,
#: tangent-plane normal propagation, no decimation): ``reconstruct(cloud,
#: **LEGACY_OPTIONS)`` gives the meshes it gave, for comparisons.
LEGACY_OPTIONS = {"method": "screened", "depth": 8, "orient": "outward", "max_faces": None,
                  "k_normals": 30}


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
        Faces removed by the trim (distance or density), the bounds crop and
        the clean-up.
    density_threshold : float
        ``screened``: Poisson density below which vertices were trimmed;
        ``grid``: the largest distance (m) a face may lie from every point.
    n_vertices, n_faces : int
        Size of the result.
    timing : dict of str -> float
        Seconds per stage: normals, poisson, trim, crop, clean, decimate, transfer.
    method : str
        ``"grid"`` or ``"screened"``.
    depth : int
        Octree depth used (chosen from the object's size when not given).
    cell : float
        Finest Poisson cell (m): ``1.1 * max extent / 2**depth``.
    orient : str
        How normal signs were chosen: ``"view"``, ``"outward"``,
        ``"tangent_plane"``, or ``"given"`` (the cloud's own normals).
    n_faces_decimated : int
        Faces removed by decimation.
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
    method: str = "grid"
    depth: int = 0
    cell: float = 0.0
    orient: str = ""
    n_faces_decimated: int = 0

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


def _check_int(name, value, lo, hi, what):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) \
            or not lo <= value <= hi:
        raise InputError(f"{name}: expected {what} in {lo}..{hi}, got {value!r}",
                         field=name, code="range")


def _check_options(method, depth, density_quantile, crop_margin, min_component, max_gap,
                   max_faces, n_threads, orient) -> None:
    if method not in METHODS:
        raise InputError(f"method: expected one of {METHODS}, got {method!r}",
                         field="method", code="format")
    if depth is not None:
        _check_int("depth", depth, 1, MAX_DEPTH, "an integer octree depth")
    if density_quantile is not None and not (np.isfinite(density_quantile)
                                             and 0.0 <= density_quantile < 1.0):
        raise InputError(f"density_quantile (--trim): expected a fraction in [0, 1), got "
                         f"{density_quantile!r}", field="density_quantile", code="range")
    if density_quantile and method == "grid":
        raise InputError("density_quantile (--trim) trims method 'screened' only; method "
                         "'grid' trims by distance to the points (max_gap, --max-gap)",
                         field="density_quantile", code="format")
    if not (np.isfinite(crop_margin) and crop_margin >= 0.0):
        raise InputError(f"crop_margin: expected a distance >= 0 m, got {crop_margin!r}",
                         field="crop_margin", code="range")
    if not (np.isfinite(min_component) and 0.0 <= min_component < 1.0):
        raise InputError(f"min_component: expected a fraction in [0, 1), got "
                         f"{min_component!r}", field="min_component", code="range")
    if max_gap is not None and not (np.isfinite(max_gap) and max_gap > 0.0):
        raise InputError(f"max_gap: expected a distance > 0 m, got {max_gap!r}",
                         field="max_gap", code="range")
    if max_faces is not None and max_faces != "auto":
        _check_int("max_faces", max_faces, 100, 10_000_000, "'auto', None or a face count")
    if isinstance(n_threads, bool) or not isinstance(n_threads, int | np.integer) \
            or not (n_threads == -1 or n_threads >= 1):
        raise InputError(f"n_threads: expected -1 (all cores) or an integer >= 1, got "
                         f"{n_threads!r}", field="n_threads", code="range")
    if orient not in ORIENT_MODES:
        raise InputError(f"orient: expected one of {ORIENT_MODES}, got {orient!r}",
                         field="orient", code="format")


def _cloud_material(points, n: int):
    """Return the cloud's per-point material label ``(n,) int32`` (``extra['material']`` of
    an estimated cloud), or None when it carries none."""
    label = (getattr(points, "extra", None) or {}).get("material")
    if label is None:
        return None
    label = np.asarray(label)
    if label.shape != (n,) or not (np.issubdtype(label.dtype, np.integer)
                                   or np.all(np.mod(label, 1) == 0)) or label.min() < 0:
        raise InputError(f"cloud: per-point 'material' must be ({n},) integers >= 0, got "
                         f"{label.shape} {label.dtype}", field="material", code="format")
    return label.astype(np.int32)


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


def _view_index(points, viewpoints) -> np.ndarray | None:
    """Return the cloud's per-point camera index (``extra['view']``) when it indexes
    ``viewpoints`` (the cloud's own, or as many given), else None."""
    view = (getattr(points, "extra", None) or {}).get("view")
    if view is None or viewpoints is None:
        return None
    own = getattr(points, "viewpoints", None)
    m = len(np.atleast_2d(viewpoints))
    if own is not viewpoints and (len(view) == 0 or int(np.max(view)) >= m):
        return None
    return view


def _small_pieces(vertices: np.ndarray, faces: np.ndarray, min_component: float) -> np.ndarray:
    """Return a face mask of the connected pieces with less than ``min_component`` of the
    largest piece's area."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(vertices)
    i = np.concatenate([faces[:, 0], faces[:, 1]])
    j = np.concatenate([faces[:, 1], faces[:, 2]])
    _, label = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)),
                                    directed=False)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    piece_area = np.bincount(label[faces[:, 0]], area)
    return piece_area[label[faces[:, 0]]] < min_component * piece_area.max()


def _grid_surface(xyz, normals, weights, cell, *, max_gap, crop_margin, min_component,
                  timing) -> tuple[np.ndarray, np.ndarray, dict]:
    """Return ``(vertices, faces, counts)`` of the FFT Poisson surface, trimmed, cropped
    and cleaned (see :func:`meshing.screened.screened_surface` for ``counts``)."""
    from .grid_poisson import poisson_indicator
    from .surface_nets import surface_nets

    t0 = time.perf_counter()
    vertices, faces = surface_nets(poisson_indicator(xyz, normals, weights, cell))
    n_poisson = len(faces)
    timing["poisson"] = time.perf_counter() - t0
    if n_poisson == 0:
        raise InputError(f"cloud: reconstruction produced no faces (Poisson on a {cell:.4g} m "
                         f"grid found no surface in {len(xyz)} points)", field="faces",
                         code="empty")
    t0 = time.perf_counter()
    gap = max_gap if max_gap is not None else MESHING.max_gap_cells * cell
    _, dist = nearest_index(vertices[faces].mean(axis=1), xyz, workers=-1)
    keep = dist <= gap
    timing["trim"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    lo, hi = xyz.min(axis=0) - crop_margin, xyz.max(axis=0) + crop_margin
    outside = ((vertices < lo) | (vertices > hi)).any(axis=1)
    inside = keep & ~outside[faces].any(axis=1)
    n_cropped = int((keep & ~inside).sum())
    timing["crop"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    faces = faces[inside]
    before_clean = len(faces)
    vertices, faces = remove_degenerate(vertices, faces)
    if len(faces) and min_component > 0:
        small = _small_pieces(vertices, faces, min_component)
        if small.any():
            vertices, faces = remove_degenerate(vertices, faces[~small])
    timing["clean"] = time.perf_counter() - t0
    counts = {"poisson": n_poisson, "trimmed": int((~keep).sum()), "cropped": n_cropped,
              "cleaned": before_clean - len(faces), "density_threshold": float(gap)}
    return vertices, faces, counts


def reconstruct_with_report(cloud, *, method: str = MESHING.method, depth: int | None = None,
                            feature_size: float = MESHING.feature_size,
                            max_faces: int | str | None = MESHING.max_faces,
                            density_quantile: float | None = None, max_gap: float | None = None,
                            crop_margin: float = MESHING.crop_margin, mu=None, mu_var=None,
                            default_mu: float | None = None, k_normals: int | None = None,
                            orient: str = MESHING.orient, viewpoints=None,
                            use_cloud_normals: bool = True,
                            min_component: float = MESHING.min_component, seed: int = 0,
                            n_threads: int = 1,
                            ) -> tuple[FrictionMesh, ReconstructReport]:
    """Return the friction mesh of :func:`reconstruct` and a :class:`ReconstructReport`.

    Parameters are those of :func:`reconstruct`.
    """
    timing: dict[str, float] = {}
    _check_options(method, depth, density_quantile, crop_margin, min_component, max_gap,
                   max_faces, n_threads, orient)
    feature_size = check_feature_size(feature_size)
    points = _points_of(cloud)
    xyz = _cloud_points(points)
    n = len(xyz)
    point_mu, point_var, mu_source = cloud_friction(cloud, n, mu=mu, mu_var=mu_var,
                                                    default_mu=default_mu)
    extent = np.ptp(xyz, axis=0)
    depth = choose_depth(extent, feature_size) if depth is None else int(depth)
    cell = cell_size(extent, depth)

    t0 = time.perf_counter()
    given = getattr(points, "normals", None) if use_cloud_normals else None
    if viewpoints is None and orient in ("auto", "view"):
        viewpoints = getattr(points, "viewpoints", None)
    view = _view_index(points, viewpoints)
    known = viewpoints is not None and (view is not None or len(np.atleast_2d(viewpoints)) == 1)
    used_orient = "given" if given is not None else (
        orient if orient != "auto" else ("view" if known else "outward"))
    if k_normals is None:
        k_normals = MESHING.k_normals_view if used_orient == "view" else \
            MESHING.k_normals_propagate
    k = int(min(k_normals, n)) if isinstance(k_normals, int | np.integer) else k_normals
    radius = None
    if used_orient == "view":
        # numpy PCA, each normal towards the camera that saw its point (no open3d)
        if viewpoints is None:
            raise InputError("orient 'view': needs the camera viewpoints the cloud was seen "
                             "from (viewpoints=, --viewpoint X Y Z, or a cloud that carries "
                             "them)", field="viewpoints", code="missing")
        vp = check_points(viewpoints, "viewpoints")
        view = check_view(view, n, len(vp))
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 3:
            raise InputError(f"k: expected an integer >= 3 neighbours, got {k_normals!r}",
                             field="k", code="range")
        normals, radius = pca_normals(xyz, k)
        normals = orient_to_viewpoints(xyz, normals, vp, view)
    else:
        normals = estimate_normals(xyz, k=k_normals, orient=orient, viewpoints=viewpoints,
                                   normals=given, seed=seed)
    weights = None
    if method == "grid":
        # the area each point stands for: pi r_k^2 / k, r_k its k-th neighbour's distance
        if radius is None:
            from scipy.spatial import cKDTree

            radius = cKDTree(xyz).query(xyz, k=[k], workers=-1)[0][:, 0]
        weights = np.pi * radius ** 2 / k
    timing["normals"] = time.perf_counter() - t0

    if method == "grid":
        vertices, faces, counts = _grid_surface(
            xyz, normals, weights, cell, max_gap=max_gap, crop_margin=crop_margin,
            min_component=min_component, timing=timing)
    else:
        from .screened import screened_surface

        if max_gap is not None:
            raise InputError("max_gap trims method 'grid' only; method 'screened' trims by "
                             "density (density_quantile, --trim)", field="max_gap",
                             code="format")
        vertices, faces, counts = screened_surface(
            xyz, normals, depth=depth,
            density_quantile=MESHING.density_quantile if density_quantile is None
            else density_quantile,
            crop_margin=crop_margin, min_component=min_component, n_threads=n_threads,
            timing=timing)
        before = len(faces)
        vertices, faces = remove_degenerate(vertices, faces)
        counts["cleaned"] += before - len(faces)
    if len(faces) == 0:
        raise InputError(
            f"cloud: reconstruction produced no faces after trimming and cropping "
            f"({counts['poisson']} Poisson faces: {counts['trimmed']} trimmed, "
            f"{counts['cropped']} outside the bounds + {crop_margin:g} m, {counts['cleaned']} "
            f"degenerate or in small pieces); loosen the trim or check the normals",
            field="faces", code="empty")

    t0 = time.perf_counter()
    before = len(faces)
    if max_faces is not None:
        tri = vertices[faces]
        area = 0.5 * float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0],
                                                   tri[:, 2] - tri[:, 0]), axis=1).sum())
        target = target_faces(area, feature_size) if max_faces == "auto" else int(max_faces)
        vertices, faces = decimate(vertices, faces, target)
        # a collapse may place a vertex a little past the crop: the bounds still hold
        vertices = np.clip(vertices, xyz.min(axis=0) - crop_margin,
                           xyz.max(axis=0) + crop_margin)
    timing["decimate"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    tm = trimesh.Trimesh(vertices, faces, process=False)
    # each face takes the friction (and the material label, when the cloud has one) of
    # the cloud point nearest its centroid
    nearest, _ = nearest_index(tm.triangles_center, xyz, workers=-1)
    values = np.column_stack([point_mu, point_var])[nearest]
    material = _cloud_material(points, n)
    face_material = None if material is None else material[nearest]
    timing["transfer"] = time.perf_counter() - t0
    fmesh = FrictionMesh(tm, values[:, 0], values[:, 1], face_material=face_material)
    report = ReconstructReport(
        n_points=n, normals_estimated=given is None, mu_source=mu_source,
        n_faces_poisson=counts["poisson"], n_faces_trimmed=counts["trimmed"],
        n_faces_cropped=counts["cropped"], n_faces_cleaned=counts["cleaned"],
        density_threshold=counts["density_threshold"], n_vertices=len(tm.vertices),
        n_faces=len(tm.faces), timing=timing, method=method, depth=depth, cell=cell,
        orient=used_orient, n_faces_decimated=before - len(faces))
    return fmesh, report


def reconstruct(cloud, **options) -> FrictionMesh:
    """Return a FrictionMesh reconstructed from a point cloud with per-point friction.

    Parameters
    ----------
    cloud : PointCloud or EstimatedCloud
        ``xyz (n, 3)`` in metres, n >= :data:`MIN_POINTS`; optional unit
        ``normals`` pointing out of the object; optional ``viewpoints`` (the
        capture's camera centres) with ``extra['view']``; friction in
        ``extra['mu']`` and ``extra['mu_var']`` (what ``friction_model.read_cloud``
        gives for an estimated cloud), or the ``mu`` / ``mu_var`` of an
        EstimatedCloud (whose points are its ``.cloud``).
    method : {"grid", "screened"}
        ``"grid"`` (default): Poisson solved by FFT on a regular grid, surface
        nets, no open3d. ``"screened"``: open3d's screened octree Poisson.
    depth : int, optional
        Octree depth (the finest cell is ``1.1 * max extent / 2**depth``);
        chosen from the object's size and ``feature_size`` when omitted
        (:func:`meshing.sizing.choose_depth`; 6 for a mug).
    feature_size : float
        The smallest detail the grasp needs resolved (m): the finger pad's
        contact radius, 5 mm for the Panda. Sets the automatic depth and face count.
    max_faces : "auto", int or None
        Decimate to this many faces: ``"auto"`` (default) to a mean face area of
        ``feature_size**2 / 4`` (:func:`meshing.sizing.target_faces`), None
        keeps every Poisson face.
    density_quantile : float, optional
        ``screened`` only: vertices whose Poisson density is below this quantile
        are removed (default ``MESHING.density_quantile``; 0 keeps everything).
    max_gap : float, optional
        ``grid`` only: faces whose centroid is farther than this (m) from every
        point are removed (default ``MESHING.max_gap_cells`` cells, :mod:`meshing.params`).
    crop_margin : float
        Metres added to each side of the cloud's axis-aligned bounds; vertices
        outside are removed, so the mesh never leaves ``bounds +/- margin``.
    mu, mu_var : (n,) float, optional
        Per-point friction and variance overriding the cloud's properties.
    default_mu : float, optional
        One friction for every face (variance 0) when the cloud has no ``mu``.
    k_normals : int, optional
        Neighbours for normal estimation and orientation (default
        ``MESHING.k_normals_view`` when oriented towards the cameras, else
        ``MESHING.k_normals_propagate``; :mod:`meshing.params`).
    orient : {"auto", "view", "outward", "tangent_plane"}
        See :func:`meshing.normals.estimate_normals`; ``"auto"`` orients
        towards the viewpoints when known (given here or carried by the cloud).
    viewpoints : (m, 3) float, optional
        Camera centres; default: the cloud's own ``viewpoints``.
    use_cloud_normals : bool
        Use the cloud's own normals when it has them (validated: finite, unit
        length); False estimates them regardless.
    min_component : float
        Connected pieces with less than this fraction of the largest piece's
        area are removed.
    seed : int
        Seeds the only random step (a sub-micron jitter used when Qhull
        rejects degenerate input during tangent-plane orientation).
    n_threads : int
        Threads for screened Poisson. The default 1 gives bit-identical
        meshes run to run; ``grid`` is deterministic whatever the threads.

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
    fmesh, _ = reconstruct_with_report(cloud, **options)
    return fmesh
