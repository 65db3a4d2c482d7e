"""Reading rosbag2 recordings without ROS: topics, stamps and the tf tree.

Built on the ``rosbags`` library (pure Python; reads sqlite3 and mcap storage,
and rosbag1 files too). Every message is taken at its ``header.stamp`` (the
time the sensor measured it), not at the time the bag recorder received it;
a topic whose stamps go backwards is refused, because the trace and the
transform lookups below interpolate in stamp order.

Transforms follow tf2's rules: ``/tf`` holds timed edges ``parent -> child``
(a ``geometry_msgs/TransformStamped`` gives ``parent_from_child``),
``/tf_static`` edges hold at every time. A lookup ``base_from_frame`` at a
time chains the edges from the frame up to the base, each dynamic edge
interpolated linearly in translation and by slerp in rotation between its two
samples around that time, and is unavailable outside an edge's sampled span
(no extrapolation).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgrasp_core.checks import InputError

__all__ = ["BagTopic", "open_bag", "read_topic", "TfTree", "read_tf", "stamp_seconds",
           "WRENCH_TYPE", "POSE_TYPE", "TF_TYPE", "CLOUD_TYPE"]

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
TF_TYPE = "tf2_msgs/msg/TFMessage"
CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"


def stamp_seconds(stamp) -> float:
    """Return a ``builtin_interfaces/Time`` (``sec``, ``nanosec``) in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


@dataclass(frozen=True, eq=False)
class BagTopic:
    """The messages of one topic, in stamp order.

    Attributes
    ----------
    name : str
    msgtype : str
        The ROS type, e.g. ``geometry_msgs/msg/WrenchStamped``.
    t : (m,) float64
        ``header.stamp`` of each message, seconds (non-decreasing).
    messages : list
        The deserialised messages (rosbags dataclasses).
    """

    name: str
    msgtype: str
    t: np.ndarray
    messages: list = field(repr=False)

    def __len__(self) -> int:
        return len(self.messages)


@contextlib.contextmanager
def open_bag(path):
    """Yield an open ``rosbags.highlevel.AnyReader`` of the bag at ``path``; close it after.

    ``path`` is a rosbag2 directory (``metadata.yaml`` beside sqlite3 or mcap
    files), or a rosbag1 ``.bag`` file.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise InputError(f"{path}: no such bag (a rosbag2 directory or a .bag file)",
                         field="bag", code="missing")
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise InputError(f"{path}: not a readable rosbag ({type(exc).__name__}: {exc})",
                         field="bag", code="format") from None
    try:
        yield reader
    finally:
        reader.close()


def _topic_list(reader) -> str:
    return ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(reader.topics.items()))


def read_topic(reader, topic: str, msgtypes: tuple[str, ...], *, where: str = "bag",
               stamped: bool = True) -> BagTopic:
    """Return every message of ``topic``, checked and in stamp order.

    Parameters
    ----------
    reader : AnyReader
        From :func:`open_bag`.
    topic : str
        Topic name (a leading '/' is optional).
    msgtypes : tuple of str
        Accepted message types.
    where : str
        The bag's name, for error messages.
    stamped : bool
        The type has a ``header``: take its stamps and refuse stamps that go
        backwards. Else ``t`` is the bag's receive time.

    Raises
    ------
    InputError
        The topic is absent (the message lists the bag's topics), has another
        type, holds no message, or its stamps go backwards.
    """
    name = topic if topic.startswith("/") else "/" + topic
    conns = [c for c in reader.connections if c.topic == name]
    if not conns:
        raise InputError(f"{where}: no topic {name!r}; the bag has {_topic_list(reader)}",
                         field="topic", code="missing")
    types = {c.msgtype for c in conns}
    if not types <= set(msgtypes):
        raise InputError(f"{where}: topic {name!r} is {', '.join(sorted(types))}, expected "
                         f"{' or '.join(msgtypes)}", field="topic", code="format")
    t, messages = [], []
    for conn, bag_ns, raw in reader.messages(connections=conns):
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise InputError(f"{where}: message {len(messages)} of {name!r} does not decode as "
                             f"{conn.msgtype} ({exc})", field="topic", code="format") from None
        t.append(stamp_seconds(msg.header.stamp) if stamped else 1e-9 * bag_ns)
        messages.append(msg)
    if not messages:
        raise InputError(f"{where}: topic {name!r} holds no message", field="topic",
                         code="empty")
    t = np.asarray(t, dtype=np.float64)
    if stamped:
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise InputError(f"{where}: the header stamps of {name!r} go backwards at message "
                             f"{i} ({t[i]:.6f} s after {t[i - 1]:.6f} s; {back.size} such "
                             f"step(s)); the recording is out of order", field="topic",
                             code="invalid")
    return BagTopic(name, conns[0].msgtype, t, messages)


@dataclass
class _Edge:
    parent: str
    t: np.ndarray            # (m,) s; empty for a static edge
    translation: np.ndarray  # (m, 3)
    q_xyzw: np.ndarray       # (m, 4)


def _quat_xyzw(q) -> list[float]:
    return [float(q.x), float(q.y), float(q.z), float(q.w)]


def _vec3(v) -> list[float]:
    return [float(v.x), float(v.y), float(v.z)]


class TfTree:
    """The transforms of ``/tf`` and ``/tf_static``; looks up ``base_from_frame`` in time.

    Parameters
    ----------
    dynamic, static : list of geometry_msgs/TransformStamped
        The transforms as recorded (any order within a stamp).
    """

    def __init__(self, dynamic: list, static: list = ()):
        from scipy.spatial.transform import Rotation

        self._rotation = Rotation
        grouped: dict[str, list] = {}
        for tr in dynamic:
            grouped.setdefault(str(tr.child_frame_id).lstrip("/"), []).append(tr)
        self.edges: dict[str, _Edge] = {}
        for tr in static:
            child = str(tr.child_frame_id).lstrip("/")
            self.edges[child] = _Edge(str(tr.header.frame_id).lstrip("/"), np.empty(0),
                                      np.array([_vec3(tr.transform.translation)]),
                                      np.array([_quat_xyzw(tr.transform.rotation)]))
        for child, trs in grouped.items():
            parents = {str(tr.header.frame_id).lstrip("/") for tr in trs}
            if len(parents) > 1:
                raise InputError(f"tf: frame {child!r} has several parents "
                                 f"({', '.join(sorted(parents))}); tf allows one",
                                 field="tf", code="invalid")
            t = np.array([stamp_seconds(tr.header.stamp) for tr in trs])
            back = np.flatnonzero(np.diff(t) < 0)
            if back.size:
                i = int(back[0]) + 1
                raise InputError(f"tf: the stamps of frame {child!r} go backwards at its "
                                 f"transform {i} ({t[i]:.6f} s after {t[i - 1]:.6f} s); the "
                                 f"recording is out of order", field="tf", code="invalid")
            # a repeated stamp keeps its last sample (tf2 overwrites too)
            keep = np.append(np.diff(t) > 0, True)
            trs = [tr for tr, k in zip(trs, keep, strict=True) if k]
            self.edges[child] = _Edge(parents.pop(), t[keep],
                                      np.array([_vec3(tr.transform.translation) for tr in trs]),
                                      np.array([_quat_xyzw(tr.transform.rotation) for tr in trs]))

    def frames(self) -> list[str]:
        """Return every frame named in the tree, sorted."""
        return sorted(set(self.edges) | {e.parent for e in self.edges.values()})

    def chain(self, frame: str) -> list[str]:
        """Return ``[frame, parent, ..., root]``."""
        frame = frame.lstrip("/")
        if frame not in self.edges and frame not in {e.parent for e in self.edges.values()}:
            raise InputError(f"tf: no frame {frame!r}; the tree has {', '.join(self.frames())}",
                             field="frame", code="missing")
        out = [frame]
        while out[-1] in self.edges:
            out.append(self.edges[out[-1]].parent)
            if out[-1] in out[:-1]:
                raise InputError(f"tf: the frames {' -> '.join(out)} form a loop",
                                 field="tf", code="invalid")
        return out

    def root(self, frame: str) -> str:
        """Return the root of the tree ``frame`` belongs to."""
        return self.chain(frame)[-1]

    def lookup(self, base: str, frame: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``base_from_frame`` at each time and where it is available.

        Parameters
        ----------
        base, frame : str
            ``base`` must be ``frame`` or one of its ancestors.
        t : (k,) float64
            Times, s.

        Returns
        -------
        T : (k, 4, 4) float64
            The transforms (identity where unavailable).
        ok : (k,) bool
            Every dynamic edge on the way was sampled before and after the time.
        """
        base = base.lstrip("/")
        t = np.asarray(t, dtype=np.float64)
        chain = self.chain(frame)
        if base not in chain:
            raise InputError(f"tf: {base!r} is not above {frame!r} (its chain is "
                             f"{' -> '.join(chain)})", field="base_frame", code="invalid")
        k = len(t)
        T = np.tile(np.eye(4), (k, 1, 1))
        ok = np.ones(k, dtype=bool)
        for child in chain[:chain.index(base)]:
            E, good = self._edge_at(self.edges[child], t)
            T = E @ T
            ok &= good
        return T, ok

    def _edge_at(self, e: _Edge, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``parent_from_child`` of one edge at times ``t``, and where it is known."""
        R = self._rotation
        k = len(t)
        E = np.tile(np.eye(4), (k, 1, 1))
        if e.t.size == 0:  # static
            E[:, :3, :3] = R.from_quat(e.q_xyzw[0]).as_matrix()
            E[:, :3, 3] = e.translation[0]
            return E, np.ones(k, dtype=bool)
        ok = (t >= e.t[0]) & (t <= e.t[-1])
        if not ok.any():
            return E, ok
        tq = t[ok]
        if e.t.size == 1:
            E[ok, :3, :3] = R.from_quat(e.q_xyzw[0]).as_matrix()
            E[ok, :3, 3] = e.translation[0]
            return E, ok
        from scipy.spatial.transform import Slerp

        E[ok, :3, :3] = Slerp(e.t, R.from_quat(e.q_xyzw))(tq).as_matrix()
        E[ok, :3, 3] = np.column_stack([np.interp(tq, e.t, e.translation[:, i])
                                        for i in range(3)])
        return E, ok


def read_tf(reader, *, where: str = "bag", required: bool = True) -> TfTree | None:
    """Return the bag's tf tree (``/tf`` and ``/tf_static``).

    Without ``/tf`` and ``/tf_static`` it raises InputError when ``required``, else
    returns None.
    """
    names = {c.topic for c in reader.connections}
    if "/tf" not in names and "/tf_static" not in names:
        if required:
            raise InputError(f"{where}: no /tf or /tf_static topic; the bag has "
                             f"{_topic_list(reader)}", field="tf", code="missing")
        return None
    dynamic, static = [], []
    for topic, out in (("/tf", dynamic), ("/tf_static", static)):
        if topic in names:
            for msg in read_topic(reader, topic, (TF_TYPE,), where=where,
                                  stamped=False).messages:
                out.extend(msg.transforms)
    return TfTree(dynamic, static)
