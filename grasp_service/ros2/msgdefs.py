"""ROS 2 interface definitions (``.msg`` / ``.srv``): the bundled files, parsed into fields.

The definitions the bridge speaks are data files under ``interfaces/`` (see
``interfaces/SOURCES.md``), read at run time. :func:`parse_msg` turns one
message text into its fields the way rosidl does for hashing: constants are
dropped (they are not part of a type description), ``char`` is ``uint8`` and
``byte`` is ``octet`` (rosidl_adapter's mapping), relative type names resolve
into the package, and a message without fields gets rosidl's stand-in member
``uint8 structure_needs_at_least_one_member``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

from fgrasp_core.checks import InputError

__all__ = ["DISTROS", "FieldType", "Field", "MessageDef", "InterfaceLibrary", "parse_msg",
           "split_srv", "PRIMITIVES", "load_library"]

#: ROS 2 distributions the bundled definitions cover; "jazzy" also stands for
#: Kilted and Rolling (same definitions), "humble" has no type hashes.
DISTROS = ("jazzy", "humble")

#: .msg primitive type names (``char`` and ``byte`` keep their .msg spelling here).
PRIMITIVES = frozenset({"bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32",
                        "uint32", "int64", "uint64", "float32", "float64", "string",
                        "wstring"})

_EMPTY_MEMBER = "structure_needs_at_least_one_member"
_TYPE_RE = re.compile(r"^(?P<base>[A-Za-z][A-Za-z0-9_]*(?:/[A-Za-z][A-Za-z0-9_]*){0,2})"
                      r"(?:<=(?P<sbound>[0-9]+))?"
                      r"(?:\[(?P<arr>(?:<=)?[0-9]*)\])?$")
_FIELD_RE = re.compile(r"^[a-z][a-z0-9_]*$")
_CONST_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")


@dataclass(frozen=True)
class FieldType:
    """The type of one field.

    Attributes
    ----------
    base : str
        A primitive (``"float64"``, ``"string"``, ...) or a full message name
        ``"pkg/msg/Name"``.
    string_bound : int
        Upper bound of a bounded string (``string<=N``), else 0.
    kind : str
        ``""`` (single value), ``"array"`` (``T[N]``), ``"bounded"``
        (``T[<=N]``) or ``"sequence"`` (``T[]``).
    size : int
        Array length or sequence bound, else 0.
    """

    base: str
    string_bound: int = 0
    kind: str = ""
    size: int = 0

    @property
    def is_nested(self) -> bool:
        return self.base not in PRIMITIVES


@dataclass(frozen=True)
class Field:
    name: str
    type: FieldType


@dataclass(frozen=True)
class MessageDef:
    """One message type: its full name (``pkg/msg/Name`` or ``pkg/srv/Name_Request``),
    its fields in order, its constants ``{NAME: value text}`` and its source text."""

    name: str
    fields: tuple[Field, ...]
    text: str
    constants: tuple[tuple[str, str], ...] = ()

    def constant(self, name: str) -> str:
        """Return the value text of constant ``name``."""
        for n, v in self.constants:
            if n == name:
                return v
        raise InputError(f"{self.name}: no constant {name!r}", field="constant",
                         code="missing")


def _strip_comment(line: str) -> str:
    quote = None
    for i, c in enumerate(line):
        if quote:
            if c == quote:
                quote = None
        elif c in "\"'":
            quote = c
        elif c == "#":
            return line[:i]
    return line


def _resolve(base: str, package: str, where: str) -> str:
    if base in PRIMITIVES:
        return base
    parts = base.split("/")
    if len(parts) == 1:
        return f"{package}/msg/{base}"
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if parts[1] != "msg":
        raise InputError(f"{where}: type {base!r} is not a message type (pkg/msg/Name)",
                         field="type", code="format")
    return base


def parse_msg(text: str, name: str) -> MessageDef:
    """Return the fields of message ``name`` (``pkg/msg/Name``, or ``pkg/srv/Name_Request``
    for a service part) defined by ``text``; relative type names resolve to ``pkg/msg/``.

    Raises
    ------
    InputError
        A line that is neither a field nor a constant, naming the line.
    """
    package = name.split("/", 1)[0]
    fields: list[Field] = []
    constants: list[tuple[str, str]] = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = _strip_comment(raw).strip()
        if not line:
            continue
        where = f"{name} line {number}"
        type_text, _, rest = line.partition(" ")
        rest = rest.strip()
        if "=" in rest and _CONST_RE.match(rest.split("=", 1)[0].strip()):
            # a constant: not part of the type description
            cname, _, value = rest.partition("=")
            constants.append((cname.strip(), value.strip()))
            continue
        m = _TYPE_RE.match(type_text)
        field_name = rest.split(None, 1)[0] if rest else ""
        if m is None or not _FIELD_RE.match(field_name):
            raise InputError(f"{where}: expected '<type> <field_name> [default]' or "
                             f"'<type> <CONSTANT>=<value>', got {raw.strip()!r}",
                             field="definition", code="format")
        base = _resolve(m.group("base"), package, where)
        sbound = int(m.group("sbound") or 0)
        if sbound and base not in ("string", "wstring"):
            raise InputError(f"{where}: only strings take a bound '<=N', not {base!r}",
                             field="definition", code="format")
        arr = m.group("arr")
        if arr is None:
            kind, size = "", 0
        elif arr == "":
            kind, size = "sequence", 0
        elif arr.startswith("<="):
            kind, size = "bounded", int(arr[2:])
        else:
            kind, size = "array", int(arr)
        fields.append(Field(field_name, FieldType(base, sbound, kind, size)))
    if not fields:
        fields.append(Field(_EMPTY_MEMBER, FieldType("uint8")))
    return MessageDef(name, tuple(fields), text, tuple(constants))


def split_srv(text: str, name: str) -> tuple[str, str]:
    """Return the request and response texts of service ``name`` (split at ``---``)."""
    lines = text.splitlines()
    cut = [i for i, line in enumerate(lines) if line.strip() == "---"]
    if len(cut) != 1:
        raise InputError(f"{name}: a .srv needs exactly one '---' line between request and "
                         f"response, found {len(cut)}", field="definition", code="format")
    return "\n".join(lines[:cut[0]]), "\n".join(lines[cut[0] + 1:])


class InterfaceLibrary:
    """All bundled message and service definitions of one distribution.

    Attributes
    ----------
    distro : str
    messages : dict of str -> MessageDef
        Every message type, including each service's ``_Request`` and
        ``_Response`` (named ``pkg/srv/Name_Request``).
    services : tuple of str
        Service names ``pkg/srv/Name``.
    """

    def __init__(self, texts: dict[str, str], distro: str = "jazzy"):
        self.distro = distro
        self.messages: dict[str, MessageDef] = {}
        services = []
        for name, text in sorted(texts.items()):
            if "/srv/" in name:
                req, resp = split_srv(text, name)
                # relative names in a .srv resolve to the package's messages
                for suffix, part in (("_Request", req), ("_Response", resp)):
                    self.messages[name + suffix] = parse_msg(part, name + suffix)
                services.append(name)
            else:
                self.messages[name] = parse_msg(text, name)
        self.services = tuple(services)
        for md in self.messages.values():
            for f in md.fields:
                if f.type.is_nested and f.type.base not in self.messages:
                    raise InputError(f"{md.name}: field {f.name!r} uses {f.type.base}, which "
                                     f"is not among the bundled definitions", field="type",
                                     code="missing")

    def get(self, name: str) -> MessageDef:
        try:
            return self.messages[name]
        except KeyError:
            raise InputError(f"unknown message type {name!r}", field="type",
                             code="missing") from None


def _bundled_texts(distro: str) -> dict[str, str]:
    root = resources.files(__package__) / "interfaces"
    texts: dict[str, str] = {}

    def walk(directory, override: bool) -> None:
        for pkg in directory.iterdir():
            if not pkg.is_dir() or (not override and pkg.name in DISTROS):
                continue
            for kind in ("msg", "srv"):
                sub = pkg / kind
                if not sub.is_dir():
                    continue
                for f in sub.iterdir():
                    if f.name.endswith(f".{kind}"):
                        texts[f"{pkg.name}/{kind}/{f.name[:-4]}"] = f.read_text("utf-8")

    walk(root, override=False)
    if (root / distro).is_dir():
        walk(root / distro, override=True)
    return texts


@lru_cache(maxsize=4)
def load_library(distro: str = "jazzy") -> InterfaceLibrary:
    """Return the bundled interface definitions of ``distro`` (one of :data:`DISTROS`)."""
    if distro not in DISTROS:
        raise InputError(f"ROS 2 distribution {distro!r}: expected one of "
                         f"{', '.join(DISTROS)}", field="ros_distro", code="format")
    return InterfaceLibrary(_bundled_texts(distro), distro)
