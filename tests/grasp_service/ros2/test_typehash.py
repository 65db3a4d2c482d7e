"""RIHS01 type hashes (REP-2011) against hashes a ROS 2 build publishes."""

import pytest

from fgrasp_core.checks import InputError
from grasp_service.ros2.msgdefs import InterfaceLibrary, _bundled_texts, load_library, parse_msg
from grasp_service.ros2.typehash import (
    NO_TYPE_HASH,
    field_type_id,
    rihs01,
    type_description,
    type_hash_for,
)

# std_srvs as shipped by ROS 2 (common_interfaces), comments included
TRIGGER = ("---\nbool success   # indicate successful run of triggered service\n"
           "string message # informational, e.g. for error messages\n")
SET_BOOL = "bool data # e.g. for hardware enabling / disabling\n" + TRIGGER

# Published by ROS 2 Jazzy builds (ros2 topic info -v, rmw_zenoh key expressions)
KNOWN = {
    "std_msgs/msg/String": "df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "std_msgs/msg/Header": "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    "builtin_interfaces/msg/Time":
        "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
    "sensor_msgs/msg/PointCloud2":
        "9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
    "std_srvs/srv/Trigger": "eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f",
    "std_srvs/srv/Trigger_Request":
        "d010825374ce8918e72bfd826c82603e60f45419e932ea976f807b74a863a199",
    "std_srvs/srv/SetBool": "abe9e4bb6b41b40e6789712c00ec8871923e089af3f667a79992a428cff2da0a",
}


@pytest.fixture(scope="module")
def lib():
    texts = _bundled_texts("jazzy")
    texts.update({"std_msgs/msg/String": "string data", "std_srvs/srv/Trigger": TRIGGER,
                  "std_srvs/srv/SetBool": SET_BOOL})
    return InterfaceLibrary(texts)


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_reproduces_published_hashes(lib, name):
    # services cover the request / response / event construction, the empty request
    # its placeholder member, and the event's char[16] client_gid rosidl's char -> uint8
    assert rihs01(name, lib) == "RIHS01_" + KNOWN[name]


def test_bundled_messages_agree_with_rosbags():
    from rosbags.typesys import Stores, get_typestore

    jazzy = get_typestore(Stores.ROS2_JAZZY)
    lib = load_library("jazzy")
    checked = 0
    for name, md in lib.messages.items():
        if name not in jazzy.types:
            continue
        if any(f.type.base == "char" for f in md.fields):
            # rosbags hashes .msg 'char' as FIELD_TYPE_CHAR; rosidl maps it to uint8,
            # which the published std_srvs hashes above confirm
            assert rihs01(name, lib) != jazzy.hash_rihs01(name)
            continue
        assert rihs01(name, lib) == jazzy.hash_rihs01(name), name
        checked += 1
    assert checked >= 15  # the bundled common_interfaces files equal Jazzy's


def test_moveit_hashes_follow_their_definitions():
    jazzy, humble = load_library("jazzy"), load_library("humble")
    h = rihs01("moveit_msgs/srv/GraspPlanning", jazzy)
    assert h.startswith("RIHS01_")
    assert len(h) == 7 + 64
    # Humble's MoveItErrorCodes lacks message/source: a different type, a different hash
    assert rihs01("moveit_msgs/srv/GraspPlanning", humble) != h
    assert type_hash_for("moveit_msgs/srv/GraspPlanning", "jazzy") == h
    assert type_hash_for("moveit_msgs/srv/GraspPlanning", "humble") == NO_TYPE_HASH
    desc = type_description("moveit_msgs/srv/GraspPlanning", jazzy)
    names = [t["type_name"] for t in desc["referenced_type_descriptions"]]
    assert names == sorted(names)
    assert "moveit_msgs/srv/GraspPlanning_Event" in names
    assert "service_msgs/msg/ServiceEventInfo" in names
    assert "object_recognition_msgs/msg/ObjectType" in names


def test_defaults_and_constants_are_not_hashed():
    a = InterfaceLibrary({"p/msg/A": "float64 w 1.0\nint32 K=3\nstring s 'x#y'"})
    b = InterfaceLibrary({"p/msg/A": "float64 w\nstring s"})
    assert rihs01("p/msg/A", a) == rihs01("p/msg/A", b)
    assert a.get("p/msg/A").constant("K") == "3"
    c = InterfaceLibrary({"p/msg/A": "float32 w\nstring s"})
    assert rihs01("p/msg/A", c) != rihs01("p/msg/A", b)


@pytest.mark.parametrize(("line", "type_id", "capacity", "string_capacity"), [
    ("float64[4] coef", 59, 4, 0),
    ("uint8[] data", 147, 0, 0),
    ("float64[<=3] dimensions", 107, 3, 0),
    ("string<=5[<=3] names", 117, 3, 5),
    ("byte operation", 16, 0, 0),
    ("char c", 3, 0, 0),
    ("bool b", 15, 0, 0),
    ("geometry_msgs/Point[] points", 145, 0, 0),
])
def test_field_type_ids(line, type_id, capacity, string_capacity):
    md = parse_msg(line, "p/msg/T")
    f = md.fields[0]
    assert field_type_id(f.type) == type_id
    lib = InterfaceLibrary({"p/msg/T": line, "geometry_msgs/msg/Point":
                            "float64 x\nfloat64 y\nfloat64 z"})
    t = type_description("p/msg/T", lib)["type_description"]["fields"][0]["type"]
    assert (t["capacity"], t["string_capacity"]) == (capacity, string_capacity)


def test_definition_errors_name_the_place():
    with pytest.raises(InputError, match=r"p/msg/T line 2: expected '<type> <field_name>"):
        parse_msg("int32 a\nint32\n", "p/msg/T")
    with pytest.raises(InputError, match="only strings take a bound"):
        parse_msg("int32<=3 a", "p/msg/T")
    with pytest.raises(InputError, match="exactly one '---'"):
        InterfaceLibrary({"p/srv/S": "int32 a"})
    with pytest.raises(InputError, match="uses q/msg/Missing, which is not among"):
        InterfaceLibrary({"p/msg/T": "q/Missing m"})
    with pytest.raises(InputError, match="unknown interface type 'p/msg/Nope'"):
        rihs01("p/msg/Nope", InterfaceLibrary({"p/msg/T": "int32 a"}))
    with pytest.raises(InputError, match="ROS 2 distribution 'iron'"):
        load_library("iron")
