"""The Franka driver: a Franka arm and hand through franky-control, served as ``fgrasp.robot/1``.

``FrankaBackend`` implements RobotBackend on the arm (IK on the robot's model,
the rotate-and-hold trial, the impedance-controlled stroke); ``python -m
robot_bridge.franka.driver`` serves it over zenoh; ``FrankySimWorld`` runs
franky-sim (the libfranka protocol on MuJoCo) with a library object on loopback
for tests and trials without an arm. Names load lazily (franky, mujoco).
"""

from importlib import import_module

__all__ = ["FrankaBackend", "FrankaParams", "assemble_trace", "FrankySimWorld", "SimObserver",
           "ExternalWrenchEstimate", "WrenchTopic", "solve_ik", "FR3_LIMITS", "PANDA_LIMITS",
           "open_franka"]

_WHERE = {
    "FrankaBackend": "backend", "FrankaParams": "backend", "assemble_trace": "backend",
    "FrankySimWorld": "sim_world", "SimObserver": "sim_world",
    "ExternalWrenchEstimate": "wrench", "WrenchTopic": "wrench",
    "solve_ik": "kinematics", "FR3_LIMITS": "kinematics", "PANDA_LIMITS": "kinematics",
    "open_franka": "driver",
}


def __getattr__(name):
    if name in _WHERE:
        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module 'robot_bridge.franka' has no attribute {name!r}")
