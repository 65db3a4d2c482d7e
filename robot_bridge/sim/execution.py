"""Grasp execution and the rotate-and-hold test (paper, Sec. V-C).

The arm goes from its start pose to a pre-grasp pose (IK), approaches along
the gripper's +z, closes with the set grasp force, moves back to the start
pose (lifting the object), rotates about the last joint, and holds. The trial
succeeds when the object is still held at the end. Every waypoint is solved
before the arm moves: an unreachable grasp fails with the reason and no motion.

"Held" is decided from physics, not from the Coulomb bound: both fingers touch
the object, the object touches nothing else, and the object has slid less than
:attr:`TrialParams.max_slip` in the hand since the fingers closed.

The trial steps only as long as the motion needs (the defaults; the
settings of the first release are :data:`LEGACY_TRIAL_PARAMS`): the fingers
open while the arm moves to the pre-grasp pose; waits end once the arm (or the
closing fingers, or the object in the hand) has come to rest; a grasp that
drops or slips past the limit during the lift or the rotation fails there,
without finishing the motion; the hold ends early once the object is at rest in
the hand with the slip projected over the rest of the hold well inside the
limit. The arm's links (not the hand, not the fingers) do not collide with the
object (a planned grasp keeps them far from it), and the backend restores a
saved snapshot of the settled world instead of rebuilding it for every trial.
``benchmarks/bench_trials.py`` checks that outcomes agree with the old settings.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError
from grasp_service.grasp import Grasp
from grasp_service.gripper import PANDA_MAX_WIDTH, width_refusal

from ..backend import FailureStage, TrialResult, pregrasp_unreachable, trial_waypoints
from .panda import FINGER_JOINTS, HOME_Q, MAX_FINGER_FORCE, Panda
from .scene import TIME_STEP, Scene, object_pose

__all__ = ["TrialParams", "LEGACY_TRIAL_PARAMS", "run_trial", "check_grasp_force",
           "ARM_LINKS"]

#: The arm's links that never hold the object (the hand is 8, the fingers 9 and 10).
ARM_LINKS = tuple(range(8))
# Waits end when every arm joint turns slower than this (rad/s) ...
_REST_JOINT_SPEED = 0.02
# ... and the fingers close slower than this (m/s), for _REST_STEPS steps in a row.
_REST_FINGER_SPEED = 0.002
_REST_STEPS = 6
# Drops and slips are watched for every this many steps during the lift and rotation.
_WATCH_EVERY = 12
# A contact of the object with the table or the hand counts above this normal force (N).
_TOUCH_FORCE = 0.01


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
    settle_detection : bool
        End waits (after each move, the close, the hold) once things are at
        rest, and fail a dropped or slipped grasp during the lift and rotation
        where it happens; False steps the fixed times of the first release.
    min_hold_time : float
        With ``settle_detection``, the hold lasts at least this long (s) and
        ends early only when the object moved less than ``hold_rest_slip`` (m)
        in the hand over the last 0.1 s and the slip projected to the end of
        ``hold_time`` stays under half of ``max_slip``.
    hold_rest_slip : float
    ik_every : int
        Physics steps between IK waypoints of straight-line moves (joint
        angles are interpolated in between).
    arm_collides_with_object : bool
        Whether the arm's links (:data:`ARM_LINKS`) collide with the object.
    reuse_world : bool
        The backend restores the settled world from a snapshot instead of
        rebuilding it for each trial.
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
    settle_detection: bool = True
    min_hold_time: float = 0.3
    hold_rest_slip: float = 0.0005
    ik_every: int = 4
    arm_collides_with_object: bool = False
    reuse_world: bool = True


#: The rotate-and-hold test as first released: fixed waits, full arm
#: collisions, a rebuilt world per trial. (A 0.25 m/s approach and IK every 8
#: steps were tried as well and dropped: they changed outcomes, 49 of 54 the
#: same, one grasp unreachable.)
LEGACY_TRIAL_PARAMS = TrialParams(settle_detection=False, arm_collides_with_object=True,
                                  reuse_world=False)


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
        """The object touches the table or a robot link other than the fingers.

        A contact point counts when it pushes (normal force above
        :data:`_TOUCH_FORCE`) or the bodies overlap: pybullet also reports points
        up to its contact threshold apart with no force, and a mug rim 1 mm
        below the palm is not resting on it.
        """
        pb, s = self.pb, self.scene

        def real(c) -> bool:
            return c[9] > _TOUCH_FORCE or c[8] < 0.0

        if any(real(c) for c in pb.getContactPoints(s.body, s.table,
                                                       physicsClientId=s.client)):
            return True
        return any(c[3] not in FINGER_JOINTS and real(c)
                   for c in pb.getContactPoints(s.robot, s.body, physicsClientId=s.client))

    def slip(self) -> float:
        if self.com_hand0 is None:
            return 0.0
        return float(np.linalg.norm(self.com_in_hand() - self.com_hand0))


class _Lost(Exception):
    """Raised from the step callback when the grasp is lost mid-motion."""


def _watch(panda: Panda, mon: _Monitor, params: TrialParams):
    """Return a step callback that raises _Lost once a finger lets go or the slip passes
    ``max_slip`` (checked every ``_WATCH_EVERY`` steps)."""
    count = [0]

    def on_step():
        count[0] += 1
        if count[0] % _WATCH_EVERY:
            return
        left, right = mon.fingers_touching()
        if not (left and right) or mon.slip() > params.max_slip:
            raise _Lost
    return on_step


def _rest(panda: Panda, max_time: float, at_rest) -> None:
    """Step until ``at_rest()`` has held for _REST_STEPS steps in a row, or ``max_time`` s."""
    calm = 0
    for _ in range(int(round(max_time / TIME_STEP))):
        panda.step()
        calm = calm + 1 if at_rest() else 0
        if calm >= _REST_STEPS:
            return


def _arm_still(panda: Panda) -> bool:
    st = panda.pb.getJointStates(panda.robot, range(7), physicsClientId=panda.cid)
    return max(abs(s[1]) for s in st) < _REST_JOINT_SPEED


def _fingers_still(panda: Panda, mon: _Monitor) -> bool:
    st = panda.pb.getJointStates(panda.robot, FINGER_JOINTS, physicsClientId=panda.cid)
    return max(abs(s[1]) for s in st) < _REST_FINGER_SPEED and all(mon.fingers_touching())


def set_arm_object_collisions(scene: Scene, enabled: bool) -> None:
    """Switch collisions between the arm's links (:data:`ARM_LINKS`) and the object on or off."""
    import pybullet as pb

    for link in ARM_LINKS:
        for obj_link in range(-1, len(scene.link_part)):
            pb.setCollisionFilterPair(scene.robot, scene.body, link, obj_link, int(enabled),
                                      physicsClientId=scene.client)


def _hold(panda: Panda, mon: _Monitor, params: TrialParams) -> None:
    """Hold for ``hold_time``, or less once the object rests in the hand (settle detection)."""
    n = int(round(params.hold_time / TIME_STEP))
    if not params.settle_detection:
        panda.step(n)
        return
    window = max(1, int(round(0.1 / TIME_STEP)))
    n_min = int(round(params.min_hold_time / TIME_STEP))
    history = [mon.slip()]
    for k in range(1, n + 1):
        panda.step()
        if k % window:
            continue
        history.append(mon.slip())
        ok, _ = _held(mon, params)
        if not ok:
            return                       # lost: the caller reports why
        rate = abs(history[-1] - history[-2])            # m per window
        projected = history[-1] + rate * (n - k) / window
        if k >= n_min and rate < params.hold_rest_slip and projected < 0.5 * params.max_slip:
            return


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

    refusal = width_refusal(grasp.width, "the Panda")
    if refusal:
        return result(False, FailureStage.APPROACH, refusal)

    T_grasp, T_pre, T_lift = trial_waypoints(grasp, params.pregrasp_distance,
                                             params.lift_height)
    # solve every waypoint before moving: an unreachable grasp never moves the arm
    pre = panda.ik(T_pre, q_seed=HOME_Q)
    if not pre.ok:
        return result(False, FailureStage.UNREACHABLE, pregrasp_unreachable(T_pre, pre))
    approach_path = panda.plan_line(T_pre, T_grasp, pre.q, speed=params.approach_speed,
                                    ik_every=params.ik_every)
    if approach_path is None:
        return result(False, FailureStage.UNREACHABLE,
                      f"the approach line to {np.round(T_grasp[:3, 3], 3).tolist()} m leaves "
                      f"the arm's reach; the arm did not move")
    lift_path = panda.plan_line(T_grasp, T_lift, approach_path[-1], speed=params.lift_speed,
                                ik_every=params.ik_every)
    if lift_path is None:
        return result(False, FailureStage.UNREACHABLE,
                      "the lift after the grasp leaves the arm's reach; the arm did not move")

    fast = params.settle_detection
    settle = 0.0 if fast else 0.1
    if not params.arm_collides_with_object:
        set_arm_object_collisions(scene, False)

    def rest_arm():
        if fast:
            _rest(panda, 0.1, lambda: _arm_still(panda))

    T_obj0 = object_pose(scene)
    opening = min(PANDA_MAX_WIDTH, grasp.width + 0.02)
    if not fast:  # the fingers open first; otherwise they open on the way
        panda.open(opening)
    panda.hold_fingers(opening)
    panda.move_joints(pre.q, speed=params.joint_speed, settle=settle)
    rest_arm()
    panda.follow(approach_path, settle=settle)
    rest_arm()
    push = float(np.linalg.norm(object_pose(scene)[:3, 3] - T_obj0[:3, 3]))
    if push > params.max_push:
        return result(False, FailureStage.APPROACH,
                      f"the hand pushed the object {1000 * push:.0f} mm during the approach")

    panda.squeeze(force)
    if fast:
        _rest(panda, params.close_time, lambda: _fingers_still(panda, mon))
    else:
        panda.step(int(round(params.close_time / TIME_STEP)))
    left, right = mon.fingers_touching()
    if not (left and right):
        which = "both fingers" if not (left or right) else ("the left finger" if not left
                                                            else "the right finger")
        return result(False, FailureStage.CLOSE,
                      f"{which} closed on nothing (opening now {1000 * panda.width():.0f} mm)")
    mon.com_hand0 = mon.com_in_hand()

    def watched(motion) -> None:
        """Run ``motion``; with settle detection stop it where the grasp is lost."""
        if not fast:
            motion()
            return
        panda.on_step = _watch(panda, mon, params)
        try:
            motion()
        except _Lost:
            pass
        finally:
            panda.on_step = None

    def lift():
        panda.follow(lift_path, settle=settle)
        rest_arm()
        if fast and not _held(mon, params)[0]:
            return                     # not held at the top of the lift line: fail now
        panda.move_joints(HOME_Q, speed=params.joint_speed, settle=settle)
        rest_arm()

    watched(lift)
    ok, why = _held(mon, params)
    if not ok:
        return result(False, FailureStage.LIFT, f"while moving back to the start pose {why}")

    q_rot = HOME_Q.copy()
    q_rot[6] = float(np.clip(HOME_Q[6] + params.rotate_angle, -2.9, 2.9))
    watched(lambda: panda.move_joints(q_rot, speed=params.joint_speed, settle=0.0))
    ok, why = _held(mon, params)
    if not ok:
        return result(False, FailureStage.ROTATE, f"during the rotation {why}")

    _hold(panda, mon, params)
    ok, why = _held(mon, params)
    if not ok:
        return result(False, FailureStage.HOLD, f"during the hold {why}")
    return result(True, FailureStage.NONE)
