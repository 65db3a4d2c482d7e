"""``moveit_msgs/srv/GraspPlanning``: one request's CDR in, the response's CDR out.

Runs in the service's worker processes (:func:`answer_request` never raises).
The request's ``target`` (a ``moveit_msgs/CollisionObject``) is resolved to a
FrictionMesh:

============================  ==========================  ============================
target                        id stored in the service    id not stored (or empty)
============================  ==========================  ============================
no mesh, no primitive         the stored mesh and map     INVALID_OBJECT_NAME
meshes and / or primitives    the request's geometry,     the request's geometry,
(posed by ``pose`` and        friction taken from the     ``uniform:<fallback_mu>``
``mesh_poses`` /              stored map (nearest face;   (INVALID_OBJECT_NAME
``primitive_poses``)          FRAME_TRANSFORM_FAILURE     without one)
                              when it lies elsewhere)
============================  ==========================  ============================

Stored maps are used with the ``friction`` mode of the settings (``estimated``
or ``lcb:<k>``); a ``uniform:<mu>`` mode ignores maps. Each returned Grasp
carries ``grasp_pose`` (the pose of the hand's parent-link frame: the fingertip
centre moved back ``tcp_offset`` along the approach), ``grasp_quality`` (the
score the plan ranks by, the settings' ``rank``: Ferrari-Canny ``quality``, the
hold margin ``hold`` for the grasp force, or ``p_hold``), pre-grasp approach and
post-grasp / post-place retreat along the approach axis, finger postures and the
grasp force; the ``error_code`` says what happened in words too (``message``,
Jazzy and later).
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError

__all__ = ["Ros2Settings", "answer_request", "error_codes", "SOURCE", "REQUEST", "RESPONSE",
           "SERVICE"]

SERVICE = "moveit_msgs/srv/GraspPlanning"
REQUEST = SERVICE + "_Request"
RESPONSE = SERVICE + "_Response"
#: ``MoveItErrorCodes.source`` of every answer.
SOURCE = "friction_grasp"


@dataclass(frozen=True)
class Ros2Settings:
    """How the ROS 2 bridge names itself and plans (``fgrasp serve --ros-*``).

    Attributes
    ----------
    domain : int
        ROS domain id (0-232).
    name : str
        Fully qualified service name; the friction map goes on ``<name>/friction_map``.
    node : str
        Node name announced in the graph (namespace ``/``).
    distro : str
        ``"jazzy"`` (also Kilted, Rolling) or ``"humble"``.
    friction : str
        Friction mode for stored maps (``estimated``, ``lcb:<k>``; ``uniform:<mu>``
        ignores them).
    fallback_mu : float or None
        Uniform friction for a target with geometry but no stored map; None refuses it.
    frame : str
        Frame of stored objects and of published friction maps (the robot base).
    n_samples, top_k, seed : int
        Planner parameters.
    rank : {"quality", "hold", "p_hold"}
        What the grasps are ranked by, and so what ``grasp_quality`` carries: the
        Ferrari-Canny L1 epsilon, the hold margin (multiples of the object's weight
        held through the rotate-and-hold test at ``grasp_force`` per finger) or the
        probability that it is >= 1 (see :mod:`grasp_service.hold`).
    density : float or None
        kg/m^3 for the object's mass in the hold margin (mesh volume x density; a
        GraspPlanning request carries no mass); None: the planner's default, 1000.
    tcp_offset : float
        Metres from the grasp_pose frame to the fingertip centre along the approach
        (0.1034: Franka's panda_hand to its TCP).
    grasp_force : float
        Newtons: finger effort, ``max_contact_force`` and the hold margin's grip force.
    finger_joints : tuple of str
    transfer_tolerance : float
        Metres: how far a target face may lie from the stored map's nearest face.
    max_faces : int
        Largest target mesh accepted.
    """

    domain: int = 0
    name: str = "/friction_grasp/plan_grasps"
    node: str = "friction_grasp"
    distro: str = "jazzy"
    friction: str = "estimated"
    fallback_mu: float | None = None
    frame: str = "world"
    n_samples: int = 1000
    top_k: int = 10
    seed: int = 0
    rank: str = "quality"
    density: float | None = None
    tcp_offset: float = 0.1034
    grasp_force: float = 20.0
    finger_joints: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")
    transfer_tolerance: float = 0.01
    max_faces: int = 1_000_000

    def __post_init__(self):
        from ..grasp import FrictionMode
        from ..hold import MAX_GRIP_FORCE
        from ..hold_scores import RANKINGS
        from ..object_mass import MAX_DENSITY, check_mass_value
        from .graph import check_ros_name
        from .msgdefs import DISTROS

        if isinstance(self.domain, bool) or not isinstance(self.domain, int) \
                or not 0 <= self.domain <= 232:
            raise InputError(f"--ros-domain: expected an integer in [0, 232], got "
                             f"{self.domain!r}", field="ros_domain", code="range")
        object.__setattr__(self, "name", check_ros_name(self.name, "--ros-name"))
        check_ros_name("/" + str(self.node), "--ros-node")
        if "/" in self.node:
            raise InputError(f"--ros-node: {self.node!r} must be a single name, no '/'",
                             field="ros_node", code="format")
        if self.distro not in DISTROS:
            raise InputError(f"--ros-distro: expected one of {', '.join(DISTROS)}, got "
                             f"{self.distro!r}", field="ros_distro", code="format")
        object.__setattr__(self, "friction", str(FrictionMode.parse(self.friction)))
        if self.fallback_mu is not None and not (math.isfinite(self.fallback_mu)
                                                 and 0.0 <= self.fallback_mu <= 10.0):
            raise InputError(f"--ros-fallback-mu: expected a friction in [0, 10], got "
                             f"{self.fallback_mu!r}", field="ros_fallback_mu", code="range")
        for label, value, lo, hi in (("--ros-tcp-offset", self.tcp_offset, 0.0, 0.5),
                                     ("--ros-grasp-force", self.grasp_force, 1e-6,
                                      MAX_GRIP_FORCE),
                                     ("transfer_tolerance", self.transfer_tolerance, 0.0, 1.0)):
            if not (math.isfinite(value) and lo <= value <= hi):
                raise InputError(f"{label}: expected a value in [{lo:g}, {hi:g}], got "
                                 f"{value!r}", field=label.lstrip("-"), code="range")
        if self.rank not in RANKINGS:
            raise InputError(f"--ros-rank: expected one of {', '.join(RANKINGS)}, got "
                             f"{self.rank!r}", field="ros_rank", code="format")
        if self.density is not None:
            try:
                check_mass_value(self.density, "density", "kg/m^3", MAX_DENSITY)
            except InputError as exc:
                raise InputError(f"--ros-density: {exc}", field="ros_density",
                                 code=exc.code) from None
        if not self.frame or any(c.isspace() for c in self.frame):
            raise InputError(f"--ros-frame: {self.frame!r} is not a frame id",
                             field="ros_frame", code="format")


def error_codes(distro: str = "jazzy") -> dict[str, int]:
    """Return MoveItErrorCodes' constants ``{name: value}`` from the bundled definition."""
    from .msgdefs import load_library

    md = load_library(distro).get("moveit_msgs/msg/MoveItErrorCodes")
    return {name: int(value) for name, value in md.constants}


class _Refused(Exception):
    """A request answered with an error code (and no grasps)."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code, self.message = code, message


# ------------------------------------------------------------ messages -> geometry

def _pose_matrix(msg, field: str) -> np.ndarray:
    """Return the 4x4 of a geometry_msgs/Pose (quaternion xyzw, normalised)."""
    from scipy.spatial.transform import Rotation

    p = np.array([msg.position.x, msg.position.y, msg.position.z], dtype=np.float64)
    q_xyzw = np.array([msg.orientation.x, msg.orientation.y, msg.orientation.z,
                       msg.orientation.w], dtype=np.float64)
    if not (np.isfinite(p).all() and np.isfinite(q_xyzw).all()):
        raise _Refused("FAILURE", f"{field}: position or orientation is not finite")
    norm = float(np.linalg.norm(q_xyzw))
    if abs(norm - 1.0) > 1e-2:
        raise _Refused("FAILURE", f"{field}.orientation: quaternion (x, y, z, w) must have "
                                  f"unit norm, got {norm:.4g}")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q_xyzw / norm).as_matrix()
    T[:3, 3] = p
    return T


def _poses_for(items, poses, what: str) -> list[np.ndarray]:
    if len(poses) == 0:
        return [np.eye(4)] * len(items)  # omitted in a hand-written request: identity
    if len(poses) != len(items):
        raise _Refused("FAILURE", f"target: {len(items)} {what}s but {len(poses)} "
                                  f"{what}_poses (give one pose per {what}, or none)")
    return [_pose_matrix(p, f"target.{what}_poses[{i}]") for i, p in enumerate(poses)]


def _primitive(prim, i: int):
    import trimesh

    kinds = {1: "BOX", 2: "SPHERE", 3: "CYLINDER", 4: "CONE", 5: "PRISM"}
    kind = kinds.get(int(prim.type), f"type {prim.type}")
    dims = np.asarray(prim.dimensions, dtype=np.float64)
    need = {"BOX": 3, "SPHERE": 1, "CYLINDER": 2, "CONE": 2}.get(kind)
    if need is None:
        raise _Refused("FAILURE", f"target.primitives[{i}]: {kind} is not supported (BOX, "
                                  f"SPHERE, CYLINDER, CONE are; send a PRISM as a mesh)")
    if len(dims) != need or not np.isfinite(dims).all() or (dims <= 0).any():
        raise _Refused("FAILURE", f"target.primitives[{i}]: a {kind} needs {need} positive "
                                  f"dimensions (m), got {dims.tolist()}")
    if kind == "BOX":
        return trimesh.creation.box(extents=dims)
    if kind == "SPHERE":
        return trimesh.creation.icosphere(subdivisions=3, radius=dims[0])
    height, radius = dims
    if kind == "CYLINDER":
        return trimesh.creation.cylinder(radius=radius, height=height, sections=48)
    cone = trimesh.creation.cone(radius=radius, height=height, sections=48)
    cone.apply_translation([0.0, 0.0, -height / 2])  # ROS cones are centred on their origin
    return cone


def _mesh_part(mesh, i: int, max_faces: int):
    import trimesh

    v = np.array([[p.x, p.y, p.z] for p in mesh.vertices], dtype=np.float64).reshape(-1, 3)
    f = np.array([t.vertex_indices for t in mesh.triangles], dtype=np.int64).reshape(-1, 3)
    if len(f) == 0 or len(v) < 3:
        raise _Refused("FAILURE", f"target.meshes[{i}]: has {len(f)} triangles and "
                                  f"{len(v)} vertices")
    if len(f) > max_faces:
        raise _Refused("FAILURE", f"target.meshes[{i}]: {len(f)} triangles, more than the "
                                  f"limit of {max_faces}")
    if not np.isfinite(v).all():
        raise _Refused("FAILURE", f"target.meshes[{i}]: vertices contain NaN or infinite "
                                  f"values")
    if f.max() >= len(v):
        raise _Refused("FAILURE", f"target.meshes[{i}]: a triangle uses vertex {f.max()} "
                                  f"of {len(v)}")
    return trimesh.Trimesh(v, f, process=True)


def target_geometry(target, max_faces: int):
    """Return the target's meshes and primitives as one trimesh in its header frame
    (``pose`` and the per-shape poses applied), or None when it has neither."""
    import trimesh

    if not target.meshes and not target.primitives:
        return None
    object_pose = _pose_matrix(target.pose, "target.pose")
    parts = []
    for i, (m, T) in enumerate(zip(target.meshes, _poses_for(target.meshes,
                                                             target.mesh_poses, "mesh"),
                                       strict=True)):
        part = _mesh_part(m, i, max_faces)
        part.apply_transform(object_pose @ T)
        parts.append(part)
    for i, (p, T) in enumerate(zip(target.primitives,
                                   _poses_for(target.primitives, target.primitive_poses,
                                              "primitive"), strict=True)):
        part = _primitive(p, i)
        part.apply_transform(object_pose @ T)
        parts.append(part)
    mesh = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
    if len(mesh.faces) > max_faces:
        raise _Refused("FAILURE", f"target: {len(mesh.faces)} triangles in all, more than the "
                                  f"limit of {max_faces}")
    return mesh


def _transfer(mesh, stored, oid: str, tolerance: float):
    """Return a FrictionMesh of ``mesh`` with the stored map's friction (nearest face)."""
    from meshing.friction_mesh import FrictionMesh
    from meshing.transfer import nearest_index

    src = stored.mesh.triangles_center
    idx, dist = nearest_index(mesh.triangles_center, src)
    edge = float(np.mean(stored.mesh.edges_unique_length))
    reach = tolerance + edge
    far = float(np.percentile(dist, 90))
    if far > reach:
        raise _Refused("FRAME_TRANSFORM_FAILURE",
                       f"target: its geometry lies away from the friction map stored for "
                       f"{oid!r} (90 % of faces within {far:.3f} m, tolerance {reach:.3f} m): "
                       f"send the mesh in the frame and pose the map was estimated in, or "
                       f"no geometry to plan on the stored mesh")
    return FrictionMesh(mesh, stored.face_mu[idx], stored.face_mu_var[idx])


def resolve_target(target, settings: Ros2Settings, data_dir: str):
    """Return ``(FrictionMesh, friction mode, frame_id, words)`` for the request's target.

    Raises _Refused with the MoveIt error code name when it cannot be planned.
    """
    from meshing.friction_mesh import FrictionMesh

    from ..grasp import FrictionMode
    from ..service_worker import _load_mesh  # the worker's per-process mesh cache
    from ..store import ID_PATTERN, ObjectStore

    oid = str(target.id)
    frame = str(target.header.frame_id) or settings.frame
    stored = None
    if oid:
        import re

        if not re.fullmatch(ID_PATTERN, oid):
            raise _Refused("INVALID_OBJECT_NAME", f"target.id {oid!r} is not a valid object "
                                                  f"id (letters, digits, '_', '.', '-')")
        if ObjectStore(data_dir).exists(oid):
            stored = _load_mesh(data_dir, {"object_id": oid}, None)
    mode = FrictionMode.parse(settings.friction)
    geometry = target_geometry(target, settings.max_faces)
    if geometry is None:
        if stored is None:
            raise _Refused("INVALID_OBJECT_NAME",
                           f"no object {oid!r} is stored on this service and the target has "
                           f"no mesh or primitive" if oid else
                           "the target has no id, no mesh and no primitive")
        return stored, mode, frame, f"the stored mesh and map of {oid!r}"
    if mode.kind == "uniform":
        return FrictionMesh.uniform(geometry, mode.value), mode, frame, \
            f"the request's geometry, {mode} friction"
    if stored is not None:
        fm = _transfer(geometry, stored, oid, settings.transfer_tolerance)
        return fm, mode, frame, f"the request's geometry with the map stored for {oid!r}"
    if settings.fallback_mu is None:
        raise _Refused("INVALID_OBJECT_NAME",
                       f"no friction map is stored for {oid!r} and this service has no "
                       f"fallback (start it with --ros-fallback-mu MU to plan such targets "
                       f"with a uniform guess)" if oid else
                       "the target has no id, so no stored friction map, and this service "
                       "has no fallback (--ros-fallback-mu MU)")
    fallback = FrictionMode("uniform", float(settings.fallback_mu))
    return FrictionMesh.uniform(geometry, fallback.value), fallback, frame, \
        f"the request's geometry, {fallback} friction (no map stored for {oid or 'it'!r})"


# ------------------------------------------------------------ grasps -> messages

def _stamp(types, ns: int):
    return types.new("builtin_interfaces/msg/Time", sec=ns // 1_000_000_000,
                     nanosec=ns % 1_000_000_000)


def _header(types, frame: str, ns: int):
    return types.new("std_msgs/msg/Header", stamp=_stamp(types, ns), frame_id=frame)


def _pose_msg(types, T: np.ndarray):
    from ..grasp import pose_to_msg

    d = pose_to_msg(T)
    p, q = d["position"], d["orientation"]
    return types.new("geometry_msgs/msg/Pose",
                     position=types.new("geometry_msgs/msg/Point", x=p[0], y=p[1], z=p[2]),
                     orientation=types.new("geometry_msgs/msg/Quaternion", x=q[0], y=q[1],
                                           z=q[2], w=q[3]))


def _translation(types, frame: str, ns: int, direction: np.ndarray, distance: float):
    vec = types.new("geometry_msgs/msg/Vector3", x=float(direction[0]),
                    y=float(direction[1]), z=float(direction[2]))
    return types.new("moveit_msgs/msg/GripperTranslation",
                     direction=types.new("geometry_msgs/msg/Vector3Stamped",
                                         header=_header(types, frame, ns), vector=vec),
                     desired_distance=float(distance), min_distance=float(distance) / 2)


def _posture(types, joints, position: float, effort: float | None):
    n = len(joints)
    point = types.new("trajectory_msgs/msg/JointTrajectoryPoint",
                      positions=np.full(n, position), velocities=np.zeros(0),
                      accelerations=np.zeros(0),
                      effort=np.full(n, effort) if effort is not None else np.zeros(0),
                      time_from_start=types.new("builtin_interfaces/msg/Duration", sec=0,
                                                nanosec=500_000_000))
    return types.new("trajectory_msgs/msg/JointTrajectory",
                     header=types.new("std_msgs/msg/Header", stamp=_stamp(types, 0),
                                      frame_id=""),
                     joint_names=list(joints), points=[point])


#: What ``grasp_quality`` is, in the response's message, for each ranking.
_SCORE_WORDS = {"quality": "the Ferrari-Canny L1 epsilon",
                "hold": "the hold margin (multiples of the object's weight the grip holds "
                        "through the rotate-and-hold test; >= 1: predicted to hold)",
                "p_hold": "p_hold (the probability that the hold margin is >= 1)"}


def ranking_score(grasp, rank: str = "quality") -> float:
    """Return the score the plan ranked ``grasp`` by: its ``quality``, ``hold`` or ``p_hold``."""
    value = getattr(grasp, rank)
    if value is None:  # a plan without hold scores cannot have been ranked by them
        raise InputError(f"grasp has no {rank!r} score", field="rank", code="missing")
    return float(value)


def grasp_message(types, grasp, rank: int, oid: str, frame: str, settings: Ros2Settings,
                  hand, ns: int):
    """Return the ``moveit_msgs/msg/Grasp`` of one planned grasp."""
    offset = np.eye(4)
    offset[2, 3] = -settings.tcp_offset
    hand_pose = grasp.pose @ offset  # the parent link sits behind the fingertip centre
    approach = grasp.pose[:3, 2]
    opening = min(grasp.width + 2 * hand.clearance, hand.max_width)
    # each Panda finger joint moves one finger: half the opening; squeeze 5 mm past contact
    squeeze = max(grasp.width - 0.01, 0.0) / 2
    return types.new(
        "moveit_msgs/msg/Grasp",
        id=f"{oid or 'target'}/{rank}",
        pre_grasp_posture=_posture(types, settings.finger_joints, opening / 2, None),
        grasp_posture=_posture(types, settings.finger_joints, squeeze, settings.grasp_force),
        grasp_pose=types.new("geometry_msgs/msg/PoseStamped", header=_header(types, frame, ns),
                             pose=_pose_msg(types, hand_pose)),
        grasp_quality=ranking_score(grasp, settings.rank),
        pre_grasp_approach=_translation(types, frame, ns, approach, hand.approach_distance),
        post_grasp_retreat=_translation(types, frame, ns, -approach, hand.approach_distance),
        post_place_retreat=_translation(types, frame, ns, -approach, hand.approach_distance),
        max_contact_force=float(settings.grasp_force),
        allowed_touch_objects=[oid] if oid else [])


def _response(types, grasps, code: int, message: str):
    cls = types.cls("moveit_msgs/msg/MoveItErrorCodes")
    names = {f.name for f in dataclasses.fields(cls)}
    kw = {"val": int(code)}
    if "message" in names:  # Jazzy and later; Humble's has only val
        kw.update(message=message, source=SOURCE)
    return types.new(RESPONSE, grasps=list(grasps), error_code=cls(**kw))


def answer_request(payload: bytes, settings: Ros2Settings, data_dir: str) -> tuple[bytes, dict]:
    """Plan one GraspPlanning request; return ``(response CDR, summary)``, never raising.

    ``summary`` is ``{"code": name, "message": str, "n_grasps": int, "work_s": float}``.
    Every failure (undecodable CDR, unknown object, no grasp, planner error, a bug)
    is a response with an error code and a message saying what went wrong.
    """
    from .cdr import CdrError, ros2_types

    t0 = time.perf_counter()
    types = ros2_types(settings.distro)
    codes = error_codes(settings.distro)
    grasps: list = []
    try:
        try:
            req = types.decode(payload, REQUEST)
        except CdrError as exc:
            raise _Refused("COMMUNICATION_FAILURE", f"request: {exc}") from None
        code, message, grasps = _plan(types, req, settings, data_dir)
    except _Refused as exc:
        code, message = exc.code, exc.message
    except InputError as exc:
        code, message = "FAILURE", str(exc)
    except MemoryError:
        code, message = "FAILURE", "the request needs more memory than the worker has"
    except Exception as exc:  # a bug: say so, and keep serving
        traceback.print_exc()
        code, message = "FAILURE", f"internal error: {type(exc).__name__}: {exc}"
    try:
        data = types.encode(_response(types, grasps, codes[code], message), RESPONSE)
    except Exception as exc:  # e.g. a non-finite float the encoder refuses
        traceback.print_exc()
        code, message, grasps = "FAILURE", f"internal error encoding the response: {exc}", []
        data = types.encode(_response(types, [], codes[code], message), RESPONSE)
    return data, {"code": code, "message": message, "n_grasps": len(grasps),
                  "work_s": time.perf_counter() - t0}


def _plan(types, req, settings: Ros2Settings, data_dir: str):
    from ..gripper import PandaHand
    from ..planner import plan

    mesh, mode, frame, words = resolve_target(req.target, settings, data_dir)
    support_z = float(mesh.mesh.bounds[0, 2]) if req.support_surfaces else None
    result = plan(mesh, friction=mode, n_samples=settings.n_samples, top_k=settings.top_k,
                  seed=settings.seed, support_z=support_z, rank=settings.rank,
                  grip_force=settings.grasp_force, density=settings.density)
    notes = []
    if req.candidate_grasps:
        notes.append(f"{len(req.candidate_grasps)} candidate_grasps were not evaluated "
                     f"(this planner proposes its own)")
    if req.movable_obstacles:
        notes.append(f"{len(req.movable_obstacles)} movable_obstacles were not considered")
    if not result.grasps:
        raise _Refused("PLANNING_FAILED", f"no grasp on {words}: {result.explain()}" +
                       "".join(f"; {n}" for n in notes))
    hand, ns, oid = PandaHand(), time.time_ns(), str(req.target.id)
    msgs = [grasp_message(types, g, i, oid, frame, settings, hand, ns)
            for i, g in enumerate(result.grasps)]
    message = (f"{len(msgs)} grasps on {words}, planned with {result.friction_mode} friction; "
               f"grasp_quality is {_SCORE_WORDS[result.rank]}; {result.explain()}" +
               "".join(f"; {n}" for n in notes))
    return "SUCCESS", message, msgs
