"""franky-sim with a library object to grasp: the Franka driver's loopback test bench.

franky-sim (PyPI) serves the libfranka network protocol from a MuJoCo model of
the FR3 and its hand, so the driver talks to it exactly as to a real arm. Its
scene is an MJCF tree that may be extended before it starts; this module adds:

- **the object**, one free body with a geom per primitive of each part (boxes,
  cylinders, spheres; meshes are not converted), each part's mass and true
  friction. MuJoCo combines friction by taking the larger coefficient, so the
  object's geoms get ``priority=1``: a contact takes the part's coefficient, as
  in the pybullet world (finger and table at 1.0, product rule). Torsional
  friction is the soft-finger limit the planner scores with,
  ``(2/3) r_c mu`` (r_c = 5 mm), with ``condim=4``; elliptic friction cones.
- **an F/T sensor** at the hand (a MuJoCo force/torque sensor between flange and
  hand), published as ``geometry_msgs/msg/WrenchStamped`` CDR on a zenoh key at
  200 Hz: the "separate F/T sensor topic" of the driver, fed by MuJoCo's contact
  forces. franky-sim itself reports ``O_F_ext_hat_K = 0`` always.
- **a grasp force**: franky-sim's gripper servoes its fingers to the commanded
  width under a force limit, so a grasp at the object's width would squeeze
  with ~0 N. A real Franka Hand closes at the set force until the fingers stall;
  the bench makes ``grasp`` do that (target closed, force-limited per finger,
  as pybullet's velocity-controlled squeeze).
- **an observer** for scoring only (never given to planning): the object's pose,
  which fingers touch it, whether it touches anything else, sampled every
  10 ms in the simulation thread; and an object reset.

Every socket is on loopback: franky-sim binds its libfranka ports (TCP 1337 and
1338, UDP state) to the first free address of ``hostnames`` (default 127.0.0.1,
then 127.0.0.2 ...), the F/T publisher's zenoh session listens on a free TCP
port of 127.0.0.1.
"""

from __future__ import annotations

import copy
import socket
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError

from ..objects.library import load_object
from ..objects.types import ObjectSpec
from ..sim.scene import FINGER_FRICTION, FINGER_SPINNING_FRICTION
from .kinematics import HOME_Q

__all__ = ["FrankySimWorld", "SimObserver", "ObjectObservation", "free_port", "mjcf_object"]

#: Simulation steps between two observer samples (1 ms steps).
OBSERVE_EVERY = 10
#: Simulation steps between two published F/T samples.
FT_EVERY = 5


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _quat_wxyz(R: np.ndarray) -> str:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return f"{w:.9g} {x:.9g} {y:.9g} {z:.9g}"


def mjcf_object(spec: ObjectSpec, world_from_object: np.ndarray, *, name: str = "object",
                free: bool = True) -> ET.Element:
    """Return the MJCF ``<body>`` of a library object (one geom per primitive).

    ``free``: the body has a free joint; else it is fixed to the world (clamped).

    Raises
    ------
    InputError
        A part has a mesh primitive (not converted to MuJoCo).
    """
    body = ET.Element("body", name=name, pos=" ".join(f"{v:.9g}" for v in world_from_object[:3, 3]),
                      quat=_quat_wxyz(world_from_object[:3, :3]))
    if free:
        ET.SubElement(body, "freejoint", name=f"{name}_joint")
    for i, part in enumerate(spec.parts):
        volume = sum(p.volume for p in part.primitives)
        for j, prim in enumerate(part.primitives):
            if prim.kind == "mesh":
                raise InputError(f"object {spec.name!r}, part {part.name!r}: mesh primitives "
                                 f"are not converted to MuJoCo (boxes, cylinders, spheres only)",
                                 field="object", code="invalid")
            size = {"box": prim.size, "cylinder": prim.size[:2], "sphere": prim.size[:1]}
            T = prim.object_from_shape
            mu = float(part.mu)
            # torsion as the pybullet world has it: bullet combines the fingers' Hertz
            # lever with the part's mu and the part's own spinning friction with the
            # fingers' mu (robot_bridge.sim.scene.FINGER_SPINNING_FRICTION)
            torsion = (FINGER_SPINNING_FRICTION * mu
                       + float(part.spinning_friction) * FINGER_FRICTION)
            ET.SubElement(
                body, "geom", name=f"{name}_p{i}_{j}", type=prim.kind,
                size=" ".join(f"{v:.9g}" for v in size[prim.kind]),
                pos=" ".join(f"{v:.9g}" for v in T[:3, 3]), quat=_quat_wxyz(T[:3, :3]),
                mass=f"{part.mass * prim.volume / volume:.9g}", priority="1", condim="4",
                friction=f"{mu:.6g} {torsion:.6g} 0",
                rgba=" ".join(f"{c:.4g}" for c in part.rgb) + " 1")
    return body


@dataclass(frozen=True)
class ObjectObservation:
    """One sample of the object in the simulation (scoring only).

    Attributes
    ----------
    t : float
        Simulation time, s.
    pose : (4, 4) float64
        ``world_from_object``.
    com_in_hand : (3,) float64
        The object's centre of mass in the hand frame, m.
    left, right : bool
        The left / right finger touches the object.
    other : bool
        The object touches anything but the fingers (table, other links).
    """

    t: float
    pose: np.ndarray
    com_in_hand: np.ndarray
    left: bool
    right: bool
    other: bool


class SimObserver:
    """What the test bench sees of the object; the driver uses it only to score trials.

    The same decisions as the pybullet trial's: held when both fingers touch
    the object, it touches nothing else, and it has slid less than
    ``max_slip`` in the hand since the grasp closed.
    """

    def __init__(self, world: FrankySimWorld):
        self._world = world
        self._baseline: np.ndarray | None = None

    def object_pose(self) -> np.ndarray:
        """Return the object's (4, 4) pose now."""
        return self._world.observe().pose

    def reset_object(self) -> None:
        """Put the object back at its start pose, at rest."""
        self._world.reset_object()

    def mark_grasped(self) -> None:
        """Remember where the object sits in the hand (the slip reference)."""
        self._baseline = self._world.observe().com_in_hand

    def slip(self) -> float:
        """Return how far (m) the object moved in the hand since :meth:`mark_grasped`."""
        if self._baseline is None:
            return 0.0
        return float(np.linalg.norm(self._world.observe().com_in_hand - self._baseline))

    def fingers(self) -> tuple[bool, bool]:
        """Return whether the left and right fingers touch the object."""
        o = self._world.observe()
        return o.left, o.right

    def held(self, max_slip: float) -> tuple[bool, str]:
        """Return ``(held, reason)`` by the pybullet trial's rules."""
        o = self._world.observe()
        if not (o.left and o.right):
            return False, "the object left the fingers (dropped)"
        if self._baseline is not None:
            slip = float(np.linalg.norm(o.com_in_hand - self._baseline))
            if slip > max_slip:
                return False, f"the object slid {1000 * slip:.0f} mm in the hand"
        if o.other:
            return False, "the object rests on the table or the hand, not between the fingers"
        return True, ""


class FrankySimWorld:
    """franky-sim running with one library object, an F/T topic and an observer.

    Parameters
    ----------
    object_name_or_spec : str, path or ObjectSpec
    world_from_object : (4, 4) array_like, optional
        The object's start pose (default its rest pose, as in the pybullet world).
    hostnames : sequence of str
        Loopback addresses to try for franky-sim's sockets, in order.
    ft_key : str or None
        zenoh key of the F/T topic (None: no F/T sensor).
    realtime : float
        Wall seconds per simulated second (1: real time, as libfranka expects).
    clamped : bool
        Fix the object to the table (no free joint), as one clamps a light object
        for a stroke: a finger on sandpaper (mu 1) drags a 165 g board whose
        underside has mu 0.35 along with it, and then measures the wrong part.

    Use as a context manager; ``hostname`` is the robot's address, ``ft_endpoint``
    the zenoh endpoint of the F/T publisher.
    """

    def __init__(self, object_name_or_spec, *, world_from_object=None,
                 hostnames=("127.0.0.1", "127.0.0.2", "127.0.0.3", "127.0.0.4"),
                 ft_key: str | None = "fgrasp/sim/ft/wrench", realtime: float = 1.0,
                 clamped: bool = False):
        self.spec = load_object(object_name_or_spec)
        self.start_pose = (self.spec.world_from_object() if world_from_object is None
                           else np.asarray(world_from_object, dtype=np.float64))
        self.hostnames = tuple(hostnames)
        self.ft_key = ft_key
        self.realtime = float(realtime)
        self.clamped = bool(clamped)
        self.hostname: str | None = None
        self.ft_endpoint: str | None = None
        self._lock = threading.Lock()
        self._obs: ObjectObservation | None = None
        self._reset_request = threading.Event()
        self._reset_done = threading.Event()
        self._drop_request = threading.Event()
        self._steps = 0
        self._sim = self._server = self._session = self._publisher = None
        self._typestore = None

    # -- life cycle -----------------------------------------------------------------------

    def __enter__(self) -> FrankySimWorld:
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> FrankySimWorld:
        """Build the scene, start the simulation server and the F/T publisher."""
        import mujoco
        from franky_sim import SimulationServer
        from franky_sim.mujoco_simulator import MujocoSimulator

        self._mujoco = mujoco
        sim = MujocoSimulator()
        sim.init()
        self._sim = sim
        robot = sim.add_robot(initial_q=tuple(HOME_Q), initial_hand_width=0.08)
        self._robot = robot
        option = sim.scene.find("option")
        option.set("cone", "elliptic")
        option.set("impratio", "10")
        ground = sim.worldbody.find("geom[@name='ground']")
        ground.set("friction", "1 0.005 0.0001")
        sim.worldbody.append(mjcf_object(self.spec, self.start_pose, free=not self.clamped))
        hand = next(b for b in sim.worldbody.iter("body") if b.get("name") == "robot0_hand")
        ET.SubElement(hand, "site", name="ft_site", pos="0 0 0")
        sensors = ET.SubElement(sim.scene, "sensor")
        ET.SubElement(sensors, "force", name="ft_force", site="ft_site")
        ET.SubElement(sensors, "torque", name="ft_torque", site="ft_site")
        sim.register_pre_step_callback(self._pre_step)
        sim.register_post_step_callback(self._post_step)
        if self.ft_key is not None:
            self._open_publisher()
        self._server = SimulationServer(sim, hostname_candidates=list(self.hostnames))
        try:
            self._server.init()
        except OSError as exc:
            raise InputError(f"franky-sim: no free loopback address among "
                             f"{', '.join(self.hostnames)} for the libfranka ports 1337/1338 "
                             f"({exc})", field="hostnames", code="busy") from None
        self.hostname = robot.hostname
        self._index()
        self._server.run_async(realtime=self.realtime)
        t0 = time.monotonic()
        while self._obs is None and time.monotonic() - t0 < 10:
            time.sleep(0.01)
        return self

    def close(self) -> None:
        """Stop the server and the publisher; safe to call twice."""
        if self._server is not None:
            try:
                self._server.cleanup()
            finally:
                self._server = None
        if self._sim is not None:
            try:
                self._sim.cleanup()
            except RuntimeError:
                pass
            self._sim = None
        if self._session is not None:
            self._session.close()
            self._session = None

    def _open_publisher(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        from fgrasp_core.zenoh import open_session
        self._typestore = get_typestore(Stores.ROS2_HUMBLE)
        self.ft_endpoint = f"tcp/127.0.0.1:{free_port()}"
        self._session = open_session(listen=[self.ft_endpoint])
        self._publisher = self._session.declare_publisher(self.ft_key)

    def _index(self) -> None:
        """Look up the ids the callbacks use (after the model is compiled)."""
        mj, m = self._mujoco, self._sim.model
        self._body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "object")
        jid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, "object_joint")
        self._qadr, self._dadr = ((int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid])) if jid >= 0
                                  else (None, None))
        self._hand = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "robot0_hand")
        self._left = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "robot0_left_finger")
        self._right = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "robot0_right_finger")
        self._sensor = int(m.sensor_adr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_SENSOR, "ft_force")])
        self._torque = int(m.sensor_adr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_SENSOR, "ft_torque")])
        self._start_q = np.concatenate([self.start_pose[:3, 3],
                                        np.roll(Rotation.from_matrix(
                                            self.start_pose[:3, :3]).as_quat(), 1)])
        self._patch_grasp()

    def _patch_grasp(self) -> None:
        """Make the gripper's grasp close at its force until the fingers stall (module doc)."""
        gripper = self._server.robot_servers[0].gripper_server
        robot = self._robot
        original = gripper.start_grasp

        def start_grasp(width, speed, force, epsilon_inner, epsilon_outer, command_id,
                        tcp_socket):
            original(width, speed, force, epsilon_inner, epsilon_outer, command_id, tcp_socket)
            robot._hand_goal_width = -0.1  # PD target past closed: the force limit decides

        gripper.start_grasp = start_grasp

    # -- the simulation thread ------------------------------------------------------------

    def _pre_step(self, sim) -> None:
        if self._drop_request.is_set():
            # closes the libfranka TCP and UDP sockets, as a cable pulled out would; the
            # server accepts the next connection (between two steps: no send is cut short)
            self._server.robot_servers[0].reset_state()
            self._drop_request.clear()
        if self._reset_request.is_set():
            if self._qadr is None:  # clamped: it never moves
                self._reset_request.clear()
                self._reset_done.set()
                return
            d = sim.data
            d.qpos[self._qadr:self._qadr + 7] = self._start_q
            d.qvel[self._dadr:self._dadr + 6] = 0.0
            self._reset_request.clear()
            self._reset_done.set()

    def _post_step(self, sim) -> None:
        self._steps += 1
        if self._publisher is not None and self._steps % FT_EVERY == 0:
            self._publish_ft(sim.data)
        if self._steps % OBSERVE_EVERY == 0 or self._obs is None:
            self._observe(sim.model, sim.data)

    def _observe(self, m, d) -> None:
        left = right = other = False
        gb = m.geom_bodyid
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(gb[c.geom1]), int(gb[c.geom2])
            if self._body not in (b1, b2):
                continue
            peer = b2 if b1 == self._body else b1
            if peer == self._left:
                left = True
            elif peer == self._right:
                right = True
            else:
                other = True
        T = np.eye(4)
        T[:3, :3] = np.asarray(d.xmat[self._body]).reshape(3, 3)
        T[:3, 3] = d.xpos[self._body]
        H = np.asarray(d.xmat[self._hand]).reshape(3, 3)
        com = H.T @ (np.asarray(d.xipos[self._body]) - np.asarray(d.xpos[self._hand]))
        obs = ObjectObservation(float(d.time), T, com, left, right, other)
        with self._lock:
            self._obs = obs

    def _publish_ft(self, d) -> None:
        ts = self._typestore
        t = float(d.time)
        f = d.sensordata[self._sensor:self._sensor + 3]
        tq = d.sensordata[self._torque:self._torque + 3]
        vec = ts.types["geometry_msgs/msg/Vector3"]
        msg = ts.types["geometry_msgs/msg/WrenchStamped"](
            header=ts.types["std_msgs/msg/Header"](
                stamp=ts.types["builtin_interfaces/msg/Time"](sec=int(t),
                                                              nanosec=int((t % 1) * 1e9)),
                frame_id="ft_sensor"),
            wrench=ts.types["geometry_msgs/msg/Wrench"](
                force=vec(x=float(f[0]), y=float(f[1]), z=float(f[2])),
                torque=vec(x=float(tq[0]), y=float(tq[1]), z=float(tq[2]))))
        self._publisher.put(bytes(ts.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped")))

    # -- what the bench offers ------------------------------------------------------------

    def observe(self) -> ObjectObservation:
        """Return the latest observation of the object."""
        with self._lock:
            return copy.copy(self._obs)

    def reset_object(self, timeout: float = 5.0) -> None:
        """Put the object back at its start pose at rest (applied between two steps)."""
        self._reset_done.clear()
        self._reset_request.set()
        if not self._reset_done.wait(timeout):
            raise RuntimeError("franky-sim did not step within 5 s (is the server running?)")
        time.sleep(3 * OBSERVE_EVERY * 1e-3)  # let the observer see the new state

    def drop_connection(self, timeout: float = 5.0) -> None:
        """Close the arm's libfranka connection from the robot's side (a network fault).

        The client's next command fails with libfranka's ``NetworkException``; the
        server takes the next connection as a real arm does after a fault.
        """
        self._drop_request.set()
        t_end = time.monotonic() + timeout
        while self._drop_request.is_set():
            if time.monotonic() > t_end:
                raise RuntimeError("franky-sim did not step within 5 s (is the server running?)")
            time.sleep(0.005)

    def observer(self) -> SimObserver:
        """Return a scoring observer of this world's object."""
        return SimObserver(self)
