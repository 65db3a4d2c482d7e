"""The running service under hostile requests: a bounded fuzz run, the corpus of requests
that were answered ``internal`` (or stalled the workers), deadlines that free workers, and
workers that die with a killed replica."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from grasp_service.client import GraspClient
from tests.fuzz.service_fuzz import fuzz_service, running_replica, send, unpack
from tests.fuzz.targets import corpus_dir, tiny_mesh
from tests.loopback import free_port
from tests.processes import kill_group, wait_dead

pytestmark = pytest.mark.slow

EMPTY_ELEMENT_PLY = b"ply\nformat ascii 1.0\nelement junk 999999999999\nend_header\n"


@pytest.fixture(scope="module")
def replica():
    with running_replica(2) as r:
        yield r


def _plan(session, prefix, **kw):
    return send(session, prefix, "plan", json.dumps({"version": "fgrasp/1", **kw}).encode(),
                None)


def _error(session, prefix, key, doc, blob=None) -> dict:
    payload, attachment = (blob, doc) if blob is not None else (doc, None)
    kw = {} if attachment is None else {"attachment": attachment}
    replies = list(session.get(f"{prefix}/{key}", payload=payload, timeout=10, **kw))
    assert len(replies) == 1, replies
    assert replies[0].ok is None, replies
    return json.loads(replies[0].err.payload.to_bytes())


def test_the_60_byte_ply_does_not_stall_the_service(replica):
    session, prefix, service = replica
    doc = json.dumps({"version": "fgrasp/1", "n_samples": 50}).encode()
    for _ in range(4):  # once, two of these took every worker for good
        body = _error(session, prefix, "plan", doc, EMPTY_ELEMENT_PLY)
        assert (body["code"], body["field"]) == ("malformed", "mesh"), body
        assert "declares 999999999999 rows" in body["message"]
    for _ in range(3):
        outcome, seconds, detail = _plan(session, prefix, object_id="fuzzobj", n_samples=60)
        assert outcome == "valid", detail
        assert seconds < 5


def test_a_request_past_its_deadline_frees_its_worker(replica):
    """The work of a timed-out request is stopped: its worker is replaced at once, and
    plans asked right after are answered without waiting for it."""
    session, prefix, service = replica
    before = set(service.health()["worker_pids"])
    body = _error(session, prefix, "plan",
                  json.dumps({"version": "fgrasp/1", "object_id": "fuzzobj",
                              "n_samples": 50000, "deadline_ms": 300}).encode())
    assert (body["code"], body["field"]) == ("timeout", "deadline_ms")
    assert "the work was stopped" in body["message"]
    t0 = time.perf_counter()
    for _ in range(3):
        outcome, _, detail = _plan(session, prefix, object_id="fuzzobj", n_samples=60)
        assert outcome == "valid", detail
    assert time.perf_counter() - t0 < 10
    after = set(service.health()["worker_pids"])
    assert len(before - after) == 1   # the one worker that ran past the deadline


def test_objects_keys_that_name_no_single_object_are_refused(replica):
    session, prefix, service = replica
    mesh = tiny_mesh().to_ply()
    put = b'{"version": "fgrasp/1", "op": "put"}'
    body = _error(session, prefix, "objects/*", put, mesh)
    assert (body["code"], body["reason"]) == ("schema", "wildcard")
    body = _error(session, prefix, "objects/*", b'{"version": "fgrasp/1", "op": "delete"}')
    assert (body["code"], body["reason"]) == ("schema", "wildcard")
    body = _error(session, prefix, "objects/a?b", put, mesh)
    assert (body["code"], body["reason"]) == ("schema", "selector")
    assert "'?' starts them" in body["message"]
    names = [o["id"] for o in json.loads(list(session.get(f"{prefix}/objects"))[0]
                                         .ok.payload.to_bytes())["objects"]]
    assert "a" not in names
    assert "fuzzobj" in names


def test_estimate_params_are_checked(replica):
    session, prefix, _ = replica
    for name, field, reason in (("params_unknown_key", "params.bogus", "unknown"),
                                ("params_duplicate_seed", "params.seed", "duplicate"),
                                ("params_max_iter_-1", "params.max_iter", "range")):
        key, doc, blob = unpack((corpus_dir() / "request" / f"issue17_{name}.bin").read_bytes())
        body = _error(session, prefix, key, doc, blob)
        assert (body["code"], body["field"], body["reason"]) == ("invalid", field, reason), body


def test_request_corpus_is_answered_and_never_internal(replica):
    session, prefix, _ = replica
    files = sorted((corpus_dir() / "request").glob("*.bin"))
    assert len(files) >= 10
    for f in files:
        key, doc, blob = unpack(f.read_bytes())
        outcome, seconds, detail = send(session, prefix, key, doc, blob)
        assert outcome == "input_error", (f.name, outcome, detail)


def test_deep_nesting_and_long_numbers_are_not_internal(replica):
    session, prefix, _ = replica
    for name, code in (("nested_1000", "too_large"), ("integer_5000_digits", "too_large"),
                       ("huge_string", "too_large")):
        key, doc, blob = unpack((corpus_dir() / "request" / f"issue17_{name}.bin").read_bytes())
        body = _error(session, prefix, key, doc, blob)
        assert body["code"] == code, body
        assert len(body["message"]) < 2100


def test_bounded_fuzz_run_of_the_service():
    counts = fuzz_service(120, 2024)
    assert counts.inputs == 120
    assert counts.crashes == 0, counts.failures[:3]
    assert counts.hangs == 0, counts.failures[:3]
    assert counts.valid >= 11
    assert counts.input_error > 40


def test_workers_die_with_a_killed_replica(tmp_path):
    """kill -9 of ``fgrasp serve`` takes its workers with it, busy or idle."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"fuzz/kill{os.getpid()}"
    proc = subprocess.Popen([sys.executable, "-m", "grasp_service.service_commands", "serve",
                             "--listen", endpoint, "--prefix", prefix, "--workers", "2",
                             "--data-dir", str(tmp_path / "data"), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True)
    try:
        line = []
        t = threading.Thread(target=lambda: line.append(proc.stdout.readline()), daemon=True)
        t.start()
        t.join(90)
        assert line
        assert json.loads(line[0])["event"] == "ready"
        import zenoh

        from grasp_service.client import client_config

        with GraspClient(prefix=prefix, connect=[endpoint], timeout=30) as c:
            pids = c.health()["worker_pids"]
            c.put_object("box", tiny_mesh())
        session = zenoh.open(client_config([endpoint]))
        try:  # one worker busy with a long plan, the other idle
            session.get(f"{prefix}/plan", payload=json.dumps(
                {"version": "fgrasp/1", "object_id": "box", "n_samples": 50000}).encode(),
                timeout=60)
            time.sleep(1.0)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)
        finally:
            session.close()
        assert len(pids) == 2
        assert wait_dead(pids, timeout=5) == []
    finally:
        kill_group(proc.pid)
