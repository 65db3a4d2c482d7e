"""grasp_service: gripper model, friction cones, antipodal sampling, Ferrari-Canny L1
with per-contact friction, the planner, and the zenoh service."""

from .grasp import (
    FrictionMode,
    Grasp,
    grasps_from_dicts,
    grasps_to_dicts,
    pose_from_msg,
    pose_to_msg,
)
from .gripper import GripperCollisionChecker, PandaHand
from .planner import REJECTION_STAGES, PlanResult, plan
from .quality import ferrari_canny_l1, ferrari_canny_l1_batch

__all__ = [
    "FrictionMode",
    "Grasp",
    "GripperCollisionChecker",
    "PandaHand",
    "PlanResult",
    "REJECTION_STAGES",
    "ferrari_canny_l1",
    "ferrari_canny_l1_batch",
    "grasps_from_dicts",
    "grasps_to_dicts",
    "plan",
    "pose_from_msg",
    "pose_to_msg",
]
