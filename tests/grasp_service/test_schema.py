"""The fgrasp/1 wire format: decoding, JSON Schema validation, limits and error codes."""

import json

import jsonschema
import pytest

from grasp_service.schema import (
    ACCEPTED_VERSIONS,
    MESSAGES,
    VERSION,
    ErrorCode,
    Limits,
    ServiceError,
    check_blob_limits,
    deadline_seconds,
    decode_request,
    dumps,
    encoding_for,
    load_schema,
    loads_strict,
    ply_counts,
    schema_of_encoding,
    validate,
)

LIM = Limits()


def _doc(**kw):
    return dumps({"version": VERSION, **kw})


def _code(excinfo):
    return excinfo.value.code


def test_every_schema_file_is_a_valid_json_schema():
    for name in MESSAGES:
        schema = load_schema(name)
        jsonschema.validators.validator_for(schema).check_schema(schema)
        newest = ACCEPTED_VERSIONS.get(name, (VERSION,))[-1]
        assert schema["$id"] == f"{newest}/{name}"


def test_error_schema_lists_exactly_the_error_codes():
    assert set(load_schema("error")["properties"]["code"]["enum"]) == {c.value for c in ErrorCode}


def test_encoding_names_schema_and_version():
    enc = encoding_for("plan-reply")
    assert enc == "application/json;fgrasp/1/plan-reply"
    assert schema_of_encoding(enc) == "plan-reply"
    assert schema_of_encoding(encoding_for("estimate-reply", "application/x-ply")) == \
        "estimate-reply"
    assert schema_of_encoding("application/json") is None


def test_plan_request_round_trip():
    req = decode_request("plan-request", _doc(object_id="mug", n_samples=10, request_id="r1"),
                         None, LIM)
    assert req.doc["n_samples"] == 10
    assert req.blob is None
    assert req.request_id == "r1"


def test_blob_travels_in_payload_with_json_attachment():
    req = decode_request("plan-request", b"ply\nbinary", _doc(top_k=3), LIM)
    assert req.blob == b"ply\nbinary"
    assert req.doc["top_k"] == 3


@pytest.mark.parametrize(("payload", "code", "field"), [
    (b"\xff\xfe\x00", ErrorCode.MALFORMED, "payload"),
    (b"{not json", ErrorCode.MALFORMED, "payload"),
    (b'{"object_id": "mug"}', ErrorCode.VERSION, "version"),
    (b'{"version": "fgrasp/0", "object_id": "mug"}', ErrorCode.VERSION, "version"),
    (b'[1, 2]', ErrorCode.SCHEMA, ""),
    (b'{"version": "fgrasp/1", "n_samples": "many"}', ErrorCode.SCHEMA, "n_samples"),
    (b'{"version": "fgrasp/1", "top_k": 0}', ErrorCode.SCHEMA, "top_k"),
    (b'{"version": "fgrasp/1", "speed": 1}', ErrorCode.SCHEMA, "speed"),
    (b'{"version": "fgrasp/1", "object_id": "../etc"}', ErrorCode.SCHEMA, "object_id"),
    (b'{"version": "fgrasp/1", "friction": "sticky"}', ErrorCode.SCHEMA, "friction"),
    (b'{"version": "fgrasp/1", "contact_radius": NaN}', ErrorCode.INVALID, "contact_radius"),
    (b'{"version": "fgrasp/1", "support_z": -Infinity}', ErrorCode.INVALID, "support_z"),
    (b"", ErrorCode.SCHEMA, "version"),
])
def test_bad_requests_name_code_and_field(payload, code, field):
    with pytest.raises(ServiceError) as ei:
        decode_request("plan-request", payload, None, LIM)
    assert ei.value.code == code
    assert ei.value.field == field
    body = ei.value.to_dict()
    validate("error", body)
    assert body["message"]


def test_missing_required_field_is_named():
    with pytest.raises(ServiceError, match="uniform_mu") as ei:
        decode_request("compare-request", _doc(object_id="m"), None, LIM)
    assert ei.value.field == "uniform_mu"


def test_nan_inside_a_trace_names_its_position():
    text = ('{"version": "fgrasp/1", "trace": {"contact_xyz": [[0, 0, 0]], "f_tangential": [1],'
            ' "f_normal": [NaN], "t": [0]}}')
    with pytest.raises(ServiceError, match=r"trace.f_normal\[0\] is NaN") as ei:
        decode_request("estimate-request", text.encode(), None, LIM)
    assert ei.value.code == ErrorCode.INVALID
    assert ei.value.reason == "nan"


def test_oversized_request_is_too_large():
    small = Limits(max_request_bytes=100)
    with pytest.raises(ServiceError, match="more than the limit of 100 bytes") as ei:
        decode_request("plan-request", b"x" * 80, b"y" * 30, small)
    assert ei.value.code == ErrorCode.TOO_LARGE


def test_empty_allowed_for_health_and_objects():
    assert decode_request("health-request", None, None, LIM, allow_empty=True).doc == {}
    assert decode_request("objects-request", b"", None, LIM, allow_empty=True).doc == {}


def test_ply_counts_and_limits():
    blob = (b"ply\nformat binary_little_endian 1.0\nelement vertex 12\nproperty float x\n"
            b"element face 20\nproperty list uchar int vertex_indices\nend_header\n")
    assert ply_counts(blob) == {"vertex": 12, "face": 20}
    with pytest.raises(ServiceError, match="20 faces, more than the limit of 10") as ei:
        check_blob_limits(blob, Limits(max_faces=10), field="mesh", kind="mesh")
    assert ei.value.code == ErrorCode.TOO_LARGE
    assert ei.value.field == "mesh"
    with pytest.raises(ServiceError, match="12 points"):
        check_blob_limits(blob, Limits(max_points=5), field="cloud", kind="cloud")
    with pytest.raises(ServiceError, match="not a PLY") as ei:
        ply_counts(b"\x00\x01garbage")
    assert ei.value.code == ErrorCode.MALFORMED
    with pytest.raises(ServiceError, match="no end_header"):
        ply_counts(b"ply\nformat ascii 1.0\n")


def test_deadline():
    assert deadline_seconds({}, LIM) == LIM.default_deadline_s
    assert deadline_seconds({"deadline_ms": 250}, LIM) == 0.25
    assert deadline_seconds({"deadline_ms": 10_000}, Limits(max_deadline_s=5)) == 5
    with pytest.raises(ServiceError, match="positive number") as ei:
        deadline_seconds({"deadline_ms": -1}, LIM)
    assert ei.value.code == ErrorCode.INVALID


def test_service_error_round_trips_through_its_payload():
    exc = ServiceError(ErrorCode.BUSY, "full", field="x", request_id="r", replica="a")
    back = ServiceError.from_payload(dumps(exc.to_dict()))
    assert (back.code, back.message, back.field, back.request_id, back.replica) == \
        (ErrorCode.BUSY, "full", "x", "r", "a")
    assert ServiceError.from_payload(b"Timeout") is None
    assert "busy: full" in str(exc)


def test_loads_strict_and_dumps_refuse_non_finite():
    assert loads_strict(b'{"a": [1, 2.5]}') == {"a": [1, 2.5]}
    with pytest.raises(ValueError, match="not JSON compliant"):
        dumps({"a": float("nan")})
    assert json.loads(dumps({"a": 1})) == {"a": 1}


def test_plan_request_v2_adds_the_hold_fields_and_v1_is_still_answered():
    v2 = decode_request("plan-request", dumps({"version": "fgrasp/2", "object_id": "mug",
                                               "rank": "p_hold", "object_mass": 0.4,
                                               "grip_force": 15.0}), None, LIM)
    assert v2.doc["rank"] == "p_hold"
    v1 = decode_request("plan-request", _doc(object_id="mug", top_k=2), None, LIM)
    assert v1.doc["version"] == "fgrasp/1"
    with pytest.raises(ServiceError, match="fgrasp/2 field") as exc:
        decode_request("plan-request", _doc(object_id="mug", rank="hold"), None, LIM)
    assert exc.value.code == ErrorCode.VERSION
    assert exc.value.field == "rank"
    with pytest.raises(ServiceError) as exc:
        decode_request("plan-request", dumps({"version": "fgrasp/2", "rank": "luck"}), None,
                       LIM)
    assert exc.value.code == ErrorCode.SCHEMA
    assert exc.value.field == "rank"


def test_grasp_request_takes_the_hold_fields_in_fgrasp_2_only():
    trace = {"contact_xyz": [[0.5, 0.0, 0.05]], "f_tangential": [1.0], "f_normal": [5.0],
             "t": [0.0]}

    def grasp_request(document: bytes):  # the cloud PLY is the payload, the JSON attached
        return decode_request("grasp-request", b"ply", document, LIM)

    v2 = grasp_request(dumps({"version": "fgrasp/2", "trace": trace, "rank": "p_hold",
                              "object_mass": 0.3, "density": 900.0, "grip_force": 15.0,
                              "torsion_radius": 0.004, "patch_radius": 0.0}))
    assert v2.doc["rank"] == "p_hold"
    assert grasp_request(_doc(trace=trace)).doc["version"] == "fgrasp/1"
    for field, value in (("rank", "hold"), ("object_mass", 0.3), ("grip_force", 10.0)):
        with pytest.raises(ServiceError, match="fgrasp/2 field") as exc:
            grasp_request(_doc(trace=trace, **{field: value}))
        assert (exc.value.code, exc.value.field) == (ErrorCode.VERSION, field)
    with pytest.raises(ServiceError) as exc:
        grasp_request(dumps({"version": "fgrasp/2", "trace": trace, "rank": "luck"}))
    assert (exc.value.code, exc.value.field) == (ErrorCode.SCHEMA, "rank")


def test_hold_request_speaks_fgrasp_2_only():
    doc = {"version": "fgrasp/2", "object_id": "mug", "grasps": []}
    assert decode_request("hold-request", dumps(doc), None, LIM).doc["grasps"] == []
    with pytest.raises(ServiceError) as exc:
        decode_request("hold-request", _doc(object_id="mug", grasps=[]), None, LIM)
    assert exc.value.code == ErrorCode.VERSION
    assert schema_of_encoding(encoding_for("plan-reply", version="fgrasp/2")) == "plan-reply"
