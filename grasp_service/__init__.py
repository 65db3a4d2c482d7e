"""grasp_service: gripper model, friction cones, antipodal sampling, Ferrari-Canny L1
with per-contact friction, the planner, and the zenoh service."""

from .grasp import FrictionMode, Grasp, grasps_from_dicts, grasps_to_dicts, pose_from_msg, pose_to_msg

__all__ = [
    "FrictionMode",
    "Grasp",
    "grasps_from_dicts",
    "grasps_to_dicts",
    "pose_from_msg",
    "pose_to_msg",
]
