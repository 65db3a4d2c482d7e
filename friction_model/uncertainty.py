"""How much of an object is still unknown: area weights, the stopping statistic, the prior.

:func:`area_weighted_sd` is the statistic an exploration loop stops on, and
:func:`prior_cloud` the estimate before any stroke (every point equally
unknown) from which a first stroke can be planned
(:func:`friction_model.stroke_planning.plan_stroke`).

Area weighting: the cloud's density varies with distance and view, so each
point stands for the surface of the voxel it occupies (``voxel_size`` a side,
area ``voxel_size**2`` shared equally among the points in that voxel); an
area-weighted mean is the mean over occupied voxels of the within-voxel mean.
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError, check_positive

from .estimated_cloud import EstimatedCloud
from .params import PLANNER, SUPERVOXELS
from .pointcloud import PointCloud

__all__ = ["point_areas", "area_weighted_sd", "prior_cloud", "DEFAULT_VOXEL_SIZE"]

#: Edge (m) of the voxel whose area a point stands for (the supervoxels' voxel).
DEFAULT_VOXEL_SIZE = PLANNER.voxel_size


def point_areas(xyz: np.ndarray, voxel_size: float = DEFAULT_VOXEL_SIZE) -> np.ndarray:
    """Return (n,) the surface area (m^2) each point of ``xyz`` (n, 3) stands for.

    Each occupied voxel of edge ``voxel_size`` stands for ``voxel_size**2`` of
    surface, shared equally among its points.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    if len(xyz) == 0:
        return np.zeros(0)
    keys = np.floor((xyz - xyz.min(axis=0)) / voxel_size).astype(np.int64)
    extent = keys.max(axis=0) + 1
    if float(np.prod(extent.astype(np.float64))) < 2.0 ** 62:
        # one int64 per voxel (row-major over the extents): a 1-D unique, several times
        # faster than unique over rows, with the same voxels
        flat = (keys[:, 0] * extent[1] + keys[:, 1]) * extent[2] + keys[:, 2]
        _, inv, counts = np.unique(flat, return_inverse=True, return_counts=True)
    else:
        _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    return voxel_size ** 2 / counts[inv.ravel()]


def area_weighted_sd(estimated: EstimatedCloud, *, voxel_size: float = DEFAULT_VOXEL_SIZE
                     ) -> float:
    """Return the mean predicted SD of friction, weighted by the area each point stands for.

    ``sum(a_i sd_i) / sum(a_i)`` with ``a_i`` from :func:`point_areas`: the mean
    over occupied ``voxel_size`` voxels of the mean SD of their points, so a
    densely seen face does not outweigh a sparsely seen one of the same size.

    Raises
    ------
    InputError
        An empty cloud or a non-positive ``voxel_size``.
    """
    check_positive(voxel_size, "voxel_size")
    if len(estimated) == 0:
        raise InputError("estimated: has no points", field="estimated", code="empty")
    a = point_areas(estimated.cloud.xyz, voxel_size)
    return float(np.sum(a * estimated.mu_sd) / np.sum(a))


def prior_cloud(cloud: PointCloud, *, mu_var: float = 1.0, seed: int = 0,
                voxel_resolution: float = SUPERVOXELS.voxel_resolution,
                seed_resolution: float = SUPERVOXELS.seed_resolution,
                **filter_kwargs) -> EstimatedCloud:
    """Return the object points before any stroke: regions, every point equally unknown.

    Filters ``cloud`` as :func:`friction_model.estimate_friction` does
    (``filter_kwargs`` go to :func:`friction_model.filtering.filter_cloud`),
    cuts it into supervoxels and sets ``mu = 0``, ``mu_var`` everywhere, nothing
    explored, so a first stroke can be planned from geometry
    (:func:`friction_model.stroke_planning.plan_stroke`).
    """
    from .filtering import filter_cloud
    from .supervoxels import supervoxels

    check_positive(mu_var, "mu_var")
    filt = filter_cloud(cloud, seed=seed, **filter_kwargs)
    obj = cloud.select(filt.index)
    sv = supervoxels(obj.xyz, obj.rgb, obj.normals, voxel_resolution=voxel_resolution,
                     seed_resolution=seed_resolution)
    n = len(obj)
    return EstimatedCloud(obj, np.zeros(n), np.full(n, float(mu_var)), sv.labels,
                          np.zeros(n, bool))
