"""CDR (de)serialisation of the bridge's ROS 2 messages, through rosbags.

rosbags is the maintained pure-Python CDR implementation used to read and write
ROS 2 bags without ROS; it builds (de)serialisers from the same ``.msg`` text the
type hashes are computed from (one source of truth), checks every declared
sequence length against the bytes left (so a forged length cannot make it
allocate gigabytes) and reports malformed input as one exception type.
Payloads carry the 4-byte encapsulation header ``00 01 00 00`` (little-endian CDR).
"""

from __future__ import annotations

from functools import lru_cache

from fgrasp_core.checks import InputError

from .msgdefs import load_library

__all__ = ["CdrError", "Ros2Types", "ros2_types"]

# The longest sequence any request may declare; rosbags also checks lengths against
# the bytes actually left, this caps what the bytes could otherwise justify.
MAX_SEQUENCE_LENGTH = 10_000_000


class CdrError(InputError):
    """A payload that is not the CDR of the expected message type."""


def _rosbags_name(name: str) -> str:
    # rosbags names every type pkg/msg/Name; the CDR layout does not depend on the name
    return name.replace("/srv/", "/msg/")


class Ros2Types:
    """The bundled message types of one distribution, ready to (de)serialise.

    ``types.new("geometry_msgs/msg/Point", x=0.0, y=0.0, z=0.0)`` makes a message;
    :meth:`encode` / :meth:`decode` turn messages into CDR bytes and back.
    """

    def __init__(self, distro: str = "jazzy"):
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self.distro = distro
        self.library = load_library(distro)
        store = get_typestore(Stores.EMPTY)
        store.max_sequence_length = MAX_SEQUENCE_LENGTH
        defs: dict = {}
        for name, md in self.library.messages.items():
            defs.update(get_types_from_msg(_resolved_text(md), _rosbags_name(name)))
        store.register(defs)
        self._store = store

    def cls(self, name: str):
        """Return the message class of ``name`` (``pkg/msg/Name`` or ``pkg/srv/Name_Request``)."""
        try:
            return self._store.types[_rosbags_name(name)]
        except KeyError:
            raise InputError(f"unknown message type {name!r}", field="type",
                             code="missing") from None

    def new(self, type_name: str, /, **fields):
        """Return a message of type ``type_name`` with the given fields (all of them)."""
        return self.cls(type_name)(**fields)

    def encode(self, message, name: str) -> bytes:
        """Return the CDR bytes (little-endian, with encapsulation header) of ``message``."""
        return bytes(self._store.serialize_cdr(message, _rosbags_name(name),
                                               little_endian=True))

    def decode(self, data: bytes, name: str):
        """Return the message of type ``name`` in ``data``.

        Raises
        ------
        CdrError
            ``data`` is empty, truncated, has trailing bytes, declares a sequence
            longer than the bytes left, has an unknown encapsulation or invalid
            UTF-8: the message says which and where.
        """
        from rosbags.serde import SerdeError

        if not data:
            raise CdrError(f"payload: empty; expected the CDR of {name}", field="payload",
                           code="empty")
        try:
            return self._store.deserialize_cdr(bytes(data), _rosbags_name(name))
        except SerdeError as exc:
            raise CdrError(f"payload: not the CDR of {name} ({len(data)} bytes): {exc}",
                           field="payload", code="format") from None
        except (IndexError, KeyError, TypeError, ValueError, OverflowError,
                MemoryError) as exc:  # defence in depth: never a traceback to the caller
            raise CdrError(f"payload: not the CDR of {name} ({len(data)} bytes): "
                           f"{type(exc).__name__}: {exc}", field="payload",
                           code="format") from None


def _resolved_text(md) -> str:
    """Return ``md``'s fields as .msg text with every nested type spelled in full, so
    rosbags resolves them the same way the hash does (service parts included)."""
    lines = []
    for f in md.fields:
        t = f.type
        base = t.base if not t.is_nested else _rosbags_name(t.base)
        if t.string_bound:
            base += f"<={t.string_bound}"
        suffix = {"": "", "array": f"[{t.size}]", "bounded": f"[<={t.size}]",
                  "sequence": "[]"}[t.kind]
        lines.append(f"{base}{suffix} {f.name}")
    return "\n".join(lines)


@lru_cache(maxsize=4)
def ros2_types(distro: str = "jazzy") -> Ros2Types:
    """Return the (cached) :class:`Ros2Types` of ``distro``."""
    return Ros2Types(distro)
