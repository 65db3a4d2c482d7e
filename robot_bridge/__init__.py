"""robot_bridge: the robot backends (pybullet and hardware), the object library,
exploration, grasp trials and their ``fgrasp`` sub-commands (the experiments that run
them over many objects are in :mod:`fgrasp_app.experiment`).

Names load lazily, so ``import robot_bridge`` needs neither pybullet nor zenoh.
"""

from fgrasp_core.lazy import lazy_exports

_WHERE = {
    "RobotBackend": ".backend", "TrialResult": ".backend", "FailureStage": ".backend",
    "DEFAULT_GRASP_FORCE": ".backend", "DEFAULT_NORMAL_FORCE": ".backend",
    "PybulletBackend": ".sim.pybullet_backend",
    "ObjectSpec": ".objects.types", "load_object": ".objects.library",
    "list_objects": ".objects.library", "true_friction": ".objects.geometry",
    "part_index": ".objects.geometry", "choose_stroke": ".objects.strokes",
    "check_stroke": ".objects.strokes", "hand_press_direction": ".objects.strokes",
    "TrialParams": ".sim.execution", "ExploreParams": ".sim.exploration",
    "HardwareBackend": ".hardware", "DEFAULT_PRESS_DIRECTION": ".backend",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
