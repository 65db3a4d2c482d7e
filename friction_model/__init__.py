"""friction_model: point clouds, filtering, supervoxels, haptic traces and the
visuo-haptic GMM/GMR friction estimator (Le et al., sections III-V)."""

from fgrasp_core.lazy import lazy_exports

# Each public name -> the module defining it, imported on first use (fgrasp_core.lazy):
# ``import friction_model`` loads none of them.
_WHERE = {
    "InputError": "fgrasp_core.errors",
    "PointCloud": ".pointcloud",
    "read_cloud": ".pointcloud",
    "write_cloud": ".pointcloud",
    "HapticTrace": ".haptics",
    "read_trace": ".haptics",
    "friction_samples": ".haptics",
    "TABLE_PLANE": ".filtering",
    "FilterResult": ".filtering",
    "filter_cloud": ".filtering",
    "remove_plane": ".filtering",
    "ransac_plane": ".filtering",
    "crop_distance": ".filtering",
    "remove_outliers": ".filtering",
    "Supervoxels": ".supervoxels",
    "supervoxels": ".supervoxels",
    "Association": ".association",
    "associate": ".association",
    "GMMRegularization": ".gmm",
    "ConvergenceWarning": ".gmm",
    "Conditional": ".gmr",
    "condition": ".gmr",
    "FrictionEstimator": ".estimator",
    "EstimatedCloud": ".estimated_cloud",
    "RegionSummary": ".estimated_cloud",
    "estimate_friction": ".pipeline",
    "StrokeProposal": ".active",
    "propose_stroke": ".active",
    "random_stroke": ".active",
    "concatenate_traces": ".active",
    "area_weighted_sd": ".active",
    "prior_cloud": ".active",
    "spatial_update": ".spatial",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
