"""Inverse kinematics for the Franka arm on the robot's own kinematic model.

libfranka has no IK, and a Cartesian motion to an unreachable pose ends in a
reflex halfway. The driver therefore solves every waypoint of a trial before
the arm moves (as the pybullet backend does), with damped least squares on the
model the robot reports (``franky.Model``: forward kinematics and the zero
Jacobian of the end-effector frame), from several seeds, inside the arm's joint
limits. A pose is reachable when a solution lands within 1 mm and 1 degree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["JointLimits", "FR3_LIMITS", "PANDA_LIMITS", "IKSolution", "solve_ik",
           "affine_to_matrix", "matrix_to_affine", "HOME_Q"]

#: The start pose of a trial (rad): the pybullet backend's, hand 0.36 m above the table,
#: pointing down. Inside the FR3's and the Panda's limits.
HOME_Q = np.array([0.0, -0.4, 0.0, -2.4, 0.0, 2.0, 0.785])


@dataclass(frozen=True)
class JointLimits:
    """Joint position limits (rad), ``(7,)`` each."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def clip(self, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Return ``q`` clipped into the limits shrunk by ``margin`` rad."""
        return np.clip(q, np.add(self.lower, margin), np.subtract(self.upper, margin))

    def inside(self, q: np.ndarray, margin: float = 0.0) -> bool:
        """Return whether every joint of ``q`` is within the limits (less ``margin``)."""
        return bool(np.all(q >= np.add(self.lower, margin))
                    and np.all(q <= np.subtract(self.upper, margin)))


#: Franka Research 3 (the model franky-sim simulates).
FR3_LIMITS = JointLimits((-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
                         (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159))
#: Franka Emika Panda.
PANDA_LIMITS = JointLimits((-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
                           (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973))

_SEEDS = (
    HOME_Q,
    np.array([0.0, 0.3, 0.0, -2.2, 0.0, 2.5, 0.785]),
    np.array([0.0, 0.0, 0.0, -1.6, 0.0, 1.6, 0.785]),
    np.array([0.6, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785]),
    np.array([-0.6, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785]),
    np.array([0.0, 0.5, 0.0, -1.5, 0.0, 2.0, -0.785]),
)


def affine_to_matrix(a) -> np.ndarray:
    """Return the (4, 4) matrix of a ``franky.Affine``."""
    return np.asarray(a.matrix, dtype=np.float64)


def matrix_to_affine(T: np.ndarray):
    """Return the ``franky.Affine`` of a (4, 4) pose."""
    import franky

    return franky.Affine(np.asarray(T, dtype=np.float64))


@dataclass(frozen=True)
class IKSolution:
    """One IK answer: ``q`` (7,) rad, valid when ``ok``; the residual errors (m, rad)."""

    q: np.ndarray
    ok: bool
    position_error: float
    angle_error: float


def _error(T: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Return the 6-vector (position, rotation vector) from ``T`` to ``target``, base frame."""
    dp = target[:3, 3] - T[:3, 3]
    dr = Rotation.from_matrix(target[:3, :3] @ T[:3, :3].T).as_rotvec()
    return np.concatenate([dp, dr])


def solve_ik(fk, jacobian, target: np.ndarray, *, limits: JointLimits = FR3_LIMITS,
             q_seed: np.ndarray | None = None, max_iter: int = 200,
             position_tol: float = 1e-3, angle_tol: float = np.radians(1.0),
             margin: float = 0.02) -> IKSolution:
    """Return joint angles that put the end effector at ``target``.

    Parameters
    ----------
    fk : callable
        ``fk(q) -> (4, 4)`` base_from_end_effector.
    jacobian : callable
        ``jacobian(q) -> (6, 7)`` zero (base-frame) Jacobian, linear rows first.
    target : (4, 4) float64
    limits : JointLimits
    q_seed : (7,) float64, optional
        Tried first, then the built-in seeds; the first valid solution is
        returned (else the one of smallest position error, ``ok`` False).
    margin : float
        Keep this far (rad) inside the joint limits.
    """
    seeds = ([np.asarray(q_seed, dtype=np.float64)] if q_seed is not None else []) + list(_SEEDS)
    best = None
    for seed in seeds:
        q = limits.clip(seed.copy(), margin)
        lam = 1e-2
        for _ in range(max_iter):
            e = _error(fk(q), target)
            if np.linalg.norm(e[:3]) < position_tol and np.linalg.norm(e[3:]) < angle_tol:
                break
            J = jacobian(q)
            dq = J.T @ np.linalg.solve(J @ J.T + lam * lam * np.eye(6), e)
            step = np.linalg.norm(dq)
            if step > 0.3:
                dq *= 0.3 / step
            q = limits.clip(q + dq, margin)
        e = _error(fk(q), target)
        sol = IKSolution(q, bool(np.linalg.norm(e[:3]) < position_tol
                                 and np.linalg.norm(e[3:]) < angle_tol),
                         float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:])))
        if sol.ok:
            return sol
        if best is None or sol.position_error < best.position_error:
            best = sol
    return best
