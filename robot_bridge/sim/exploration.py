"""Haptic exploration: lateral sliding under hybrid force/position control.

The closed gripper's fingertips (plastic, lateral friction 1.0) slide along a
straight path on one face of the object. Position control moves the tip along
the path; an admittance loop on the normal direction holds the set normal
force, read from the wrist force/torque sensor (pybullet's joint reaction of
the flange-hand joint, ``enableJointForceTorqueSensor``). The sensor carries
the hand's weight, so it is tared in free space just before contact. Each
sample gives the tangential and normal force split about the commanded press
direction (what the robot knows: ``f_n`` along it, ``f_t`` across it, never the
object model's face normal), the fingertip position by forward kinematics, the
force vector, the press direction and the fingertip's ridge (``tip_axis``), so
the estimator can find on the captured cloud where along the ridge it touched.
On a face the press direction is not square to, the split is off the way it
would be on a real robot (a tilt in the sliding plane reads
``tan(atan(mu) +/- tilt)``).

The object model is consulted once, before anything moves, to refuse a path
that misses the object or leaves one face (as a real robot's own checks would);
nothing it holds enters the trace.

As in the paper the object is held still during the stroke (there by a
person, here by a temporary fixed constraint).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from friction_model.haptics import HapticTrace

from ..backend import check_press_direction
from ..objects.strokes import check_stroke
from .panda import FT_JOINT, HAND_LINK, HOME_Q, Panda
from .scene import TIME_STEP, Scene, object_pose, pose_to_pb
from .stroke_posture import TRACK_ANG_TOL, TRACK_POS_TOL, solve_ik, stroke_posture

log = logging.getLogger(__name__)

__all__ = ["ExploreParams", "run_stroke", "check_normal_force", "TIP_OFFSET",
           "MAX_NORMAL_FORCE"]

#: Distance (m) from the gripper frame origin to the closed fingertips along +z.
TIP_OFFSET = 0.0072
#: Half the length (m) of the closed fingertips' ridge along the closing axis (the
#: gripper's y; :data:`robot_bridge.sim.stroke_posture.FINGERTIP_PROFILE`): each
#: sample records it as the trace's ``tip_axis``, what the robot knows of where along
#: its finger it may touch.
TIP_RIDGE_HALF = 0.0145
#: Largest normal force a stroke may press with (N).
MAX_NORMAL_FORCE = 15.0


@dataclass(frozen=True)
class ExploreParams:
    """Settings of one stroke (SI units).

    Attributes
    ----------
    speed : float
        Sliding speed along the path, m/s.
    standoff : float
        Start height above the surface along its normal, m.
    descend_speed : float
        Approach speed towards the surface until contact, m/s.
    admittance : float
        Normal-force loop gain, m/(N s): the tip backs off this fast per newton of excess.
    settle_time : float
        Force-controlled rest before sliding, s.
    sensor_noise : float
        Standard deviation of the F/T force noise per axis, N (ATI Mini45 class).
    sample_every : int
        Physics steps per recorded sample (240 Hz / 2 = 120 Hz).
    hop, max_hops : float, int
        When the tip catches on a rising step it backs off by ``hop`` m along the
        normal and the force loop brings it down again, at most ``max_hops`` times.
    """

    speed: float = 0.04
    standoff: float = 0.015
    descend_speed: float = 0.03
    admittance: float = 2e-3
    settle_time: float = 0.3
    sensor_noise: float = 0.05
    sample_every: int = 2
    hop: float = 0.004
    max_hops: int = 6


def check_normal_force(normal_force: float) -> float:
    """Return ``normal_force`` (N) after checking it lies in [0.5, 15]."""
    try:
        f = float(normal_force)
    except (TypeError, ValueError):
        raise InputError(f"normal_force: expected a number of newtons, got {normal_force!r}",
                         field="normal_force", code="format") from None
    if not math.isfinite(f) or f < 0.5 or f > MAX_NORMAL_FORCE:
        raise InputError(f"normal_force: must be in [0.5, {MAX_NORMAL_FORCE:g}] N, got {f:g}",
                         field="normal_force", code="range")
    return f


class _Sensor:
    """The wrist F/T sensor: external force on the hand in the world frame, tare, noise.

    The reading is pybullet's joint reaction of the flange-hand joint
    (``enableJointForceTorqueSensor``): the load the hand puts on the flange,
    i.e. the hand's weight plus every contact force on the hand and fingers.
    It is clean only while the arm's servos get consistent targets (one IK
    solution per physics step with its velocity fed forward, see
    :meth:`Panda.command`) and no user constraint loads the hand (the finger gear
    is slackened during a stroke): otherwise constraint forces leak into it
    (Bullet's btMultiBody joint-feedback error, bullet3 #2966/#4451). With both,
    it equals the summed contact forces to a few hundredths of a newton
    (:meth:`contact_force`, used by the tests).
    """

    def __init__(self, panda: Panda, rng: np.random.Generator, sigma: float):
        import pybullet as pb

        self.pb, self.panda, self.rng, self.sigma = pb, panda, rng, sigma
        if not panda.ft_enabled:
            pb.enableJointForceTorqueSensor(panda.robot, FT_JOINT, True,
                                            physicsClientId=panda.cid)
            panda.ft_enabled = True
            panda.step()
        self.bias = np.zeros(3)

    def raw(self) -> np.ndarray:
        """Return the untared reading: the force on the hand from everything but the
        flange (weight and contacts), world frame, N."""
        f = np.array(self.pb.getJointState(self.panda.robot, FT_JOINT,
                                           physicsClientId=self.panda.cid)[2][:3])
        R = self.panda.link_pose(HAND_LINK)[:3, :3]
        # the reaction is the hand's load on the flange, in the hand frame
        return -(R @ f)

    def contact_force(self) -> np.ndarray:
        """Return the summed contact force on the hand and fingers from the object (world,
        N): the ground truth the reading is checked against."""
        s = self.panda.scene
        total = np.zeros(3)
        for c in self.pb.getContactPoints(s.robot, s.body, physicsClientId=s.client):
            total += c[9] * np.asarray(c[7])            # normal force, normal on B points to A
            total += c[10] * np.asarray(c[11]) + c[12] * np.asarray(c[13])
        return total

    def tare(self, n_steps: int) -> None:
        acc = np.zeros(3)
        for _ in range(n_steps):
            self.panda.step()
            acc += self.raw()
        self.bias = acc / n_steps

    def read(self) -> np.ndarray:
        """Return the tared, noisy external force on the hand (world, N)."""
        return self.raw() - self.bias + self.rng.normal(scale=self.sigma, size=3)


def link_normal_forces(scene: Scene) -> dict[int, float]:
    """Return ``{object link: summed normal force (N) from the hand}`` now, from
    pybullet's contact points: ground truth, for scoring and diagnosis only."""
    import pybullet as pb

    by: dict[int, float] = {}
    for c in pb.getContactPoints(scene.robot, scene.body, physicsClientId=scene.client):
        by[c[4]] = by.get(c[4], 0.0) + c[9]
    return by


def pressed_part(scene: Scene) -> int:
    """Return the part (index into ``scene.spec.parts``) whose link carries the most normal
    force from the hand now (:func:`link_normal_forces`), or -1 when the hand touches no
    part: ground truth, for scoring only."""
    by = link_normal_forces(scene)
    if not by or max(by.values()) <= 0.0:
        return -1
    link = max(by, key=by.get)
    return int(scene.link_part[link]) if 0 <= link < len(scene.link_part) else -1


def run_stroke(panda: Panda, scene: Scene, start, end, *, normal_force: float,
               rng: np.random.Generator, params: ExploreParams = ExploreParams(),
               press_direction=None, pressed: list | None = None) -> HapticTrace:
    """Slide the closed fingertips from ``start`` to ``end`` (world, m); return the trace.

    The finger presses along ``press_direction`` ((3,) world, default straight
    down): the force loop, the approach and the ``f_t`` / ``f_n`` split all use it.
    On a side face the hand is pitched and its wrist turned so the arm clears the
    table (:mod:`robot_bridge.sim.stroke_posture`); each sample's contact point is
    the fingertip point that touches. Given a list ``pressed``, it is filled with the
    part the hand pressed at each sample (:func:`pressed_part`: ground truth for
    scoring, never part of the trace).

    Raises
    ------
    InputError
        A path that misses the object or leaves one face, a press direction along
        the path, a normal force out of range, a path out of the arm's reach or too
        low for the arm to clear the table (checked before moving: the message names
        the link and the lowest height that works), or no contact found below the
        start.
    """
    import pybullet as pb

    f_set = check_normal_force(normal_force)
    p0 = check_vector(start, "start", 3)
    p1 = check_vector(end, "end", 3)
    press = check_press_direction(press_direction, p0, p1)
    # refuses a path off the object; its face normal is deliberately not used
    check_stroke(scene.spec, p0, p1, object_pose(scene), press_direction=press)
    n = -press
    d = (p1 - p0) - ((p1 - p0) @ n) * n
    length = float(np.linalg.norm(d))
    d /= length
    # the hand's orientation, the fingertip point that touches, and arm configurations
    # checked against the table (pitched and turned on a side face)
    posture = stroke_posture(panda, p0, p1, n, standoff=params.standoff,
                             tip_offset=TIP_OFFSET)

    Tobj = object_pose(scene)
    pos, q_xyzw = pose_to_pb(Tobj)
    hold = pb.createConstraint(scene.body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                               pos, childFrameOrientation=q_xyzw,
                               physicsClientId=scene.client)
    pb.changeConstraint(hold, maxForce=1000, physicsClientId=scene.client)
    # the fingers stay shut at their joint limits on their own motors; the gear
    # constraint is slackened meanwhile, since pybullet leaves user-constraint forces
    # out of the joint reaction it reports (about 2 N with the hand horizontal)
    pb.changeConstraint(scene.gear, maxForce=0, physicsClientId=scene.client)
    try:
        panda.hold_fingers(0.0)
        if posture.side:
            # a side stroke may start a few cm above the table: come in from above and
            # away from the face, then straight along the normal to the standoff
            q_via = solve_ik(panda, posture.gripper_at(p0 + (params.standoff + 0.05) * n
                                                       + np.array([0.0, 0.0, 0.05])),
                             posture.q_above)
            if q_via is not None:
                panda.move_joints(q_via, speed=1.5, settle=0.0)
        # let the arm come to rest before taring: a hand still swinging after a long
        # move tares a few tenths of a newton of inertia into the bias
        panda.move_joints(posture.q_above, speed=1.5, settle=0.3)
        sensor = _Sensor(panda, rng, params.sensor_noise)
        sensor.tare(int(round(0.2 / TIME_STEP)))

        q = panda.q()
        qd = np.zeros(7)
        h = params.standoff          # commanded tip height above the path along n
        s = 0.0                       # distance travelled along the path
        f_meas = np.zeros(3)
        contact = False
        settle = int(round(params.settle_time / TIME_STEP))
        samples = []
        k = 0
        phase = "descend"
        above = 0
        hops = 0
        k_quiet = 0
        # no material of the library needs more than mu 3 at the set force
        jam_force = max(20.0, 3.0 * f_set)
        # after a hop the force loop closes the gap at the approach speed: the impact
        # when it lands is no catch, so no catch is looked for until 0.1 s after it
        # (0.15 s flat made a pitched fingertip hop over a whole band, 5 times)
        quiet_steps = int(round((params.hop / params.descend_speed + 0.1) / TIME_STEP))
        t0 = 0.0
        fn = 0.0
        while True:
            # a first-order filter (about 20 ms) keeps sensor noise and contact chatter
            # out of the force loop
            fn += 0.2 * (float(f_meas @ n) - fn)
            if phase == "descend":
                # ramp the speed up over 0.1 s: a step in velocity jolts the hand (its
                # inertia shows on the wrist sensor as a false contact)
                h -= params.descend_speed * min(1.0, k * TIME_STEP / 0.1) * TIME_STEP
                # above the arm's own jolts (about 1 N while it accelerates)
                above = above + 1 if fn >= max(0.5 * f_set, 1.5) else 0
                if above >= 3:
                    phase, contact, k_contact = "settle", True, k
                elif h < -0.02:
                    raise InputError(f"stroke: no contact found within 2 cm below the start "
                                     f"{np.round(p0, 3).tolist()} m; the path misses the "
                                     f"object", field="start", code="range")
            else:
                # off the surface (past a step down) the loop closes the gap at the
                # approach speed instead of the slow admittance rate
                rate = (-params.descend_speed if fn < 0.3 * f_set
                        else params.admittance * (fn - f_set))
                h += rate * TIME_STEP
                if phase == "settle" and k - k_contact >= settle:
                    phase, t0 = "slide", k * TIME_STEP
                elif phase == "slide":
                    # constant speed after a 0.1 s ramp keeps the hand's inertia out of f_t
                    tt = k * TIME_STEP - t0
                    s = min(length, params.speed * (tt - 0.05) if tt > 0.1 else
                            params.speed * tt * tt / 0.2)
            tip = p0 + s * d + h * n
            # one IK per step with its velocity fed forward: a target that changes every
            # other step makes the servo's share of the wrist reading alternate
            T_tip = posture.gripper_at(tip)
            q_new = (solve_ik(panda, T_tip, q, pos_tol=TRACK_POS_TOL, ang_tol=TRACK_ANG_TOL,
                              iters=10) if posture.side else None)
            if q_new is None:
                q_new = panda.ik(T_tip, q_seed=q, iters=1, pos_tol=0.01).q
            qd = (q_new - q) / TIME_STEP if k > 0 else np.zeros(7)
            q = q_new
            panda.command(q, qd)
            panda.step()
            k += 1
            if k % 10 == 0 and pb.getContactPoints(scene.robot, scene.table,
                                                   physicsClientId=scene.client):
                raise InputError(f"stroke from {np.round(p0, 3).tolist()} m: the arm touches "
                                 f"the table; the path is too low for the hand",
                                 field="start", code="range")
            f_meas = sensor.read()
            if phase == "slide" and k % params.sample_every == 0 and \
                    k * TIME_STEP - t0 > 0.15:
                G = panda.link_pose()
                tip_now = posture.contact_of(G)
                ft = float(np.linalg.norm(f_meas - (f_meas @ n) * n))
                # the tip caught on a rising step (a band's edge): it lags the path while
                # f_t soars. Like a compliant finger it hops: back off along the normal
                # and let the force loop bring it down on the far side; the samples of
                # the catch and the hop are not friction and are dropped
                lag = s - float((tip_now - p0) @ d)
                caught = ft > jam_force or lag > 0.003
                if caught and hops < params.max_hops and k >= k_quiet:
                    hops += 1
                    h += params.hop
                    k_quiet = k + quiet_steps
                    while samples and samples[-1][3] > k * TIME_STEP - 0.05:
                        samples.pop()
                elif caught and hops >= params.max_hops:
                    log.warning("stroke stopped at %s m: the finger caught on a step "
                                "%d times; %d samples kept", np.round(tip_now, 3).tolist(),
                                hops, len(samples))
                    break
                elif k >= k_quiet and abs(float(f_meas @ n) - f_set) < 0.5 * f_set:
                    samples.append((tip_now, ft, float(f_meas @ n), k * TIME_STEP,
                                    f_meas.copy(), G[:3, 1] * TIP_RIDGE_HALF,
                                    pressed_part(scene) if pressed is not None else -1))
            if phase == "slide" and s >= length:
                break
        if not contact or not samples:
            raise InputError("stroke: the finger never touched the object", field="start",
                             code="range")
        # back off along the normal, clear the object from above, and go home while
        # the object is still held: the swing home from a stroke on a side face
        # passes close to it
        for offset in (0.05 * n, np.array([0.0, 0.0, 0.08])):
            T_away = panda.link_pose()
            T_away[:3, 3] += offset
            panda.move_line(T_away, speed=0.15, settle=0.0)
        panda.move_joints(HOME_Q, speed=1.5)
    finally:
        pb.removeConstraint(hold, physicsClientId=scene.client)
        pb.changeConstraint(scene.gear, maxForce=50, physicsClientId=scene.client)
    if pressed is not None:
        pressed[:] = [s_[6] for s_ in samples]
    xyz = np.array([s_[0] for s_ in samples])
    return HapticTrace(xyz, np.array([s_[1] for s_ in samples]),
                       np.array([s_[2] for s_ in samples]), np.array([s_[3] for s_ in samples]),
                       force=np.array([s_[4] for s_ in samples]),
                       press=np.tile(press / np.linalg.norm(press), (len(samples), 1)),
                       tip_axis=np.array([s_[5] for s_ in samples]))
