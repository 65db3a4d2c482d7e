"""How rmw_zenoh names things: key expressions, liveliness tokens, GIDs, QoS, attachments.

Written from rmw_zenoh_cpp's design notes and sources (``liveliness_utils.cpp``,
``attachment_helpers.cpp``, ``rmw_service_data.cpp``, ``qos.cpp``):

- data key of a topic or service: ``<domain>/<name without leading '/'>/<type>/<hash>``,
  ``<type>`` the DDS-style name (``sensor_msgs::msg::dds_::PointCloud2_``; a service
  is named without ``Request_`` / ``Response_``: ``moveit_msgs::srv::dds_::GraspPlanning_``);
- liveliness token: ``@ros2_lv/<domain>/<zid>/<nid>/<id>/<kind>/<enclave>/<namespace>/
  <node>[/<name>/<type>/<hash>/<qos>]``, every ``/`` inside a part written as ``%``;
  ``kind`` is NN (node), MP (publisher), MS, SS (service server), SC;
- an entity's GID is the XXH3-128 of its token, low 64 bits first, each little-endian;
- attachment of a request, reply or sample: zenoh-ext serialisation of (int64
  sequence number, int64 source timestamp in ns, 16-byte GID) = 8 + 8 + 1 + 16 bytes
  (the byte array is prefixed with its LEB128 length, 0x10).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

from fgrasp_core.checks import InputError

__all__ = ["ADMIN_SPACE", "GID_SIZE", "Attachment", "QoS", "SERVICE_QOS", "MAP_QOS",
           "dds_type_name", "check_ros_name", "data_key", "mangle", "liveliness_token",
           "gid_of", "encode_attachment", "decode_attachment"]

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
_TOKEN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ENTITY_KINDS = ("NN", "MP", "MS", "SS", "SC")


@dataclass(frozen=True)
class QoS:
    """The QoS an entity announces (rmw_qos_profile_t fields rmw_zenoh encodes).

    ``reliability`` 1 = reliable, 2 = best effort; ``durability`` 1 = transient
    local, 2 = volatile; ``history`` 1 = keep last, 2 = keep all (rmw's enums).
    """

    reliability: int = 1
    durability: int = 2
    history: int = 1
    depth: int = 10

    def keyexpr(self) -> str:
        """Return rmw_zenoh's QoS part of a token: only values that differ from its
        defaults (reliable, volatile, keep last 42, infinite deadline / lifespan /
        lease, automatic liveliness) are written, e.g. ``"::,10:,:,:,,"``."""
        d = QoS(1, 2, 1, 42)

        def diff(v, dv):
            return "" if v == dv else str(v)

        return (f"{diff(self.reliability, d.reliability)}:{diff(self.durability, d.durability)}:"
                f"{diff(self.history, d.history)},{diff(self.depth, d.depth)}:,:,:,,")


#: rmw_qos_profile_services_default: reliable, volatile, keep last 10.
SERVICE_QOS = QoS(1, 2, 1, 10)
#: The friction map topic: reliable, transient local, keep last 1 (a late subscriber
#: that asks for transient local gets the last map, like nav2's /map).
MAP_QOS = QoS(1, 1, 1, 1)


def dds_type_name(type_name: str) -> str:
    """Return ``pkg::kind::dds_::Name_`` for ``pkg/kind/Name`` (msg or srv)."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv"):
        raise InputError(f"type {type_name!r}: expected 'pkg/msg/Name' or 'pkg/srv/Name'",
                         field="type", code="format")
    return f"{parts[0]}::{parts[1]}::dds_::{parts[2]}_"


def check_ros_name(name: str, field: str = "ros_name", *, namespace: str = "/") -> str:
    """Return the fully qualified ROS name of ``name`` (a relative one goes under
    ``namespace``); InputError naming ``field`` when it is not a valid ROS 2 name."""
    if not isinstance(name, str) or not name or name.endswith("/") and name != "/":
        raise InputError(f"{field}: {name!r} is not a ROS name (e.g. /friction_grasp/"
                         f"plan_grasps)", field=field, code="format")
    full = name if name.startswith("/") else namespace.rstrip("/") + "/" + name
    tokens = full[1:].split("/") if full != "/" else []
    for t in tokens:
        if not _TOKEN_RE.match(t):
            raise InputError(f"{field}: {name!r} is not a ROS name: each part between '/' "
                             f"must be letters, digits and '_' and not start with a digit, "
                             f"got {t!r}", field=field, code="format")
    return full


def data_key(domain: int, name: str, type_name: str, type_hash: str) -> str:
    """Return the zenoh key of a topic or service: ``<domain>/<name>/<dds type>/<hash>``."""
    return f"{int(domain)}/{name.strip('/')}/{dds_type_name(type_name)}/{type_hash}"


def mangle(part: str) -> str:
    """Return a token part with every ``/`` written as ``%`` (rmw_zenoh's mangle_name)."""
    return part.replace("/", "%")


def liveliness_token(domain: int, zid: str, nid: int, eid: int, kind: str, node: str, *,
                     namespace: str = "/", enclave: str = "/", name: str | None = None,
                     type_name: str | None = None, type_hash: str | None = None,
                     qos: QoS | None = None) -> str:
    """Return the liveliness key expression of one graph entity.

    A node (``kind="NN"``) has ``eid == nid`` and no topic part; every other kind
    needs ``name`` (fully qualified), ``type_name`` (``pkg/msg/Name`` or
    ``pkg/srv/Name``), ``type_hash`` and ``qos``.
    """
    if kind not in _ENTITY_KINDS:
        raise InputError(f"entity kind {kind!r}: expected one of {_ENTITY_KINDS}",
                         field="kind", code="format")
    parts = [ADMIN_SPACE, str(int(domain)), str(zid), str(int(nid)), str(int(eid)), kind,
             mangle(enclave), mangle(namespace), mangle(node)]
    if kind != "NN":
        if name is None or type_name is None or type_hash is None or qos is None:
            raise InputError(f"a {kind} token needs the name, type, type hash and QoS",
                             field="kind", code="missing")
        parts += [mangle(name), mangle(dds_type_name(type_name)), mangle(type_hash),
                  qos.keyexpr()]
    return "/".join(parts)


def gid_of(token: str) -> bytes:
    """Return the 16-byte GID rmw_zenoh derives from a liveliness token (XXH3-128)."""
    import xxhash  # same digest as rmw_zenoh's simplified_XXH3_128bits

    h = xxhash.xxh3_128_intdigest(token.encode("utf-8"))
    # struct {uint64 low64; uint64 high64;} copied byte for byte on a little-endian host
    return h.to_bytes(16, "little")


@dataclass(frozen=True)
class Attachment:
    """The metadata rmw_zenoh attaches to a request, a reply or a sample."""

    sequence_number: int
    source_timestamp_ns: int
    gid: bytes


def encode_attachment(sequence_number: int, gid: bytes, timestamp_ns: int | None = None
                      ) -> bytes:
    """Return the attachment bytes; ``timestamp_ns`` defaults to now (ns since the epoch)."""
    from zenoh.ext import Int64, z_serialize

    if len(gid) != GID_SIZE:
        raise InputError(f"gid: expected {GID_SIZE} bytes, got {len(gid)}", field="gid",
                         code="format")
    ts = time.time_ns() if timestamp_ns is None else int(timestamp_ns)
    return z_serialize((Int64(int(sequence_number)), Int64(ts), bytes(gid))).to_bytes()


def decode_attachment(data: bytes | None) -> Attachment:
    """Return the attachment of a request; InputError (field ``attachment``) when it is
    missing or not rmw_zenoh's layout."""
    from zenoh import ZBytes
    from zenoh.ext import Int64, ZDeserializeError, z_deserialize

    if data is None:
        raise InputError("attachment: missing; an rmw_zenoh request carries (sequence "
                         "number, timestamp, client GID) as its attachment",
                         field="attachment", code="missing")
    if len(data) != ATTACHMENT_SIZE:
        raise InputError(f"attachment: expected {ATTACHMENT_SIZE} bytes (int64 sequence "
                         f"number, int64 timestamp, 16-byte GID), got {len(data)}",
                         field="attachment", code="format")
    try:
        seq, ts, gid = z_deserialize(tuple[Int64, Int64, bytes], ZBytes(bytes(data)))
    except (ZDeserializeError, ValueError, TypeError) as exc:
        raise InputError(f"attachment: not (int64, int64, 16 bytes): {exc}",
                         field="attachment", code="format") from None
    if len(gid) != GID_SIZE:
        raise InputError(f"attachment: the GID has {len(gid)} bytes, expected {GID_SIZE}",
                         field="attachment", code="format")
    if seq < 0:
        raise InputError(f"attachment: negative sequence number {seq}", field="attachment",
                         code="range")
    return Attachment(int(seq), int(ts), bytes(gid))
