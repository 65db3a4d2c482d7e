"""Friction maps as ``sensor_msgs/PointCloud2``: float32 fields x, y, z, mu, mu_var.

One point per estimated point (or per face centroid of a friction mesh), packed
little-endian, 20 bytes a point, in one row (``height`` 1), so rviz2 shows the
map coloured by ``mu`` or ``mu_var`` (PointCloud2 display, colour transformer
"Intensity", channel ``mu``).
"""

from __future__ import annotations

import time

import numpy as np

from fgrasp_core.checks import InputError, check_points

__all__ = ["MAP_FIELDS", "point_dtype", "friction_cloud", "friction_from_cloud"]

#: Field names in order; each is one float32.
MAP_FIELDS = ("x", "y", "z", "mu", "mu_var")
_FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32


def point_dtype() -> np.dtype:
    """Return the packed little-endian point record of the map (20 bytes)."""
    return np.dtype([(n, "<f4") for n in MAP_FIELDS])


def friction_cloud(types, xyz: np.ndarray, mu: np.ndarray, mu_var: np.ndarray, *,
                   frame_id: str = "world", stamp_ns: int | None = None):
    """Return a ``sensor_msgs/msg/PointCloud2`` message of a friction map.

    Parameters
    ----------
    types : Ros2Types
    xyz : (N, 3) float
        Point positions, metres, in ``frame_id``.
    mu, mu_var : (N,) float
        Friction coefficient and its variance at each point.
    frame_id : str
    stamp_ns : int, optional
        Header stamp, ns since the epoch; default now.
    """
    p = check_points(xyz, "xyz", allow_empty=True)
    n = len(p)
    mu = np.asarray(mu, dtype=np.float64).reshape(-1)
    mu_var = np.asarray(mu_var, dtype=np.float64).reshape(-1)
    if len(mu) != n or len(mu_var) != n:
        raise InputError(f"friction map: {n} points but {len(mu)} mu and {len(mu_var)} "
                         f"mu_var values", field="mu", code="shape")
    rec = np.empty(n, dtype=point_dtype())
    rec["x"], rec["y"], rec["z"] = p[:, 0], p[:, 1], p[:, 2]
    rec["mu"], rec["mu_var"] = mu, mu_var
    ns = time.time_ns() if stamp_ns is None else int(stamp_ns)
    header = types.new("std_msgs/msg/Header",
                       stamp=types.new("builtin_interfaces/msg/Time", sec=ns // 1_000_000_000,
                                       nanosec=ns % 1_000_000_000),
                       frame_id=frame_id)
    fields = [types.new("sensor_msgs/msg/PointField", name=name, offset=4 * i,
                        datatype=_FLOAT32, count=1) for i, name in enumerate(MAP_FIELDS)]
    step = rec.dtype.itemsize
    dense = bool(np.isfinite(p).all() and np.isfinite(mu).all() and np.isfinite(mu_var).all())
    return types.new("sensor_msgs/msg/PointCloud2", header=header, height=1, width=n,
                     fields=fields, is_bigendian=False, point_step=step, row_step=step * n,
                     data=np.frombuffer(rec.tobytes(), dtype=np.uint8), is_dense=dense)


def friction_from_cloud(msg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(xyz (N, 3), mu (N,), mu_var (N,))`` float64 of a friction-map PointCloud2.

    Raises
    ------
    InputError
        The cloud lacks one of the float32 fields or its sizes do not add up.
    """
    offsets = {f.name: f.offset for f in msg.fields if f.datatype == _FLOAT32 and f.count == 1}
    missing = [n for n in MAP_FIELDS if n not in offsets]
    if missing:
        raise InputError(f"PointCloud2: no float32 field(s) {', '.join(missing)}",
                         field="fields", code="missing")
    n = int(msg.width) * int(msg.height)
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.point_step * n != len(data):
        raise InputError(f"PointCloud2: {n} points of {msg.point_step} bytes but "
                         f"{len(data)} data bytes", field="data", code="shape")
    order = ">" if msg.is_bigendian else "<"
    dtype = np.dtype({"names": list(MAP_FIELDS), "formats": [order + "f4"] * 5,
                      "offsets": [offsets[k] for k in MAP_FIELDS], "itemsize": msg.point_step})
    rec = np.frombuffer(data.tobytes(), dtype=dtype, count=n)
    xyz = np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(np.float64)
    return xyz, rec["mu"].astype(np.float64), rec["mu_var"].astype(np.float64)
