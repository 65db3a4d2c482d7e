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
    "StrokeProposal": ".face_strokes",
    "propose_stroke": ".face_strokes",
    "random_stroke": ".face_strokes",
    "plan_stroke": ".stroke_planning",
    "plan_random_stroke": ".stroke_planning",
    "concatenate_traces": ".haptics",
    "area_weighted_sd": ".uncertainty",
    "prior_cloud": ".uncertainty",
    "spatial_update": ".spatial",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
