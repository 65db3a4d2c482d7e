"""RIHS01 type hashes (REP-2011) of messages and services, from their definitions.

The hash is SHA-256 over a JSON text of the type's description: the type's own
fields, then every type it refers to (directly or not), sorted by name; each
field as ``{"name", "type": {"type_id", "capacity", "string_capacity",
"nested_type_name"}}`` (default values are not hashed), written by Python's
``json.dumps`` with ``", "`` and ``": "`` separators and no sorting of keys.
That is what ROS 2's reference generator (rosidl_generator_type_description)
hashes, so the strings here equal those of a ROS 2 build of the same
definitions: ``std_msgs/msg/String`` gives
``RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18``.

A service ``pkg/srv/S`` is the type with fields ``request_message``
(``S_Request``), ``response_message`` (``S_Response``) and ``event_message``
(``S_Event``: ``service_msgs/msg/ServiceEventInfo info``, ``S_Request[<=1]
request``, ``S_Response[<=1] response``), as rosidl_parser builds it.
"""

from __future__ import annotations

import hashlib
import json

from fgrasp_core.checks import InputError

from .msgdefs import FieldType, InterfaceLibrary, load_library

__all__ = ["RIHS01_PREFIX", "NO_TYPE_HASH", "field_type_id", "type_description", "rihs01",
           "type_hash_for"]

RIHS01_PREFIX = "RIHS01_"
#: What rmw_zenoh writes in place of the hash on distributions without type hashes (Humble).
NO_TYPE_HASH = "TypeHashNotSupported"

# type_description_interfaces/msg/FieldType.msg: value type ids, plus 48 for T[N],
# 96 for T[<=N] and 144 for T[]. The keys are .msg spellings: rosidl maps the .msg
# 'char' to uint8 and 'byte' to octet (FIELD_TYPE_BYTE).
_TYPE_IDS = {"nested": 1, "int8": 2, "uint8": 3, "char": 3, "int16": 4, "uint16": 5,
             "int32": 6, "uint32": 7, "int64": 8, "uint64": 9, "float32": 10, "float64": 11,
             "bool": 15, "byte": 16, "string": 17, "wstring": 18}
_BOUNDED_STRING = {"string": 21, "wstring": 22}
_KIND_OFFSET = {"": 0, "array": 48, "bounded": 96, "sequence": 144}


def field_type_id(t: FieldType) -> int:
    """Return the ``type_description_interfaces/FieldType`` id of a field type."""
    if t.is_nested:
        value = _TYPE_IDS["nested"]
    elif t.string_bound:
        value = _BOUNDED_STRING[t.base]
    else:
        value = _TYPE_IDS[t.base]
    return value + _KIND_OFFSET[t.kind]


def _individual(name: str, fields) -> dict:
    """Return the IndividualTypeDescription of ``name`` for ``(field_name, FieldType)`` pairs."""
    return {"type_name": name,
            "fields": [{"name": n,
                        "type": {"type_id": field_type_id(t),
                                 "capacity": t.size if t.kind in ("array", "bounded") else 0,
                                 "string_capacity": t.string_bound,
                                 "nested_type_name": t.base if t.is_nested else ""}}
                       for n, t in fields]}


def _individuals(lib: InterfaceLibrary) -> dict[str, dict]:
    out = {name: _individual(name, [(f.name, f.type) for f in md.fields])
           for name, md in lib.messages.items()}
    for srv in lib.services:
        req, resp, event = srv + "_Request", srv + "_Response", srv + "_Event"
        out[event] = _individual(event, [
            ("info", FieldType("service_msgs/msg/ServiceEventInfo")),
            ("request", FieldType(req, kind="bounded", size=1)),
            ("response", FieldType(resp, kind="bounded", size=1))])
        out[srv] = _individual(srv, [("request_message", FieldType(req)),
                                     ("response_message", FieldType(resp)),
                                     ("event_message", FieldType(event))])
    return out


def type_description(name: str, lib: InterfaceLibrary | None = None) -> dict:
    """Return the TypeDescription of message or service ``name`` as the JSON-ready dict
    that is hashed: ``{"type_description": ..., "referenced_type_descriptions": [...]}``.

    Raises
    ------
    InputError
        ``name`` (or a type it refers to) is not among the definitions.
    """
    lib = lib or load_library()
    table = _individuals(lib)
    if name not in table:
        raise InputError(f"unknown interface type {name!r}", field="type", code="missing")
    seen: set[str] = set()
    todo = [f["type"]["nested_type_name"] for f in table[name]["fields"]]
    while todo:
        ref = todo.pop()
        if not ref or ref in seen:
            continue
        if ref not in table:
            raise InputError(f"{name}: refers to {ref!r}, which is not defined", field="type",
                             code="missing")
        seen.add(ref)
        todo.extend(f["type"]["nested_type_name"] for f in table[ref]["fields"])
    return {"type_description": table[name],
            "referenced_type_descriptions": [table[r] for r in sorted(seen)]}


def rihs01(name: str, lib: InterfaceLibrary | None = None) -> str:
    """Return ``"RIHS01_<64 hex>"``, the REP-2011 hash of message or service ``name``."""
    text = json.dumps(type_description(name, lib), ensure_ascii=True, allow_nan=False,
                      separators=(", ", ": "), sort_keys=False)
    return RIHS01_PREFIX + hashlib.sha256(text.encode("utf-8")).hexdigest()


def type_hash_for(name: str, distro: str = "jazzy") -> str:
    """Return the type-hash part of rmw_zenoh's key expressions for ``name`` on ``distro``:
    the RIHS01 hash, or :data:`NO_TYPE_HASH` on Humble."""
    lib = load_library(distro)
    return NO_TYPE_HASH if distro == "humble" else rihs01(name, lib)
