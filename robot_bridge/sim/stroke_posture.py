"""How the hand is held for a stroke on a side face: pitch, wrist, clearance of the table.

A stroke on a top face is pressed with the hand pointing down, as before. On a
side face (the face normal within 45 degrees of horizontal) the hand keeps its
closing axis horizontal (along the face), so the hand's narrow side, not its
20 cm width, faces the table, and is pitched down by the least angle
``beta`` of :data:`PITCHES_DEG` at which every link of the arm clears the
table by :data:`TABLE_CLEARANCE` at the start, above the start and at the end
of the path. Pitched, the palm and the wrist rise behind the fingertip, so a
stroke can run a couple of centimetres above the table (the fingertip itself
is then the lowest part); the wrist is turned by solving the arm's inverse
kinematics from seeds that differ in the last joint. Where no pitch works,
:func:`side_posture` says which part of the arm touches the table and the
lowest height of the path that would work there.

The finger touches with the point of its tip farthest along the press
direction (:data:`FINGERTIP_PROFILE`, from the Panda's finger collision mesh):
the centre of the flat tip when the hand points along the press, the rim of
the tip when it is pitched. The stroke moves that point along the path, and
records it as the contact, so a pitched hand samples where it touches.

The clearance test runs in the kinematics-only twin of the arm (a copy of the
table is added there once), never in the simulated world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError

from .panda import _LOWER, _SEEDS, _UPPER, GRIPPER_LINK, HOME_Q, Panda
from .scene import _TABLE_CENTRE, _TABLE_HALF

__all__ = ["StrokePosture", "stroke_posture", "side_posture", "is_side_face",
           "fingertip_contact", "TABLE_CLEARANCE", "PITCHES_DEG", "FINGERTIP_PROFILE",
           "SIDE_FACE_SIN"]

#: A face whose outward normal has an up component below this (sin 45 deg) is a side face.
SIDE_FACE_SIN = math.sin(math.radians(45.0))
#: Pitch angles (deg, fingers down from the press direction) tried in order on a side face.
#: 50 deg is the most: beyond it the palm's edge (2.3 cm proud of the fingers) comes
#: within a centimetre of the face above the contact.
PITCHES_DEG = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)
#: Least distance (m) every arm link keeps from the table top (pybullet's contact
#: margin is a few millimetres).
TABLE_CLEARANCE = 0.005
#: The closed fingertip in the gripper frame (x across the finger, z along it, m):
#: its flat end (x within +-5.5 mm at the tip) and the rim of its chamfer (+-8.8 mm,
#: 3.2 mm back), read from ``franka_panda/meshes/collision/finger.obj``; along y
#: (the closing axis) the two tips form a 29 mm ridge.
FINGERTIP_PROFILE = np.array([[-0.0055, 0.0], [0.0055, 0.0], [-0.0088, -0.0032],
                              [0.0088, -0.0032]])
_UP = np.array([0.0, 0.0, 1.0])
_DLS_DAMPING = 0.05     # damped least squares, rad-per-m scale of the damping
_DLS_STEP = 0.3         # largest joint change per iteration (rad)
_DLS_ITERS = 100
_SEARCH_ITERS = 40      # a posture seed that has not converged by then will not
_DLS_POS_TOL = 1e-3     # m
_DLS_ANG_TOL = 0.01     # rad
#: Tolerances (m, rad) of the IK that tracks a side stroke step by step.
TRACK_POS_TOL, TRACK_ANG_TOL = 2e-5, 2e-4
_RAISE_STEP = 0.005     # m: the search for the lowest working height


def is_side_face(normal: np.ndarray) -> bool:
    """Return True when the outward unit ``normal`` (3,) is within 45 deg of horizontal."""
    return abs(float(np.asarray(normal, float) @ _UP)) < SIDE_FACE_SIN


def fingertip_contact(R: np.ndarray, normal: np.ndarray, tip_offset: float) -> np.ndarray:
    """Return the (3,) gripper-frame point of the closed fingertip that touches a face of
    outward ``normal`` (world) with the hand at rotation ``R`` (3, 3): the support point
    of :data:`FINGERTIP_PROFILE` along ``-normal`` (ties averaged, so the flat tip pressed
    square touches at its centre, ``(0, 0, tip_offset)``)."""
    press = R.T @ -np.asarray(normal, float)
    xz = np.array([press[0], press[2]])
    pts = FINGERTIP_PROFILE + np.array([0.0, tip_offset])
    reach = pts @ xz
    touch = pts[reach >= reach.max() - 1e-4].mean(axis=0)
    return np.array([touch[0], 0.0, touch[1]])


@dataclass(frozen=True, eq=False)
class StrokePosture:
    """The hand's orientation and arm configurations for one stroke.

    Attributes
    ----------
    R : (3, 3) float64
        world_from_gripper rotation held along the whole stroke.
    contact : (3,) float64
        The fingertip point that touches, gripper frame (m).
    q_above, q_end : (7,) float64
        Arm angles with the contact at ``standoff`` above the start, and at the end.
    pitch : float
        Degrees the fingers point down from the press direction (0 on a top face).
    clearance : float
        Least distance (m) of the arm from the table over the checked poses (inf when
        not checked: a top face).
    side : bool
        Pressed on a side face.
    """

    R: np.ndarray
    contact: np.ndarray
    q_above: np.ndarray
    q_end: np.ndarray
    pitch: float
    clearance: float
    side: bool

    def gripper_at(self, contact_world: np.ndarray) -> np.ndarray:
        """Return the (4, 4) world_from_gripper pose with the contact point at ``contact_world``."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = np.asarray(contact_world, float) - self.R @ self.contact
        return T

    def contact_of(self, world_from_gripper: np.ndarray) -> np.ndarray:
        """Return the (3,) world position of the contact point of a gripper pose."""
        return world_from_gripper[:3, :3] @ self.contact + world_from_gripper[:3, 3]


# ---------------------------------------------------------------------- the twin
def _twin_table(panda: Panda) -> int:
    """Return the body id of the table copy in the IK client, made on first use (the
    client holds nothing else but the twin, so any other body is the table)."""
    pb, cid = panda.pb, panda.ik_client
    for i in range(pb.getNumBodies(physicsClientId=cid)):
        uid = pb.getBodyUniqueId(i, physicsClientId=cid)
        if uid != panda.twin:
            return uid
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=_TABLE_HALF, physicsClientId=cid)
    return pb.createMultiBody(0, shape, -1, _TABLE_CENTRE, physicsClientId=cid)


def _set_twin(panda: Panda, q: np.ndarray) -> None:
    for j, v in enumerate(q):
        panda.pb.resetJointState(panda.twin, j, float(v), physicsClientId=panda.ik_client)


def table_clearance(panda: Panda, q: np.ndarray, reach: float = 0.2) -> tuple[float, str]:
    """Return ``(distance (m), link name)`` of the arm link nearest the table at ``q``
    (the base and link 0, which stand on it, excepted; ``(reach, "")`` when none is
    within ``reach``)."""
    pb = panda.pb
    table = _twin_table(panda)
    _set_twin(panda, q)
    best = (float(reach), "")
    for c in pb.getClosestPoints(panda.twin, table, reach, physicsClientId=panda.ik_client):
        if c[3] <= 0:
            continue
        if c[8] < best[0]:
            name = pb.getJointInfo(panda.twin, c[3], physicsClientId=panda.ik_client)[12]
            best = (float(c[8]), name.decode())
    return best


def solve_ik(panda: Panda, T: np.ndarray, seed: np.ndarray, *, pos_tol: float = _DLS_POS_TOL,
             ang_tol: float = _DLS_ANG_TOL, iters: int = _DLS_ITERS) -> np.ndarray | None:
    """Return arm angles (7,) putting the gripper at ``T`` (4, 4), by damped least squares
    from ``seed`` in the twin, or None when it does not converge within ``pos_tol`` (m)
    and ``ang_tol`` (rad) in ``iters`` iterations.

    pybullet's own solver rarely finds the folded poses a low side stroke needs. A
    stroke tracks its path with tight tolerances, so each step's target moves with the
    path instead of lagging and jumping (the servo's share of the wrist reading
    follows the targets).
    """
    pb = panda.pb
    cid, twin = panda.ik_client, panda.twin
    q = np.clip(np.asarray(seed, dtype=np.float64).copy(), _LOWER, _UPPER)
    zeros = [0.0] * 9
    for _ in range(iters):
        _set_twin(panda, q)
        s = pb.getLinkState(twin, GRIPPER_LINK, computeForwardKinematics=True,
                            physicsClientId=cid)
        R = np.asarray(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        e_pos = T[:3, 3] - np.asarray(s[4])
        e_ang = _rotvec(T[:3, :3] @ R.T)
        if np.linalg.norm(e_pos) < pos_tol and np.linalg.norm(e_ang) < ang_tol:
            return q
        jl, ja = pb.calculateJacobian(twin, GRIPPER_LINK, [0.0, 0.0, 0.0], list(q) + [0.0, 0.0],
                                      zeros, zeros, physicsClientId=cid)
        J = np.vstack([np.asarray(jl), np.asarray(ja)])[:, :7]
        e = np.concatenate([e_pos, e_ang])
        dq = J.T @ np.linalg.solve(J @ J.T + _DLS_DAMPING ** 2 * np.eye(6), e)
        big = float(np.abs(dq).max())
        if big > _DLS_STEP:
            dq *= _DLS_STEP / big
        q = np.clip(q + dq, _LOWER, _UPPER)
    return None


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Return the (3,) rotation vector of a rotation matrix (scipy's is slow per call)."""
    c = float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = float(np.linalg.norm(w))
    if s < 1e-9:
        if c > 0:
            return 0.5 * w
        # a half turn: the axis is the column of R + I of largest norm
        M = R + np.eye(3)
        axis = M[:, int(np.argmax(np.linalg.norm(M, axis=0)))]
        return math.pi * axis / np.linalg.norm(axis)
    return w / s * math.atan2(s / 2.0, c)


# ---------------------------------------------------------------------- postures
def _top_rotation(normal: np.ndarray, direction: np.ndarray) -> np.ndarray:
    z = -normal
    y = np.cross(z, direction)
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def _side_rotation(normal: np.ndarray, pitch_deg: float, sign: float) -> np.ndarray:
    """Closing axis horizontal along the face, fingers ``pitch_deg`` below ``-normal``."""
    y = sign * np.cross(_UP, normal)
    y /= np.linalg.norm(y)
    down = _UP - (_UP @ normal) * normal
    down /= max(float(np.linalg.norm(down)), 1e-12)
    b = math.radians(pitch_deg)
    z = -math.cos(b) * normal - math.sin(b) * down
    z /= np.linalg.norm(z)
    return np.column_stack([np.cross(y, z), y, z])


def _seeds(p: np.ndarray):
    """IK seeds: the fixed seeds of the arm, and each turned towards ``p`` with the
    last joint (the wrist) a quarter turn either way."""
    yaw = math.atan2(float(p[1]), float(p[0]))
    for s in _SEEDS:
        yield s
        for dq7 in (0.0, -1.5, 1.5):
            t = np.array(s, dtype=np.float64)
            t[0] = yaw
            t[6] = float(np.clip(t[6] + dq7, _LOWER[6] + 0.1, _UPPER[6] - 0.1))
            yield t


def _try(panda: Panda, R: np.ndarray, normal: np.ndarray, p0, p1, standoff: float, tip_offset):
    """Return (posture or None, best (clearance, link) seen) for one hand rotation."""
    contact = fingertip_contact(R, normal, tip_offset)
    probe = StrokePosture(R, contact, HOME_Q, HOME_Q, 0.0, math.inf, True)
    poses = (probe.gripper_at(p0 + standoff * normal), probe.gripper_at(p0),
             probe.gripper_at(p1))
    best: tuple[float, str] = (-math.inf, "")
    for seed in _seeds(p0):
        qs = []
        for T in poses:
            q = solve_ik(panda, T, qs[-1] if qs else seed, iters=_SEARCH_ITERS)
            if q is None:
                break
            qs.append(q)
        if len(qs) < len(poses):
            continue
        worst = min((table_clearance(panda, q) for q in qs), key=lambda c: c[0])
        if worst[0] > best[0]:
            best = worst
        if worst[0] >= TABLE_CLEARANCE:
            return StrokePosture(R, contact, qs[0], qs[2], 0.0, worst[0], True), best
    return None, best


def side_posture(panda: Panda, start, end, normal, *, standoff: float, tip_offset: float
                 ) -> StrokePosture:
    """Return the StrokePosture of a side-face stroke ``start -> end`` (world, m) pressed
    along ``-normal``: the least pitch of :data:`PITCHES_DEG` at which the arm clears
    the table by :data:`TABLE_CLEARANCE`.

    Raises
    ------
    InputError
        No pitch works: the message names the arm link nearest the table and the
        lowest height of the path that would work (or says the path is out of reach).
    """
    p0, p1 = np.asarray(start, float), np.asarray(end, float)
    n = np.asarray(normal, float)
    worst: tuple[float, str] = (-math.inf, "")
    for pitch in PITCHES_DEG:
        for sign in (1.0, -1.0):
            R = _side_rotation(n, pitch, sign)
            posture, seen = _try(panda, R, n, p0, p1, standoff, tip_offset)
            if posture is not None:
                return StrokePosture(posture.R, posture.contact, posture.q_above,
                                     posture.q_end, pitch, posture.clearance, True)
            if seen[0] > worst[0]:
                worst = seen
    low = float(min(p0[2], p1[2]))
    if not math.isfinite(worst[0]):
        raise InputError(f"stroke from {np.round(p0, 3).tolist()} m on a side face (normal "
                         f"{np.round(n, 2).tolist()}) is out of the arm's reach with the hand "
                         f"pitched 0-{PITCHES_DEG[-1]:g} deg", field="start", code="range")
    height = _lowest_height(panda, p0, p1, n, standoff, tip_offset)
    where = (f"the lowest path height that works here is {height:.3f} m" if height is not None
             else "no height up to 10 cm higher works either")
    gap = (f"would come within {worst[0] * 1000:.0f} mm of the table" if worst[0] >= 0
           else f"would reach {-worst[0] * 1000:.0f} mm into the table")
    raise InputError(f"stroke from {np.round(p0, 3).tolist()} m: the hand cannot reach the path "
                     f"at {low:.3f} m above the table: the arm's {worst[1]} {gap} (at its "
                     f"best pitch of 0-{PITCHES_DEG[-1]:g} deg; {TABLE_CLEARANCE * 1000:.0f} mm "
                     f"needed); {where}", field="start", code="range")


def _lowest_height(panda, p0, p1, n, standoff, tip_offset) -> float | None:
    """Return the lowest height (m) of the path's lower end at which some posture clears
    the table, raising the path in :data:`_RAISE_STEP` steps up to 10 cm."""
    for k in range(1, int(round(0.1 / _RAISE_STEP)) + 1):
        lift = np.array([0.0, 0.0, k * _RAISE_STEP])
        for pitch in PITCHES_DEG:
            for sign in (1.0, -1.0):
                posture, _ = _try(panda, _side_rotation(n, pitch, sign), n, p0 + lift,
                                  p1 + lift, standoff, tip_offset)
                if posture is not None:
                    return float(min(p0[2], p1[2]) + k * _RAISE_STEP)
    return None


def stroke_posture(panda: Panda, start, end, normal, *, standoff: float, tip_offset: float
                   ) -> StrokePosture:
    """Return the StrokePosture of the stroke ``start -> end`` (world, m) pressed along
    ``-normal``: on a top face the hand points along the press with its x axis along the
    path (IK seeded at home, as it always was); on a side face :func:`side_posture`.

    Raises
    ------
    InputError
        Out of reach (top face), or as :func:`side_posture`.
    """
    p0, p1 = np.asarray(start, float), np.asarray(end, float)
    n = np.asarray(normal, float)
    if is_side_face(n):
        return side_posture(panda, p0, p1, n, standoff=standoff, tip_offset=tip_offset)
    d = (p1 - p0) - ((p1 - p0) @ n) * n
    R = _top_rotation(n, d / np.linalg.norm(d))
    posture = StrokePosture(R, np.array([0.0, 0.0, tip_offset]), HOME_Q, HOME_Q, 0.0,
                            math.inf, False)
    q_above = panda.ik(posture.gripper_at(p0 + standoff * n), q_seed=HOME_Q)
    if not q_above.ok:
        raise InputError(f"stroke start {np.round(p0, 3).tolist()} m is out of the arm's reach "
                         f"with the finger along {np.round(-n, 2).tolist()}", field="start",
                         code="range")
    q_end = panda.ik(posture.gripper_at(p1), q_seed=q_above.q)
    if not q_end.ok:
        raise InputError(f"stroke end {np.round(p1, 3).tolist()} m is out of the arm's reach",
                         field="end", code="range")
    return StrokePosture(R, posture.contact, q_above.q, q_end.q, 0.0, math.inf, False)
