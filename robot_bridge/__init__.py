"""robot_bridge: the robot backends (pybullet and hardware), the object library,
exploration, grasp trials and the ``fgrasp`` command."""

__all__: list[str] = []
