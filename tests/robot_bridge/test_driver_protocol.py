"""The driver side of fgrasp.robot/1: raw zenoh requests against a driver.

A scripted FakeBackend (exact, known answers) is served in-process for speed;
one test runs the ``python -m robot_bridge.driver`` process. Loopback only,
each test on its own free port; every session and process is closed at the end.
The scripted robot and the process helpers are in fake_driver.py.
"""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import threading
import time

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from fgrasp_core.zenoh import open_session
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from grasp_service.grasp import pose_from_msg
from robot_bridge.backend import FailureStage, TrialResult
from robot_bridge.driver import load_backend, serve_driver
from robot_bridge.wire import (
    SCHEMA,
    DriverLimits,
    RobotBusy,
    RobotDriverError,
    RobotUnavailable,
    raise_for_error,
)
from tests.loopback import endpoint, free_port
from tests.robot_bridge.fake_driver import (
    FAKE_DRIVER_FILE,
    SPEC,
    FakeBackend,
    driver_process,
    expected_cloud,
    expected_pose,
    expected_trace,
    make_grasp,
)


def ask(session, key: str, payload: bytes | None = b"", timeout: float = 5.0):
    """Return ``(reply bytes or None, error dict or None, encoding, seconds)``."""
    t0 = time.monotonic()
    kwargs = {} if payload is None else {"payload": payload}
    for reply in session.get(key, timeout=timeout, **kwargs):
        dt = time.monotonic() - t0
        if reply.ok is not None:
            return reply.ok.payload.to_bytes(), None, str(reply.ok.encoding), dt
        err = reply.err.payload.to_bytes()
        return None, json.loads(err), str(reply.err.encoding), dt
    return None, None, "", time.monotonic() - t0


def req(**fields) -> bytes:
    return json.dumps({"schema": SCHEMA, **fields}).encode()


@contextlib.contextmanager
def served(backend=None, *, name="sim", limits=None):
    """Yield (driver, raw client session, backend) on a fresh loopback port."""
    backend = backend if backend is not None else FakeBackend()
    port = free_port()
    with serve_driver(backend, name=name, listen=[endpoint(port)], limits=limits) as drv:
        client = open_session(connect=[endpoint(port)])
        try:
            wait_until_served(client, drv.key.replace("*", "state"))
            yield drv, client, backend
        finally:
            client.close()


def wait_until_served(session, key: str, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ok, _, _, _ = ask(session, key, timeout=1.0)
        if ok is not None:
            return
        time.sleep(0.02)
    pytest.fail(f"nothing answers {key} within {timeout} s")


KEY = "fgrasp/default/robot/sim/"


@pytest.fixture
def rig():
    with served() as r:
        yield r


# -- state and discovery ---------------------------------------------------------------

def test_state_answers_with_schema_name_ops_and_limits(rig):
    drv, client, backend = rig
    ok, err, enc, _ = ask(client, KEY + "state", None)
    assert err is None
    assert enc == "application/json"
    body = json.loads(ok)
    assert body["schema"] == SCHEMA
    assert body["name"] == "sim"
    assert body["ops"] == ["state", "reset", "object_pose", "capture", "explore", "execute"]
    assert body["busy"] is False
    assert body["queued"] == 0
    assert body["limits"]["queue_limit"] == DriverLimits().queue_limit
    assert body["backend"] == "FakeBackend"
    assert backend.calls == []  # state never touches the robot


def test_wildcard_query_discovers_drivers_by_state(rig):
    drv, client, _ = rig
    with serve_driver(FakeBackend(), name="arm2", session=drv._session):
        time.sleep(0.1)
        import zenoh
        names = sorted(
            json.loads(r.ok.payload.to_bytes())["name"]
            for r in client.get("fgrasp/default/robot/*/state", target=zenoh.QueryTarget.ALL,
                                timeout=2.0) if r.ok is not None)
    assert names == ["arm2", "sim"]


# -- bad requests: error reply, the robot untouched, the driver keeps serving ------------

BAD_REQUESTS = [
    ("state", b"\xff\xfe\x00garbage", "json", "payload"),
    ("explore", b"{not json", "json", "payload"),
    ("explore", b"[1, 2, 3]", "json", "payload"),
    ("explore", b"[" * 200_000, "json", "payload"),
    ("explore", json.dumps({"start": [0, 0, 0]}).encode(), "schema", "schema"),
    ("explore", json.dumps({"schema": "fgrasp.robot/2"}).encode(), "schema", "schema"),
    ("explore", req(end=[0.6, 0.1, 0.1]), "missing", "start"),
    ("explore", req(start=[0.5, 0.1], end=[0.6, 0.1, 0.1]), "shape", "start"),
    ("explore", req(start="here", end=[0.6, 0.1, 0.1]), "format", "start"),
    ("explore", req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], normal_force="5"), "format",
     "normal_force"),
    ("explore", req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], normal_force=300.0), "range",
     "normal_force"),
    ("explore", req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], normal_force=-1), "range",
     "normal_force"),
    ("explore", b'{"schema": "fgrasp.robot/1", "start": [0.5, 0.1, NaN], "end": [0, 0, 0]}',
     "nan", "start"),
    ("explore", req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], press_direction="down"),
     "format", "press_direction"),
    ("explore", req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], press_direction=[0, -1]),
     "shape", "press_direction"),
    ("explore", req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], press_direction=[0, 0, 0]),
     "range", "press_direction"),
    ("explore", req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], press_direction=[1, 0, 0]),
     "range", "press_direction"),
    ("capture", req(views=0), "range", "views"),
    ("capture", req(views=2.5), "format", "views"),
    ("capture", req(views=99), "range", "views"),
    ("reset", req(seed=-3), "format", "seed"),
    ("execute", req(grasp_force=20.0), "missing", "grasp"),
    ("execute", req(grasp="strong"), "format", "grasp"),
    ("execute", req(grasp={**make_grasp().to_dict(), "pose": {"position": [0, 0, 0],
                                                              "orientation": [0, 0, 0, 2]}}),
     "range", "grasp.pose.orientation"),
    ("execute", req(grasp=make_grasp().to_dict(), grasp_force=500.0), "range", "grasp_force"),
    ("dance", req(), "unknown_op", "key"),
]


@pytest.mark.parametrize(("op", "payload", "code", "field"), BAD_REQUESTS,
                         ids=[f"{b[0]}-{b[2]}-{i}" for i, b in enumerate(BAD_REQUESTS)])
def test_bad_request_gets_error_reply_and_driver_keeps_serving(rig, op, payload, code, field):
    drv, client, backend = rig
    ok, err, enc, dt = ask(client, KEY + op, payload)
    assert ok is None, ok
    assert err is not None, "no error reply"
    assert enc == "application/json"
    assert err["schema"] == SCHEMA
    assert err["code"] == code, err
    assert err["field"] == field, err
    assert isinstance(err["message"], str)
    assert len(err["message"]) > 10
    assert dt < 2.0
    assert backend.calls == []  # refused before it reached the robot
    ok, err, _, _ = ask(client, KEY + "state", b"")
    assert err is None
    assert json.loads(ok)["failed"] == 1


def test_oversized_request_is_refused():
    with served(limits=DriverLimits(max_request_bytes=256)) as (_, client, backend):
        _, err, _, _ = ask(client, KEY + "capture", req(views=1, pad="x" * 1000))
    assert err["code"] == "too_large"
    assert "256" in err["message"]
    assert backend.calls == []


def test_wildcard_query_for_a_motion_is_refused(rig):
    _, client, backend = rig
    _, err, _, _ = ask(client, KEY + "ex$*", req())
    assert err["code"] == "unknown_op"
    assert "state" in err["message"]
    assert backend.calls == []


def test_backend_input_error_comes_back_with_its_field(rig):
    _, client, backend = rig
    _, err, _, _ = ask(client, KEY + "explore", req(start=[0.5, 0.1, 0.1], end=[0.5, 0.1, 0.1]))
    assert err == {"schema": SCHEMA, "code": "range", "message": "path: start and end coincide",
                   "field": "path"}
    assert [c[0] for c in backend.calls] == ["explore"]


def test_backend_input_error_with_unknown_code_is_sent_as_invalid(rig):
    _, client, _ = rig
    _, err, _, _ = ask(client, KEY + "explore",
                       req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], normal_force=14.0))
    assert err == {"schema": SCHEMA, "code": "invalid", "message": "surface too soft to press",
                   "field": "start"}


@pytest.mark.parametrize(("body", "exc_type", "match"), [
    ({"code": "busy", "message": "queue full"}, RobotBusy, "queue full"),
    ({"code": "closed", "message": "bye"}, RobotUnavailable, "bye"),
    ({"code": "units", "message": "mm?", "field": "start"}, InputError, "mm"),
    ({"code": "reflex", "message": "joint 4 torque reflex"}, RobotDriverError, "reflex"),
    ({"code": "internal", "message": "boom"}, RobotDriverError, "boom"),
    ({"message": "no code"}, RobotDriverError, "unreadable error reply"),
])
def test_error_body_maps_to_exception(body, exc_type, match):
    with pytest.raises(exc_type, match=match) as exc:
        raise_for_error(json.dumps(body).encode(), "robot 'sim' explore")
    if exc_type is RobotDriverError and "code" in body:
        assert exc.value.code == body["code"]
    if exc_type is InputError:
        assert exc.value.field == "start"
    assert not (exc_type is not InputError and isinstance(exc.value, InputError))


def test_zenoh_timeout_error_is_robot_unavailable():
    with pytest.raises(RobotUnavailable, match="did not answer within the timeout"):
        raise_for_error(b"Timeout", "robot 'sim' state")


def test_backend_crash_is_internal_error_and_driver_keeps_serving(rig):
    _, client, backend = rig
    _, err, _, _ = ask(client, KEY + "explore",
                       req(start=[0.5, 0.1, 0.1], end=[0.6, 0.1, 0.1], normal_force=13.0))
    assert err["code"] == "internal"
    assert "RuntimeError: sensor cable unplugged" in err["message"]
    ok, err, _, _ = ask(client, KEY + "object_pose", req())
    assert err is None
    assert np.allclose(pose_from_msg(json.loads(ok)["pose"]), expected_pose(), atol=1e-12)


# -- good requests ---------------------------------------------------------------------

def test_capture_replies_binary_ply_of_the_backend_cloud(rig):
    _, client, backend = rig
    ok, err, enc, _ = ask(client, KEY + "capture", req(views=2))
    assert err is None
    assert enc == "application/octet-stream;ply"
    assert ok.startswith(b"ply\nformat binary_little_endian")
    cloud = PointCloud.from_ply(ok)
    want = expected_cloud(2, 0)
    assert len(cloud) == 800
    np.testing.assert_array_equal(cloud.xyz, want.xyz)  # float64 on the wire: exact
    np.testing.assert_allclose(cloud.rgb, want.rgb, atol=1e-12)
    np.testing.assert_allclose(cloud.normals, want.normals, atol=1e-7)
    assert backend.calls[0][:2] == ("capture", (2,))


def test_explore_execute_reset_round_trip(rig):
    _, client, backend = rig
    ok, err, _, _ = ask(client, KEY + "explore",
                        req(start=[0.45, 0.1, 0.1], end=[0.55, 0.12, 0.1], normal_force=4.0))
    assert err is None
    body = json.loads(ok)
    trace = HapticTrace.from_dict(body["trace"])
    want = expected_trace([0.45, 0.1, 0.1], [0.55, 0.12, 0.1], 4.0)
    np.testing.assert_array_equal(trace.contact_xyz, want.contact_xyz)
    np.testing.assert_array_equal(trace.f_normal, want.f_normal)

    ok, err, _, _ = ask(client, KEY + "execute", req(grasp=make_grasp(0.2).to_dict()))
    result = TrialResult.from_dict(json.loads(ok)["result"])
    assert (result.success, result.stage, result.displacement) == (False, FailureStage.ROTATE,
                                                                   0.02)
    assert backend.calls[-1][:2] == ("execute", (20.0,))  # default grasp force (paper)

    ok, err, _, _ = ask(client, KEY + "reset", req(seed=7))
    assert json.loads(ok) == {"schema": SCHEMA, "ok": True, "seed": 7}
    assert backend.seed == 7
    # every motion ran on the driver's one worker thread, never on this one
    threads = {c[2] for c in backend.calls}
    assert len(threads) == 1
    assert threading.get_ident() not in threads


class PressingBackend(FakeBackend):
    """FakeBackend whose explore takes the press direction (and records it)."""

    def explore(self, start, end, *, normal_force=5.0, press_direction=None):
        with self._motion("explore", tuple(start), tuple(end), normal_force,
                          tuple(press_direction)):
            return expected_trace(start, end, normal_force)


def test_press_direction_reaches_the_backend_unit_length_default_down():
    with served(PressingBackend()) as (_, client, backend):
        for press, want in (([0.0, 2.0, -2.0], [0.0, 2 ** -0.5, -(2 ** -0.5)]),
                            (None, [0.0, 0.0, -1.0])):
            fields = {} if press is None else {"press_direction": press}
            ok, err, _, _ = ask(client, KEY + "explore",
                                req(start=[0.45, 0.1, 0.1], end=[0.55, 0.1, 0.1], **fields))
            assert err is None, err
            np.testing.assert_allclose(backend.calls[-1][1][3], want, atol=1e-12)


def test_backend_without_press_direction_refuses_all_but_straight_down(rig):
    _, client, backend = rig
    ok, err, _, _ = ask(client, KEY + "explore",
                        req(start=[0.45, 0.1, 0.1], end=[0.55, 0.1, 0.1],
                            press_direction=[0.0, 0.0, -3.0]))
    assert err is None, err                       # straight down: the old call
    assert backend.calls[-1][1][2] == 5.0
    ok, err, _, _ = ask(client, KEY + "explore",
                        req(start=[0.45, 0.1, 0.1], end=[0.55, 0.1, 0.1],
                            press_direction=[0.0, 1.0, 0.0]))
    assert ok is None
    assert err["code"] == "invalid"
    assert err["field"] == "press_direction"
    assert "presses straight down only" in err["message"]
    assert len(backend.calls) == 1                # the refused stroke never reached it


# -- concurrency: one motion at a time, state at once, busy beyond the bound -----------------

def _ask_in_thread(client, key, payload, out, timeout=10.0):
    t = threading.Thread(target=lambda: out.append(ask(client, key, payload, timeout)))
    t.start()
    return t


def test_motions_are_serialised_and_state_answers_during_a_motion():
    with served(FakeBackend(delay=0.6), limits=DriverLimits(queue_limit=2)) as (_, client, be):
        out: list = []
        threads = [_ask_in_thread(client, KEY + "execute", req(grasp=make_grasp().to_dict()),
                                  out) for _ in range(2)]
        time.sleep(0.2)
        ok, err, _, dt = ask(client, KEY + "state", b"")
        for t in threads:
            t.join(10)
    state = json.loads(ok)
    assert dt < 0.5  # not stuck behind the 0.6 s motion
    assert state["busy"] is True
    assert state["current"] == "execute"
    assert state["queued"] == 1
    assert be.max_active == 1
    assert len(out) == 2
    assert all(o[1] is None for o in out)
    first, second = sorted(o[3] for o in out)
    assert first >= 0.55  # each took its 0.6 s ...
    assert 1.15 <= second < 5.0  # ... and the second waited for the first


def test_busy_when_queue_bound_exceeded():
    with served(FakeBackend(delay=0.8), limits=DriverLimits(queue_limit=0)) as (_, client, be):
        out: list = []
        t = _ask_in_thread(client, KEY + "capture", req(views=1), out)
        time.sleep(0.2)
        ok, err, _, dt = ask(client, KEY + "explore",
                             req(start=[0.45, 0.1, 0.1], end=[0.55, 0.1, 0.1]))
        t.join(10)
        assert err["code"] == "busy"
        assert "retry" in err["message"]
        assert dt < 0.5  # at once, not after the 0.8 s capture
        assert out[0][1] is None  # the running capture was answered
        ok, err, _, _ = ask(client, KEY + "object_pose", req())  # free again
        assert err is None
    assert [c[0] for c in be.calls] == ["capture", "object_pose"]


def test_close_answers_queued_requests_closed_and_stops_answering():
    backend = FakeBackend(delay=0.5)
    port = free_port()
    drv = serve_driver(backend, name="sim", listen=[endpoint(port)],
                       limits=DriverLimits(queue_limit=3))
    client = open_session(connect=[endpoint(port)])
    try:
        wait_until_served(client, KEY + "state")
        out: list = []
        threads = [_ask_in_thread(client, KEY + "capture", req(views=1), out) for _ in range(3)]
        time.sleep(0.2)
        drv.close()
        for t in threads:
            t.join(10)
        codes = sorted("ok" if o[1] is None else o[1]["code"] for o in out)
        assert codes == ["closed", "closed", "ok"]
        ok, err, _, dt = ask(client, KEY + "state", b"", timeout=2.0)
        assert ok is None
        assert err is None
        assert dt < 1.0
        assert drv.wait(0.1) is True
        assert backend.closed is False  # the driver's owner closes the backend
        drv.close()  # idempotent
    finally:
        drv.close()
        client.close()


# -- the driver process ----------------------------------------------------------------

def test_load_backend_specs():
    assert load_backend(SPEC) is not None
    with pytest.raises(InputError, match="expected one of"):
        load_backend("no-colon-here")
    with pytest.raises(InputError, match="cannot import"):
        load_backend("no_such_module_xyz:Thing")
    with pytest.raises(InputError, match="no file"):
        load_backend("/nonexistent/robot.py:Thing")
    with pytest.raises(InputError, match="no callable 'Nope'"):
        load_backend(f"{FAKE_DRIVER_FILE}:Nope")


def test_driver_process_serves_and_stops_on_sigterm(tmp_path):
    port = free_port()
    with driver_process("--backend", SPEC, "--object", "mug", "--seed", "3", "--name", "proc",
                        "--listen", endpoint(port), tmp_path=tmp_path) as (dp, ready):
        assert ready["name"] == "proc"
        assert ready["key"] == "fgrasp/default/robot/proc/*"
        client = open_session(connect=[endpoint(port)])
        try:
            wait_until_served(client, "fgrasp/default/robot/proc/state")
            ok, err, _, _ = ask(client, "fgrasp/default/robot/proc/capture", req(views=1))
            assert np.array_equal(PointCloud.from_ply(ok).xyz, expected_cloud(1, 3).xyz)
            _, err, _, _ = ask(client, "fgrasp/default/robot/proc/capture", b"\x00\x01")
            assert err["code"] == "json"
        finally:
            client.close()
        t0 = time.monotonic()
        dp.proc.send_signal(signal.SIGTERM)
        assert dp.next_event(10) == {"event": "stopped", "name": "proc", "served": 1}
        assert dp.proc.wait(10) == 0
        assert time.monotonic() - t0 < 5.0


@pytest.mark.parametrize(("args", "message"), [
    (["--backend", "nosuch_mod_zz:X", "--name", "a"], "cannot import"),
    (["--backend", SPEC, "--name", "a/b"], "one key chunk"),
    (["--backend", SPEC, "--name", "a", "--queue-limit", "-1"], "queue_limit"),
    (["--backend", SPEC, "--name", "a", "--listen", "tcp/127.0.0.1"], "not a zenoh endpoint"),
])
def test_driver_bad_arguments_exit_2(capsys, args, message):
    from robot_bridge.driver import main

    handlers = [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)]
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("robot_bridge.driver: error: ")
    assert message in captured.err
    assert captured.out == ""
    # the caller's signal handlers are back
    assert [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)] == handlers


def test_driver_port_in_use_exits_2(capsys):
    from robot_bridge.driver import main

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["--backend", SPEC, "--name", "a", "--listen", endpoint(port)]) == 2
    # one line naming the endpoint and the way out, no path from zenoh's build tree
    captured = capsys.readouterr()
    assert captured.err == (f"robot_bridge.driver: error: cannot listen on "
                            f"tcp/127.0.0.1:{port}: the port is in use (another fgrasp serve, "
                            f"driver or zenoh peer?); stop it, or listen elsewhere with "
                            f"--listen tcp/127.0.0.1:PORT\n")
    assert captured.out == ""
