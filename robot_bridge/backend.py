"""The RobotBackend interface and the result of a grasp trial.

One interface, two backends: the pybullet world and the hardware backend
(drivers reached over zenoh). All poses are 4x4 float64 in the robot base
frame; units are SI.
"""

from __future__ import annotations

import abc
import enum
import math
from dataclasses import dataclass

import numpy as np

from fgrasp_core.tolerances import NO_DIRECTION
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from grasp_service.grasp import Grasp

__all__ = ["FailureStage", "TrialResult", "RobotBackend", "DEFAULT_GRASP_FORCE",
           "trial_waypoints", "pregrasp_unreachable",
           "DEFAULT_NORMAL_FORCE", "DEFAULT_PRESS_DIRECTION", "MAX_PRESS_ALONG_PATH",
           "check_press_direction"]

#: Grasp force (N) the paper closes with.
DEFAULT_GRASP_FORCE = 20.0
#: Normal force (N) pressed during a lateral-sliding stroke.
DEFAULT_NORMAL_FORCE = 5.0
#: Direction (base frame) a stroke presses along when the caller names none: straight
#: down, onto a top surface.
DEFAULT_PRESS_DIRECTION = (0.0, 0.0, -1.0)
#: Largest |cos| between the press direction and the path: a path that runs into the
#: surface rather than along it is refused (about 78 degrees or more between them).
MAX_PRESS_ALONG_PATH = 0.2


def check_press_direction(press_direction, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Return the unit (3,) press direction of a stroke ``start -> end`` (base frame).

    The press direction is what the robot commands: the finger presses along it and the
    wrist force is split into ``f_n`` (along it) and ``f_t`` (across it). ``None`` gives
    :data:`DEFAULT_PRESS_DIRECTION`.

    Raises
    ------
    InputError
        Not a finite 3-vector, of zero length, or not across the path (the path would run
        into the surface, not along it).
    """
    from fgrasp_core.checks import InputError, check_vector

    v = check_vector(DEFAULT_PRESS_DIRECTION if press_direction is None else press_direction,
                     "press_direction", 3)
    norm = float(np.linalg.norm(v))
    if norm < NO_DIRECTION:
        raise InputError("press_direction: must not be the zero vector", field="press_direction",
                         code="range")
    v = v / norm
    path = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    length = float(np.linalg.norm(path))
    if length > 0 and abs(float(v @ path)) / length > MAX_PRESS_ALONG_PATH:
        raise InputError(f"press_direction {np.round(v, 3).tolist()}: the path runs along it "
                         f"(into the surface), not across it; a stroke slides across the "
                         f"direction it presses", field="press_direction", code="range")
    return v


def trial_waypoints(grasp: Grasp, pregrasp_distance: float, lift_height: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the trial's hand poses ``(T_grasp, T_pre, T_lift)``, each (4, 4), base frame.

    ``T_pre`` is ``pregrasp_distance`` m back along the approach axis (the hand's z),
    ``T_lift`` ``lift_height`` m straight up from the grasp: what every backend's
    rotate-and-hold trial moves through.
    """
    T_grasp = np.asarray(grasp.pose, dtype=np.float64)
    T_pre, T_lift = T_grasp.copy(), T_grasp.copy()
    T_pre[:3, 3] -= pregrasp_distance * T_grasp[:3, 2]
    T_lift[:3, 3] += (0.0, 0.0, lift_height)
    return T_grasp, T_pre, T_lift


def pregrasp_unreachable(T_pre: np.ndarray, solution) -> str:
    """Return the reason of a trial whose pre-grasp pose ``T_pre`` (4, 4) has no IK
    solution; ``solution`` carries the best ``position_error`` (m) and ``angle_error`` (rad)."""
    return (f"no IK solution for the pre-grasp pose at "
            f"{np.round(T_pre[:3, 3], 3).tolist()} m (best error "
            f"{1000 * solution.position_error:.0f} mm, "
            f"{math.degrees(solution.angle_error):.0f} deg); the arm did not move")


class FailureStage(enum.Enum):
    """Where a grasp trial failed; ``NONE`` for a success."""

    NONE = "none"
    UNREACHABLE = "unreachable"  # no IK solution for the pre-grasp or grasp pose
    APPROACH = "approach"
    CLOSE = "close"
    LIFT = "lift"
    ROTATE = "rotate"
    HOLD = "hold"


@dataclass(frozen=True, eq=False)
class TrialResult:
    """The outcome of one executed grasp (rotate-and-hold test).

    Attributes
    ----------
    grasp : Grasp
    success : bool
        The object is still held at the end of the hold phase.
    stage : FailureStage
        ``NONE`` on success, else the first stage that failed.
    displacement : float
        How far (m) the object moved relative to the hand between closing and
        the end of the test (slip in the hand).
    reason : str
        A sentence for people (empty on success).
    seconds : float
        Wall time of the trial.
    """

    grasp: Grasp
    success: bool
    stage: FailureStage
    displacement: float
    reason: str = ""
    seconds: float = 0.0

    def to_dict(self) -> dict:
        """Return the JSON form of the result."""
        return {"grasp": self.grasp.to_dict(), "success": bool(self.success),
                "stage": self.stage.value, "displacement": float(self.displacement),
                "reason": self.reason, "seconds": float(self.seconds)}

    @classmethod
    def from_dict(cls, d: dict) -> TrialResult:
        """Return the TrialResult of its JSON form."""
        return cls(Grasp.from_dict(d["grasp"]), bool(d["success"]), FailureStage(d["stage"]),
                   float(d["displacement"]), str(d.get("reason", "")),
                   float(d.get("seconds", 0.0)))


class RobotBackend(abc.ABC):
    """A robot with a camera, a wrist force/torque sensor and a parallel gripper.

    Use as a context manager, or call :meth:`close`; every backend releases its
    connection (pybullet client, zenoh session) on every path.
    """

    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Put the robot at its home pose and the object at its start pose."""

    @abc.abstractmethod
    def object_pose(self) -> np.ndarray:
        """Return the (4, 4) ``world_from_object`` pose of the object."""

    @abc.abstractmethod
    def capture(self, views: int = 3) -> PointCloud:
        """Return one coloured cloud in the base frame, merged from ``views`` viewpoints."""

    @abc.abstractmethod
    def explore(self, start: np.ndarray, end: np.ndarray, *,
                normal_force: float = DEFAULT_NORMAL_FORCE,
                press_direction: np.ndarray | None = None) -> HapticTrace:
        """Slide the finger along the straight path ``start`` -> ``end`` ((3,) m, base
        frame, on the object's surface) pressing ``normal_force`` N along
        ``press_direction`` ((3,) base frame, default straight down; see
        :func:`check_press_direction`); return the trace.

        The trace's ``f_normal`` is the measured force along the commanded press
        direction and ``f_tangential`` the rest: what a robot knows, not the true face
        normal."""

    @abc.abstractmethod
    def execute(self, grasp: Grasp, *, grasp_force: float = DEFAULT_GRASP_FORCE) -> TrialResult:
        """Execute ``grasp`` and run the rotate-and-hold test; return the result."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release every connection the backend holds; safe to call twice."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
