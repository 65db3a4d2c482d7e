"""friction_model: point clouds, filtering, supervoxels, haptic traces and the
visuo-haptic GMM/GMR friction estimator (Le et al., sections III-V)."""

from .active import (
    StrokeProposal,
    area_weighted_sd,
    concatenate_traces,
    prior_cloud,
    propose_stroke,
    random_stroke,
)
from .association import Association, associate
from .checks import InputError
from .estimated_cloud import EstimatedCloud, RegionSummary
from .estimator import FrictionEstimator
from .filtering import (
    TABLE_PLANE,
    FilterResult,
    crop_distance,
    filter_cloud,
    ransac_plane,
    remove_outliers,
    remove_plane,
)
from .gmm import ConvergenceWarning, GMMRegularization
from .gmr import Conditional, condition
from .haptics import DEFAULT_MIN_NORMAL_FORCE, HapticTrace, friction_samples, read_trace
from .pipeline import estimate_friction
from .pointcloud import PointCloud, read_cloud, write_cloud
from .spatial import spatial_update
from .supervoxels import Supervoxels, supervoxels

__all__ = [
    "InputError",
    "PointCloud",
    "read_cloud",
    "write_cloud",
    "HapticTrace",
    "read_trace",
    "friction_samples",
    "DEFAULT_MIN_NORMAL_FORCE",
    "TABLE_PLANE",
    "FilterResult",
    "filter_cloud",
    "remove_plane",
    "ransac_plane",
    "crop_distance",
    "remove_outliers",
    "Supervoxels",
    "supervoxels",
    "Association",
    "associate",
    "GMMRegularization",
    "ConvergenceWarning",
    "Conditional",
    "condition",
    "FrictionEstimator",
    "EstimatedCloud",
    "RegionSummary",
    "estimate_friction",
    "StrokeProposal",
    "propose_stroke",
    "random_stroke",
    "concatenate_traces",
    "area_weighted_sd",
    "prior_cloud",
    "spatial_update",
]
