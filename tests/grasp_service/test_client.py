"""GraspClient against two replicas: spreading, one answer to plain gets, failover on
loss and on timeout, objects on every replica, and the --remote / compare commands."""

import argparse
import json
import os
import signal
import threading
import time
import uuid

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from grasp_service.client import GraspClient, client_config
from grasp_service.schema import VERSION, ErrorCode, ServiceError, dumps
from tests.grasp_service.friction_meshes import mug_mesh
from tests.grasp_service.replicas import Replica, friction_scene
from tests.loopback import free_port

pytestmark = pytest.mark.slow

PREFIX = f"test/{uuid.uuid4().hex[:8]}"


@pytest.fixture(scope="module")
def replicas(tmp_path_factory):
    made = []
    try:
        for name in ("a", "b"):
            tmp = tmp_path_factory.mktemp(f"rep-{name}")
            made.append(Replica(tmp, PREFIX, workers=1, extra=["--replica-id", f"rep-{name}"]))
        yield made
    finally:
        for r in made:
            r.stop()


@pytest.fixture(scope="module")
def client(replicas):
    with GraspClient(prefix=PREFIX, connect=[r.endpoint for r in replicas], timeout=20) as c:
        deadline = time.monotonic() + 5
        while len(c.replicas()) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        yield c


@pytest.fixture(scope="module")
def mug():
    return mug_mesh()


def test_client_finds_both_replicas(client):
    assert client.replicas() == ["rep-a", "rep-b"]


def test_requests_are_spread_over_replicas(client):
    served_by = [client.health()["replica"] for _ in range(20)]
    assert served_by.count("rep-a") == served_by.count("rep-b") == 10


def test_put_object_reaches_every_replica(client, mug):
    info = client.put_object("mug", mug)
    assert sorted(info["stored_on"]) == ["rep-a", "rep-b"]
    for rid in ("rep-a", "rep-b"):
        assert [o["id"] for o in client.objects(replica=rid)] == ["mug"]
        r = client.plan(object_id="mug", n_samples=50, top_k=1, replica=rid)
        assert r["replica"] == rid


def test_plain_get_on_shared_key_gets_one_answer_from_two_replicas(replicas, client):
    import zenoh

    s = zenoh.open(client_config([r.endpoint for r in replicas]))
    try:
        time.sleep(0.5)
        payload = dumps({"version": VERSION, "object_id": "mug", "n_samples": 40, "top_k": 1})
        for kw in ({}, {"target": zenoh.QueryTarget.ALL}):
            replies = list(s.get(f"{PREFIX}/plan", payload=payload, timeout=20, **kw))
            assert len(replies) == 1
            assert replies[0].ok is not None
            replies = list(s.get(f"{PREFIX}/health", timeout=20, **kw))
            assert len(replies) == 1
    finally:
        s.close()


def test_failover_when_a_replica_does_not_answer(replicas):
    """A live token whose queryable never answers: the client times out on it, then
    goes to a real replica, and skips the silent one afterwards."""
    import zenoh

    from fgrasp_core.zenoh import zenoh_config

    # peers do not relay for each other: the client must reach the fake directly
    fake_ep = f"tcp/127.0.0.1:{free_port()}"
    fake = zenoh.open(zenoh_config(listen=[fake_ep], connect=[]))
    held = []
    try:
        token = fake.liveliness().declare_token(f"{PREFIX}/replica/aaa-silent")
        q = fake.declare_queryable(f"{PREFIX}/replica/aaa-silent/health", held.append,
                                   complete=True)
        with GraspClient(prefix=PREFIX, connect=[fake_ep] + [r.endpoint for r in replicas],
                         timeout=1.0) as c:
            deadline = time.monotonic() + 5
            while len(c.replicas()) < 3 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert "aaa-silent" in c.replicas()
            t0 = time.monotonic()
            answers = [c.health()["replica"] for _ in range(6)]
            assert set(answers) <= {"rep-a", "rep-b"}
            assert held  # the silent one was tried ...
            assert time.monotonic() - t0 < 6  # ... and then skipped
        q.undeclare()
        token.undeclare()
    finally:
        for query in held:
            query.drop()
        fake.close()


def test_client_errors():
    with pytest.raises(InputError, match="timeout"):
        GraspClient(prefix="nowhere", connect=["tcp/127.0.0.1:1"], timeout=0)
    with GraspClient(prefix=f"nowhere/{uuid.uuid4().hex[:6]}", connect=["tcp/127.0.0.1:1"],
                     timeout=1, discover_timeout=0.1) as c:
        with pytest.raises(ServiceError, match="no replica") as ei:
            c.health()
        assert ei.value.code == ErrorCode.UNAVAILABLE
        with pytest.raises(InputError, match="either a mesh or an object_id"):
            c.plan()
        with pytest.raises(InputError, match="not a valid object id"):
            c.get_object("../../etc/passwd")


def test_service_errors_reach_the_caller(client, mug):
    with pytest.raises(ServiceError, match="not stored") as ei:
        client.plan(object_id="absent")
    assert ei.value.code == ErrorCode.NOT_FOUND
    with pytest.raises(ServiceError, match="n_samples") as ei:
        client.plan(mug, n_samples=0)
    assert (ei.value.code, ei.value.field) == (ErrorCode.SCHEMA, "n_samples")


def _args(**kw):
    return argparse.Namespace(**kw)


def test_remote_plan_prints_what_plan_prints(replicas, client, mug, tmp_path, capsys):
    from grasp_service.planner import plan
    from grasp_service.service_commands import remote_plan
    from meshing.friction_mesh import FrictionMesh

    path = tmp_path / "mug.ply"
    mug.to_ply(str(path))
    args = _args(mesh=str(path), friction="uniform:0.6", samples=200, top=3, seed=2,
                 approaches=8, edges=8, contact_radius=0.005, support_z=0.0, default_mu=None,
                 json=True, prefix=PREFIX, connect=[r.endpoint for r in replicas], config=None,
                 timeout=20)
    assert remote_plan(args) == 0
    remote = json.loads(capsys.readouterr().out)
    local = plan(FrictionMesh.from_ply(str(path)), friction="uniform:0.6", n_samples=200,
                 top_k=3, seed=2).to_dict()
    assert [g["quality"] for g in remote["grasps"]] == \
        pytest.approx([g["quality"] for g in local["grasps"]])
    assert set(remote) == set(local)
    args.json = False
    assert remote_plan(args) == 0
    assert "friction mode: uniform:0.6" in capsys.readouterr().out
    args.object_id, args.json = "absent", True
    with pytest.raises(InputError, match="not stored"):
        remote_plan(args)


def test_remote_estimate_writes_the_cloud(replicas, tmp_path, capsys):
    import friction_model
    from grasp_service.estimate_command import remote_estimate

    if not hasattr(friction_model, "estimate_friction"):
        pytest.skip("friction_model.estimate_friction has not landed")

    cloud, trace = friction_scene()
    cloud.to_ply(str(tmp_path / "cloud.ply"))
    trace.to_json(str(tmp_path / "trace.json"))
    out = tmp_path / "est.ply"
    # the arguments of `fgrasp estimate`
    args = _args(cloud=str(tmp_path / "cloud.ply"), trace=str(tmp_path / "trace.json"),
                 output=str(out), materials=None, plane="table", max_distance=1.5, seed=0,
                 png=None, force=False, json=True, prefix=PREFIX,
                 connect=[r.endpoint for r in replicas], config=None, timeout=60)
    assert remote_estimate(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["output"] == str(out)
    assert out.read_bytes().startswith(b"ply")
    with pytest.raises(InputError, match="exists"):
        remote_estimate(args)
    args.force, args.json = True, False
    assert remote_estimate(args) == 0
    text = capsys.readouterr().out
    assert f"{out}: " in text
    assert "material 0: mu" in text
    # the same breakdown of dropped samples as the local command prints
    for words in ("low force", "transient", "implausible", "far", "at a colour edge"):
        assert f"{words} " in text, words
    assert "estimated by replica rep-" in text
    args.plane = "1,2"
    with pytest.raises(InputError, match="--plane"):
        remote_estimate(args)


def test_a_replica_id_serves_once(replicas, tmp_path, capsys):
    """A second replica with a live replica's id refuses to start (exit 2) and leaves no
    data folder behind."""
    from fgrasp_app.cli import main

    data_dir = tmp_path / "data"
    assert main(["serve", "--prefix", PREFIX, "--listen", f"tcp/127.0.0.1:{free_port()}",
                 "--connect", replicas[1].endpoint, "--replica-id", "rep-b", "--workers", "1",
                 "--data-dir", str(data_dir)]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("fgrasp serve: error: replica id 'rep-b' is already "
                                   f"serving {PREFIX}")
    assert len(captured.err.splitlines()) == 1
    assert not data_dir.exists()


def test_compare_command_local_and_remote(replicas, mug, tmp_path, capsys):
    from grasp_service.service_commands import main

    path = tmp_path / "mug.ply"
    mug.to_ply(str(path))
    common = [str(path), "--uniform", "0.5", "--samples", "200", "--top", "3", "--json"]
    assert main(["compare", *common]) == 0
    local = json.loads(capsys.readouterr().out)
    ep = [x for r in replicas for x in ("--connect", r.endpoint)]
    assert main(["compare", *common, "--remote", "--prefix", PREFIX, *ep]) == 0
    remote = json.loads(capsys.readouterr().out)
    assert local["order"] == remote["order"] == ["uniform:0.5", "estimated", "lcb:2"]
    for name in local["order"]:
        assert local["modes"][name]["qualities"] == \
            pytest.approx(remote["modes"][name]["qualities"])
    assert main(["compare", str(path), "--uniform", "0.5", "--samples", "100"]) == 0
    text = capsys.readouterr().out
    assert "overlap uniform:0.5 vs estimated" in text
    assert main(["compare", str(tmp_path / "missing.ply"), "--uniform", "0.5"]) == 2


def test_objects_store_commands_put_list_get_plan_delete(replicas, mug, tmp_path, capsys):
    """Before the test that kills replica a: both replicas are live."""
    from fgrasp_app.cli import main

    path = tmp_path / "mug.ply"
    mug.to_ply(str(path))
    svc = ["--remote", "--prefix", PREFIX, "--timeout", "20"]
    for r in replicas:
        svc += ["--connect", r.endpoint]
    assert main(["objects", "put", "cli-mug", str(path), *svc]) == 0
    # a one-shot command still reaches every replica (each keeps its own store)
    assert f"stored {path} as 'cli-mug' ({mug.n_faces} faces) on rep-a, rep-b" in \
        capsys.readouterr().out
    assert main(["objects", "list", *svc, "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["objects"]
    assert [o["n_faces"] for o in listed if o["id"] == "cli-mug"] == [mug.n_faces]
    copy = tmp_path / "copy.ply"
    assert main(["objects", "get", "cli-mug", "-o", str(copy), *svc]) == 0
    assert copy.read_bytes() == mug.to_ply()
    assert main(["objects", "get", "cli-mug", "-o", str(copy), *svc]) == 2   # kept unasked
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["plan", "--object-id", "cli-mug", "--samples", "200", "--json", *svc]) == 0
    assert json.loads(capsys.readouterr().out)["grasps"]
    assert main(["objects", "delete", "cli-mug", *svc]) == 0
    deleted = capsys.readouterr().out
    assert "deleted 'cli-mug' from rep-a, rep-b" in deleted, deleted
    assert main(["objects", "get", "cli-mug", *svc]) == 2
    assert "not stored" in capsys.readouterr().err


def test_one_replica_killed_mid_load_every_request_answered(replicas, client):
    """4 threads x 15 plans; replica a is SIGKILLed (with its workers) a third of the way
    through. Every request must still come back with grasps."""
    results, errors = [], []
    lock = threading.Lock()
    started = threading.Event()

    def run():
        for _ in range(15):
            try:
                r = client.plan(object_id="mug", n_samples=60, top_k=1)
                with lock:
                    results.append(r["replica"])
                    if len(results) >= 20:
                        started.set()
            except Exception as exc:
                with lock:
                    errors.append(exc)

    threads = [threading.Thread(target=run) for _ in range(4)]
    for t in threads:
        t.start()
    started.wait(60)
    os.killpg(replicas[0].proc.pid, signal.SIGKILL)
    for t in threads:
        t.join(120)
    assert not errors, errors
    assert len(results) == 60
    assert "rep-b" in results[20:]
    deadline = time.monotonic() + 10
    while "rep-a" in client.replicas() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert client.replicas() == ["rep-b"]
    assert client.health()["replica"] == "rep-b"


def test_fgrasp_plan_remote_through_the_entry_point(replicas, client, mug, tmp_path, capsys):
    from fgrasp_app.cli import main

    path = tmp_path / "mug.ply"
    mug.to_ply(str(path))
    ep = [x for r in replicas[1:] for x in ("--connect", r.endpoint)]
    argv = ["plan", str(path), "--samples", "150", "--top", "2", "--json"]
    assert main(argv) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*argv, "--remote", "--prefix", PREFIX, *ep]) == 0
    remote = json.loads(capsys.readouterr().out)
    assert [g["quality"] for g in remote["grasps"]] == \
        pytest.approx([g["quality"] for g in local["grasps"]])


def test_fgrasp_estimate_remote_through_the_entry_point(replicas, tmp_path, capsys):
    from fgrasp_app.cli import main

    cloud, trace = friction_scene()
    cloud.to_ply(str(tmp_path / "cloud.ply"))
    trace.to_json(str(tmp_path / "trace.json"))
    ep = [x for r in replicas[1:] for x in ("--connect", r.endpoint)]
    argv = ["estimate", str(tmp_path / "cloud.ply"), str(tmp_path / "trace.json"), "--json"]
    assert main([*argv, "-o", str(tmp_path / "local.ply")]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*argv, "-o", str(tmp_path / "remote.ply"), "--remote", "--prefix", PREFIX,
                 *ep]) == 0
    remote = json.loads(capsys.readouterr().out)
    assert [m["mu"] for m in remote["materials"]] == \
        pytest.approx([m["mu"] for m in local["materials"]])
    from friction_model import EstimatedCloud

    a = EstimatedCloud.from_ply(str(tmp_path / "local.ply"))
    b = EstimatedCloud.from_ply(str(tmp_path / "remote.ply"))
    np.testing.assert_allclose(a.mu, b.mu, atol=1e-6)


def test_fgrasp_plan_a_stored_object_by_id(replicas, client, mug, tmp_path, capsys):
    from fgrasp_app.cli import main

    client.put_object("mug-by-id", mug)
    ep = [x for r in replicas[1:] for x in ("--connect", r.endpoint)]
    png = tmp_path / "g.png"
    assert main(["plan", "--object-id", "mug-by-id", "--remote", "--prefix", PREFIX, *ep,
                 "--samples", "150", "--top", "2", "--json", "--png", str(png)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert 1 <= len(doc["grasps"]) <= 2
    assert png.read_bytes()[:4] == b"\x89PNG"          # the stored mesh was fetched to draw
    assert main(["plan", "--object-id", "mug-by-id"]) == 2
    assert "needs --remote" in capsys.readouterr().err
    assert main(["plan"]) == 2
    assert "give MESH.ply" in capsys.readouterr().err



class _CancellingSession:
    """A zenoh session stand-in whose get is cancelled mid-answer: the replica's token
    goes (the client marks its waiters lost and cancels them), then the channel raises
    zenoh's "Query was cancelled"."""

    def __init__(self, client, rid, *, lose: bool = True):
        self.client, self.rid, self.lose = client, rid, lose

    def get(self, key, **kwargs):
        import zenoh

        if self.lose:
            with self.client._lock:
                self.client._live.pop(self.rid, None)
                waiters = list(self.client._waiters.get(self.rid, ()))
            for w in waiters:
                w.lost = True
                w.token.cancel()

        def channel():
            raise zenoh.ZError("Query was cancelled")
            yield
        return channel()


def _bare_client(rid):
    import itertools
    import threading

    import zenoh

    from grasp_service.client import GraspClient

    c = object.__new__(GraspClient)
    c.prefix, c.timeout, c._zenoh = PREFIX, 1.0, zenoh
    c._lock, c._live, c._suspect, c._waiters = threading.Lock(), {rid: 0.0}, {}, {}
    c._rr = itertools.count()
    return c


def test_a_get_cancelled_because_its_replica_went_is_a_lost_replica():
    c = _bare_client("rep-a")
    c._session = _CancellingSession(c, "rep-a")
    kind, reason = c._get_once("k", "rep-a", b"", None, "application/json", 1.0)
    assert (kind, reason) == ("lost", "replica rep-a went away while answering")
    assert c._waiters["rep-a"] == set()          # the waiter is dropped either way


def test_a_cancelled_get_the_client_did_not_cancel_is_raised():
    import zenoh

    c = _bare_client("rep-a")
    c._session = _CancellingSession(c, "rep-a", lose=False)
    with pytest.raises(zenoh.ZError, match="cancelled"):
        c._get_once("k", "rep-a", b"", None, "application/json", 1.0)
