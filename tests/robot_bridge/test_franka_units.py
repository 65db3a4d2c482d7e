"""The Franka driver's parts that need no running robot: traces from synthetic wrench
readings, the F/T topic, the MuJoCo object model, and an unreachable robot."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError
from fgrasp_core.zenoh import open_session
from friction_model.haptics import friction_samples
from robot_bridge.franka.backend import assemble_trace
from robot_bridge.franka.wrench import ExternalWrenchEstimate, WrenchTopic
from robot_bridge.wire import RobotUnavailable

from .bag_fixtures import typestore
from .test_driver_protocol import free_port

pytest.importorskip("franky")


def _state(force=(0.0, 0.0, 0.0), R=None, p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.eye(3) if R is None else R, p
    return SimpleNamespace(O_F_ext_hat_K=np.array([*force, 0.0, 0.0, 0.0]),
                           O_T_EE=SimpleNamespace(matrix=T))


def test_external_wrench_estimate_trace_on_synthetic_readings():
    """franky-sim reports O_F_ext_hat_K = 0, so this path is checked on synthetic states:
    a slide along +x at 6 N normal with mu 0.45, readings offset by the hand's weight."""
    rng = np.random.default_rng(2235)
    source = ExternalWrenchEstimate()
    k = 200
    xs = np.linspace(0.45, 0.50, k)
    bias = np.array([0.3, -0.2, -7.2])
    noise = rng.normal(0.0, 0.02, size=(k, 3))
    R_down = np.diag([1.0, -1.0, -1.0])
    states = [_state(bias + [-0.45 * 6.0, 0.0, 6.0] + noise[i], R_down, (x, 0.02, 0.1))
              for i, x in enumerate(xs)]
    forces = np.stack([source.read(s) for s in states])
    poses = np.stack([s.O_T_EE.matrix for s in states])
    tare = source.read(_state(bias))
    trace = assemble_trace(poses, forces, np.arange(k) * 0.01 + 5.0, bias=tare,
                           fingertip_offset=0.0088)
    np.testing.assert_allclose(trace.contact_xyz[:, 2], 0.1 - 0.0088)  # tool z points down
    np.testing.assert_allclose(trace.contact_xyz[:, 0], xs)
    assert trace.t[0] == 0.0
    mu, keep = friction_samples(trace)
    assert keep.all()
    assert abs(np.median(mu) - 0.45) < 0.01
    # untared, the hand's weight would read as normal force
    raw = assemble_trace(poses, forces, np.arange(k) * 0.01, bias=np.zeros(3),
                         fingertip_offset=0.0088)
    assert abs(np.median(friction_samples(raw)[0]) - 0.45) > 0.1


def _publish_wrench(pub, force):
    ts = typestore()
    vec = ts.types["geometry_msgs/msg/Vector3"]
    msg = ts.types["geometry_msgs/msg/WrenchStamped"](
        header=ts.types["std_msgs/msg/Header"](
            stamp=ts.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="ft"),
        wrench=ts.types["geometry_msgs/msg/Wrench"](force=vec(x=force[0], y=force[1],
                                                              z=force[2]),
                                                    torque=vec(x=0.0, y=0.0, z=0.0)))
    pub.put(bytes(ts.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped")))


def test_wrench_topic_rotates_into_the_base_frame_and_refuses_stale_data():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_session(listen=[endpoint]) as pub_session, \
            open_session(connect=[endpoint], listen=[]) as sub_session:
        ee_from_sensor = Rotation.from_euler("z", 90, degrees=True).as_matrix()
        topic = WrenchTopic("0/ft_sensor/wrench/**", sub_session, ee_from_sensor=ee_from_sensor,
                            max_age=0.3)
        pub = pub_session.declare_publisher("0/ft_sensor/wrench/geometry_msgs::msg::dds_::"
                                            "WrenchStamped_/RIHS01_x")
        R_ee = np.diag([1.0, -1.0, -1.0])
        with pytest.raises(InputError, match="no WrenchStamped within the last 0.3 s"):
            topic.read(_state(R=R_ee))
        deadline = time.monotonic() + 5
        while True:
            _publish_wrench(pub, (1.0, 2.0, 3.0))
            time.sleep(0.05)
            try:
                f = topic.read(_state(R=R_ee))
                break
            except InputError:
                assert time.monotonic() < deadline, "no sample arrived"
        np.testing.assert_allclose(f, R_ee @ ee_from_sensor @ [1.0, 2.0, 3.0], atol=1e-12)
        pub.put(b"not cdr")
        time.sleep(0.4)
        with pytest.raises(InputError, match="1 payloads on it were not WrenchStamped CDR"):
            topic.read(_state(R=R_ee))
        topic.close()


def test_mujoco_object_model_keeps_masses_friction_and_shape():
    mujoco = pytest.importorskip("mujoco")
    import xml.etree.ElementTree as ET

    from robot_bridge.franka.sim_world import mjcf_object
    from robot_bridge.objects.library import load_object
    from robot_bridge.sim.scene import FINGER_FRICTION, FINGER_SPINNING_FRICTION

    spec = load_object("yellow_mug")
    root = ET.Element("mujoco")
    ET.SubElement(root, "worldbody").append(mjcf_object(spec, spec.world_from_object()))
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert m.body_mass[body] == pytest.approx(spec.mass, rel=1e-6)
    geoms = np.flatnonzero(m.geom_bodyid == body)
    assert len(geoms) == sum(len(p.primitives) for p in spec.parts)
    mus = sorted({round(float(m.geom_friction[g, 0]), 6) for g in geoms})
    assert mus == sorted({round(float(p.mu), 6) for p in spec.parts})
    # torsion as bullet combines it in the pybullet world: the fingers' Hertz lever
    # (0.32 mm, not the planner's r_c) times the part's mu, plus the part's own
    # spinning friction times the fingers' mu
    part_of = {f"object_p{i}_{j}": p for i, p in enumerate(spec.parts)
               for j in range(len(p.primitives))}
    want = [FINGER_SPINNING_FRICTION * p.mu + p.spinning_friction * FINGER_FRICTION
            for p in (part_of[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)]
                      for g in geoms)]
    np.testing.assert_allclose(m.geom_friction[geoms, 1], want, rtol=1e-5)
    assert 3.0e-4 < FINGER_SPINNING_FRICTION < 3.4e-4
    assert (m.geom_priority[geoms] == 1).all()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    lo = min(float(d.geom_xpos[g, 2] - m.geom_rbound[g]) for g in geoms)
    assert lo < 0.01  # resting on the table, as in the pybullet world


def test_unreachable_robot_is_a_clear_error(capsys):
    from robot_bridge.franka.backend import FrankaBackend
    from robot_bridge.franka.driver import main

    t = time.monotonic()
    with pytest.raises(RobotUnavailable, match=r"cannot connect to the Franka at "
                                               r"'127.0.0.213' .*FCI enabled"):
        FrankaBackend("127.0.0.213")
    assert time.monotonic() - t < 10
    status = main(["--host", "127.0.0.213", "--name", "panda", "--listen",
                   f"tcp/127.0.0.1:{free_port()}"])
    err = capsys.readouterr().err
    assert status == 2
    assert "robot_bridge.franka.driver: error: cannot connect to the Franka" in err
    assert "Traceback" not in err


def test_driver_needs_exactly_one_robot():
    from robot_bridge.franka.driver import open_franka

    with pytest.raises(InputError, match="give --host ADDRESS .* or --sim OBJECT"), open_franka():
        pass
    with pytest.raises(InputError, match="one of them"), open_franka(host="x", sim="black_cup"):
        pass


def test_franka_explore_presses_straight_down_only():
    """The tool points down and the force constraint is along z: a side press is refused
    with its field before any motion (no robot is touched: the arm is not connected)."""
    from robot_bridge.franka.backend import FrankaBackend, FrankaParams

    class _NoArm:
        def __getattr__(self, name):
            raise AssertionError(f"the arm was used ({name}) before the press was checked")

    b = FrankaBackend.__new__(FrankaBackend)
    b.params, b.robot, b.gripper = FrankaParams(), _NoArm(), _NoArm()
    start, end = np.array([0.45, 0.0, 0.05]), np.array([0.45, 0.0, 0.10])
    with pytest.raises(InputError, match="press_direction .*straight down only") as e:
        b.explore(start, end, press_direction=[1.0, 0.0, 0.0])
    assert e.value.field == "press_direction"
    with pytest.raises(InputError, match="runs along it"):
        b.explore(start, end, press_direction=[0.0, 0.0, -1.0])   # vertical path, down press
