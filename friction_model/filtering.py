"""Object-cloud filtering: support-plane removal, distance crop, outlier removal.

The paper (section IV-A) removes the supporting surface, whose pose is known
from the camera calibration, and the far background; we add a statistical
outlier filter because depth noise leaves stray points at object edges. Each
step is a batched function of ``(n, 3)`` points that returns the indices it
kept, so the caller can count what every step dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_points

from .params import FILTER
from .pointcloud import PointCloud

__all__ = [
    "TABLE_PLANE",
    "FilterResult",
    "remove_plane",
    "ransac_plane",
    "crop_distance",
    "remove_outliers",
    "filter_cloud",
    "OUTLIER_GRID_ABOVE",
    "OUTLIER_GRID_VOXEL",
]

#: The support plane of the robot base frame: ``z = 0`` as ``(a, b, c, d)`` with
#: ``a x + b y + c z + d = 0`` and the unit normal ``(a, b, c)`` pointing up.
TABLE_PLANE = (0.0, 0.0, 1.0, 0.0)


@dataclass(frozen=True, eq=False)
class FilterResult:
    """Which points of a cloud the filter kept, and how many each step dropped.

    Attributes
    ----------
    index : (m,) int64
        Indices into the input cloud of the points kept, ascending.
    plane : (4,) float64 or None
        The support plane used (``a x + b y + c z + d = 0``, unit normal up).
    dropped : dict of str -> int
        Points removed by each step: ``"plane"``, ``"distance"``, ``"outliers"``.
    """

    index: np.ndarray
    plane: np.ndarray | None
    dropped: dict[str, int]


def _check_plane(plane) -> np.ndarray:
    p = check_array(plane, "plane", (4,))
    norm = float(np.linalg.norm(p[:3]))
    if norm < 1e-12:
        raise InputError("plane: normal (a, b, c) is zero", field="plane", code="range")
    return p / norm


def remove_plane(xyz: np.ndarray, plane=TABLE_PLANE, *,
                 distance: float = FILTER.plane_distance) -> np.ndarray:
    """Return the indices of points more than ``distance`` above ``plane``.

    Parameters
    ----------
    xyz : (n, 3) float
        Points in metres.
    plane : (4,) float
        ``(a, b, c, d)`` with ``a x + b y + c z + d = 0``; the side the normal
        points to is "above". Default: the table ``z = 0`` of the base frame.
    distance : float
        Points closer to the plane than this (m), or below it, are dropped. It
        must exceed the depth noise: the Kinect model gives sigma ~1.4 mm at
        0.75 m, and in simulated captures 5 mm lets through ~1 table point in
        400k while keeping a 6 mm thin knife handle; 8 mm loses most of a
        butcher knife.

    Returns
    -------
    (m,) int64
    """
    p = _check_plane(plane)
    signed = xyz @ p[:3] + p[3]
    return np.flatnonzero(signed > distance)


def ransac_plane(xyz: np.ndarray, *, distance: float = FILTER.plane_distance,
                 n_iter: int = FILTER.ransac_iterations,
                 seed: int = 0) -> np.ndarray:
    """Return the dominant plane ``(a, b, c, d)`` found by RANSAC (open3d).

    The normal is oriented so that the majority of the non-inlier points lie
    above the plane (the object sits on the table).

    Parameters
    ----------
    xyz : (n, 3) float
    distance : float
        Inlier threshold in metres.
    n_iter : int
        RANSAC iterations.
    seed : int
        Seed of open3d's random generator, for a reproducible plane.
    """
    import open3d as o3d

    if len(xyz) < 3:
        raise InputError(f"xyz: RANSAC needs at least 3 points, got {len(xyz)}",
                         field="xyz", code="empty")
    o3d.utility.random.seed(int(seed))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    model, inliers = pcd.segment_plane(distance_threshold=float(distance), ransac_n=3,
                                       num_iterations=int(n_iter))
    p = np.asarray(model, dtype=np.float64)
    p = p / np.linalg.norm(p[:3])
    out = np.ones(len(xyz), bool)
    out[np.asarray(inliers, dtype=np.int64)] = False
    if out.any() and np.median(xyz[out] @ p[:3] + p[3]) < 0:
        p = -p
    return p


def crop_distance(xyz: np.ndarray, *, max_distance: float = FILTER.max_distance,
                  origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Return the indices of points within ``max_distance`` (m) of ``origin``.

    Parameters
    ----------
    xyz : (n, 3) float
    max_distance : float
        Radius in metres; farther points are background (walls, floor).
    origin : (3,) float
        Centre of the kept ball, in the cloud's frame (default: robot base).
    """
    if not max_distance > 0:
        raise InputError(f"max_distance must be > 0 m, got {max_distance}",
                         field="max_distance", code="range")
    o = check_array(origin, "origin", (3,))
    d2 = ((xyz - o) ** 2).sum(axis=1)
    return np.flatnonzero(d2 <= max_distance**2)


#: Above this many points, :func:`filter_cloud` runs the outlier test on a
#: 3 mm voxel grid instead of per point (2-5x fewer neighbour queries, same
#: verdicts on the test and simulated clouds: strays are alone in their voxel).
OUTLIER_GRID_ABOVE = 5000
OUTLIER_GRID_VOXEL = 0.003


def remove_outliers(xyz: np.ndarray, *, k: int = FILTER.outlier_k,
                    std_ratio: float = FILTER.outlier_std,
                    voxel: float | None = None) -> np.ndarray:
    """Return the indices of points that are not statistical outliers.

    A point is an outlier when its mean distance to its ``k`` nearest
    neighbours exceeds the mean of that quantity over the cloud by more than
    ``std_ratio`` standard deviations (PCL's StatisticalOutlierRemoval).

    Parameters
    ----------
    xyz : (n, 3) float
    k : int
        Neighbours per point.
    std_ratio : float
        Threshold in standard deviations.
    voxel : float or None
        When given (m), the test runs on the centroids of a voxel grid of this
        size (statistics weighted by the points per voxel) and every point
        shares its voxel's verdict: an isolated stray point is alone in its
        voxel either way, and a dense cloud needs far fewer queries.
    """
    from scipy.spatial import cKDTree

    n = len(xyz)
    if n <= k:
        return np.arange(n)
    if voxel is None:
        pts, weight, inverse = xyz, None, None
    else:
        ijk = np.floor((xyz - xyz.min(axis=0)) / voxel).astype(np.int64)
        dims = ijk.max(axis=0) + 1
        _, inverse, weight = np.unique((ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2],
                                       return_inverse=True, return_counts=True)
        inverse = inverse.ravel()
        pts = np.stack([np.bincount(inverse, xyz[:, a]) for a in range(3)], axis=1)
        pts /= weight[:, None]
        if len(pts) <= k:
            return np.arange(n)
    tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)  # faster build, same answer
    dist, _ = tree.query(pts, k=k + 1, workers=-1)
    mean_d = dist[:, 1:].mean(axis=1)
    mu = np.average(mean_d, weights=weight)
    sd = np.sqrt(np.average((mean_d - mu) ** 2, weights=weight))
    ok = mean_d <= mu + std_ratio * sd
    return np.flatnonzero(ok if inverse is None else ok[inverse])


def filter_cloud(cloud: PointCloud, *, plane=TABLE_PLANE,
                 plane_distance: float = FILTER.plane_distance,
                 max_distance: float = FILTER.max_distance, origin=(0.0, 0.0, 0.0),
                 outlier_k: int = FILTER.outlier_k, outlier_std: float = FILTER.outlier_std,
                 seed: int = 0) -> FilterResult:
    """Return the points of ``cloud`` that belong to the object on the table.

    Steps, in order: support-plane removal, distance crop, statistical outlier
    removal.

    Parameters
    ----------
    cloud : PointCloud
        The scene in the robot base frame.
    plane : (4,) float, ``"ransac"`` or None
        The known support plane (default ``z = 0``), ``"ransac"`` to find it in
        the cloud, or None to skip plane removal.
    plane_distance : float
        Points within this height (m) of the plane are dropped.
    max_distance : float
        Points farther than this (m) from ``origin`` are dropped.
    origin : (3,) float
    outlier_k, outlier_std : int, float
        See :func:`remove_outliers`; ``outlier_k=0`` skips the step. Above
        :data:`OUTLIER_GRID_ABOVE` points the test runs on a 3 mm voxel grid.
    seed : int
        RANSAC seed.

    Raises
    ------
    InputError
        When no point is left (``code="empty"``), naming the step that removed
        the last of them.
    """
    xyz = check_points(cloud.xyz, "xyz", allow_empty=True)
    if not plane_distance >= 0:
        raise InputError(f"plane_distance must be >= 0 m, got {plane_distance}",
                         field="plane_distance", code="range")
    if outlier_k < 0 or not outlier_std > 0:
        raise InputError(f"need outlier_k >= 0 and outlier_std > 0, got {outlier_k}, "
                         f"{outlier_std}", field="outlier_k", code="range")
    n = len(xyz)
    if n == 0:
        raise InputError("cloud: has no points", field="xyz", code="empty")
    index = np.arange(n)
    dropped = {"plane": 0, "distance": 0, "outliers": 0}
    used_plane = None
    if plane is not None:
        if isinstance(plane, str):
            if plane != "ransac":
                raise InputError(f"plane: expected (a, b, c, d), 'ransac' or None, got {plane!r}",
                                 field="plane", code="format")
            used_plane = ransac_plane(xyz, distance=plane_distance / 2.0, seed=seed)
        else:
            used_plane = _check_plane(plane)
        index = index[remove_plane(xyz[index], used_plane, distance=plane_distance)]
        dropped["plane"] = n - len(index)
        _require(index, n, "support-plane removal",
                 f"no point is more than {plane_distance} m above the plane "
                 f"{np.round(used_plane, 4).tolist()}; is the cloud in the robot base frame "
                 f"(table at z = 0) and in metres?")
    m = len(index)
    index = index[crop_distance(xyz[index], max_distance=max_distance, origin=origin)]
    dropped["distance"] = m - len(index)
    _require(index, n, "distance crop",
             f"no point within {max_distance} m of {list(origin)}; wrong frame or units?")
    if outlier_k > 0:
        m = len(index)
        grid = OUTLIER_GRID_VOXEL if m > OUTLIER_GRID_ABOVE else None
        index = index[remove_outliers(xyz[index], k=outlier_k, std_ratio=outlier_std,
                                      voxel=grid)]
        dropped["outliers"] = m - len(index)
    return FilterResult(index=index.astype(np.int64), plane=used_plane, dropped=dropped)


def _require(index: np.ndarray, n: int, step: str, why: str) -> None:
    if len(index) == 0:
        raise InputError(f"cloud: no points left after {step} (of {n}): {why}",
                         field="xyz", code="empty")
