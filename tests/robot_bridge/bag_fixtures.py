"""rosbag2 recordings written by rosbags itself, with known ground truth.

A straight stroke: the fingertip slides ``LENGTH`` m along ``direction`` on a
surface of outward normal ``normal`` pressing ``F_N`` N; the friction force is
``MU * F_N`` against the motion. The F/T sensor frame is rotated against the
fingertip (as a wrist sensor is), so a wrong rotation shows in the split.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

MU = 0.4
F_N = 5.0
LENGTH = 0.05
START = np.array([0.45, 0.02, 0.06])
#: fingertip_from_sensor: a sensor mounted turned 90 deg about z and flipped about x
TIP_FROM_SENSOR = Rotation.from_euler("xz", [180, 90], degrees=True)
#: world_from_base: the robot base sits 0.8 m above the world origin
BASE_IN_WORLD = np.array([0.0, 0.0, 0.8])


def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _time(ts, t: float):
    ns = int(round(t * 1e9))
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ts, t: float, frame: str):
    return ts.types["std_msgs/msg/Header"](stamp=_time(ts, t), frame_id=frame)


def _vec(ts, v):
    return ts.types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat(ts, q_xyzw):
    return ts.types["geometry_msgs/msg/Quaternion"](x=float(q_xyzw[0]), y=float(q_xyzw[1]),
                                                    z=float(q_xyzw[2]), w=float(q_xyzw[3]))


def transform(ts, t: float, parent: str, child: str, xyz, q_xyzw):
    """Return a geometry_msgs/TransformStamped ``parent_from_child``."""
    T = ts.types["geometry_msgs/msg/Transform"](translation=_vec(ts, xyz),
                                                 rotation=_quat(ts, q_xyzw))
    return ts.types["geometry_msgs/msg/TransformStamped"](header=_header(ts, t, parent),
                                                          child_frame_id=child, transform=T)


def stroke(normal=(0.0, 0.0, 1.0), direction=(1.0, 0.0, 0.0), *, duration=1.0, rate=500.0,
           bias=(0.0, 0.0, 0.0), free_time=0.0):
    """Return the ground truth of a stroke: times, tip positions, tip rotations, base forces.

    ``free_time`` seconds in free space (zero contact force) come first; ``bias`` is
    added to every sensor reading (an untared sensor, in the sensor frame).
    """
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    d = np.asarray(direction, float)
    d = d - (d @ n) * n
    d /= np.linalg.norm(d)
    t = np.arange(0.0, free_time + duration, 1.0 / rate)
    s = np.clip((t - free_time) / duration, 0.0, 1.0)
    xyz = START + LENGTH * s[:, None] * d
    # the tip points along -n (pressing), its x axis along the stroke
    R_tip = Rotation.from_matrix(np.column_stack([d, np.cross(-n, d), -n]))
    force = F_N * n - MU * F_N * d  # on the finger: normal reaction + friction against motion
    F = np.where((t >= free_time)[:, None], force, 0.0)
    R_sensor = R_tip * TIP_FROM_SENSOR
    F_sensor = R_sensor.inv().apply(F) + np.asarray(bias)
    return t, xyz, R_tip, F, F_sensor


def write_stroke_bag(path, *, storage="sqlite3", normal=(0.0, 0.0, 1.0),
                     direction=(1.0, 0.0, 0.0), with_tf=True, with_pose=True,
                     wrench_frame="ft_sensor", shuffle_wrench=False, bias=(0.0, 0.0, 0.0),
                     free_time=0.0, t0=1000.0):
    """Write a stroke bag; return its ground truth ``(t, xyz, F_base)`` (t from ``t0``).

    Topics: ``/ft/wrench`` (WrenchStamped in ``wrench_frame``, 500 Hz), ``/tf``
    (``base -> fingertip``, 100 Hz), ``/tf_static`` (``world -> base``,
    ``fingertip -> ft_sensor``), ``/tip_pose`` (PoseStamped in ``base``, 100 Hz).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    t, xyz, R_tip, F, F_sensor = stroke(normal, direction, bias=bias, free_time=free_time)
    if wrench_frame == "base":
        F_sensor = F + np.asarray(bias)
    elif wrench_frame == "fingertip":
        F_sensor = R_tip.inv().apply(F) + np.asarray(bias)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        c_wrench = w.add_connection("/ft/wrench", "geometry_msgs/msg/WrenchStamped",
                                    typestore=ts)
        c_tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts) if with_tf else None
        c_static = (w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
                    if with_tf else None)
        c_pose = (w.add_connection("/tip_pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
                  if with_pose else None)
        tf_msg = ts.types["tf2_msgs/msg/TFMessage"]
        if with_tf:
            static = tf_msg(transforms=[
                transform(ts, t0, "world", "base", BASE_IN_WORLD, [0, 0, 0, 1]),
                transform(ts, t0, "fingertip", "ft_sensor", [0, 0, 0.01],
                          TIP_FROM_SENSOR.as_quat())])
            w.write(c_static, int(t0 * 1e9), ts.serialize_cdr(static, tf_msg.__msgtype__))
        order = np.arange(len(t))
        if shuffle_wrench:
            order[[100, 101]] = order[[101, 100]]
        Wrench = ts.types["geometry_msgs/msg/Wrench"]
        WS = ts.types["geometry_msgs/msg/WrenchStamped"]
        for i, k in enumerate(order):
            stamp = t0 + t[k]
            msg = WS(header=_header(ts, stamp, wrench_frame),
                     wrench=Wrench(force=_vec(ts, F_sensor[k]), torque=_vec(ts, [0, 0, 0])))
            bag_ns = int((t0 + t[i]) * 1e9) + 1000  # received in file order
            w.write(c_wrench, bag_ns, ts.serialize_cdr(msg, WS.__msgtype__))
            if k % 5:
                continue
            q = R_tip.as_quat()
            if with_tf:
                m = tf_msg(transforms=[transform(ts, stamp, "base", "fingertip", xyz[k], q)])
                w.write(c_tf, bag_ns, ts.serialize_cdr(m, tf_msg.__msgtype__))
            if with_pose:
                PS = ts.types["geometry_msgs/msg/PoseStamped"]
                pose = ts.types["geometry_msgs/msg/Pose"](
                    position=ts.types["geometry_msgs/msg/Point"](x=xyz[k][0], y=xyz[k][1],
                                                                  z=xyz[k][2]),
                    orientation=_quat(ts, q))
                m = PS(header=_header(ts, stamp, "base"), pose=pose)
                w.write(c_pose, bag_ns, ts.serialize_cdr(m, PS.__msgtype__))
    return t, xyz, F


def pointcloud2(ts, xyz, rgb, *, frame: str, t: float, nan_rows: int = 0):
    """Return a sensor_msgs/PointCloud2 (x y z float32, packed rgb float32, PCL layout)."""
    n = len(xyz) + nan_rows
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("pad", "<f4"),
                             ("rgb", "<u4"), ("pad2", "<u4", 3)])
    rec["x"][:len(xyz)], rec["y"][:len(xyz)], rec["z"][:len(xyz)] = np.asarray(xyz).T
    rec["x"][len(xyz):] = np.nan
    c8 = np.clip(np.rint(np.asarray(rgb) * 255), 0, 255).astype(np.uint32)
    rec["rgb"][:len(xyz)] = (c8[:, 0] << 16) | (c8[:, 1] << 8) | c8[:, 2]
    PF = ts.types["sensor_msgs/msg/PointField"]
    fields = [PF(name="x", offset=0, datatype=7, count=1),
              PF(name="y", offset=4, datatype=7, count=1),
              PF(name="z", offset=8, datatype=7, count=1),
              PF(name="rgb", offset=16, datatype=7, count=1)]
    return ts.types["sensor_msgs/msg/PointCloud2"](
        header=_header(ts, t, frame), height=1, width=n, fields=fields, is_bigendian=False,
        point_step=32, row_step=32 * n, data=rec.view(np.uint8).copy(), is_dense=nan_rows == 0)


def write_cloud_bag(path, xyz, rgb, *, storage="sqlite3", frame="camera_optical",
                    base_from_camera=None, messages=2, nan_rows=5, t0=50.0):
    """Write ``messages`` PointCloud2 messages on /camera/depth/points (the k-th shifted
    k cm along the camera's z) and, when given, a static ``base -> frame`` transform."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        c = w.add_connection("/camera/depth/points", "sensor_msgs/msg/PointCloud2",
                             typestore=ts)
        if base_from_camera is not None:
            tf_msg = ts.types["tf2_msgs/msg/TFMessage"]
            cs = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
            q = Rotation.from_matrix(base_from_camera[:3, :3]).as_quat()
            m = tf_msg(transforms=[transform(ts, t0, "base", frame, base_from_camera[:3, 3], q)])
            w.write(cs, int(t0 * 1e9), ts.serialize_cdr(m, tf_msg.__msgtype__))
        for k in range(messages):
            shifted = np.asarray(xyz) + [0.0, 0.0, 0.01 * k]
            msg = pointcloud2(ts, shifted, rgb, frame=frame, t=t0 + k, nan_rows=nan_rows)
            w.write(c, int((t0 + k) * 1e9), ts.serialize_cdr(msg, msg.__msgtype__))
