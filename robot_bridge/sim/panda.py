"""The simulated Franka Panda: inverse kinematics, interpolated motion, the gripper.

Inverse kinematics runs on a second, kinematics-only pybullet client holding
another Panda, so solving never disturbs the simulated arm; a solution is
accepted only when its forward kinematics lands within tolerance of the
target. Motions are interpolated with a minimum-jerk profile (step targets make
grasped objects slip). The fingers are coupled by the scene's gear constraint
and closed under a force limit (the Panda's finger motors give at most 20 N).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from grasp_service.gripper import PANDA_MAX_WIDTH

from .scene import TIME_STEP, Scene, pose_from_pb, pose_to_pb

__all__ = ["Panda", "IKResult", "HOME_Q", "ARM_JOINTS", "FINGER_JOINTS", "GRIPPER_LINK",
           "HAND_LINK", "FT_JOINT", "MAX_FINGER_FORCE", "min_jerk"]

#: The arm's start configuration (rad): hand 0.36 m above the table, pointing down.
HOME_Q = np.array([0.0, -0.4, 0.0, -2.4, 0.0, 2.0, 0.785])
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
#: ``panda_grasptarget``: midway between the finger pads, the DESIGN's gripper frame.
GRIPPER_LINK = 11
HAND_LINK = 8
#: The fixed joint between the flange and the hand: the wrist force/torque sensor.
FT_JOINT = 8
MAX_FINGER_FORCE = 20.0
JOINT_LOWER = np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671])
JOINT_UPPER = np.array([2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671])
IK_SEEDS = (
    np.array([0.0, -0.4, 0.0, -2.4, 0.0, 2.0, 0.785]),
    np.array([0.0, 0.3, 0.0, -2.2, 0.0, 1.0, 0.785]),      # hand horizontal, forward
    np.array([0.0, 0.6, 0.0, -1.8, 0.0, 1.0, 0.785]),
    np.array([0.0, 0.0, 0.0, -1.6, 0.0, 1.6, 0.785]),
    np.array([0.8, 0.2, 0.0, -2.0, 0.0, 2.0, 0.785]),
    np.array([-0.8, 0.2, 0.0, -2.0, 0.0, 2.0, 0.785]),
)
_ARM_FORCE = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
# pybullet's IK limits of the arm and both fingers (built once: the IK runs every step)
_IK_LOWER = list(map(float, JOINT_LOWER)) + [0.0, 0.0]
_IK_UPPER = list(map(float, JOINT_UPPER)) + [0.04, 0.04]
_IK_RANGES = list(map(float, JOINT_UPPER - JOINT_LOWER)) + [0.04, 0.04]
_ARM_FORCE_LIST = list(map(float, _ARM_FORCE))


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Return the minimum-jerk time scaling ``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


@dataclass(frozen=True)
class IKResult:
    """One inverse-kinematics answer.

    Attributes
    ----------
    q : (7,) float64
        Arm joint angles (rad); valid only when ``ok``.
    ok : bool
    position_error, angle_error : float
        Forward-kinematics error of ``q`` (m, rad).
    """

    q: np.ndarray
    ok: bool
    position_error: float
    angle_error: float


class Panda:
    """The Panda of one scene, with a kinematics-only twin for IK.

    Parameters
    ----------
    scene : Scene
    ik_client : int
        A pybullet client holding nothing but the twin (made by the caller,
        who also closes it).
    on_step : callable, optional
        Called after every physics step (monitors).
    """

    def __init__(self, scene: Scene, ik_client: int, *, twin: int,
                 on_step: Callable[[], None] | None = None):
        import pybullet as pb

        self.pb = pb
        self.scene = scene
        self.cid = scene.client
        self.robot = scene.robot
        self.ik_client = ik_client
        self.twin = twin
        self.on_step = on_step
        self.steps = 0
        self.finger_force = MAX_FINGER_FORCE
        #: set once the wrist sensor of this world is switched on
        self.ft_enabled = False

    # ------------------------------------------------------------------ state
    def q(self) -> np.ndarray:
        """Return the (7,) arm joint angles."""
        st = self.pb.getJointStates(self.robot, ARM_JOINTS, physicsClientId=self.cid)
        return np.array([s[0] for s in st])

    def width(self) -> float:
        """Return the finger opening (m)."""
        st = self.pb.getJointStates(self.robot, FINGER_JOINTS, physicsClientId=self.cid)
        return float(st[0][0] + st[1][0])

    def link_pose(self, link: int = GRIPPER_LINK) -> np.ndarray:
        """Return the (4, 4) world pose of a link frame (default: the gripper frame)."""
        s = self.pb.getLinkState(self.robot, link, computeForwardKinematics=True,
                                 physicsClientId=self.cid)
        return pose_from_pb(s[4], s[5])

    # ------------------------------------------------------------------ kinematics
    def fk(self, q: np.ndarray, link: int = GRIPPER_LINK) -> np.ndarray:
        """Return the (4, 4) pose of ``link`` at arm angles ``q`` (twin, no physics)."""
        for j, v in enumerate(q):
            self.pb.resetJointState(self.twin, j, float(v), physicsClientId=self.ik_client)
        s = self.pb.getLinkState(self.twin, link, computeForwardKinematics=True,
                                 physicsClientId=self.ik_client)
        return pose_from_pb(s[4], s[5])

    def ik(self, world_from_gripper: np.ndarray, q_seed: np.ndarray | None = None, *,
           pos_tol: float = 0.004, ang_tol: float = 0.05, iters: int = 4,
           retry: bool = True) -> IKResult:
        """Return the IKResult of the gripper pose, seeded at ``q_seed`` (current by default).

        When the seed fails and ``retry``, a few fixed seeds (pointing down, forward,
        sideways) are tried; the first solution within tolerance wins (deterministic).
        """
        best = self._ik(world_from_gripper, q_seed, pos_tol, ang_tol, iters)
        if best.ok or not retry:
            return best
        for seed in IK_SEEDS:
            for solve in (self._ik, None):
                res = (self._ik(world_from_gripper, seed, pos_tol, ang_tol, max(iters, 4))
                       if solve else self._homotopy(world_from_gripper, seed, pos_tol, ang_tol))
                if res.ok:
                    return res
                if res.position_error < best.position_error:
                    best = res
        return best

    def _homotopy(self, target: np.ndarray, seed: np.ndarray, pos_tol, ang_tol) -> IKResult:
        """IK by small steps from the seed's own pose to the target (large re-orientations)."""
        from scipy.spatial.transform import Rotation, Slerp

        T0 = self.fk(seed)
        rots = Rotation.from_matrix(np.stack([T0[:3, :3], target[:3, :3]]))
        slerp = Slerp([0.0, 1.0], rots)
        q = seed
        for a in np.linspace(0.125, 1.0, 8):
            T = np.eye(4)
            T[:3, :3] = slerp([a]).as_matrix()[0]
            T[:3, 3] = (1 - a) * T0[:3, 3] + a * target[:3, 3]
            q = self._ik(T, q, pos_tol, ang_tol, 3).q
        return self._ik(target, q, pos_tol, ang_tol, 4)

    def _ik(self, world_from_gripper, q_seed, pos_tol, ang_tol, iters) -> IKResult:
        pb = self.pb
        pos, q_xyzw = pose_to_pb(world_from_gripper)
        q = self.q() if q_seed is None else np.asarray(q_seed, dtype=np.float64)
        rest = list(map(float, q)) + [0.04, 0.04]
        lower, upper, ranges = _IK_LOWER, _IK_UPPER, _IK_RANGES
        for _ in range(iters):
            for j, v in enumerate(q):
                pb.resetJointState(self.twin, j, float(v), physicsClientId=self.ik_client)
            sol = pb.calculateInverseKinematics(
                self.twin, GRIPPER_LINK, pos, q_xyzw, lowerLimits=lower, upperLimits=upper,
                jointRanges=ranges, restPoses=rest, maxNumIterations=60,
                residualThreshold=1e-6, physicsClientId=self.ik_client)
            q = np.clip(np.array(sol[:7]), JOINT_LOWER, JOINT_UPPER)
        T = self.fk(q)
        perr = float(np.linalg.norm(T[:3, 3] - world_from_gripper[:3, 3]))
        R = T[:3, :3].T @ world_from_gripper[:3, :3]
        aerr = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
        return IKResult(q, perr <= pos_tol and aerr <= ang_tol, perr, aerr)

    # ------------------------------------------------------------------ motion
    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` steps, calling the monitor after each."""
        for _ in range(n):
            self.pb.stepSimulation(physicsClientId=self.cid)
            self.steps += 1
            if self.on_step is not None:
                self.on_step()

    def command(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Send arm position targets with feed-forward velocities ``qd`` (rad/s).

        Stiff joint servos with the Panda's torque limits. The velocity target
        matters: without it the servo's damping term pulls towards rest and
        pybullet reports that pull in the wrist joint's reaction force.
        """
        qd = np.zeros(7) if qd is None else qd
        self.pb.setJointMotorControlArray(
            self.robot, ARM_JOINTS, self.pb.POSITION_CONTROL, targetPositions=list(map(float, q)),
            targetVelocities=list(map(float, qd)), forces=_ARM_FORCE_LIST,
            positionGains=[0.3] * 7, velocityGains=[1.0] * 7,
            physicsClientId=self.cid)

    def move_joints(self, q_target: np.ndarray, *, speed: float = 1.0,
                    min_time: float = 0.3, settle: float = 0.1) -> None:
        """Move to ``q_target`` along a minimum-jerk joint path at up to ``speed`` rad/s."""
        q0 = self.q()
        dq = np.asarray(q_target) - q0
        duration = max(min_time, 1.875 * float(np.abs(dq).max()) / speed)
        n = max(1, int(round(duration / TIME_STEP)))
        for k in range(1, n + 1):
            s0, s1 = min_jerk(np.array([(k - 1) / n, k / n]))
            self.command(q0 + s1 * dq, (s1 - s0) * dq / TIME_STEP)
            self.step()
        self.command(np.asarray(q_target))
        self.step(int(round(settle / TIME_STEP)))

    def plan_line(self, T_start: np.ndarray, T_target: np.ndarray, q_start: np.ndarray, *,
                  speed: float = 0.1, min_time: float = 0.3, ik_every: int = 4
                  ) -> np.ndarray | None:
        """Return the (n, 7) per-step joint path of a straight gripper line (minimum-jerk
        timing, orientation of ``T_target``), or None when a waypoint has no IK solution."""
        d = T_target[:3, 3] - T_start[:3, 3]
        duration = max(min_time, 1.875 * float(np.linalg.norm(d)) / speed)
        n = max(1, int(round(duration / TIME_STEP)))
        ks = np.unique(np.append(np.arange(0, n, ik_every), n))
        qs = [np.asarray(q_start, dtype=np.float64)]
        for k in ks[1:]:
            T = T_target.copy()
            T[:3, 3] = T_start[:3, 3] + float(min_jerk(np.array(k / n))) * d
            res = self.ik(T, q_seed=qs[-1], iters=2)
            if not res.ok:
                return None
            qs.append(res.q)
        qs = np.array(qs)
        steps = np.arange(1, n + 1)
        return np.column_stack([np.interp(steps, ks, qs[:, j]) for j in range(7)])

    def follow(self, path: np.ndarray, settle: float = 0.1) -> None:
        """Command a per-step joint path, then hold its last point for ``settle`` s."""
        qd = np.gradient(path, TIME_STEP, axis=0) if len(path) > 1 else np.zeros_like(path)
        for q, v in zip(path, qd, strict=True):
            self.command(q, v)
            self.step()
        self.command(path[-1])
        self.step(int(round(settle / TIME_STEP)))

    def move_line(self, T_target: np.ndarray, *, speed: float = 0.1, min_time: float = 0.3,
                  settle: float = 0.1) -> bool:
        """Move the gripper along a straight line to ``T_target``; False (no motion at all)
        when part of the line is out of reach."""
        path = self.plan_line(self.link_pose(), T_target, self.q(), speed=speed,
                              min_time=min_time)
        if path is None:
            return False
        self.follow(path, settle)
        return True

    # ------------------------------------------------------------------ gripper
    def open(self, width: float = PANDA_MAX_WIDTH, duration: float = 0.3) -> None:
        """Open the fingers to ``width`` (m), interpolated."""
        w0 = self.width()
        n = max(1, int(round(duration / TIME_STEP)))
        for k in range(1, n + 1):
            w = w0 + (width - w0) * float(min_jerk(np.array(k / n)))
            self._fingers_position(w)
            self.step()

    def hold_fingers(self, width: float) -> None:
        """Servo the fingers at ``width`` (m)."""
        self._fingers_position(width)

    def _fingers_position(self, width: float) -> None:
        half = float(np.clip(width / 2.0, 0.0, PANDA_MAX_WIDTH / 2.0))
        self.pb.setJointMotorControlArray(
            self.robot, FINGER_JOINTS, self.pb.POSITION_CONTROL, targetPositions=[half, half],
            forces=[MAX_FINGER_FORCE] * 2, physicsClientId=self.cid)

    def squeeze(self, force: float) -> None:
        """Drive both fingers closed with at most ``force`` N each (velocity control)."""
        self.finger_force = float(force)
        self.pb.setJointMotorControlArray(
            self.robot, FINGER_JOINTS, self.pb.VELOCITY_CONTROL, targetVelocities=[-0.05, -0.05],
            forces=[self.finger_force] * 2, physicsClientId=self.cid)
