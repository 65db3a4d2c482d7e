"""grasp_service: gripper model, friction cones, antipodal sampling, Ferrari-Canny L1
with per-contact friction, the planner, and the zenoh service."""

__all__: list[str] = []
