"""The Franka backend: RobotBackend on a Franka arm and hand through franky-control.

franky-control (PyPI ``franky-control``) is the maintained Python client of
libfranka; this backend speaks to the arm's FCI (or to franky-sim, which serves
the same protocol) and implements the trial and the stroke of the driver
protocol (docs/robot-driver-protocol.md, section "The Franka driver"):

- ``execute``: every waypoint is solved by IK on the robot's own model before
  the arm moves (an unreachable grasp is a result, never a motion); joint move
  to the pre-grasp pose, straight Cartesian approach, ``grasp`` at the set
  force, straight lift, joint move back to the start pose, last joint rotated,
  hold, open. The object counts as held while the gripper's opening stays
  within the grasp's width band (a real hand's only sensor); with an observer
  (franky-sim, or a tracker on hardware) also by the pybullet trial's rules.
- ``explore``: fingers closed, tool pointing down, the fingertip pressed onto
  the path's start under Cartesian impedance control with a force constraint
  along the press direction (hybrid force/position: force along z, stiffness in
  x, y and the rotations), slid to the end at constant speed, lifted. Forces
  come from a :class:`~robot_bridge.franka.wrench.WrenchSource` (the external
  wrench estimate, or an F/T topic), tared above the start in free space; the
  normal is the commanded press direction (+z up), contact points are the
  fingertip's forward kinematics.
- ``capture`` needs a camera source, ``object_pose`` an observer: a bare arm has
  neither, and says so.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from grasp_service.grasp import Grasp
from grasp_service.gripper import PANDA_MAX_WIDTH, width_refusal

from ..backend import (
    DEFAULT_GRASP_FORCE,
    DEFAULT_NORMAL_FORCE,
    DEFAULT_PRESS_DIRECTION,
    FailureStage,
    RobotBackend,
    TrialResult,
    check_press_direction,
    pregrasp_unreachable,
    trial_waypoints,
)
from ..recordings.bag_trace import split_forces
from ..wire import RobotUnavailable
from .kinematics import FR3_LIMITS, HOME_Q, JointLimits, affine_to_matrix, solve_ik
from .wrench import ExternalWrenchEstimate, WrenchSource

__all__ = ["FrankaBackend", "FrankaParams", "assemble_trace", "MAX_HAND_FORCE", "TOOL_DOWN"]

log = logging.getLogger("robot_bridge.franka")

#: The Franka Hand's continuous grasp force, N.
MAX_HAND_FORCE = 70.0
#: End-effector orientation of a stroke: tool z pointing down, x along the base's x.
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class FrankaParams:
    """Settings of the Franka trial and stroke (SI units).

    Attributes
    ----------
    pregrasp_distance, lift_height : float
        Stand-off on the approach axis before the grasp; straight lift after it, m.
    rotate_angle, hold_time : float
        Last-joint rotation at the start pose (rad); hold afterwards (s).
    joint_dynamics, cartesian_dynamics : float
        franky's relative dynamics factor (fraction of the arm's velocity,
        acceleration and jerk limits) of joint moves and of straight Cartesian
        lines (0.1: about 0.17 m/s, the pybullet trial's 0.15 m/s).
    gripper_speed : float
        Finger speed, m/s.
    width_tolerance : float
        The grasp counts as closed on the object while the opening stays within
        this (m) of the grasp's width (libfranka's epsilon inner / outer).
    open_margin : float
        Opening beyond the grasp's width before the approach, m.
    max_slip, max_push : float
        With an observer: in-hand slip that loses the grasp; object motion
        during the approach that fails it (m), as the pybullet trial's.
    fingertip_offset : float
        From the end-effector frame (between the pads) to the closed fingertips'
        lowest point along the tool z, m (Franka Hand: 8.8 mm).
    hover : float
        Height above the stroke's start where the sensor is tared, m.
    stroke_speed : float
        Sliding speed, m/s.
    press_time : float
        At most this long (s) for the pressing fingertip to come to rest on the
        surface before sliding.
    translational_stiffness, rotational_stiffness : float
        Impedance along the free directions (N/m, N m/rad).
    sample_period : float
        Trace sampling period, s.
    tare_time : float
        Free-space averaging before the press, s.
    """

    pregrasp_distance: float = 0.10
    lift_height: float = 0.10
    rotate_angle: float = math.pi / 2
    hold_time: float = 1.0
    joint_dynamics: float = 0.5
    cartesian_dynamics: float = 0.1
    gripper_speed: float = 0.05
    width_tolerance: float = 0.01
    open_margin: float = 0.02
    max_slip: float = 0.02
    max_push: float = 0.01
    fingertip_offset: float = 0.0088
    hover: float = 0.03
    stroke_speed: float = 0.02
    press_time: float = 5.0
    translational_stiffness: float = 1000.0
    rotational_stiffness: float = 100.0
    sample_period: float = 0.01
    tare_time: float = 0.3


def assemble_trace(ee_poses: np.ndarray, forces: np.ndarray, t: np.ndarray, *,
                   bias: np.ndarray, fingertip_offset: float,
                   press_direction=(0.0, 0.0, -1.0)) -> HapticTrace:
    """Return the HapticTrace of sampled end-effector poses and raw forces.

    Parameters
    ----------
    ee_poses : (k, 4, 4) float64
        ``base_from_end_effector`` at each sample.
    forces : (k, 3) float64
        Raw force readings in the base frame, N.
    t : (k,) float64
        Sample times, s (made relative to the first).
    bias : (3,) float64
        The free-space reading (tare), subtracted from every force.
    fingertip_offset : float
        Fingertip below the end-effector origin along its z, m.
    press_direction : (3,) array_like
        The commanded press direction (into the surface); the normal is its opposite.
    """
    d = check_vector(press_direction, "press_direction", 3)
    normal = -d / np.linalg.norm(d)
    contact = ee_poses[:, :3, 3] + fingertip_offset * ee_poses[:, :3, 2]
    fn, ft = split_forces(np.asarray(forces, dtype=np.float64) - bias, normal)
    return HapticTrace(contact, ft, fn, np.asarray(t, dtype=np.float64) - t[0])


def _translate(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 3] += d
    return out


class FrankaBackend(RobotBackend):
    """A Franka arm and hand reached through franky-control.

    Parameters
    ----------
    host : str
        The robot's FCI address (franky-sim: its loopback hostname).
    seed : int
        Kept for the protocol's ``reset``; a real arm has no randomness to seed.
    wrench : WrenchSource, optional
        Stroke forces (default: the external wrench estimate ``O_F_ext_hat_K``).
    observer : object, optional
        Scoring and object pose (``object_pose()``, ``reset_object()``,
        ``mark_grasped()``, ``slip()``, ``fingers()``, ``held(max_slip)``): franky-sim's
        :class:`~robot_bridge.franka.sim_world.SimObserver` or a tracker.
    camera : callable, optional
        ``camera(views) -> PointCloud`` in the base frame.
    limits : JointLimits
        The arm's joint limits (FR3 by default; ``PANDA_LIMITS`` for a Panda).
    realtime : bool
        Enforce libfranka's real-time scheduling (a real arm on a PREEMPT_RT kernel).
    params : FrankaParams
    """

    def __init__(self, host: str, *, seed: int = 0, wrench: WrenchSource | None = None,
                 observer=None, camera=None, limits: JointLimits = FR3_LIMITS,
                 realtime: bool = False, params: FrankaParams = FrankaParams()):
        import franky

        self._franky = franky
        self.host = host
        self.seed = int(seed)
        self.params = params
        self.limits = limits
        self.observer = observer
        self.camera = camera
        self.wrench = wrench if wrench is not None else ExternalWrenchEstimate()
        self._realtime = franky.RealtimeConfig.Enforce if realtime else franky.RealtimeConfig.Ignore
        self._connect()

    def _connect(self) -> None:
        """Open the arm's and the hand's connections (and clear a reflex).

        Raises
        ------
        RobotUnavailable
            The arm does not answer at ``host``.
        """
        f = self._franky
        try:
            self.robot = f.Robot(self.host, realtime_config=self._realtime)
            self.gripper = f.Gripper(self.host)
            self.robot.recover_from_errors()
            # the kinematic model and the flange/tool frames come with the connection
            self._model = self.robot.model
            state = self.robot.state
            self._F_T_EE, self._EE_T_K = state.F_T_EE, state.EE_T_K
        except f.Exception as exc:
            raise RobotUnavailable(f"cannot connect to the Franka at {self.host!r} ({exc}); is "
                                   f"the arm on, FCI enabled in Desk, and the address right?"
                                   ) from None

    def _reconnect(self, exc: Exception) -> None:
        """Replace connections libfranka has given up on (``NetworkException``).

        libfranka drops the connection when the arm's 1 kHz state stops arriving for
        a second; every later command then fails, so the driver connects again
        instead of failing for good. Raises RobotUnavailable when the arm is gone.
        """
        log.warning("the connection to the Franka at %r dropped (%s); connecting again",
                    self.host, exc)
        self.robot = self.gripper = None
        self._connect()

    # -- kinematics -----------------------------------------------------------------------

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Return ``base_from_end_effector`` (4, 4) at joint angles ``q``."""
        f = self._franky
        return affine_to_matrix(self._model.pose(f.Frame.EndEffector, np.asarray(q),
                                                 self._F_T_EE, self._EE_T_K))

    def ik(self, T: np.ndarray, q_seed=None):
        """Return the :class:`~robot_bridge.franka.kinematics.IKSolution` for pose ``T``."""
        f = self._franky

        def jac(q):
            return np.asarray(self._model.zero_jacobian(f.Frame.EndEffector, np.asarray(q),
                                                        self._F_T_EE, self._EE_T_K))

        return solve_ik(self.fk, jac, T, limits=self.limits, q_seed=q_seed)

    def _line_ok(self, A: np.ndarray, B: np.ndarray, q0: np.ndarray, n: int = 6):
        """Return the joint angles at ``B`` if the straight line A -> B stays solvable and
        continuous from ``q0`` (no joint jumps more than 0.5 rad between steps), else None."""
        from scipy.spatial.transform import Rotation, Slerp

        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([A[:3, :3], B[:3, :3]])))
        q = q0
        for s in np.linspace(0.0, 1.0, n)[1:]:
            T = np.eye(4)
            T[:3, :3] = slerp([s]).as_matrix()[0]
            T[:3, 3] = (1 - s) * A[:3, 3] + s * B[:3, 3]
            sol = self.ik(T, q_seed=q)
            if not sol.ok or np.max(np.abs(sol.q - q)) > 0.5:
                return None
            q = sol.q
        return q

    # -- motions --------------------------------------------------------------------------

    def _move_joints(self, q: np.ndarray) -> None:
        f = self._franky
        self.robot.move(f.JointWaypointMotion([f.JointWaypoint(f.JointState(np.asarray(q)))],
                                              relative_dynamics_factor=self.params.joint_dynamics))

    def _move_pose(self, T: np.ndarray) -> None:
        f = self._franky
        self.robot.move(f.CartesianMotion(f.Affine(np.asarray(T)),
                                          relative_dynamics_factor=self.params.cartesian_dynamics))

    def _ee(self) -> np.ndarray:
        return affine_to_matrix(self.robot.state.O_T_EE)

    # -- RobotBackend ---------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> None:
        """Open the hand, move the arm to the start pose, put the object back (simulation)."""
        if seed is not None:
            self.seed = int(seed)
        try:
            self._go_home()
        except self._franky.NetworkException as exc:  # reset is safe to repeat
            self._reconnect(exc)
            self._go_home()
        if self.observer is not None and hasattr(self.observer, "reset_object"):
            self.observer.reset_object()

    def _go_home(self) -> None:
        self.robot.recover_from_errors()
        self.gripper.move(PANDA_MAX_WIDTH, self.params.gripper_speed)
        self._move_joints(HOME_Q)

    def object_pose(self) -> np.ndarray:
        """Return the object's pose from the observer (a bare arm cannot see it)."""
        if self.observer is None:
            raise InputError("this Franka driver has no object observer (perception or a "
                             "fiducial tracker); object_pose is unavailable", field="",
                             code="invalid")
        return self.observer.object_pose()

    def capture(self, views: int = 3) -> PointCloud:
        """Return a cloud from the camera source (a bare arm has no camera)."""
        if self.camera is None:
            raise InputError("this Franka driver has no camera source; capture is "
                             "unavailable (record with `fgrasp cloud from-rgbd` or from a "
                             "bag)", field="views", code="invalid")
        return self.camera(views)

    def explore(self, start, end, *, normal_force: float = DEFAULT_NORMAL_FORCE,
                press_direction=None) -> HapticTrace:
        """Press ``normal_force`` N at ``start`` and slide to ``end``; return the trace.

        The tool points straight down and the force constraint is along the base z,
        so ``press_direction`` (the :class:`~robot_bridge.backend.RobotBackend`
        argument) may only be straight down (None or ``[0, 0, -1]``); the forces are
        split about it. Any other direction is refused before the arm moves.
        """
        p = self.params
        start = check_vector(start, "start", 3)
        end = check_vector(end, "end", 3)
        press = check_press_direction(press_direction, start, end)
        if float(press @ np.asarray(DEFAULT_PRESS_DIRECTION)) < 1.0 - 1e-6:
            raise InputError(f"press_direction {np.round(press, 3).tolist()}: this Franka "
                             f"backend presses straight down only (its tool points down)",
                             field="press_direction", code="invalid")
        length = float(np.linalg.norm(end - start))
        if length < 1e-3:
            raise InputError(f"start and end are {1000 * length:.1f} mm apart; a stroke needs "
                             f"1 mm or more", field="end", code="range")
        lift = np.array([0.0, 0.0, p.fingertip_offset + p.hover])
        T_above = np.eye(4)
        T_above[:3, :3] = TOOL_DOWN
        T_above[:3, 3] = start + lift
        T_end = _translate(T_above, end - start)
        above = self.ik(T_above, q_seed=HOME_Q)
        if not above.ok or self._line_ok(T_above, T_end, above.q) is None:
            raise InputError(f"the stroke {np.round(start, 3).tolist()} -> "
                             f"{np.round(end, 3).tolist()} m is out of the arm's reach",
                             field="start", code="range")
        self.robot.recover_from_errors()
        self.gripper.move(0.0, p.gripper_speed)
        self._move_joints(above.q)
        self._move_pose(T_above)
        bias = self._tare()
        poses, forces, times = self._slide(T_above, start, end, normal_force)
        self.robot.recover_from_errors()
        self._move_pose(_translate(self._ee(), np.array([0.0, 0.0, p.hover])))
        trace = assemble_trace(poses, forces, times, bias=bias,
                               fingertip_offset=p.fingertip_offset, press_direction=press)
        if np.all(trace.f_normal < 0.5):
            log.warning("stroke: the %s reading stayed under 0.5 N (franky-sim reports "
                        "O_F_ext_hat_K = 0; give the driver an F/T topic)", self.wrench.name)
        return trace

    def _tare(self) -> np.ndarray:
        samples = []
        t_end = time.monotonic() + self.params.tare_time
        while time.monotonic() < t_end:
            samples.append(self.wrench.read(self.robot.state))
            time.sleep(self.params.sample_period)
        return np.mean(samples, axis=0)

    def _slide(self, T_above, start, end, normal_force):
        """Press and slide under impedance control; return (poses, forces, times) sampled."""
        f, p = self._franky, self.params
        motion = f.CartesianImpedanceTrackingMotion(
            translational_stiffness=p.translational_stiffness,
            rotational_stiffness=p.rotational_stiffness,
            force_constraints=[None, None, -float(normal_force), None, None, None])
        T = T_above.copy()
        T[:3, 3] = start + np.array([0.0, 0.0, p.fingertip_offset])
        motion.set_reference(f.CartesianReference(target=f.Affine(T)))
        self.robot.move(motion, asynchronous=True)
        poses, forces, times = [], [], []
        try:
            self._wait_for_contact(p.press_time)
            duration = float(np.linalg.norm(end - start)) / p.stroke_speed
            t0 = time.monotonic()
            while True:
                s = min(1.0, (time.monotonic() - t0) / duration)
                T[:3, 3] = start + s * (end - start) + np.array([0.0, 0.0, p.fingertip_offset])
                motion.set_reference(f.CartesianReference(target=f.Affine(T)))
                state = self.robot.state
                poses.append(affine_to_matrix(state.O_T_EE))
                forces.append(self.wrench.read(state))
                times.append(time.monotonic())
                if s >= 1.0:
                    break
                time.sleep(p.sample_period)
        finally:
            self.robot.stop()
            try:
                self.robot.join_motion(timeout=5.0)
            except f.ControlException as exc:  # stopping an impedance motion preempts it
                if "preempted" not in str(exc):
                    raise
        return np.stack(poses), np.stack(forces), np.asarray(times)

    def _wait_for_contact(self, timeout: float) -> None:
        """Wait until the pressing fingertip has stopped descending (it rests on the surface
        under the force constraint), at most ``timeout`` s."""
        period = self.params.sample_period
        z = [self._ee()[2, 3]]
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            time.sleep(period)
            z.append(self._ee()[2, 3])
            # 10 samples within 0.2 mm, after moving down at least 1 mm: resting on contact
            if len(z) > 10 and z[0] - z[-1] > 1e-3 and np.ptp(z[-10:]) < 2e-4:
                return

    def execute(self, grasp: Grasp, *, grasp_force: float = DEFAULT_GRASP_FORCE) -> TrialResult:
        """Run the rotate-and-hold trial of ``grasp``; return its result."""
        t_wall = time.perf_counter()
        p = self.params
        force = float(grasp_force)
        if not (math.isfinite(force) and 0 < force <= MAX_HAND_FORCE):
            raise InputError(f"grasp_force: must be in (0, {MAX_HAND_FORCE:g}] N (the Franka "
                             f"Hand's continuous force), got {grasp_force}",
                             field="grasp_force", code="range")
        width0: list[float] = []
        obs = self.observer

        def result(ok: bool, stage: FailureStage, reason: str = "") -> TrialResult:
            if obs is not None:
                disp = obs.slip()
            else:  # a bare hand measures only its own opening
                disp = abs(self.gripper.width - width0[0]) if width0 else 0.0
            return TrialResult(grasp, ok, stage, float(disp), reason,
                               time.perf_counter() - t_wall)

        refusal = width_refusal(grasp.width, "the Franka Hand")
        if refusal:
            return result(False, FailureStage.APPROACH, refusal)
        T_grasp, T_pre, T_lift = trial_waypoints(grasp, p.pregrasp_distance, p.lift_height)
        pre = self.ik(T_pre, q_seed=HOME_Q)
        if not pre.ok:
            return result(False, FailureStage.UNREACHABLE, pregrasp_unreachable(T_pre, pre))
        q_grasp = self._line_ok(T_pre, T_grasp, pre.q)
        if q_grasp is None or self._line_ok(T_grasp, T_lift, q_grasp) is None:
            which = "approach" if q_grasp is None else "lift"
            return result(False, FailureStage.UNREACHABLE,
                          f"the {which} line leaves the arm's reach or its joint limits; the "
                          f"arm did not move")
        q_rot = HOME_Q.copy()
        q_rot[6] = float(np.clip(HOME_Q[6] + p.rotate_angle, self.limits.lower[6] + 0.02,
                                 self.limits.upper[6] - 0.02))
        stage = FailureStage.APPROACH
        try:
            self.robot.recover_from_errors()
            T_obj0 = obs.object_pose() if obs is not None else None
            self.gripper.move(min(PANDA_MAX_WIDTH, grasp.width + p.open_margin), p.gripper_speed)
            self._move_joints(pre.q)
            self._move_pose(T_grasp)
            if obs is not None:
                push = float(np.linalg.norm(obs.object_pose()[:3, 3] - T_obj0[:3, 3]))
                if push > p.max_push:
                    return self._end(result(False, stage, f"the hand pushed the object "
                                                          f"{1000 * push:.0f} mm during the "
                                                          f"approach"))
            stage = FailureStage.CLOSE
            closed = self.gripper.grasp(grasp.width, p.gripper_speed, force,
                                        epsilon_inner=p.width_tolerance,
                                        epsilon_outer=p.width_tolerance)
            width0.append(self.gripper.width)
            if not closed:
                return self._end(result(False, stage, f"the hand closed to "
                                                      f"{1000 * width0[0]:.0f} mm, not within "
                                                      f"{1000 * p.width_tolerance:.0f} mm of "
                                                      f"the grasp's {1000 * grasp.width:.0f} "
                                                      f"mm: nothing between the fingers"))
            if obs is not None:
                left, right = obs.fingers()
                if not (left and right):
                    which = "the left finger" if right else ("the right finger" if left
                                                             else "both fingers")
                    return self._end(result(False, stage, f"{which} closed on nothing"))
                obs.mark_grasped()
            checks = ((FailureStage.LIFT, "while moving back to the start pose",
                       lambda: (self._move_pose(T_lift), self._move_joints(HOME_Q))),
                      (FailureStage.ROTATE, "during the rotation",
                       lambda: self._move_joints(q_rot)),
                      (FailureStage.HOLD, "during the hold", lambda: time.sleep(p.hold_time)))
            for stage, when, act in checks:
                act()
                ok, why = self._held(grasp.width)
                if not ok:
                    return self._end(result(False, stage, f"{when} {why}"))
            return self._end(result(True, FailureStage.NONE))
        except self._franky.NetworkException as exc:
            self._reconnect(exc)
            return self._end(result(False, stage, f"the connection to the arm dropped ({exc}); "
                                                  f"the driver connected again"))
        except self._franky.Exception as exc:
            self.robot.recover_from_errors()
            return self._end(result(False, stage, f"the robot stopped: {exc}"))

    def _held(self, width: float) -> tuple[bool, str]:
        w = self.gripper.width
        if w < width - self.params.width_tolerance:
            return False, (f"the hand closed to {1000 * w:.0f} mm (grasp {1000 * width:.0f} "
                           f"mm): the object is gone")
        if self.observer is not None:
            return self.observer.held(self.params.max_slip)
        return True, ""

    def _end(self, result: TrialResult) -> TrialResult:
        """Open the hand (the trial's last step) and return ``result``."""
        try:
            self.gripper.move(PANDA_MAX_WIDTH, self.params.gripper_speed)
        except self._franky.Exception as exc:
            log.warning("opening the hand after the trial failed: %s", exc)
        return result

    def close(self) -> None:
        """Release the wrench source; franky closes its connections with the objects."""
        if self.wrench is not None:
            self.wrench.close()
        self.robot = self.gripper = None
