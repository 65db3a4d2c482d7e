"""Grasp execution and the rotate-and-hold test (paper, Sec. V-C).

The arm goes from its start pose to a pre-grasp pose (IK), approaches along
the gripper's +z, closes with the set grasp force, moves back to the start
pose (lifting the object), rotates about the last joint, and holds. The trial
succeeds when the object is still held at the end. Every waypoint is solved
before the arm moves: an unreachable grasp fails with the reason and no motion.

"Held" is decided from physics, not from the Coulomb bound: both fingers touch
the object, the object touches nothing else, and the object has slid less than
:attr:`TrialParams.max_slip` in the hand since the fingers closed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from friction_model.checks import InputError
from grasp_service.grasp import Grasp

from ..backend import FailureStage, TrialResult
from .panda import FINGER_JOINTS, HOME_Q, MAX_FINGER_FORCE, MAX_WIDTH, Panda
from .scene import TIME_STEP, Scene, object_pose

__all__ = ["TrialParams", "run_trial", "check_grasp_force"]


@dataclass(frozen=True)
class TrialParams:
    """Settings of the rotate-and-hold test (SI units).

    Attributes
    ----------
    pregrasp_distance : float
        Stand-off along the approach axis before the final approach, m.
    approach_speed, lift_speed : float
        Peak gripper speed on the approach and the lift lines, m/s.
    lift_height : float
        Straight lift before moving back to the start pose, m.
    joint_speed : float
        Peak joint speed of joint-space moves, rad/s.
    close_time, hold_time : float
        Seconds given to closing and to the final hold.
    rotate_angle : float
        Rotation of the last joint after returning to the start pose, rad.
    max_slip : float
        In-hand displacement of the object's centre of mass (m) above which
        the grasp counts as lost. Calibrated in simulation, not from the
        Coulomb bound: over the library's objects held grasps moved under 2 mm
        and lost ones over 10 cm, so 2 cm sits in the gap.
    max_push : float
        Object displacement during the approach (m) above which the approach failed.
    """

    pregrasp_distance: float = 0.10
    approach_speed: float = 0.15
    lift_height: float = 0.10
    lift_speed: float = 0.15
    joint_speed: float = 1.5
    close_time: float = 0.5
    rotate_angle: float = math.pi / 2
    hold_time: float = 1.0
    max_slip: float = 0.02
    max_push: float = 0.01


def check_grasp_force(grasp_force: float) -> float:
    """Return ``grasp_force`` (N) after checking it lies in (0, 20] (the Panda's finger limit)."""
    try:
        f = float(grasp_force)
    except (TypeError, ValueError):
        raise InputError(f"grasp_force: expected a number of newtons, got {grasp_force!r}",
                         field="grasp_force", code="format") from None
    if not math.isfinite(f) or f <= 0 or f > MAX_FINGER_FORCE:
        raise InputError(f"grasp_force: must be in (0, {MAX_FINGER_FORCE:g}] N (the Panda's "
                         f"finger motors give at most 20 N), got {f:g}",
                         field="grasp_force", code="range")
    return f


def _translate(T: np.ndarray, d_world: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 3] = T[:3, 3] + d_world
    return out


class _Monitor:
    """Reads contacts and the object's pose relative to the hand."""

    def __init__(self, panda: Panda, scene: Scene):
        import pybullet as pb

        self.pb, self.panda, self.scene = pb, panda, scene
        spec = scene.spec
        m = np.array([p.mass for p in spec.parts])
        self.com_obj = (m[:, None] * np.array([p.centroid() for p in spec.parts])).sum(0) / m.sum()
        self.com_hand0: np.ndarray | None = None

    def com_in_hand(self) -> np.ndarray:
        T = object_pose(self.scene)
        com = T[:3, :3] @ self.com_obj + T[:3, 3]
        G = self.panda.link_pose()
        return G[:3, :3].T @ (com - G[:3, 3])

    def fingers_touching(self) -> tuple[bool, bool]:
        pb, s = self.pb, self.scene
        return tuple(bool(pb.getContactPoints(s.robot, s.body, linkIndexA=j,
                                              physicsClientId=s.client))
                     for j in FINGER_JOINTS)

    def touches_other(self) -> bool:
        """The object touches the table or a robot link other than the fingers."""
        pb, s = self.pb, self.scene
        if pb.getContactPoints(s.body, s.table, physicsClientId=s.client):
            return True
        return any(c[3] not in FINGER_JOINTS
                   for c in pb.getContactPoints(s.robot, s.body, physicsClientId=s.client))

    def slip(self) -> float:
        if self.com_hand0 is None:
            return 0.0
        return float(np.linalg.norm(self.com_in_hand() - self.com_hand0))


def _held(mon: _Monitor, params: TrialParams) -> tuple[bool, str]:
    left, right = mon.fingers_touching()
    slip = mon.slip()
    if not (left and right):
        return False, "the object left the fingers (dropped)"
    if slip > params.max_slip:
        return False, f"the object slid {1000 * slip:.0f} mm in the hand"
    if mon.touches_other():
        return False, "the object rests on the table or the hand, not between the fingers"
    return True, ""


def run_trial(panda: Panda, scene: Scene, grasp: Grasp, *, grasp_force: float,
              params: TrialParams = TrialParams()) -> TrialResult:
    """Execute ``grasp`` on the scene's object and return the TrialResult.

    The arm must be at :data:`HOME_Q` with the object at rest. A force out of
    range raises InputError (a setting, not a grasp); everything about the grasp
    and the physics (wider than the gripper opens, out of reach, knocked over,
    slipped) is a failed TrialResult with its stage and reason, so one bad grasp
    of a batch does not stop the others.
    """
    t_wall = time.perf_counter()
    force = check_grasp_force(grasp_force)
    mon = _Monitor(panda, scene)

    def result(ok: bool, stage: FailureStage, reason: str = "") -> TrialResult:
        return TrialResult(grasp, ok, stage, mon.slip(), reason, time.perf_counter() - t_wall)

    if not 0.0 <= grasp.width <= MAX_WIDTH + 1e-9:
        return result(False, FailureStage.APPROACH,
                      f"the grasp is {1000 * grasp.width:.0f} mm wide; the Panda opens "
                      f"{1000 * MAX_WIDTH:.0f} mm at most; the arm did not move")

    T_grasp = np.asarray(grasp.pose, dtype=np.float64)
    approach = T_grasp[:3, 2]
    T_pre = _translate(T_grasp, -params.pregrasp_distance * approach)
    T_lift = _translate(T_grasp, np.array([0.0, 0.0, params.lift_height]))
    # solve every waypoint before moving: an unreachable grasp never moves the arm
    pre = panda.ik(T_pre, q_seed=HOME_Q)
    if not pre.ok:
        return result(False, FailureStage.UNREACHABLE,
                      f"no IK solution for the pre-grasp pose at "
                      f"{np.round(T_pre[:3, 3], 3).tolist()} m (best error "
                      f"{1000 * pre.position_error:.0f} mm, "
                      f"{math.degrees(pre.angle_error):.0f} deg); the arm did not move")
    approach_path = panda.plan_line(T_pre, T_grasp, pre.q, speed=params.approach_speed)
    if approach_path is None:
        return result(False, FailureStage.UNREACHABLE,
                      f"the approach line to {np.round(T_grasp[:3, 3], 3).tolist()} m leaves "
                      f"the arm's reach; the arm did not move")
    lift_path = panda.plan_line(T_grasp, T_lift, approach_path[-1], speed=params.lift_speed)
    if lift_path is None:
        return result(False, FailureStage.UNREACHABLE,
                      "the lift after the grasp leaves the arm's reach; the arm did not move")

    T_obj0 = object_pose(scene)
    panda.open(min(MAX_WIDTH, grasp.width + 0.02))
    panda.hold_fingers(min(MAX_WIDTH, grasp.width + 0.02))
    panda.move_joints(pre.q, speed=params.joint_speed)
    panda.follow(approach_path)
    push = float(np.linalg.norm(object_pose(scene)[:3, 3] - T_obj0[:3, 3]))
    if push > params.max_push:
        return result(False, FailureStage.APPROACH,
                      f"the hand pushed the object {1000 * push:.0f} mm during the approach")

    panda.squeeze(force)
    panda.step(int(round(params.close_time / TIME_STEP)))
    left, right = mon.fingers_touching()
    if not (left and right):
        which = "both fingers" if not (left or right) else ("the left finger" if not left
                                                            else "the right finger")
        return result(False, FailureStage.CLOSE,
                      f"{which} closed on nothing (opening now {1000 * panda.width():.0f} mm)")
    mon.com_hand0 = mon.com_in_hand()

    panda.follow(lift_path)
    panda.move_joints(HOME_Q, speed=params.joint_speed)
    ok, why = _held(mon, params)
    if not ok:
        return result(False, FailureStage.LIFT, f"while moving back to the start pose {why}")

    q_rot = HOME_Q.copy()
    q_rot[6] = float(np.clip(HOME_Q[6] + params.rotate_angle, -2.9, 2.9))
    panda.move_joints(q_rot, speed=params.joint_speed, settle=0.0)
    ok, why = _held(mon, params)
    if not ok:
        return result(False, FailureStage.ROTATE, f"during the rotation {why}")

    panda.step(int(round(params.hold_time / TIME_STEP)))
    ok, why = _held(mon, params)
    if not ok:
        return result(False, FailureStage.HOLD, f"during the hold {why}")
    return result(True, FailureStage.NONE)
