"""The whole estimation: filter -> supervoxels -> fit -> predict (paper, fig. 2).

:func:`estimate_friction` takes the scene cloud and one stroke and returns the
object points with friction and variance, plus a JSON-ready summary: the
materials found, what each step dropped and how long each stage took.
"""

from __future__ import annotations

import time

import numpy as np

from fgrasp_core.checks import InputError

from .estimated_cloud import EstimatedCloud
from .estimator import FrictionEstimator
from .filtering import TABLE_PLANE, filter_cloud
from .haptics import HapticTrace
from .params import ASSOCIATION, FILTER, MIXTURE, SUPERVOXELS
from .pointcloud import PointCloud
from .supervoxels import supervoxels

__all__ = ["estimate_friction", "check_estimate_params", "ESTIMATE_PARAMS"]

#: Keyword parameters of :func:`estimate_friction` and their bounds:
#: ``(kind, low, high, may be None)``; kind ``"float"``, ``"int"``, ``"vec3"`` or ``"plane"``.
#: The bounds keep every stage's work finite (a 1e-300 m voxel would never finish).
ESTIMATE_PARAMS = {
    "n_materials": ("int", 1, 16, True),
    "seed": ("int", 0, 2**63 - 1, False),
    "plane": ("plane", None, None, True),
    "plane_distance": ("float", 0.0, 0.5, False),
    "max_distance": ("float", 1e-3, 100.0, False),
    "origin": ("vec3", -100.0, 100.0, False),
    "outlier_k": ("int", 0, 100, False),
    "outlier_std": ("float", 1e-3, 100.0, False),
    "voxel_resolution": ("float", 1e-4, 1.0, False),
    "seed_resolution": ("float", 1e-4, 1.0, False),
    "color_importance": ("float", 0.0, 1e3, False),
    "spatial_importance": ("float", 0.0, 1e3, False),
    "normal_importance": ("float", 0.0, 1e3, False),
    "max_association_distance": ("float", 1e-4, 1.0, False),
    "min_normal_force": ("float", 1e-3, 1e3, False),
    "edge_radius": ("float", 0.0, 1.0, False),
    "edge_color_jump": ("float", 0.0, 10.0, False),
    "force_ratio": ("float", 0.0, 1e6, True),
    "max_mu": ("float", 1e-3, 100.0, True),
    "max_materials": ("int", 1, 16, False),
    "max_iter": ("int", 1, 10000, False),
}


def _number(value, name: str, kind: str, low, high):
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(f"{name}: expected a number, got {type(value).__name__}", field=name,
                         code="format")
    if kind == "int" and float(value) != int(value):
        raise InputError(f"{name}: expected a whole number, got {value!r}", field=name,
                         code="format")
    v = int(value) if kind == "int" else float(value)
    if not (np.isfinite(float(v)) and low <= v <= high):
        raise InputError(f"{name}: must be in [{low:g}, {high:g}], got {value!r}", field=name,
                         code="range")
    return v


def check_estimate_params(params: dict) -> None:
    """Raise InputError naming the first parameter of :func:`estimate_friction` in
    ``params`` that is unknown, of the wrong type or outside :data:`ESTIMATE_PARAMS`."""
    for name, value in params.items():
        rule = ESTIMATE_PARAMS.get(name)
        if rule is None:
            raise InputError(f"{name}: not a parameter of estimate_friction (known: "
                             f"{', '.join(sorted(ESTIMATE_PARAMS))})", field=name,
                             code="unknown")
        kind, low, high, nullable = rule
        if value is None:
            if not nullable:
                raise InputError(f"{name}: may not be null", field=name, code="format")
        elif kind == "plane":
            if value == "ransac":
                continue
            if isinstance(value, str) or not isinstance(value, list | tuple | np.ndarray) \
                    or len(value) != 4:
                raise InputError(f"plane: expected 'ransac', null or [a, b, c, d], got "
                                 f"{str(value)[:80]}", field=name, code="format")
            for i, c in enumerate(value):
                _number(c, f"plane[{i}]", "float", -1e3, 1e3)
        elif kind == "vec3":
            if isinstance(value, str) or not isinstance(value, list | tuple | np.ndarray) \
                    or len(value) != 3:
                raise InputError(f"{name}: expected [x, y, z] in m", field=name, code="format")
            for i, c in enumerate(value):
                _number(c, f"{name}[{i}]", "float", low, high)
        else:
            _number(value, name, kind, low, high)


def estimate_friction(cloud: PointCloud, trace: HapticTrace, *,
                      n_materials: int | None = None, seed: int = 0,
                      plane=TABLE_PLANE, plane_distance: float = FILTER.plane_distance,
                      max_distance: float = FILTER.max_distance, origin=(0.0, 0.0, 0.0),
                      outlier_k: int = FILTER.outlier_k,
                      outlier_std: float = FILTER.outlier_std,
                      voxel_resolution: float = SUPERVOXELS.voxel_resolution,
                      seed_resolution: float = SUPERVOXELS.seed_resolution,
                      color_importance: float = SUPERVOXELS.color_importance,
                      spatial_importance: float = SUPERVOXELS.spatial_importance,
                      normal_importance: float = SUPERVOXELS.normal_importance,
                      max_association_distance: float = ASSOCIATION.max_distance,
                      min_normal_force: float = ASSOCIATION.min_normal_force,
                      edge_radius: float = ASSOCIATION.edge_radius,
                      edge_color_jump: float = ASSOCIATION.edge_color_jump,
                      force_ratio: float | None = ASSOCIATION.force_ratio,
                      max_mu: float | None = ASSOCIATION.max_mu,
                      max_materials: int = MIXTURE.max_materials,
                      max_iter: int = MIXTURE.max_iter,
                      regularization=None) -> tuple[EstimatedCloud, dict]:
    """Return friction and its variance on the object's points, and a summary.

    Parameters
    ----------
    cloud : PointCloud
        The scene in the robot base frame (m), table at ``z = 0`` by default.
    trace : HapticTrace
        One stroke, in the same frame (m, N, s).
    n_materials : int or None
        Number of materials; chosen by BIC (1 .. ``max_materials``) when None.
    seed : int
        Seed of every random choice (RANSAC, k-means start, subsampling).
    plane, plane_distance, max_distance, origin, outlier_k, outlier_std
        See :func:`friction_model.filtering.filter_cloud`.
    voxel_resolution, seed_resolution, color_importance, spatial_importance, \
normal_importance
        See :func:`friction_model.supervoxels.supervoxels`.
    max_association_distance : float
        Samples farther than this (m) from every object point are rejected.
    min_normal_force : float
        Samples with less normal force (N) are dropped.
    edge_radius, edge_color_jump : float
        Samples within ``edge_radius`` (m) of a colour edge (an RGB jump over
        ``edge_color_jump``) are set aside; ``edge_radius=0`` keeps them.
    force_ratio : float or None
        Samples whose normal force is more than this factor from the stroke's
        median (lift-off, impact) are dropped; None keeps them.
    max_mu : float or None
        Samples with a larger friction ratio are dropped as implausible.
    max_materials, max_iter
        See :class:`FrictionEstimator`.
    regularization : GMMRegularization, optional
        The mixture's floors and background (default
        :data:`friction_model.gmm.DEFAULT_REGULARIZATION`).

    Returns
    -------
    estimated : EstimatedCloud
        The object points only.
    summary : dict
        JSON-ready: ``materials`` (mu, sd, weight, rgb of each material),
        ``background``, ``dropped`` (points per filter step, samples per
        reason), ``timing_s`` per stage, counts of points, regions, samples.

    Raises
    ------
    InputError
        No point left after filtering, no usable sample, a trace far from the
        cloud (wrong frame or units), a parameter of the wrong type or outside
        its bounds (:data:`ESTIMATE_PARAMS`).
    """
    if not isinstance(cloud, PointCloud):
        raise InputError(f"cloud: expected a PointCloud, got {type(cloud).__name__}",
                         field="cloud", code="format")
    if not isinstance(trace, HapticTrace):
        raise InputError(f"trace: expected a HapticTrace, got {type(trace).__name__}",
                         field="trace", code="format")
    check_estimate_params({k: v for k, v in locals().items() if k in ESTIMATE_PARAMS})
    timing = {}
    t0 = time.perf_counter()
    filt = filter_cloud(cloud, plane=plane, plane_distance=plane_distance,
                        max_distance=max_distance, origin=origin, outlier_k=outlier_k,
                        outlier_std=outlier_std, seed=seed)
    obj = cloud.select(filt.index)
    t1 = time.perf_counter()
    timing["filter"] = t1 - t0
    sv = supervoxels(obj.xyz, obj.rgb, obj.normals, voxel_resolution=voxel_resolution,
                     seed_resolution=seed_resolution, color_importance=color_importance,
                     spatial_importance=spatial_importance,
                     normal_importance=normal_importance)
    t2 = time.perf_counter()
    timing["supervoxels"] = t2 - t1
    est = FrictionEstimator(n_materials, max_materials=max_materials, max_iter=max_iter,
                            max_distance=max_association_distance,
                            min_normal_force=min_normal_force, edge_radius=edge_radius,
                            edge_color_jump=edge_color_jump, force_ratio=force_ratio,
                            max_mu=max_mu,
                            random_state=seed,
                            **({} if regularization is None
                               else {"regularization": regularization}))
    try:
        est.fit(obj, sv.labels, trace)
    except np.linalg.LinAlgError as exc:
        # Regularisation keeps covariances definite for any real scene; what is
        # left is input with (almost) no variation, e.g. a handful of points.
        raise InputError(f"cloud: the object's {len(obj)} points and "
                         f"{len(trace)} samples are too uniform to fit a colour-friction "
                         f"model ({exc}); capture more of the object or check the colours",
                         field="cloud", code="invalid") from None
    t3 = time.perf_counter()
    timing["fit"] = t3 - t2
    dist = est.predict_distribution(obj)
    t4 = time.perf_counter()
    timing["predict"] = t4 - t3
    timing["total"] = t4 - t0
    # each point's material: its most responsible colour-friction component (the
    # background component last); meshing carries it onto the faces, and the planner
    # splits the solid by it for its centre-of-mass hypotheses
    material = np.argmax(dist.responsibility, axis=1).astype(np.int32)
    obj = PointCloud(obj.xyz, obj.rgb, obj.normals, {**obj.extra, "material": material},
                     obj.viewpoints)
    estimated = EstimatedCloud(obj, dist.mean, dist.var, sv.labels, est.explored_)
    assoc = est.association_
    comps = est.materials()
    materials = sorted((c for c in comps if not c["background"]), key=lambda c: c["mu"])
    for c in comps:
        c.pop("background")
    summary = {
        "n_points": len(cloud),
        "n_object_points": len(obj),
        "n_regions": sv.n_regions,
        "n_explored_regions": len(est.explored_regions_),
        "n_explored_points": int(est.explored_.sum()),
        "n_samples": assoc.n_samples,
        "n_samples_used": len(assoc),
        "dropped": {"plane": filt.dropped["plane"], "distance": filt.dropped["distance"],
                    "outliers": filt.dropped["outliers"],
                    "samples_low_force": assoc.dropped_low_force,
                    "samples_far": assoc.dropped_far,
                    "samples_edge": assoc.dropped_edge,
                    "samples_transient": assoc.dropped_transient,
                    "samples_implausible": assoc.dropped_implausible},
        "plane": None if filt.plane is None else [float(x) for x in filt.plane],
        "n_materials": est.n_materials_,
        "materials": materials,
        "background": comps[-1],
        "bic": {str(k): float(v) for k, v in est.bic_.items()},
        "converged": bool(est.converged_),
        "n_iter": int(est.n_iter_),
        "mu_range": [float(dist.mean.min()), float(dist.mean.max())],
        "mu_sd_median": float(np.median(np.sqrt(dist.var))),
        "timing_s": timing,
    }
    return estimated, summary
