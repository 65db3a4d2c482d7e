"""grasp_service: gripper model, friction cones, antipodal sampling, Ferrari-Canny L1
with per-contact friction, the planner, and the zenoh service."""

from fgrasp_core.lazy import lazy_exports

# Each public name -> the module defining it, imported on first use (fgrasp_core.lazy):
# ``import grasp_service`` loads none of them.
_WHERE = {
    "FrictionMode": ".grasp",
    "GraspClient": ".client",
    "GraspService": ".service",
    "ServiceConfig": ".service",
    "ServiceError": ".schema",
    "compare_modes": ".compare",
    "grasp_from_cloud": ".grasp_pipeline",
    "Grasp": ".grasp",
    "GripperCollisionChecker": ".gripper",
    "PandaHand": ".gripper",
    "PlanResult": ".planner",
    "PlanningCache": ".planning_cache",
    "REJECTION_STAGES": ".planner",
    "ferrari_canny_l1": ".quality",
    "ferrari_canny_l1_batch": ".quality",
    "grasps_from_dicts": ".grasp",
    "grasps_to_dicts": ".grasp",
    "plan": ".planner",
    "pose_from_msg": ".grasp",
    "pose_to_msg": ".grasp",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
