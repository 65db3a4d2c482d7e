"""The fgrasp/1 wire format: request decoding, JSON Schema validation, limits, error codes.

A message is one JSON document plus at most one binary blob (a PLY file).
Without a blob the JSON document is the zenoh payload; with one, the blob is the
payload and the JSON document travels as the zenoh attachment. Every payload's
encoding names the schema and version, ``<mime>;fgrasp/1/<message>``, e.g.
``application/json;fgrasp/1/plan-reply`` or ``application/x-ply;fgrasp/1/estimate-reply``.
The JSON Schemas are the files in ``grasp_service/schemas/``; docs/service.md
describes every message.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass
from enum import StrEnum
from functools import cache
from importlib import resources

from fgrasp_core.errors import MAX_MESSAGE_CHARS, clip

__all__ = [
    "VERSION",
    "PLAN_VERSION",
    "PLAN_V2_FIELDS",
    "ACCEPTED_VERSIONS",
    "ErrorCode",
    "ServiceError",
    "Limits",
    "Request",
    "MESSAGES",
    "encoding_for",
    "schema_of_encoding",
    "load_schema",
    "validate",
    "decode_request",
    "dumps",
    "loads_strict",
    "ply_counts",
    "check_blob_limits",
    "deadline_seconds",
]

#: Schema name and version carried in every document and encoding.
VERSION = "fgrasp/1"
#: The plan (and grasp) request's current version: ``fgrasp/2`` adds ranking by the hold
#: margin and the mass inputs (:data:`PLAN_V2_FIELDS`); ``fgrasp/1`` requests are still
#: answered.
PLAN_VERSION = "fgrasp/2"
#: Plan- and grasp-request fields that need ``fgrasp/2``.
PLAN_V2_FIELDS = ("rank", "object_mass", "density", "grip_force", "torsion_radius",
                  "patch_radius", "torsion_model")
#: Versions each message accepts (default: :data:`VERSION` only).
ACCEPTED_VERSIONS = {"plan-request": (VERSION, PLAN_VERSION),
                     "plan-reply": (VERSION, PLAN_VERSION),
                     "grasp-request": (VERSION, PLAN_VERSION),
                     "grasp-reply": (VERSION, PLAN_VERSION),
                     "hold-request": (PLAN_VERSION,), "hold-reply": (PLAN_VERSION,)}

#: Message names; each has ``schemas/<name>.json``.
MESSAGES = (
    "plan-request", "plan-reply", "compare-request", "compare-reply",
    "estimate-request", "estimate-reply", "mesh-request", "mesh-reply",
    "next_stroke-request", "next_stroke-reply", "grasp-request", "grasp-reply",
    "hold-request", "hold-reply",
    "objects-request", "object-info",
    "objects-list", "health-request", "health-reply", "error",
)


class ErrorCode(StrEnum):
    """Machine-readable error codes of a ``reply_err`` body."""

    #: The bytes are not UTF-8 JSON (or not a PLY where one is expected).
    MALFORMED = "malformed"
    #: ``version`` is missing or is not ``fgrasp/1``.
    VERSION = "version"
    #: The JSON document does not follow its JSON Schema (``field`` names the spot).
    SCHEMA = "schema"
    #: Well-formed but unusable content: NaN, bad shapes, units, a mesh without friction.
    INVALID = "invalid"
    #: Over a configured limit (bytes, points, faces, samples, top_k, trace samples).
    TOO_LARGE = "too_large"
    #: The object id is not stored (on the replica that answered).
    NOT_FOUND = "not_found"
    #: The worker pool and its queue are full; retry later or on another replica.
    BUSY = "busy"
    #: The work did not finish before the request's deadline.
    TIMEOUT = "timeout"
    #: The replica is shutting down.
    UNAVAILABLE = "unavailable"
    #: A fault of the service (a worker process died, an unexpected exception).
    INTERNAL = "internal"


class ServiceError(Exception):
    """An error answer of the service, or one raised while decoding a request.

    Attributes
    ----------
    code : ErrorCode
    message : str
        What is wrong, in words a person can act on.
    field : str
        The request field at fault (dotted path, ``""`` when none).
    reason : str
        A finer code (the InputError code: ``nan``, ``shape``, ``units``...).
    """

    def __init__(self, code: ErrorCode | str, message: str, *, field: str = "",
                 reason: str = "", request_id: str | None = None, replica: str | None = None):
        message = clip(message, MAX_MESSAGE_CHARS)  # a 50 MB value is not echoed whole
        super().__init__(message)
        self.code = ErrorCode(code)
        self.message = message
        self.field = clip(field, 200)
        self.reason = reason
        self.request_id = request_id
        self.replica = replica

    def __str__(self) -> str:
        where = f" (field {self.field!r})" if self.field else ""
        return f"{self.code.value}: {self.message}{where}"

    def to_dict(self) -> dict:
        """Return the ``error`` message (schemas/error.json)."""
        d = {"version": VERSION, "code": self.code.value, "message": self.message,
             "field": self.field}
        if self.reason:
            d["reason"] = self.reason
        if self.request_id is not None:
            d["request_id"] = self.request_id
        if self.replica is not None:
            d["replica"] = self.replica
        return d

    @classmethod
    def from_input_error(cls, exc) -> ServiceError:
        """Return the answer to a request an InputError was raised for: ``not_found``,
        ``too_large`` or ``invalid`` (the InputError's code becomes the reason)."""
        code = {"not_found": ErrorCode.NOT_FOUND, "too_large": ErrorCode.TOO_LARGE}.get(
            exc.code, ErrorCode.INVALID)
        return cls(code, str(exc), field=exc.field, reason=exc.code)

    @classmethod
    def from_payload(cls, payload: bytes) -> ServiceError | None:
        """Return the error a ``reply_err`` payload describes, or None when it is not ours."""
        try:
            d = json.loads(payload)
            return cls(d["code"], str(d.get("message", "")), field=str(d.get("field", "")),
                       reason=str(d.get("reason", "")), request_id=d.get("request_id"),
                       replica=d.get("replica"))
        except (ValueError, KeyError, TypeError):
            return None


@dataclass(frozen=True)
class Limits:
    """Bounds on one request; anything above is answered ``too_large``.

    Attributes
    ----------
    max_request_bytes : int
        Payload plus attachment, bytes.
    max_points : int
        Vertices of an attached point cloud (estimate, mesh).
    max_faces : int
        Faces of a mesh (attached or stored).
    max_samples : int
        ``n_samples`` of plan / compare.
    max_top_k : int
        ``top_k`` of plan / compare.
    max_trace_samples : int
        Samples of a haptic trace.
    default_deadline_s, max_deadline_s : float
        Deadline when a request gives none, and the largest one accepted, seconds.
    """

    max_request_bytes: int = 64 * 1024 * 1024
    max_points: int = 2_000_000
    max_faces: int = 1_000_000
    max_samples: int = 50_000
    max_top_k: int = 200
    max_trace_samples: int = 200_000
    default_deadline_s: float = 60.0
    max_deadline_s: float = 600.0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Request:
    """A decoded request: its JSON document and the attached blob (or None)."""

    doc: dict
    blob: bytes | None

    @property
    def request_id(self) -> str | None:
        rid = self.doc.get("request_id")
        return rid if isinstance(rid, str) else None


def encoding_for(message: str, mime: str = "application/json", version: str = VERSION) -> str:
    """Return the encoding string ``<mime>;<version>/<message>`` (``fgrasp/1`` by default)."""
    return f"{mime};{version}/{message}"


def schema_of_encoding(encoding: str) -> str | None:
    """Return the message name an encoding string names, or None when it names none."""
    _, _, schema = str(encoding).partition(";")
    for version in (VERSION, PLAN_VERSION):
        prefix = version + "/"
        if schema.startswith(prefix):
            return schema[len(prefix):]
    return None


@cache
def load_schema(name: str) -> dict:
    """Return the JSON Schema ``schemas/<name>.json``."""
    if name not in MESSAGES:
        raise KeyError(f"no schema named {name!r}")
    text = resources.files("grasp_service").joinpath("schemas", f"{name}.json").read_text()
    return json.loads(text)


@cache
def _validator(name: str):
    import jsonschema

    schema = load_schema(name)
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def _path_text(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def validate(name: str, doc) -> None:
    """Raise ServiceError(SCHEMA) naming the field when ``doc`` breaks schema ``name``."""
    errors = sorted(_validator(name).iter_errors(doc), key=lambda e: (len(e.path), e.path))
    if not errors:
        return
    err = errors[0]
    field = _path_text(err.absolute_path)
    m = re.search(r"'([^']+)' is a required property", err.message)
    if err.validator == "required" and m:
        field = f"{field}.{m.group(1)}" if field else m.group(1)
    m = re.search(r"\('([^']+)' (?:was|were) unexpected", err.message)
    if err.validator == "additionalProperties" and m:
        field = f"{field}.{m.group(1)}" if field else m.group(1)
    where = f"{field}: " if field else ""
    raise ServiceError(ErrorCode.SCHEMA, f"{name}: {where}{err.message}", field=field,
                       reason=str(err.validator))


#: ServiceError codes of the bounded JSON reader's InputError codes.
_JSON_CODES = {"format": "malformed", "too_large": "too_large", "nan": "invalid",
               "range": "invalid"}


def loads_strict(data: bytes | str, what: str = "request", *, limits: Limits | None = None):
    """Return the JSON value of ``data``; bad bytes, bad syntax, nesting, string and
    number lengths over the bounds, NaN / Infinity and out-of-range numbers are
    ServiceErrors naming the field (see :func:`fgrasp_core.jsonio.loads_bounded`)."""
    from fgrasp_core.checks import InputError
    from fgrasp_core.jsonio import loads_bounded

    max_bytes = (limits or Limits()).max_request_bytes
    try:
        return loads_bounded(data, what, field="payload", max_bytes=max_bytes)
    except InputError as exc:
        code = _JSON_CODES.get(exc.code, "malformed")
        raise ServiceError(code, str(exc), field=exc.field,
                           reason=exc.code if code != "malformed" else "") from None


def dumps(doc) -> bytes:
    """Return compact UTF-8 JSON; a non-finite float is a bug and raises ValueError."""
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


def decode_request(message: str, payload: bytes | None, attachment: bytes | None,
                   limits: Limits, *, allow_empty: bool = False) -> Request:
    """Return the request in a query's payload / attachment, validated against ``message``.

    Parameters
    ----------
    message : str
        Schema name, e.g. ``"plan-request"``.
    payload, attachment : bytes or None
        With an attachment, the attachment is the JSON document and the payload the blob.
    allow_empty : bool
        Accept an empty document (``health``, ``objects`` get / list from a plain ``get``).

    Raises
    ------
    ServiceError
        MALFORMED, VERSION, SCHEMA, INVALID or TOO_LARGE, naming the field.
    """
    payload = payload or b""
    size = len(payload) + len(attachment or b"")
    if size > limits.max_request_bytes:
        raise ServiceError(ErrorCode.TOO_LARGE, f"request is {size} bytes, more than the limit "
                           f"of {limits.max_request_bytes} bytes", field="payload", reason="bytes")
    if attachment is not None:
        text, blob = attachment, (payload or None)
    else:
        text, blob = payload, None
    if not text.strip():
        if allow_empty:
            return Request({}, blob)
        raise ServiceError(ErrorCode.SCHEMA, f"{message}: empty request; expected a JSON "
                           f"document with \"version\": \"{VERSION}\"", field="version",
                           reason="required")
    doc = loads_strict(text, message, limits=limits)
    if not isinstance(doc, dict):
        raise ServiceError(ErrorCode.SCHEMA, f"{message}: expected a JSON object, got "
                           f"{type(doc).__name__}", field="", reason="type")
    if "version" not in doc:
        raise ServiceError(ErrorCode.VERSION, f"{message}: missing \"version\"; this service "
                           f"speaks \"{VERSION}\"", field="version")
    accepted = ACCEPTED_VERSIONS.get(message, (VERSION,))
    if doc["version"] not in accepted:
        raise ServiceError(ErrorCode.VERSION, f"{message}: version {doc['version']!r} is not "
                           f"supported; this service speaks "
                           f"{' or '.join(repr(v) for v in accepted)}", field="version")
    if message in ("plan-request", "grasp-request") and doc["version"] == VERSION:
        newer = [k for k in PLAN_V2_FIELDS if k in doc]
        if newer:
            raise ServiceError(ErrorCode.VERSION, f"{message}: {newer[0]!r} is a "
                               f"{PLAN_VERSION} field; send \"version\": \"{PLAN_VERSION}\"",
                               field=newer[0])
    validate(message, doc)
    return Request(doc, blob)


def ply_counts(blob: bytes, field: str = "ply") -> dict[str, int]:
    """Return ``{element: count}`` from a PLY header without reading the body.

    The header is read by the PLY reader's own validator
    (:func:`fgrasp_core.ply.read_ply_header`), so the counts checked against
    the limits are the counts the reader will use (no ``1_000_001``, no sign).
    """
    from fgrasp_core.checks import InputError
    from fgrasp_core.ply import read_ply_header

    try:
        return read_ply_header(blob, field).counts()
    except InputError as exc:
        raise ServiceError(ErrorCode.MALFORMED, f"attached data: {exc}", field=field,
                           reason="format") from None


def check_blob_limits(blob: bytes, limits: Limits, *, field: str, kind: str) -> dict[str, int]:
    """Return the PLY element counts; raise TOO_LARGE over ``max_points`` / ``max_faces``.

    ``kind`` is ``"cloud"`` (vertex count bounded by max_points) or ``"mesh"``
    (face count bounded by max_faces).
    """
    counts = ply_counts(blob, field)
    if kind == "cloud" and counts.get("vertex", 0) > limits.max_points:
        raise ServiceError(ErrorCode.TOO_LARGE, f"{field}: {counts['vertex']} points, more than "
                           f"the limit of {limits.max_points}", field=field, reason="points")
    if kind == "mesh" and counts.get("face", 0) > limits.max_faces:
        raise ServiceError(ErrorCode.TOO_LARGE, f"{field}: {counts['face']} faces, more than the "
                           f"limit of {limits.max_faces}", field=field, reason="faces")
    return counts


def deadline_seconds(doc: dict, limits: Limits) -> float:
    """Return the deadline (s): the request's ``deadline_ms`` capped at ``max_deadline_s``,
    or ``default_deadline_s`` when it gives none."""
    ms = doc.get("deadline_ms")
    if ms is None:
        return limits.default_deadline_s
    s = float(ms) / 1000.0
    if not math.isfinite(s) or s <= 0:
        raise ServiceError(ErrorCode.INVALID, f"deadline_ms {ms} must be a positive number of "
                           f"milliseconds", field="deadline_ms", reason="range")
    return min(s, limits.max_deadline_s)
