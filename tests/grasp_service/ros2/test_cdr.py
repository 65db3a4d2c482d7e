"""CDR through rosbags, checked against the hand-written coder of the test client."""

import struct

import numpy as np
import pytest

from grasp_service.ros2.cdr import CdrError, ros2_types
from grasp_service.ros2.grasp_planning import REQUEST
from tests.grasp_service.ros2 import rmw_client as rc

VERTS = [(0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.1)]
TRIS = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]


@pytest.fixture(scope="module")
def types():
    return ros2_types("jazzy")


def request_bytes() -> bytes:
    return rc.grasp_planning_request("mug", vertices=VERTS, triangles=TRIS,
                                     primitives=[(1, (0.05, 0.06, 0.07))],
                                     pose_xyz=(0.5, -0.25, 0.125), frame="base",
                                     support_surfaces=("table", "shelf"))


def test_hand_written_request_decodes_field_by_field(types):
    req = types.decode(request_bytes(), REQUEST)
    assert req.group_name == "hand"
    t = req.target
    assert (t.id, t.header.frame_id, t.operation) == ("mug", "base", 0)
    assert (t.pose.position.x, t.pose.position.y, t.pose.position.z) == (0.5, -0.25, 0.125)
    assert t.pose.orientation.w == 1.0
    assert [(p.x, p.y, p.z) for p in t.meshes[0].vertices] == VERTS
    assert [tuple(int(i) for i in tri.vertex_indices) for tri in t.meshes[0].triangles] == TRIS
    assert t.primitives[0].type == 1
    np.testing.assert_array_equal(t.primitives[0].dimensions, [0.05, 0.06, 0.07])
    assert len(t.mesh_poses) == len(t.primitive_poses) == 1
    assert req.support_surfaces == ["table", "shelf"]
    assert req.candidate_grasps == []
    assert req.movable_obstacles == []


def test_production_encoding_is_byte_identical(types):
    data = request_bytes()
    assert types.encode(types.decode(data, REQUEST), REQUEST) == data


def test_every_truncation_is_a_clean_error(types):
    data = request_bytes()
    for cut in range(len(data)):
        with pytest.raises(CdrError, match="payload: (empty|not the CDR of moveit_msgs/srv/"
                                           "GraspPlanning_Request)"):
            types.decode(data[:cut], REQUEST)


def test_huge_declared_lengths_are_refused_without_allocating(types):
    data = bytearray(request_bytes())
    # group_name's string length, then the mesh's triangle count, set to ~4 billion:
    # refused at once because the bytes left cannot hold them
    data[4:8] = struct.pack("<I", 0xFFFFFFF0)
    with pytest.raises(CdrError, match="Invalid string length 4294967280"):
        types.decode(bytes(data), REQUEST)
    ok = request_bytes()
    tri_count_at = ok.index(struct.pack("<I", len(TRIS)) + struct.pack("<3I", *TRIS[0]))
    bad = bytearray(ok)
    bad[tri_count_at:tri_count_at + 4] = struct.pack("<I", 0xFFFFFFFF)
    with pytest.raises(CdrError, match="Invalid sequence length 4294967295"):
        types.decode(bytes(bad), REQUEST)


def test_wrong_type_bad_header_and_noise(types):
    cloud = types.encode(types.new(
        "std_msgs/msg/Header", stamp=types.new("builtin_interfaces/msg/Time", sec=1, nanosec=2),
        frame_id="x" * 40), "std_msgs/msg/Header")
    with pytest.raises(CdrError, match="not the CDR of moveit_msgs/srv/GraspPlanning_Request"):
        types.decode(cloud, REQUEST)
    with pytest.raises(CdrError, match="encapsulation"):
        types.decode(b"\x00\x07\x00\x00" + request_bytes()[4:], REQUEST)
    with pytest.raises(CdrError, match="trailing|size mismatch"):
        types.decode(request_bytes() + bytes(64), REQUEST)
    rng = np.random.default_rng(1517)
    for _ in range(300):
        noise = b"\x00\x01\x00\x00" + rng.integers(0, 256, rng.integers(0, 400),
                                                   dtype=np.uint8).tobytes()
        try:
            types.decode(noise, REQUEST)
        except CdrError:
            pass  # the only exception allowed; a few noise strings may even decode
