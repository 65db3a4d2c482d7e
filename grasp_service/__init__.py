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

# The service side loads zenoh and process pools: imported on first use only.
_LAZY = {"GraspClient": "client", "GraspService": "service", "ServiceConfig": "service",
         "ServiceError": "schema", "compare_modes": "compare",
         "grasp_from_cloud": "grasp_pipeline", "PlanningCache": "planning_cache"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "FrictionMode",
    "GraspClient",
    "GraspService",
    "ServiceConfig",
    "ServiceError",
    "compare_modes",
    "grasp_from_cloud",
    "Grasp",
    "GripperCollisionChecker",
    "PandaHand",
    "PlanResult",
    "PlanningCache",
    "REJECTION_STAGES",
    "ferrari_canny_l1",
    "ferrari_canny_l1_batch",
    "grasps_from_dicts",
    "grasps_to_dicts",
    "plan",
    "pose_from_msg",
    "pose_to_msg",
]
