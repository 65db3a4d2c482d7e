"""A haptic trace from a recorded stroke: wrench and fingertip pose in a rosbag2.

The stroke is recorded as a ``geometry_msgs/WrenchStamped`` topic (the wrist or
fingertip F/T sensor, tared or not) and the fingertip's pose, either a frame of
``/tf`` or a ``geometry_msgs/PoseStamped`` topic. Each wrench sample becomes one
trace sample:

- **contact point**: the fingertip frame's origin (plus ``tip_offset`` in that
  frame) at the wrench's stamp, interpolated between pose samples; wrench
  samples outside the span of the poses are dropped (and counted).
- **force in the base frame**: the wrench's force rotated from its
  ``header.frame_id`` into the base frame (see :func:`trace_from_bag` for how
  that rotation is found).
- **normal**: one surface normal for the whole stroke (a straight stroke on
  one face, as the robot's explore operation makes), from the commanded press
  direction: ``n = -press_direction`` when it is given; else derived from the
  data: the component of the mean contact force orthogonal to the stroke's
  direction of travel (the friction force of a straight slide lies along the
  path, so what remains of the mean force is the normal reaction).
- **split**: ``f_normal = |F . n|`` and ``f_tangential = |F - (F . n) n|``
  (magnitudes, so the trace does not depend on whether the sensor reports the
  force on the finger or by it); ``t`` is seconds from the first kept sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from friction_model.haptics import HapticTrace
from friction_model.params import ASSOCIATION

from .bags import POSE_TYPE, WRENCH_TYPE, open_bag, read_tf, read_topic

__all__ = ["BagTrace", "trace_from_bag", "split_forces", "derive_normal"]

#: A stroke shorter than this (m) has no direction of travel to derive the normal from.
MIN_STROKE_LENGTH = 0.002


@dataclass(frozen=True, eq=False)
class BagTrace:
    """A trace read from a bag and how it was made.

    Attributes
    ----------
    trace : HapticTrace
    base_frame, wrench_frame, tip_frame : str
    normal : (3,) float64
        Unit outward surface normal used for the split, base frame.
    normal_from : str
        ``"press_direction"`` or ``"derived"``.
    wrench_rotation : str
        How the wrench was rotated into the base frame (``"tf"``, ``"base"``,
        ``"pose_frame"``, ``"tip"``).
    dropped : int
        Wrench samples outside the span of the poses.
    """

    trace: HapticTrace
    base_frame: str
    wrench_frame: str
    tip_frame: str
    normal: np.ndarray
    normal_from: str
    wrench_rotation: str
    dropped: int

    def summary(self) -> dict:
        """Return a JSON-ready description (what ``fgrasp trace from-bag --json`` prints)."""
        from friction_model.haptics import friction_samples

        mu, _ = friction_samples(self.trace)
        return {"samples": len(self.trace), "dropped": int(self.dropped),
                "base_frame": self.base_frame, "wrench_frame": self.wrench_frame,
                "tip_frame": self.tip_frame, "normal": [float(v) for v in self.normal],
                "normal_from": self.normal_from, "wrench_rotation": self.wrench_rotation,
                "mu_median": float(np.median(mu)) if mu.size else None,
                "duration": float(self.trace.t[-1]) if len(self.trace) else 0.0}


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise InputError(f"{name}: must not be the zero vector", field=name, code="range")
    return v / n


def split_forces(force: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(f_normal, f_tangential)`` magnitudes of forces about a unit normal.

    Parameters
    ----------
    force : (k, 3) float64
        Contact forces, N, base frame.
    normal : (3,) float64
        Unit surface normal.

    Returns
    -------
    f_normal, f_tangential : (k,) float64
        ``|F . n|`` and ``|F - (F . n) n|``, N.
    """
    fn = force @ normal
    ft = force - fn[:, None] * normal
    return np.abs(fn), np.linalg.norm(ft, axis=1)


def derive_normal(contact_xyz: np.ndarray, force: np.ndarray, *,
                  min_force: float = ASSOCIATION.min_normal_force) -> np.ndarray:
    """Return the unit surface normal of a straight stroke from its forces and path.

    The direction of travel ``d`` is the principal axis of the contact points
    where ``|F| >= min_force``; the normal is the mean force there with its
    component along ``d`` removed, oriented along the mean force.

    Parameters
    ----------
    contact_xyz : (k, 3) float64
    force : (k, 3) float64

    Raises
    ------
    InputError
        Too few samples in contact, a stroke shorter than 2 mm, or a mean force
        (almost) along the path: give the press direction instead.
    """
    touching = np.linalg.norm(force, axis=1) >= min_force
    if touching.sum() < 3:
        raise InputError(f"the wrench exceeds {min_force:g} N in {int(touching.sum())} "
                         f"sample(s); too few to derive the normal (give --press-direction)",
                         field="wrench", code="empty")
    p = contact_xyz[touching]
    centred = p - p.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    length = float(np.ptp(centred @ vt[0]))
    if length < MIN_STROKE_LENGTH:
        raise InputError(f"the fingertip moved {1000 * length:.1f} mm while in contact; a "
                         f"stroke direction needs {1000 * MIN_STROKE_LENGTH:g} mm or more to "
                         f"derive the normal from (give --press-direction)", field="pose",
                         code="invalid")
    d = vt[0]
    mean_f = force[touching].mean(axis=0)
    n = mean_f - (mean_f @ d) * d
    if np.linalg.norm(n) < 0.1 * np.linalg.norm(mean_f):
        raise InputError("the mean contact force lies along the stroke's path; no normal "
                         "reaction to derive the normal from (give --press-direction)",
                         field="wrench", code="invalid")
    return n / np.linalg.norm(n)


def _interpolate_poses(t_pose: np.ndarray, xyz: np.ndarray, q_xyzw: np.ndarray,
                       t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (k, 4, 4) poses at times ``t`` (lerp / slerp) and where they are inside the span."""
    from scipy.spatial.transform import Rotation, Slerp

    keep = np.append(np.diff(t_pose) > 0, True)  # a repeated stamp keeps its last pose
    t_pose, xyz, q_xyzw = t_pose[keep], xyz[keep], q_xyzw[keep]
    ok = (t >= t_pose[0]) & (t <= t_pose[-1])
    T = np.tile(np.eye(4), (len(t), 1, 1))
    if not ok.any():
        return T, ok
    if len(t_pose) == 1:
        T[ok, :3, :3] = Rotation.from_quat(q_xyzw[0]).as_matrix()
        T[ok, :3, 3] = xyz[0]
        return T, ok
    T[ok, :3, :3] = Slerp(t_pose, Rotation.from_quat(q_xyzw))(t[ok]).as_matrix()
    T[ok, :3, 3] = np.column_stack([np.interp(t[ok], t_pose, xyz[:, i]) for i in range(3)])
    return T, ok


def _one_frame(topic, where: str) -> str:
    frames = {str(m.header.frame_id).lstrip("/") for m in topic.messages}
    if len(frames) != 1:
        raise InputError(f"{where}: topic {topic.name!r} changes frame_id "
                         f"({', '.join(sorted(frames))}); expected one frame", field="topic",
                         code="invalid")
    frame = frames.pop()
    if not frame:
        raise InputError(f"{where}: topic {topic.name!r} has an empty header.frame_id",
                         field="topic", code="missing")
    return frame


def trace_from_bag(bag, *, wrench_topic: str, pose_topic: str, tip_frame: str | None = None,
                   base_frame: str | None = None, press_direction=None,
                   tare_seconds: float = 0.0, tip_offset=(0.0, 0.0, 0.0),
                   wrench_in_tip_frame: bool = False) -> BagTrace:
    """Return the haptic trace of a stroke recorded in the bag at ``bag``.

    Parameters
    ----------
    bag : str or path
        A rosbag2 directory (sqlite3 or mcap) or a rosbag1 file.
    wrench_topic : str
        A ``geometry_msgs/msg/WrenchStamped`` topic.
    pose_topic : str
        ``/tf`` (then ``tip_frame`` names the fingertip frame) or a
        ``geometry_msgs/msg/PoseStamped`` topic of the fingertip.
    tip_frame : str, optional
        The fingertip's tf frame (required with ``/tf``).
    base_frame : str, optional
        The frame of the trace (default: the root of the tip's tf tree, or the
        PoseStamped's ``frame_id``).
    press_direction : (3,) array_like, optional
        The commanded press direction in the base frame (into the surface; any
        length). Default: derived from the data (module docstring).
    tare_seconds : float
        Subtract the mean force over the first this many seconds of the wrench
        topic (the finger in free space) before anything else; 0: the sensor
        was tared when recording.
    tip_offset : (3,) array_like
        The contact point in the fingertip frame, m.
    wrench_in_tip_frame : bool
        The wrench's frame is rigidly aligned with the fingertip pose (use when
        the sensor frame is in neither the tf tree nor the pose's frame).

    Notes
    -----
    The wrench's force is rotated into the base frame by, in this order: no
    rotation when its ``frame_id`` is the base frame; tf when the bag's tf tree
    holds its frame below the base; the PoseStamped's frame when it is that
    frame; the fingertip's orientation when ``wrench_in_tip_frame``. Otherwise
    the rotation is unknown and an InputError says so.
    """
    where = str(bag)
    tip_offset = check_vector(tip_offset, "tip_offset", 3)
    if not (np.isfinite(tare_seconds) and tare_seconds >= 0):
        raise InputError(f"tare_seconds: must be >= 0 s, got {tare_seconds}",
                         field="tare_seconds", code="range")
    with open_bag(bag) as reader:
        wrench = read_topic(reader, wrench_topic, (WRENCH_TYPE,), where=where)
        w_frame = _one_frame(wrench, where)
        t = wrench.t
        force = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                          for m in wrench.messages], dtype=np.float64)
        if not np.isfinite(force).all():
            bad = int(np.flatnonzero(~np.isfinite(force).all(axis=1))[0])
            raise InputError(f"{where}: wrench message {bad} of {wrench.name!r} holds NaN or "
                             f"infinite forces", field="wrench", code="nan")
        if tare_seconds > 0:
            free = t <= t[0] + tare_seconds
            force = force - force[free].mean(axis=0)
            t, force = t[~free], force[~free]
            if not len(t):
                raise InputError(f"--tare {tare_seconds:g} s covers the whole wrench topic "
                                 f"({wrench.t[-1] - wrench.t[0]:.3f} s)", field="tare",
                                 code="range")
        pose_name = pose_topic if pose_topic.startswith("/") else "/" + pose_topic
        tree = read_tf(reader, where=where, required=pose_name == "/tf")
        if pose_name == "/tf":
            if not tip_frame:
                raise InputError("--pose /tf needs --tip-frame (the fingertip's tf frame)",
                                 field="tip_frame", code="missing")
            tip = tip_frame.lstrip("/")
            base = (base_frame or tree.root(tip)).lstrip("/")
            T_tip, ok = tree.lookup(base, tip, t)
            pose_frame = None
        else:
            poses = read_topic(reader, pose_name, (POSE_TYPE,), where=where)
            pose_frame = _one_frame(poses, where)
            tip = tip_frame or f"{pose_name} (PoseStamped)"
            base = (base_frame or pose_frame).lstrip("/")
            xyz = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                            for m in poses.messages])
            q = np.array([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                           m.pose.orientation.w] for m in poses.messages])
            T_tip, ok = _interpolate_poses(poses.t, xyz, q, t)
            if base != pose_frame:
                if tree is None:
                    raise InputError(f"--base-frame {base!r} differs from the poses' frame "
                                     f"{pose_frame!r} and the bag has no tf to relate them",
                                     field="base_frame", code="missing")
                B, ok_b = tree.lookup(base, pose_frame, t)
                T_tip, ok = B @ T_tip, ok & ok_b
        R_w, ok_w, rotation = _wrench_rotation(tree, base, w_frame, pose_frame, T_tip, t,
                                               wrench_in_tip_frame, where)
    ok &= ok_w
    if not ok.any():
        raise InputError(f"{where}: the wrench stamps ({t[0]:.3f}..{t[-1]:.3f} s) do not "
                         f"overlap the fingertip poses in {pose_name!r}", field="pose",
                         code="invalid")
    T_tip, R_w, t_k, force = T_tip[ok], R_w[ok], t[ok], force[ok]
    contact = T_tip[:, :3, 3] + T_tip[:, :3, :3] @ tip_offset
    f_base = np.einsum("kij,kj->ki", R_w, force)
    if press_direction is not None:
        normal = -_unit(check_vector(press_direction, "press_direction", 3), "press_direction")
        normal_from = "press_direction"
    else:
        normal = derive_normal(contact, f_base)
        normal_from = "derived"
    fn, ft = split_forces(f_base, normal)
    trace = HapticTrace(contact, ft, fn, t_k - t_k[0])
    return BagTrace(trace, base, w_frame, tip, normal, normal_from, rotation,
                    int((~ok).sum()))


def _wrench_rotation(tree, base: str, w_frame: str, pose_frame: str | None,
                     T_tip: np.ndarray, t: np.ndarray, in_tip: bool, where: str):
    """Return ``(R (k, 3, 3), ok (k,), how)``: the rotation base_from_wrench_frame."""
    k = len(t)
    eye = np.tile(np.eye(3), (k, 1, 1))
    if w_frame == base:
        return eye, np.ones(k, dtype=bool), "base"
    if tree is not None and w_frame in tree.frames() and base in tree.chain(w_frame):
        T, ok = tree.lookup(base, w_frame, t)
        return T[:, :3, :3], ok, "tf"
    if pose_frame is not None and w_frame == pose_frame:
        if tree is None or base == pose_frame:
            return eye, np.ones(k, dtype=bool), "pose_frame"
    if in_tip:
        return T_tip[:, :3, :3].copy(), np.ones(k, dtype=bool), "tip"
    raise InputError(f"{where}: the wrench's frame {w_frame!r} is not the base frame "
                     f"{base!r} and not below it in the bag's tf; pass --wrench-in-tip-frame "
                     f"if the sensor is aligned with the fingertip pose", field="wrench",
                     code="invalid")
