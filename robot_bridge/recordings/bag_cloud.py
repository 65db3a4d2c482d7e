"""A coloured point cloud from a ``sensor_msgs/PointCloud2`` message in a rosbag2.

Depth cameras (``/camera/depth/points``, ``/camera/depth_registered/points``)
publish ``x y z`` as float32 and the colour as one float32 field ``rgb`` (or
``rgba``) whose four bytes are ``0x00RRGGBB`` (PCL's packing); separate
``r g b`` uint8 fields are read too. Points with a NaN coordinate (an
organised cloud's holes) are dropped. With a base frame, the cloud is moved
from its ``header.frame_id`` into that frame by the bag's tf at the message's
stamp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError
from friction_model.pointcloud import PointCloud

from .bags import CLOUD_TYPE, open_bag, read_tf, read_topic

__all__ = ["decode_pointcloud2", "BagCloud", "cloud_from_bag"]

#: sensor_msgs/PointField datatypes -> numpy type characters.
_POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def _field_dtype(msg) -> tuple[np.dtype, dict]:
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets, fields = [], [], [], {}
    for f in msg.fields:
        if f.datatype not in _POINTFIELD_TYPES:
            raise InputError(f"PointCloud2 field {f.name!r}: unknown datatype {f.datatype}",
                             field="fields", code="format")
        if f.count != 1:
            continue  # arrays per point (e.g. descriptors) are not ours to read
        names.append(f.name)
        formats.append(order + _POINTFIELD_TYPES[f.datatype])
        offsets.append(int(f.offset))
        fields[f.name] = _POINTFIELD_TYPES[f.datatype]
    try:
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                          "itemsize": int(msg.point_step)})
    except ValueError as exc:
        raise InputError(f"PointCloud2: fields do not fit point_step {msg.point_step} ({exc})",
                         field="point_step", code="format") from None
    return dtype, fields


def decode_pointcloud2(msg) -> PointCloud:
    """Return the PointCloud of a ``sensor_msgs/PointCloud2`` message (its own frame).

    Raises
    ------
    InputError
        No float ``x y z`` fields, no colour field, or a data size that does not
        match ``height * row_step``.
    """
    dtype, fields = _field_dtype(msg)
    present = ", ".join(f.name for f in msg.fields) or "none"
    if not all(fields.get(k, "").startswith("f") for k in ("x", "y", "z")):
        raise InputError(f"PointCloud2: needs float fields x, y, z; it has {present}",
                         field="fields", code="missing")
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size != h * int(msg.row_step) or int(msg.row_step) < w * int(msg.point_step):
        raise InputError(f"PointCloud2: {data.size} data bytes for height {h} x row_step "
                         f"{msg.row_step} (width {w} x point_step {msg.point_step})",
                         field="data", code="shape")
    rows = data.reshape(h, int(msg.row_step))[:, :w * int(msg.point_step)]
    points = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    xyz = np.column_stack([points["x"], points["y"], points["z"]]).astype(np.float64)
    if "rgb" in fields or "rgba" in fields:
        key = "rgb" if "rgb" in fields else "rgba"
        packed = np.ascontiguousarray(points[key]).view(
            np.dtype(points[key].dtype.byteorder + "u4")).astype(np.uint32)
        rgb = np.column_stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255])
        rgb = rgb.astype(np.float64) / 255.0
    elif all(k in fields for k in ("r", "g", "b")):
        rgb = np.column_stack([points["r"], points["g"], points["b"]]).astype(np.float64)
        rgb = rgb / 255.0 if fields["r"] == "u1" else rgb
    else:
        raise InputError(f"PointCloud2: no colour (a packed 'rgb'/'rgba' field or 'r g b'); "
                         f"it has {present}", field="fields", code="missing")
    valid = np.isfinite(xyz).all(axis=1)
    return PointCloud(xyz[valid], np.clip(rgb[valid], 0.0, 1.0))


@dataclass(frozen=True, eq=False)
class BagCloud:
    """A cloud read from a bag.

    Attributes
    ----------
    cloud : PointCloud
    frame : str
        The frame the points are in (the base frame when one was given).
    source_frame : str
        The message's ``header.frame_id``.
    stamp : float
        The message's stamp, s.
    index : int
        Which message of the topic (0-based).
    messages : int
        Messages on the topic.
    """

    cloud: PointCloud
    frame: str
    source_frame: str
    stamp: float
    index: int
    messages: int

    def summary(self) -> dict:
        """Return a JSON-ready description."""
        return {"points": len(self.cloud), "frame": self.frame,
                "source_frame": self.source_frame, "stamp": self.stamp, "index": self.index,
                "messages": self.messages}


def cloud_from_bag(bag, *, topic: str, index: int = 0,
                   base_frame: str | None = None) -> BagCloud:
    """Return one PointCloud2 message of ``topic`` as a PointCloud.

    Parameters
    ----------
    bag : str or path
    topic : str
        A ``sensor_msgs/msg/PointCloud2`` topic.
    index : int
        Which message (0-based; negative counts from the end).
    base_frame : str, optional
        Transform the points into this frame with the bag's tf at the stamp.
    """
    where = str(bag)
    with open_bag(bag) as reader:
        clouds = read_topic(reader, topic, (CLOUD_TYPE,), where=where)
        if not -len(clouds) <= index < len(clouds):
            raise InputError(f"{where}: --index {index} but {clouds.name!r} holds "
                             f"{len(clouds)} message(s)", field="index", code="range")
        i = index % len(clouds)
        msg = clouds.messages[i]
        source = str(msg.header.frame_id).lstrip("/")
        try:
            cloud = decode_pointcloud2(msg)
        except InputError as exc:
            raise InputError(f"{where}: {clouds.name!r} message {i}: {exc}", field=exc.field,
                             code=exc.code) from None
        frame = source
        if base_frame is not None and base_frame.lstrip("/") != source:
            tree = read_tf(reader, where=where)
            T, ok = tree.lookup(base_frame, source, clouds.t[i:i + 1])
            if not ok[0]:
                raise InputError(f"{where}: tf has no {base_frame!r} <- {source!r} transform "
                                 f"at the cloud's stamp {clouds.t[i]:.6f} s", field="tf",
                                 code="missing")
            cloud = cloud.transformed(T[0])
            frame = base_frame.lstrip("/")
    if not len(cloud):
        raise InputError(f"{where}: {clouds.name!r} message {i} has no valid point",
                         field="topic", code="empty")
    return BagCloud(cloud, frame, source, float(clouds.t[i]), i, len(clouds))
