"""friction_model: point clouds, filtering, supervoxels, haptic traces and the
visuo-haptic GMM/GMR friction estimator (Le et al., sections III-V)."""

from .checks import InputError
from .haptics import DEFAULT_MIN_NORMAL_FORCE, HapticTrace, friction_samples, read_trace
from .pointcloud import PointCloud, read_cloud, write_cloud

__all__ = [
    "InputError",
    "PointCloud",
    "read_cloud",
    "write_cloud",
    "HapticTrace",
    "read_trace",
    "friction_samples",
    "DEFAULT_MIN_NORMAL_FORCE",
]
