"""``fgrasp serve --ros2`` end to end, called the way an rmw_zenoh client calls it.

The replica runs as its own process (``python -m grasp_service.service_commands
serve --ros2``) on a free loopback port; the client is tests/.../rmw_client.py
(hand-written CDR and attachment, ALL_COMPLETE / NONE queries).
"""

import re
import time

import numpy as np
import pytest

from grasp_service.client import GraspClient
from grasp_service.planner import plan
from grasp_service.ros2.graph import data_key
from grasp_service.ros2.grasp_planning import SERVICE, error_codes
from grasp_service.ros2.typehash import rihs01

from ..test_service import Replica, _friction_scene, mug_mesh
from . import rmw_client as rc

pytestmark = pytest.mark.slow

DOMAIN, NAME = 7, "/lab/plan_grasps"
CODES = error_codes()
ROS = ["--ros2", "--ros-domain", str(DOMAIN), "--ros-name", NAME, "--ros-samples", "300",
       "--ros-top", "3", "--ros-frame", "panda_link0"]
GID = bytes(range(100, 116))


@pytest.fixture(scope="module")
def replica(tmp_path_factory):
    r = Replica(tmp_path_factory.mktemp("ros2"), "test/ros2", workers=1, extra=ROS)
    yield r
    r.stop()


@pytest.fixture(scope="module")
def session(replica):
    """A zenoh peer, as an rmw_zenoh node's session is, connected to the replica."""
    import zenoh

    from fgrasp_core.zenoh import zenoh_config

    s = zenoh.open(zenoh_config(mode="peer", listen=[], connect=[replica.endpoint]))
    time.sleep(0.5)
    try:
        yield s
    finally:
        s.close()


@pytest.fixture(scope="module")
def key(replica):
    k = data_key(DOMAIN, NAME, SERVICE, rihs01(SERVICE))
    assert replica.ready["ros2"]["key"] == k
    return k


@pytest.fixture(scope="module")
def stored(replica):
    with GraspClient(prefix="test/ros2", connect=[replica.endpoint], timeout=30) as c:
        c.put_object("mug", mug_mesh())
    return "mug"


def one_reply(session, key, request, seq, **kw):
    replies = rc.call(session, key, request, seq, GID, **kw)
    assert len(replies) == 1, replies
    return replies[0]


def test_graph_tokens(session, replica):
    tokens = sorted(str(r.ok.key_expr) for r in
                    session.liveliness().get(f"@ros2_lv/{DOMAIN}/**", timeout=3) if r.ok)
    assert len(tokens) == 3, tokens
    h = rihs01(SERVICE)
    zid = r"[0-9a-f]+"
    assert re.fullmatch(rf"@ros2_lv/7/{zid}/0/0/NN/%/%/friction_grasp", tokens[0])
    assert re.fullmatch(rf"@ros2_lv/7/{zid}/0/1/SS/%/%/friction_grasp/%lab%plan_grasps/"
                        rf"moveit_msgs::srv::dds_::GraspPlanning_/{h}/::,10:,:,:,,", tokens[1])
    assert re.fullmatch(rf"@ros2_lv/7/{zid}/0/2/MP/%/%/friction_grasp/"
                        rf"%lab%plan_grasps%friction_map/sensor_msgs::msg::dds_::PointCloud2_/"
                        rf"{rihs01('sensor_msgs/msg/PointCloud2')}/:1:,1:,:,:,,", tokens[2])


def test_round_trip_echoes_sequence_and_gid(session, key, stored):
    t0 = time.time_ns()
    kind, payload, att, reply_key = one_reply(session, key, rc.grasp_planning_request("mug"), 41)
    t1 = time.time_ns()
    assert kind == "ok"
    assert reply_key == key
    seq, ts, gid = rc.read_attachment(att)
    assert (seq, gid) == (41, GID)
    assert t0 <= ts <= t1  # the server's own timestamp, taken when it answered
    resp = rc.read_response(payload)
    assert resp["error_code"]["val"] == CODES["SUCCESS"], resp["error_code"]
    ref = plan(mug_mesh(), friction="estimated", n_samples=300, top_k=3, seed=0,
               support_z=0.0)
    assert [g["grasp_quality"] for g in resp["grasps"]] == [g.quality for g in ref.grasps]
    assert {g["grasp_pose"]["header"]["frame_id"] for g in resp["grasps"]} == {"world"}


def test_bad_requests_get_answers_and_the_server_keeps_serving(session, key, stored):
    good = rc.grasp_planning_request("mug")
    huge = bytearray(good)
    huge[4:8] = (2**32 - 1).to_bytes(4, "little")
    cloud = rc.Writer()
    cloud.string("not a request")
    for seq, payload in enumerate([b"", good[:37], bytes(huge), cloud.data()[:-1],
                                   b"\x00\x01\x00\x00" + b"\xff" * 64], start=100):
        kind, data, att, _ = one_reply(session, key, payload, seq)
        assert kind == "ok"
        assert rc.read_attachment(att)[0] == seq
        code = rc.read_response(data)["error_code"]
        assert code["val"] == CODES["COMMUNICATION_FAILURE"], code
        assert code["message"].startswith("request: payload:")
    kind, text, _, _ = one_reply(session, key, good, 1, attach=b"\x01\x02")
    assert kind == "err"
    assert "attachment: expected 33 bytes" in text
    kind, text, _, _ = one_reply(session, key, good, 1, attach=b"")
    assert kind == "err"
    code = rc.read_response(one_reply(session, key, rc.grasp_planning_request("cup"), 9)[1])
    assert code["error_code"]["val"] == CODES["INVALID_OBJECT_NAME"]
    kind, data, _, _ = one_reply(session, key, good, 200)
    assert rc.read_response(data)["error_code"]["val"] == CODES["SUCCESS"]


def test_each_estimate_is_published_as_a_point_cloud(session, replica):
    from friction_model.pointcloud import PointCloud

    cloud, trace = _friction_scene()
    got = []
    map_key = data_key(DOMAIN, NAME + "/friction_map", "sensor_msgs/msg/PointCloud2",
                       rihs01("sensor_msgs/msg/PointCloud2"))
    sub = session.declare_subscriber(map_key, lambda s: got.append(
        (s.payload.to_bytes(), None if s.attachment is None else s.attachment.to_bytes())))
    time.sleep(0.5)
    with GraspClient(prefix="test/ros2", connect=[replica.endpoint], timeout=120) as c:
        reply = c.estimate(cloud, trace, seed=0)
    deadline = time.time() + 10
    while not got and time.time() < deadline:
        time.sleep(0.1)
    sub.undeclare()
    assert len(got) == 1
    msg = rc.read_point_cloud2(got[0][0])
    seq, _, gid = rc.read_attachment(got[0][1])
    assert seq == 1
    assert len(gid) == 16
    assert msg["header"]["frame_id"] == "panda_link0"
    est = PointCloud.from_ply(reply.data)
    vals = np.frombuffer(msg["data"], dtype="<f4").reshape(-1, 5)
    assert len(vals) == len(est) == msg["width"]
    np.testing.assert_array_equal(vals[:, :3], est.xyz.astype(np.float32))
    np.testing.assert_array_equal(vals[:, 3], est.extra["mu"].astype(np.float32))
    np.testing.assert_array_equal(vals[:, 4], est.extra["mu_var"].astype(np.float32))


def test_ros_options_need_ros2(tmp_path, capsys):
    from grasp_service.service_commands import main

    assert main(["serve", "--ros-domain", "3", "--data-dir", str(tmp_path)]) == 2
    assert "--ros-domain needs --ros2" in capsys.readouterr().err
    assert main(["serve", "--ros2", "--ros-name", "no spaces", "--data-dir",
                 str(tmp_path)]) == 2
    assert "is not a ROS name" in capsys.readouterr().err
