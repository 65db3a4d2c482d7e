"""The zenoh service end to end: every queryable, every error code, limits, load, restarts.

Each replica runs as its own process group (``fgrasp serve`` through
``python -m grasp_service.service_commands``) on a free loopback port and is
stopped, with its worker processes, even when a test fails.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid

import numpy as np
import pytest
import trimesh

from friction_model.pointcloud import PointCloud
from grasp_service.client import GraspClient
from grasp_service.schema import VERSION, ErrorCode, ServiceError, dumps, validate
from meshing.friction_mesh import FrictionMesh
from tests.grasp_service.friction_meshes import mug_mesh
from tests.grasp_service.replicas import Replica, friction_scene

pytestmark = pytest.mark.slow

PREFIX = f"test/{uuid.uuid4().hex[:8]}"
LIMITS = ["--max-request-bytes", "3000000", "--max-faces", "30000", "--max-samples", "60000",
          "--max-top-k", "50", "--max-points", "100000", "--queue", "2"]


@pytest.fixture(scope="module")
def replica(tmp_path_factory):
    r = Replica(tmp_path_factory.mktemp("svc"), PREFIX, workers=2, extra=LIMITS)
    yield r
    r.stop()


@pytest.fixture(scope="module")
def client(replica):
    with GraspClient(prefix=PREFIX, connect=[replica.endpoint], timeout=30) as c:
        yield c


@pytest.fixture(scope="module")
def session(replica):
    import zenoh

    from grasp_service.client import client_config

    s = zenoh.open(client_config([replica.endpoint]))
    time.sleep(0.3)
    yield s
    s.close()


@pytest.fixture(scope="module")
def mug():
    return mug_mesh()


@pytest.fixture(scope="module")
def stored(client, mug):
    client.put_object("mug", mug)
    return "mug"


def raw_get(session, key, payload=b"", attachment=None, timeout=20.0, **kw):
    """Return [("ok", payload, attachment, encoding) | ("err", body)] of a plain zenoh get."""
    out = []
    for r in session.get(key, payload=payload, attachment=attachment, timeout=timeout, **kw):
        if r.ok is not None:
            att = r.ok.attachment
            out.append(("ok", r.ok.payload.to_bytes(), None if att is None else att.to_bytes(),
                        str(r.ok.encoding)))
        else:
            out.append(("err", json.loads(r.err.payload.to_bytes())))
    return out


def one_error(session, key, payload=b"", attachment=None, **kw) -> dict:
    replies = raw_get(session, key, payload, attachment, **kw)
    assert len(replies) == 1, replies
    assert replies[0][0] == "err", replies
    body = replies[0][1]
    validate("error", body)
    return body


def doc(**kw) -> bytes:
    return dumps({"version": VERSION, **kw})


# ------------------------------------------------------------------ round trips

def test_health_round_trip(client, replica):
    h = client.health()
    validate("health-reply", h)
    assert h["replica"] == replica.id
    assert h["workers"] == 2
    assert h["capacity"] == 4
    assert h["limits"]["max_faces"] == 30000
    assert h["uptime_s"] > 0


def test_objects_round_trip(client, session, mug):
    info = client.put_object("box.1", mug)
    validate("object-info", info)
    assert info["n_faces"] == mug.n_faces
    assert "box.1" in [o["id"] for o in client.objects()]
    back = client.get_object("box.1")
    assert back.n_faces == mug.n_faces
    np.testing.assert_allclose(back.face_mu, mug.face_mu, rtol=1e-6)
    # a plain zenoh get on a wildcard lists one reply per object, on its own key
    replies = raw_get(session, f"{PREFIX}/objects/*")
    ids = [json.loads(r[1])["id"] for r in replies if r[0] == "ok"]
    assert "box.1" in ids
    assert client.delete_object("box.1")
    with pytest.raises(ServiceError, match="'box.1' is not stored") as ei:
        client.get_object("box.1")
    assert ei.value.code == ErrorCode.NOT_FOUND


def test_plan_stored_and_inline_agree_with_in_process(client, stored, mug):
    from grasp_service.planner import plan

    kw = dict(friction="estimated", n_samples=300, top_k=4, seed=5)
    a = client.plan(object_id=stored, **kw)
    b = client.plan(mug, **kw)
    validate("plan-reply", a)
    local = plan(FrictionMesh.from_ply(mug.to_ply()), **kw).to_dict()
    qa = [g["quality"] for g in a["grasps"]]
    assert qa == [g["quality"] for g in b["grasps"]]
    assert qa == pytest.approx([g["quality"] for g in local["grasps"]])
    assert a["rejections"] == local["rejections"]
    assert a["object_id"] == stored
    assert a["n_faces"] == mug.n_faces


def test_compare_round_trip(client, stored):
    r = client.compare(object_id=stored, uniform_mu=0.5, lcb_k=2.0, n_samples=300, top_k=3)
    validate("compare-reply", r)
    assert r["order"] == ["uniform:0.5", "estimated", "lcb:2"]
    assert len(r["overlap"]) == 3


def _cloud_ply(n=2500) -> bytes:
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    pts, fi = trimesh.sample.sample_surface(m, n, seed=1)
    mu = np.where(pts[:, 2] > 0, 0.8, 0.2)
    return PointCloud(pts + [0, 0, 0.05], np.full((n, 3), 0.5), normals=m.face_normals[fi],
                      extra={"mu": mu, "mu_var": np.full(n, 0.01)}).to_ply()


def test_mesh_round_trip_and_store(client):
    reply = client.mesh(_cloud_ply(), depth=6, store_as="sphere")
    validate("mesh-reply", reply.header)
    fm = FrictionMesh.from_ply(reply.data)
    assert fm.n_faces == reply.header["n_faces"] > 100
    assert fm.face_mu.min() == pytest.approx(0.2, abs=1e-6)
    assert fm.face_mu.max() == pytest.approx(0.8, abs=1e-6)
    assert client.get_object_bytes("sphere").data == reply.data


def test_estimate_round_trip(client):
    from friction_model import estimate_friction

    cloud, trace = friction_scene()
    reply = client.estimate(cloud, trace, seed=0)
    validate("estimate-reply", reply.header)
    est = PointCloud.from_ply(reply.data)
    assert len(est) == reply.header["n_points"]
    local, _ = estimate_friction(PointCloud.from_ply(cloud.to_ply()), trace, seed=0)
    # the service's answer is the in-process estimate of the same bytes
    ref = PointCloud.from_ply(local.to_ply())
    assert len(ref) == len(est)
    np.testing.assert_allclose(est.extra["mu"], ref.extra["mu"], rtol=1e-4, atol=1e-4)
    assert 0.3 < float(np.median(est.extra["mu"])) < 1.0


def test_grasp_round_trip_matches_in_process(client, replica, tmp_path, capsys):
    from fgrasp_app.cli import main
    from grasp_service.grasp_pipeline import grasp_from_cloud

    cloud, trace = friction_scene(graspable=True)
    local = grasp_from_cloud(PointCloud.from_ply(cloud.to_ply()), trace, friction="estimated",
                             top_k=3, seed=0, n_samples=400)
    reply = client.grasp(cloud, trace, friction="estimated", top_k=3, n_samples=400,
                         return_mesh=True)
    validate("grasp-reply", reply.header)
    assert len(reply.header["grasps"]) == 3
    assert [g["quality"] for g in reply.header["grasps"]] == \
        pytest.approx([g.quality for g in local.plan.grasps])
    assert FrictionMesh.from_ply(reply.data).n_faces == reply.header["mesh"]["n_faces"] \
        == local.mesh.n_faces
    assert set(reply.header["timing"]) == {"estimate", "mesh", "plan", "total"}
    bare = client.grasp(cloud, trace, friction="estimated", top_k=3, n_samples=400)
    assert bare.data == b""
    assert bare.header["grasps"] == reply.header["grasps"]
    # the command line through the service prints the same grasps
    cloud.to_ply(str(tmp_path / "c.ply"))
    (tmp_path / "t.json").write_text(json.dumps(trace.to_dict()))
    assert main(["grasp", str(tmp_path / "c.ply"), str(tmp_path / "t.json"), "--remote",
                 "--connect", replica.endpoint, "--prefix", PREFIX, "--friction", "estimated",
                 "--top", "3", "--samples", "400", "--json", "-o", str(tmp_path / "m.ply")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grasps"] == reply.header["grasps"]
    assert "request" in doc["timing"]
    assert FrictionMesh.from_ply(str(tmp_path / "m.ply")).n_faces == doc["mesh"]["n_faces"]


def test_grasp_remote_command_loads_only_the_client(replica, tmp_path):
    """``fgrasp grasp --remote`` in a fresh interpreter: the grasps come back, and no
    meshing, planning or simulation stack was imported (only numpy and zenoh)."""
    cloud, trace = friction_scene(graspable=True)
    cloud.to_ply(str(tmp_path / "c.ply"))
    (tmp_path / "t.json").write_text(json.dumps(trace.to_dict()))
    argv = ["grasp", str(tmp_path / "c.ply"), str(tmp_path / "t.json"), "--remote",
            "--connect", replica.endpoint, "--prefix", PREFIX, "--top", "2", "--samples",
            "200", "--json"]
    code = ("import json, sys\nfrom fgrasp_app.cli import main\n"
            f"status = main({argv!r})\n"
            "print(json.dumps([status, sorted({m.split('.')[0] for m in sys.modules})]))")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": root})
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    status, loaded = json.loads(lines[-1])
    assert status == 0
    assert len(json.loads(lines[-2])["grasps"]) == 2
    assert {"zenoh", "numpy"} <= set(loaded)
    heavy = {"scipy", "trimesh", "open3d", "pybullet", "matplotlib", "fcl"} & set(loaded)
    assert not heavy, f"fgrasp grasp --remote imported {sorted(heavy)}"


def test_grasp_v2_ranks_by_p_hold_and_answers_in_its_version(client, session):
    cloud, trace = friction_scene(graspable=True)
    reply = client.grasp(cloud, trace, friction="estimated", top_k=3, n_samples=400,
                         rank="p_hold", object_mass=0.3, return_mesh=True)
    validate("grasp-reply", reply.header)
    assert reply.header["version"] == "fgrasp/2"
    assert reply.header["rank"] == "p_hold"
    assert reply.header["object_mass"]["source"] == "object_mass"
    keys = [(g["p_hold"], g["hold"]) for g in reply.header["grasps"]]
    assert keys
    assert keys == sorted(keys, reverse=True)
    # the mesh reply's encoding names the request's version too
    head = {"version": "fgrasp/2", "trace": trace.to_dict(), "friction": "estimated",
            "n_samples": 200, "top_k": 2, "rank": "hold", "return_mesh": True}
    (kind, _, att, encoding), = raw_get(session, f"{PREFIX}/grasp", cloud.to_ply(),
                                        dumps(head), timeout=60.0)
    assert kind == "ok"
    assert encoding.endswith(";fgrasp/2/grasp-reply")
    assert json.loads(att)["version"] == "fgrasp/2"
    # a v1 request with a v2 field, and a bad mass: errors naming the field
    body = one_error(session, f"{PREFIX}/grasp", cloud.to_ply(),
                     doc(trace=trace.to_dict(), rank="p_hold"))
    assert (body["code"], body["field"]) == ("version", "rank")
    body = one_error(session, f"{PREFIX}/grasp", cloud.to_ply(),
                     dumps({"version": "fgrasp/2", "trace": trace.to_dict(), "n_samples": 50,
                            "object_mass": -1.0}))
    assert (body["code"], body["field"]) == ("invalid", "object_mass")


def test_grasp_errors(session):
    body = one_error(session, f"{PREFIX}/grasp", doc(trace={"contact_xyz": [], "f_tangential": [],
                                                           "f_normal": [], "t": []}))
    assert body["code"] == "schema"
    assert "attach the point cloud PLY" in body["message"]
    cloud, trace = friction_scene()
    body = one_error(session, f"{PREFIX}/grasp", cloud.to_ply(),
                     doc(trace=trace.to_dict(), n_samples=10**5))
    assert body["code"] == "too_large"
    assert body["field"] == "n_samples"
    body = one_error(session, f"{PREFIX}/grasp", cloud.to_ply(),
                     doc(trace=trace.to_dict(), max_faces=5))
    assert body["code"] == "schema"


# ------------------------------------------------------------------ errors

def test_malformed_bytes(session):
    body = one_error(session, f"{PREFIX}/plan", b"\xff\xfe\x00garbage")
    assert body["code"] == "malformed"
    assert body["field"] == "payload"


def test_wrong_schema_version(session):
    body = one_error(session, f"{PREFIX}/plan", dumps({"version": "fgrasp/9",
                                                       "object_id": "mug"}))
    assert body["code"] == "version"
    assert "fgrasp/1" in body["message"]


def test_schema_violation_names_the_field(session):
    body = one_error(session, f"{PREFIX}/plan", doc(object_id="mug", top_k=-3))
    assert (body["code"], body["field"]) == ("schema", "top_k")
    body = one_error(session, f"{PREFIX}/plan", doc())
    assert (body["code"], body["field"]) == ("schema", "object_id")


def test_nan_in_json_and_in_mesh(session, mug):
    body = one_error(session, f"{PREFIX}/plan", b'{"version": "fgrasp/1", "object_id": "mug",'
                                                b' "contact_radius": NaN}')
    assert (body["code"], body["field"], body["reason"]) == ("invalid", "contact_radius", "nan")
    v = np.array(mug.mesh.vertices)
    v[3] = np.nan
    bad = FrictionMesh.uniform(trimesh.creation.box(extents=(0.05, 0.05, 0.05)), 0.3).to_ply()
    from fgrasp_core.ply import write_ply

    bad = write_ply({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}, mug.mesh.faces,
                    {"mu": mug.face_mu, "mu_var": mug.face_mu_var})
    body = one_error(session, f"{PREFIX}/plan", bad, doc(n_samples=10))
    assert (body["code"], body["field"], body["reason"]) == ("invalid", "vertices", "nan")


def test_plan_v2_ranks_by_p_hold_and_every_grasp_carries_the_three_scores(client, stored):
    reply = client.plan(object_id=stored, n_samples=300, top_k=4, seed=5, rank="p_hold",
                        object_mass=0.3, grip_force=20.0)
    validate("plan-reply", reply)
    assert reply["version"] == "fgrasp/2"
    assert reply["rank"] == "p_hold"
    assert reply["object_mass"]["kg"] == pytest.approx(0.3)
    assert reply["object_mass"]["source"] == "object_mass"
    keys = [(g["p_hold"], g["hold"]) for g in reply["grasps"]]
    assert keys == sorted(keys, reverse=True)
    old = client.plan(object_id=stored, n_samples=300, top_k=4, seed=5)  # fgrasp/1
    validate("plan-reply", old)
    assert old["version"] == "fgrasp/1"
    assert all("hold" in g and "p_hold" in g for g in old["grasps"])
    assert old["object_mass"]["source"] == "default_density"


@pytest.mark.parametrize(("field", "text"), [
    ("object_mass", "-1"), ("object_mass", "0"), ("density", "0"), ("grip_force", "-20"),
    ("grip_force", "1e9"), ("object_mass", "NaN"), ("density", "Infinity"),
    ("grip_force", "NaN")])
def test_bad_mass_density_or_grip_force_is_invalid_naming_the_field(session, stored, field,
                                                                    text):
    payload = (f'{{"version": "fgrasp/2", "object_id": "{stored}", "n_samples": 20, '
               f'"{field}": {text}}}').encode()
    body = one_error(session, f"{PREFIX}/plan", payload)
    assert (body["code"], body["field"]) == ("invalid", field)


def test_hold_scores_given_grasps_and_refuses_an_empty_list(client, session, stored):
    planned = client.plan(object_id=stored, n_samples=300, top_k=3, seed=5)
    reply = client.hold(planned["grasps"], object_id=stored, object_mass=0.3)
    validate("hold-reply", reply)
    assert len(reply["grasps"]) == 3
    heavy = client.hold(planned["grasps"], object_id=stored, object_mass=0.6)
    assert [g["hold"] for g in heavy["grasps"]] == pytest.approx(
        [g["hold"] / 2 for g in reply["grasps"]], rel=1e-5)
    body = one_error(session, f"{PREFIX}/hold",
                     dumps({"version": "fgrasp/2", "object_id": stored, "grasps": []}))
    assert (body["code"], body["field"]) == ("invalid", "grasps")
    body = one_error(session, f"{PREFIX}/hold",
                     dumps({"version": "fgrasp/2", "object_id": stored,
                            "grasps": [{"pose": 3}]}))
    assert body["code"] == "invalid"
    assert body["field"].startswith("grasps[0]")
    assert client.health()["served"]["hold"] >= 2  # and the service keeps serving


def test_oversized_payload(session):
    body = one_error(session, f"{PREFIX}/plan", b"ply\n" + b"\0" * 3_100_000, doc())
    assert (body["code"], body["reason"]) == ("too_large", "bytes")


def test_too_many_faces_and_samples(session, mug):
    big = trimesh.creation.icosphere(subdivisions=6, radius=0.04)  # 81920 faces
    body = one_error(session, f"{PREFIX}/plan", FrictionMesh.uniform(big, 0.4).to_ply(), doc())
    assert (body["code"], body["field"], body["reason"]) == ("too_large", "mesh", "faces")
    body = one_error(session, f"{PREFIX}/plan", doc(object_id="mug", n_samples=70000))
    assert (body["code"], body["field"]) == ("too_large", "n_samples")


def test_not_a_ply(session):
    body = one_error(session, f"{PREFIX}/objects/x", b"hello, not a mesh", doc(op="put"))
    assert (body["code"], body["field"]) == ("malformed", "mesh")


def test_not_found(session):
    body = one_error(session, f"{PREFIX}/plan", doc(object_id="no-such-object"))
    assert (body["code"], body["field"]) == ("not_found", "object_id")
    body = one_error(session, f"{PREFIX}/objects/no-such-object")
    assert body["code"] == "not_found"


def test_timeout(session, stored):
    body = one_error(session, f"{PREFIX}/plan", doc(object_id=stored, n_samples=2000,
                                                    deadline_ms=1))
    assert (body["code"], body["field"]) == ("timeout", "deadline_ms")


def test_busy_when_the_queue_is_full(session, stored, client):
    # capacity is 2 workers + 2 queued: 10 slow requests at once must see busy answers
    handlers = [session.get(f"{PREFIX}/plan", payload=doc(object_id=stored, n_samples=3000),
                            timeout=60) for _ in range(10)]
    codes = []
    for h in handlers:
        replies = list(h)
        assert len(replies) == 1
        r = replies[0]
        codes.append("ok" if r.ok is not None else json.loads(r.err.payload.to_bytes())["code"])
    assert codes.count("busy") >= 4
    assert codes.count("ok") >= 2
    assert set(codes) <= {"ok", "busy"}
    assert client.health()["queue_depth"] == 0


def test_internal_when_a_worker_dies(session, stored, client):
    pids = client.health()["worker_pids"]
    assert len(pids) == 2
    h = session.get(f"{PREFIX}/plan", payload=doc(object_id=stored, n_samples=60000),
                    timeout=60)
    time.sleep(0.5)
    for pid in pids:  # the service's own worker processes, started by this test's replica
        os.kill(pid, signal.SIGKILL)
    replies = list(h)
    assert len(replies) == 1
    body = json.loads(replies[0].err.payload.to_bytes())
    assert (body["code"], body["reason"]) == ("internal", "worker_died")
    # the service lives on with new workers
    r = client.plan(object_id=stored, n_samples=50, top_k=1)
    assert r["friction_mode"] == "estimated"
    assert set(client.health()["worker_pids"]).isdisjoint(pids)


def test_service_keeps_serving_after_bad_requests(client, replica):
    h = client.health()
    assert h["failed"]["plan"] >= 5
    assert replica.proc.poll() is None


# ------------------------------------------------------------------ load and keys

def test_plain_get_gets_exactly_one_answer(session, stored):
    for target in (None, "ALL"):
        import zenoh

        kw = {} if target is None else {"target": zenoh.QueryTarget.ALL}
        replies = raw_get(session, f"{PREFIX}/plan", doc(object_id=stored, n_samples=50), **kw)
        assert len(replies) == 1
        assert replies[0][0] == "ok"
        assert replies[0][3] == "application/json;fgrasp/1/plan-reply"


def test_eight_clients_fifty_requests_each(replica, stored):
    """8 sessions x 50 requests (health, and every 10th a small plan): exactly one reply
    each, carrying the request's own id."""
    import zenoh

    from grasp_service.client import client_config

    results: dict[str, list] = {}
    errors: list = []

    def run(ci):
        s = zenoh.open(client_config([replica.endpoint]))
        try:
            time.sleep(0.2)
            for i in range(50):
                rid = f"c{ci}-{i}"
                if i % 10 == 9:
                    key, payload = f"{PREFIX}/replica/{replica.id}/plan", doc(
                        object_id=stored, n_samples=20, top_k=1, request_id=rid)
                else:
                    key, payload = f"{PREFIX}/replica/{replica.id}/health", doc(request_id=rid)
                got = []
                for r in s.get(key, payload=payload, timeout=30):
                    if r.ok is not None:
                        got.append(json.loads(r.ok.payload.to_bytes()))
                    else:
                        got.append(json.loads(r.err.payload.to_bytes()))
                results[rid] = got
        except Exception as exc:  # surfaced below
            errors.append(exc)
        finally:
            s.close()

    threads = [threading.Thread(target=run, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors
    assert len(results) == 400
    for rid, got in results.items():
        assert len(got) == 1, (rid, got)
        assert got[0]["request_id"] == rid
        assert got[0].get("code") in (None, "busy")  # a plan may meet a full queue
    oks = sum(1 for g in results.values() if "code" not in g[0])
    assert oks >= 360


# ------------------------------------------------------------------ restart

def test_stored_object_survives_restart_and_stop_answers_unavailable(tmp_path, mug):
    import zenoh

    from grasp_service.client import client_config

    prefix = f"test/{uuid.uuid4().hex[:8]}"
    data = tmp_path / "data"
    r1 = Replica(tmp_path, prefix, workers=1, data_dir=data)
    try:
        with GraspClient(prefix=prefix, connect=[r1.endpoint], timeout=30) as c:
            c.put_object("kept", mug)
        s = zenoh.open(client_config([r1.endpoint]))
        try:
            time.sleep(0.3)
            h = s.get(f"{prefix}/plan", payload=doc(object_id="kept", n_samples=50000),
                      timeout=30)
            time.sleep(0.5)
            r1.proc.send_signal(signal.SIGTERM)
            replies = list(h)
        finally:
            s.close()
        assert len(replies) == 1
        body = json.loads(replies[0].err.payload.to_bytes())
        assert body["code"] == "unavailable"
        assert r1.proc.wait(20) == 0
        stopped = json.loads(r1.proc.stdout.readline())
        assert stopped["event"] == "stopped"
    finally:
        r1.stop()
    r2 = Replica(tmp_path, prefix, workers=1, data_dir=data)
    try:
        with GraspClient(prefix=prefix, connect=[r2.endpoint], timeout=30) as c:
            assert [o["id"] for o in c.objects()] == ["kept"]
            assert c.get_object_bytes("kept").data == mug.to_ply()
            assert c.plan(object_id="kept", n_samples=50, top_k=1)["object_id"] == "kept"
    finally:
        r2.stop()


# ------------------------------------------------------------------ commands and config

def test_serve_and_compare_are_fgrasp_commands():
    from fgrasp_app.cli import build_parser
    from grasp_service.service_commands import run_compare, run_serve

    args = build_parser().parse_args(["serve", "--prefix", "a/b", "--workers", "3",
                                      "--listen", "tcp/127.0.0.1:1", "--max-faces", "10"])
    assert args.func is run_serve
    assert (args.prefix, args.workers, args.listen, args.max_faces) == \
        ("a/b", 3, ["tcp/127.0.0.1:1"], 10)
    args = build_parser().parse_args(["compare", "m.ply", "--uniform", "0.4", "--lcb", "1"])
    assert args.func is run_compare
    assert (args.uniform, args.lcb) == (0.4, 1.0)


def test_bad_service_configuration(tmp_path, capsys):
    from grasp_service.service_commands import main
    from grasp_service.service_config import ServiceConfig

    with pytest.raises(ValueError, match="without wildcards"):
        ServiceConfig(prefix="a/*")
    with pytest.raises(ValueError, match="workers: must be >= 1"):
        ServiceConfig(workers=0)
    with pytest.raises(ValueError, match="replica_id"):
        ServiceConfig(replica_id="a/b")
    with pytest.raises(ValueError, match="threads_per_worker"):
        ServiceConfig(threads_per_worker=0)
    assert main(["serve", "--config", str(tmp_path / "none.json5")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["serve", "--max-faces", "0", "--data-dir", str(tmp_path)]) == 2
    assert "--max-faces: must be > 0" in capsys.readouterr().err


def test_serve_on_a_taken_port_fails_cleanly(replica, tmp_path, capsys):
    from grasp_service.service_commands import main

    assert main(["serve", "--listen", replica.endpoint, "--prefix", "x/y", "--workers", "1",
                 "--data-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"cannot listen on {replica.endpoint}: the port is in use" in err
    assert ".rs" not in err


def test_next_stroke_round_trip_matches_in_process(client, session):
    from friction_model import estimate_friction
    from friction_model.stroke_planning import plan_stroke

    cloud, trace = friction_scene()
    est, _ = estimate_friction(cloud, trace, seed=0)
    local = plan_stroke(est, touched_xyz=trace.contact_xyz, seed=3).to_dict()
    remote = client.next_stroke(est, touched_xyz=trace.contact_xyz, seed=3)
    np.testing.assert_allclose(remote["start"], local["start"], atol=1e-9)
    np.testing.assert_allclose(remote["end"], local["end"], atol=1e-9)
    assert remote["up"] == local["up"]
    # earlier strokes travel too (they turn the next one), and give the same answer
    strokes = [[trace.contact_xyz[0], trace.contact_xyz[-1]]]
    local = plan_stroke(est, touched_xyz=trace.contact_xyz, strokes=strokes, seed=3).to_dict()
    remote = client.next_stroke(est, touched_xyz=trace.contact_xyz, strokes=strokes, seed=3)
    np.testing.assert_allclose(remote["start"], local["start"], atol=1e-9)
    # no cloud attached: a schema error naming the cloud; the service keeps serving
    err = one_error(session, f"{PREFIX}/next_stroke", doc(seed=0))
    assert err["code"] == "schema"
    assert err["field"] == "cloud"
    assert client.health()["served"]["next_stroke"] >= 1


def test_next_stroke_on_a_cup_with_no_flat_top_is_a_side_stroke(client):
    """The service plans as ``fgrasp explore --active`` does: a cup (curved, open, no
    flat top) gets a stroke on the side facing the robot's base, not an error."""
    from dataclasses import replace

    from fgrasp_core.checks import InputError
    from friction_model.face_strokes import propose_stroke
    from friction_model.params import PLANNER
    from friction_model.stroke_planning import plan_stroke
    from tests.friction_model.friction_scenes import cup_estimate

    cup = cup_estimate()
    with pytest.raises(InputError, match="fits on the object's top surface"):
        propose_stroke(cup, replace(PLANNER, n_candidates=256), seed=0)
    remote = client.next_stroke(cup, seed=0, n_candidates=256)
    assert abs(remote["up"][2]) < 1e-9                          # a side face
    assert np.dot(remote["up"], [-1.0, 0.0, 0.0]) > 0.95        # looking at the base
    for end in (remote["start"], remote["end"]):
        assert np.hypot(end[0] - 0.5, end[1]) == pytest.approx(0.042, abs=0.003)
    local = plan_stroke(cup, replace(PLANNER, n_candidates=256), seed=0).to_dict()
    np.testing.assert_allclose(remote["start"], local["start"], atol=1e-9)
    np.testing.assert_allclose(remote["end"], local["end"], atol=1e-9)
    # a stroke the robot refused: the service keeps off its ends, as the planner does
    from friction_model.params import SIDE

    ends = np.array([remote["start"], remote["end"]]) - SIDE.side_offset * np.array(remote["up"])
    again = client.next_stroke(cup, seed=0, n_candidates=256, refused=[(ends, remote["up"])])
    for end in (again["start"], again["end"]):
        assert np.linalg.norm(ends - end, axis=1).min() > SIDE.side_avoid
    local = plan_stroke(cup, replace(PLANNER, n_candidates=256), seed=0,
                        refused=[(ends, np.array(remote["up"]))]).to_dict()
    np.testing.assert_allclose(again["start"], local["start"], atol=1e-9)
    with pytest.raises(InputError,
                       match=r"refused\[0\]\.ends: expected \(2, 3\) array, got \(3, 3\)"):
        client.next_stroke(cup, refused=[(np.zeros((3, 3)), None)])
