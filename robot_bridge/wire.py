"""The robot driver protocol on the wire: keys, request/reply codecs, errors.

Shared by the hardware backend (the client, :mod:`robot_bridge.hardware`) and
the driver process (:mod:`robot_bridge.driver`), so both sides agree on one
definition. The protocol itself is written down in
``docs/robot-driver-protocol.md``; this module is its reference implementation.

- Keys: ``<prefix>/robot/<name>/<op>`` with ``op`` one of :data:`OPS`.
- Requests: one UTF-8 JSON object carrying ``"schema": "fgrasp.robot/1"``
  (an empty payload stands for ``{"schema": SCHEMA}``).
- Replies: a JSON object with ``"schema"`` (encoding ``application/json``), or
  for ``capture`` a binary PLY cloud (encoding ``application/octet-stream;ply``).
- Errors: ``reply_err`` with a JSON body ``{"schema", "code", "message", "field"}``.

Sessions are opened with :func:`fgrasp_core.zenoh.open_session`; this module
imports no zenoh.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from grasp_service.grasp import Grasp

from .backend import check_press_direction
from .endpoints import DEFAULT_DRIVER_ENDPOINT, DEFAULT_PREFIX

__all__ = [
    "SCHEMA",
    "OPS",
    "MOTION_OPS",
    "DEFAULT_PREFIX",
    "DEFAULT_DRIVER_ENDPOINT",
    "JSON_ENCODING",
    "PLY_ENCODING",
    "ERROR_CODES",
    "INPUT_CODES",
    "RobotUnavailable",
    "RobotBusy",
    "RobotDriverError",
    "DriverLimits",
    "check_name",
    "check_prefix",
    "op_key",
    "encode_json",
    "decode_request",
    "error_body",
    "raise_for_error",
    "parse_reset",
    "parse_capture",
    "parse_explore",
    "parse_execute",
]

#: Schema tag carried by every request and reply; the number after the slash is
#: the protocol's major version (a driver refuses any other).
SCHEMA = "fgrasp.robot/1"
#: Every operation a driver answers, the last chunk of its key.
OPS = ("state", "reset", "object_pose", "capture", "explore", "execute")
#: Operations that touch the robot: serialised on the driver's one worker.
MOTION_OPS = ("reset", "object_pose", "capture", "explore", "execute")
JSON_ENCODING = "application/json"
PLY_ENCODING = "application/octet-stream;ply"

#: Error codes a driver sends, and what the hardware backend raises for each.
ERROR_CODES = {
    # bad input (InputError)
    "json": "the payload is not a UTF-8 JSON object",
    "schema": "the request's schema is missing or not fgrasp.robot/1",
    "unknown_op": "the key's last chunk is not an operation",
    "too_large": "the request is larger than the driver accepts",
    "missing": "a required field is absent",
    "format": "a field has the wrong type or form",
    "shape": "an array field has the wrong shape",
    "nan": "a number is NaN or infinite",
    "range": "a number is outside what the robot accepts",
    "units": "a value looks like it is in the wrong units",
    "empty": "an array or document is empty",
    "invalid": "the request is refused for another stated reason",
    # the robot cannot take it now (RobotBusy / RobotUnavailable)
    "busy": "the driver's motion queue is full; retry later",
    "closed": "the driver is shutting down",
    # the driver failed (RobotDriverError)
    "internal": "the backend raised an unexpected error",
}
_UNAVAILABLE_CODES = ("busy", "closed")
#: The codes that mean "your request's content is wrong" (raised as InputError).
INPUT_CODES = tuple(c for c in ERROR_CODES if c not in (*_UNAVAILABLE_CODES, "internal"))

_NAME_RE = re.compile(r"[A-Za-z0-9_.\-]+")


class RobotUnavailable(RuntimeError):  # noqa: N818 - the name says what happened
    """No driver answered: none runs under that key, it is unreachable, or it
    did not reply within the timeout, or it is shutting down."""


class RobotBusy(RobotUnavailable):  # noqa: N818
    """The driver is running motions and its queue is full; retry later."""


class RobotDriverError(RuntimeError):
    """The driver answered with a failure that is not the caller's input.

    Attributes
    ----------
    code : str
        The driver's error code (``"internal"`` for an unexpected backend error).
    field : str
        The request field concerned, when any.
    """

    def __init__(self, message: str, *, code: str = "internal", field: str = ""):
        super().__init__(message)
        self.code = code
        self.field = field


@dataclass(frozen=True)
class DriverLimits:
    """Bounds a driver enforces on requests before they reach the robot.

    Attributes
    ----------
    queue_limit : int
        Motion requests allowed to wait behind the running one; one more gets
        a ``busy`` error. 0 means a motion is refused while another runs.
    max_views : int
        Largest ``views`` a capture may ask for.
    max_normal_force : float
        Largest exploration normal force, N.
    max_grasp_force : float
        Largest grasp force, N (the Panda hand's continuous force is 70 N).
    max_request_bytes : int
        Largest request payload accepted.
    """

    queue_limit: int = 2
    max_views: int = 16
    max_normal_force: float = 30.0
    max_grasp_force: float = 70.0
    max_request_bytes: int = 1 << 20

    def __post_init__(self):
        if int(self.queue_limit) != self.queue_limit or self.queue_limit < 0:
            raise InputError(f"queue_limit must be an integer >= 0, got {self.queue_limit}",
                             field="queue_limit", code="range")
        if int(self.max_views) != self.max_views or self.max_views < 1:
            raise InputError(f"max_views must be an integer >= 1, got {self.max_views}",
                             field="max_views", code="range")
        for name in ("max_normal_force", "max_grasp_force"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a finite number > 0 N, got {v}",
                                 field=name, code="range")
        if int(self.max_request_bytes) != self.max_request_bytes or self.max_request_bytes < 64:
            raise InputError(f"max_request_bytes must be an integer >= 64, got "
                             f"{self.max_request_bytes}", field="max_request_bytes",
                             code="range")

    def to_dict(self) -> dict:
        """Return the limits as a JSON object (reported by ``state``)."""
        return {"queue_limit": int(self.queue_limit), "max_views": int(self.max_views),
                "max_normal_force": float(self.max_normal_force),
                "max_grasp_force": float(self.max_grasp_force),
                "max_request_bytes": int(self.max_request_bytes)}


def check_name(name: str, field: str = "name") -> str:
    """Return ``name`` if it is one key chunk of ``[A-Za-z0-9_.-]`` characters."""
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise InputError(f"{field}: {name!r} must be one key chunk of letters, digits, "
                         f"'_', '.', '-' (no '/', '*', '$' or spaces)", field=field,
                         code="format")
    return name


def check_prefix(prefix: str) -> str:
    """Return ``prefix`` without a trailing '/' if it is a concrete key expression."""
    if not isinstance(prefix, str):
        raise InputError(f"prefix: expected a string, got {type(prefix).__name__}",
                         field="prefix", code="format")
    p = prefix.strip("/")
    chunks = p.split("/")
    if not p or not all(_NAME_RE.fullmatch(c) for c in chunks):
        raise InputError(f"prefix: {prefix!r} must be '/'-separated chunks of letters, "
                         f"digits, '_', '.', '-' (no wildcards)", field="prefix", code="format")
    return p


def op_key(prefix: str, name: str, op: str) -> str:
    """Return the key expression ``<prefix>/robot/<name>/<op>``."""
    return f"{prefix}/robot/{name}/{op}"


def encode_json(body: dict) -> bytes:
    """Return ``body`` with the schema tag as compact UTF-8 JSON bytes."""
    return json.dumps({"schema": SCHEMA, **body}, separators=(",", ":"),
                      allow_nan=False).encode("utf-8")


def error_body(code: str, message: str, field: str = "") -> bytes:
    """Return the JSON body of an error reply."""
    return encode_json({"code": code, "message": message, "field": field})


def decode_request(payload: bytes, *, max_bytes: int = 1 << 20) -> dict:
    """Return the JSON object of a request payload, its schema checked.

    An empty payload is taken as ``{"schema": SCHEMA}``. Raises InputError with
    code ``too_large``, ``json`` or ``schema``.
    """
    if len(payload) > max_bytes:
        raise InputError(f"request is {len(payload)} bytes; this driver accepts at most "
                         f"{max_bytes}", field="payload", code="too_large")
    if not payload.strip():
        return {"schema": SCHEMA}
    from fgrasp_core.jsonio import loads_bounded

    try:  # bounded: nesting, string and number lengths, no NaN / overflow / duplicate keys
        body = loads_bounded(payload, "request", field="payload", max_bytes=max_bytes)
    except InputError as exc:
        if exc.code in ("nan", "range"):  # the protocol names the argument at fault
            arg = re.split(r"[.\[]", exc.field, maxsplit=1)[0] or "payload"
            raise InputError(str(exc), field=arg, code="nan") from None
        raise InputError(str(exc), field=exc.field or "payload", code="json") from None
    if not isinstance(body, dict):
        raise InputError(f"request must be a JSON object, got {type(body).__name__}",
                         field="payload", code="json")
    schema = body.get("schema")
    if schema is None:
        raise InputError(f"request lacks 'schema' (expected {SCHEMA!r})", field="schema",
                         code="schema")
    if schema != SCHEMA:
        raise InputError(f"schema {schema!r} is not supported; this driver speaks {SCHEMA!r}",
                         field="schema", code="schema")
    return body


def raise_for_error(payload: bytes, where: str) -> None:
    """Raise the exception an error reply stands for (always raises).

    ``busy`` -> RobotBusy; ``closed`` or zenoh's own ``Timeout`` -> RobotUnavailable;
    one of :data:`INPUT_CODES` -> InputError with the driver's field and code;
    ``internal``, a code of the driver's own (a robot fault such as ``reflex``) or
    an unreadable body -> RobotDriverError.
    """
    try:
        body = json.loads(payload.decode("utf-8"))
        code, message = str(body["code"]), str(body["message"])
        field = str(body.get("field", ""))
    except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        text = payload[:200].decode("utf-8", errors="replace")
        if text.strip() == "Timeout":
            raise RobotUnavailable(f"{where}: the driver did not answer within the "
                                   f"timeout") from None
        raise RobotDriverError(f"{where}: unreadable error reply {text!r}") from None
    if code == "busy":
        raise RobotBusy(f"{where}: {message}")
    if code in _UNAVAILABLE_CODES:
        raise RobotUnavailable(f"{where}: {message}")
    if code in INPUT_CODES:
        raise InputError(f"{where}: {message}", field=field, code=code)
    raise RobotDriverError(f"{where}: {message}", code=code, field=field)


def _number(body: dict, key: str, default: float, hi: float) -> float:
    v = body.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InputError(f"{key}: expected a number (N), got {json.dumps(v)[:40]}",
                         field=key, code="format")
    if not math.isfinite(v):
        raise InputError(f"{key}: must be finite", field=key, code="nan")
    if not 0.0 < v <= hi:
        raise InputError(f"{key}: {v:g} N is outside (0, {hi:g}] N", field=key, code="range")
    return float(v)


def _point(body: dict, key: str) -> np.ndarray:
    if key not in body:
        raise InputError(f"{key}: missing (expected [x, y, z] in metres)", field=key,
                         code="missing")
    v = body[key]
    if not isinstance(v, list) or not all(
            isinstance(c, int | float) and not isinstance(c, bool) for c in v):
        raise InputError(f"{key}: expected [x, y, z] numbers in metres, got "
                         f"{json.dumps(v)[:60]}", field=key, code="format")
    return check_vector(v, key, 3)


def parse_reset(body: dict) -> int | None:
    """Return the ``seed`` of a reset request (``None`` when absent)."""
    seed = body.get("seed")
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed: expected an integer >= 0 or null, got {json.dumps(seed)[:40]}",
                         field="seed", code="format")
    return seed


def parse_capture(body: dict, limits: DriverLimits) -> int:
    """Return the ``views`` of a capture request (default 3)."""
    views = body.get("views", 3)
    if isinstance(views, bool) or not isinstance(views, int):
        raise InputError(f"views: expected an integer, got {json.dumps(views)[:40]}",
                         field="views", code="format")
    if not 1 <= views <= limits.max_views:
        raise InputError(f"views: {views} is outside [1, {limits.max_views}]", field="views",
                         code="range")
    return views


def parse_explore(body: dict, limits: DriverLimits, default_force: float):
    """Return ``(start (3,), end (3,), normal_force N, press_direction (3,))`` of an
    explore request (``press_direction`` absent or null: straight down)."""
    start, end = _point(body, "start"), _point(body, "end")
    force = _number(body, "normal_force", default_force, limits.max_normal_force)
    press = body.get("press_direction")
    if press is not None and (not isinstance(press, list) or not all(
            isinstance(c, int | float) and not isinstance(c, bool) for c in press)):
        raise InputError(f"press_direction: expected [x, y, z] numbers (a direction in the "
                         f"base frame), got {json.dumps(press)[:60]}", field="press_direction",
                         code="format")
    return start, end, force, check_press_direction(press, start, end)


def parse_execute(body: dict, limits: DriverLimits, default_force: float):
    """Return ``(Grasp, grasp_force N)`` of an execute request."""
    if "grasp" not in body:
        raise InputError("grasp: missing (expected the JSON form of a Grasp)", field="grasp",
                         code="missing")
    try:
        grasp = Grasp.from_dict(body["grasp"], "grasp")
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"grasp: {exc}", field="grasp", code="format") from None
    force = _number(body, "grasp_force", default_force, limits.max_grasp_force)
    return grasp, force


