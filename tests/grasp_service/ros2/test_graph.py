"""rmw_zenoh's naming: key expressions, liveliness tokens, QoS strings, GIDs, attachments."""

import struct

import pytest

from fgrasp_core.checks import InputError
from grasp_service.ros2.graph import (
    MAP_QOS,
    SERVICE_QOS,
    QoS,
    check_ros_name,
    data_key,
    dds_type_name,
    decode_attachment,
    encode_attachment,
    gid_of,
    liveliness_token,
)

HASH = "RIHS01_" + "ab" * 32


def test_qos_strings():
    # rmw_qos_profile_services_default, as seen in real rmw_zenoh tokens
    assert SERVICE_QOS.keyexpr() == "::,10:,:,:,,"
    assert MAP_QOS.keyexpr() == ":1:,1:,:,:,,"  # transient local, depth 1
    assert QoS(1, 2, 1, 42).keyexpr() == "::,:,:,:,,"  # rmw_zenoh's defaults: all empty
    assert QoS(2, 2, 2, 5).keyexpr() == "2::2,5:,:,:,,"


def test_data_key_and_type_names():
    assert dds_type_name("moveit_msgs/srv/GraspPlanning") == \
        "moveit_msgs::srv::dds_::GraspPlanning_"
    assert data_key(0, "/friction_grasp/plan_grasps", "moveit_msgs/srv/GraspPlanning", HASH) \
        == f"0/friction_grasp/plan_grasps/moveit_msgs::srv::dds_::GraspPlanning_/{HASH}"
    with pytest.raises(InputError, match="expected 'pkg/msg/Name' or 'pkg/srv/Name'"):
        dds_type_name("GraspPlanning")


def test_service_and_node_tokens():
    ss = liveliness_token(3, "a1b2", 0, 1, "SS", "friction_grasp",
                          name="/friction_grasp/plan_grasps",
                          type_name="moveit_msgs/srv/GraspPlanning", type_hash=HASH,
                          qos=SERVICE_QOS)
    assert ss == ("@ros2_lv/3/a1b2/0/1/SS/%/%/friction_grasp/%friction_grasp%plan_grasps/"
                  f"moveit_msgs::srv::dds_::GraspPlanning_/{HASH}/::,10:,:,:,,")
    assert len(ss.split("/")) == 13  # what rmw_zenoh's graph cache requires of an SS token
    nn = liveliness_token(3, "a1b2", 4, 4, "NN", "n", namespace="/lab")
    assert nn == "@ros2_lv/3/a1b2/4/4/NN/%/%lab/n"
    with pytest.raises(InputError, match="a MP token needs the name, type"):
        liveliness_token(0, "z", 0, 2, "MP", "n")
    with pytest.raises(InputError, match="entity kind 'XX'"):
        liveliness_token(0, "z", 0, 2, "XX", "n")


def test_gid_is_xxh3_128_low_half_first():
    # XXH3-128 of b"" is 99aa06d3014798d8 6001c324468d497f (high, low)
    assert gid_of("") == bytes.fromhex("7f498d4624c30160" "d8984701d306aa99")
    a, b = gid_of("@ros2_lv/0/z/0/1/SS/x"), gid_of("@ros2_lv/0/z/0/2/SS/x")
    assert len(a) == 16
    assert a != b


def test_attachment_layout_and_round_trip():
    gid = bytes(range(16))
    data = encode_attachment(42, gid, timestamp_ns=1_700_000_000_123_456_789)
    assert data == struct.pack("<qqB", 42, 1_700_000_000_123_456_789, 16) + gid
    att = decode_attachment(data)
    assert (att.sequence_number, att.source_timestamp_ns, att.gid) == \
        (42, 1_700_000_000_123_456_789, gid)


@pytest.mark.parametrize(("data", "match"), [
    (None, "attachment: missing"),
    (b"abc", "expected 33 bytes"),
    (struct.pack("<qqB", 1, 2, 17) + bytes(16), "not \\(int64, int64, 16 bytes\\)"),
    (struct.pack("<qqB", 1, 2, 15) + bytes(16), "the GID has 15 bytes, expected 16"),
    (struct.pack("<qqB", -1, 2, 16) + bytes(16), "negative sequence number -1"),
], ids=["none", "short", "length-17", "length-15", "negative"])
def test_bad_attachments(data, match):
    with pytest.raises(InputError, match=match):
        decode_attachment(data)
    with pytest.raises(InputError, match="gid: expected 16 bytes"):
        encode_attachment(1, b"short")


def test_ros_names():
    assert check_ros_name("/friction_grasp/plan_grasps") == "/friction_grasp/plan_grasps"
    assert check_ros_name("plan", namespace="/lab") == "/lab/plan"
    for bad in ("", "/a//b", "/1abc", "/a b", "/a/"):
        with pytest.raises(InputError, match="is not a ROS name"):
            check_ros_name(bad)
