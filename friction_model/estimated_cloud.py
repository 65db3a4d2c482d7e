"""The estimator's output: a point cloud with friction, its variance and regions.

On disk it is a PLY whose vertices carry, beside x y z and colour, the float
properties ``mu`` and ``mu_var``, the int ``region`` and the uchar ``explored``
(MeshLab and Open3D show them as scalar fields). A plain
:func:`friction_model.read_cloud` of the file gives a PointCloud whose
``extra`` holds the same four arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_friction, check_vector

from .pointcloud import PointCloud, read_cloud, write_cloud

__all__ = ["EstimatedCloud", "RegionSummary"]

_FIELDS = ("mu", "mu_var", "region", "explored")


@dataclass(frozen=True, eq=False)
class RegionSummary:
    """Per-region statistics of an estimated cloud (one row per region).

    Attributes
    ----------
    region : (r,) int64
        Region labels, ascending.
    n_points : (r,) int64
    mu : (r,) float64
        Mean estimated friction over the region's points.
    mu_sd : (r,) float64
        Root of the mean predicted variance over the region's points.
    explored : (r,) bool
        Whether the stroke touched the region.
    centroid : (r, 3) float64
        Mean position (m).
    """

    region: np.ndarray
    n_points: np.ndarray
    mu: np.ndarray
    mu_sd: np.ndarray
    explored: np.ndarray
    centroid: np.ndarray

    def to_dicts(self) -> list[dict]:
        """Return one JSON-ready dict per region."""
        return [{"region": int(r), "n_points": int(n), "mu": float(m), "mu_sd": float(s),
                 "explored": bool(e), "centroid": [float(c) for c in x]}
                for r, n, m, s, e, x in zip(self.region, self.n_points, self.mu, self.mu_sd,
                                            self.explored, self.centroid, strict=True)]


@dataclass(frozen=True, eq=False)
class EstimatedCloud:
    """Object points with estimated friction and its uncertainty.

    Attributes
    ----------
    cloud : PointCloud
        The object points (support plane and background removed).
    mu : (n,) float64
        Estimated friction coefficient (GMR conditional mean), >= 0.
    mu_var : (n,) float64
        Its conditional variance (dimensionless^2), >= 0.
    region : (n,) int64
        Supervoxel label of each point.
    explored : (n,) bool
        Whether the point's region was touched by the stroke.
    """

    cloud: PointCloud
    mu: np.ndarray
    mu_var: np.ndarray
    region: np.ndarray
    explored: np.ndarray

    def __post_init__(self):
        n = len(self.cloud)
        object.__setattr__(self, "mu", check_friction(self.mu, "mu", n))
        var = check_vector(self.mu_var, "mu_var", n, allow_empty=True)
        if var.size and var.min() < 0:
            raise InputError(f"mu_var: variances must be >= 0, min is {var.min():.3g}",
                             field="mu_var", code="range")
        object.__setattr__(self, "mu_var", var)
        object.__setattr__(self, "region",
                           check_vector(self.region, "region", n, dtype=np.int64,
                                        allow_empty=True))
        object.__setattr__(self, "explored",
                           check_vector(self.explored, "explored", n, dtype=bool,
                                        allow_empty=True))

    def __len__(self) -> int:
        return len(self.cloud)

    @property
    def mu_sd(self) -> np.ndarray:
        """(n,) predicted standard deviation of friction."""
        return np.sqrt(self.mu_var)

    def region_summary(self) -> RegionSummary:
        """Return mean friction, mean uncertainty and explored flag of every region."""
        labels, inv, counts = np.unique(self.region, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        r = len(labels)
        mu = np.bincount(inv, self.mu, r) / counts
        var = np.bincount(inv, self.mu_var, r) / counts
        explored = np.bincount(inv, self.explored.astype(float), r) > 0
        centroid = np.stack([np.bincount(inv, self.cloud.xyz[:, a], r) for a in range(3)],
                            axis=1) / counts[:, None]
        return RegionSummary(region=labels, n_points=counts.astype(np.int64), mu=mu,
                             mu_sd=np.sqrt(var), explored=explored, centroid=centroid)

    def to_ply(self, path=None) -> bytes:
        """Return the cloud as binary PLY bytes (writing ``path`` atomically when given)."""
        extra = {k: v for k, v in self.cloud.extra.items() if k not in _FIELDS}
        extra.update(mu=self.mu.astype(np.float32), mu_var=self.mu_var.astype(np.float32),
                     region=self.region.astype(np.int32),
                     explored=self.explored.astype(np.uint8))
        c = self.cloud
        return write_cloud(PointCloud(c.xyz, c.rgb, c.normals, extra, c.viewpoints), path)

    @classmethod
    def from_ply(cls, source) -> EstimatedCloud:
        """Read an estimated cloud from a PLY path or bytes (``mu`` and ``mu_var`` required)."""
        cloud = read_cloud(source)
        where = source if isinstance(source, str) else "<bytes>"
        missing = [k for k in ("mu", "mu_var") if k not in cloud.extra]
        if missing:
            raise InputError(f"{where}: PLY lacks vertex property {', '.join(missing)}; "
                             f"not an estimated cloud",
                             field=missing[0], code="missing")
        n = len(cloud)
        ex = cloud.extra
        region = ex.get("region", np.zeros(n, np.int64))
        explored = ex.get("explored", np.zeros(n, np.uint8)) != 0
        rest = {k: v for k, v in ex.items() if k not in _FIELDS}
        try:
            return cls(PointCloud(cloud.xyz, cloud.rgb, cloud.normals, rest, cloud.viewpoints),
                       ex["mu"].astype(np.float64), ex["mu_var"].astype(np.float64),
                       region.astype(np.int64), explored)
        except InputError as exc:
            raise InputError(f"{where}: {exc}", field=exc.field, code=exc.code) from None
