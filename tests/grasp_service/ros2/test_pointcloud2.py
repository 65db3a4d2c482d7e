"""Friction maps as sensor_msgs/PointCloud2, read back by the hand-written decoder."""

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from grasp_service.ros2.cdr import ros2_types
from grasp_service.ros2.pointcloud2 import MAP_FIELDS, friction_cloud, friction_from_cloud

from . import rmw_client as rc


@pytest.fixture(scope="module")
def types():
    return ros2_types("jazzy")


def test_layout_and_values(types):
    rng = np.random.default_rng(7)
    xyz, mu, var = rng.random((50, 3)), rng.random(50), rng.random(50) / 10
    msg = friction_cloud(types, xyz, mu, var, frame_id="panda_link0", stamp_ns=3_000_000_007)
    out = rc.read_point_cloud2(types.encode(msg, "sensor_msgs/msg/PointCloud2"))
    assert out["header"] == {"sec": 3, "nanosec": 7, "frame_id": "panda_link0"}
    assert [f["name"] for f in out["fields"]] == list(MAP_FIELDS)
    assert [f["offset"] for f in out["fields"]] == [0, 4, 8, 12, 16]
    assert {f["datatype"] for f in out["fields"]} == {7}  # FLOAT32
    assert (out["height"], out["width"], out["point_step"], out["row_step"]) == (1, 50, 20, 1000)
    assert not out["is_bigendian"]
    assert out["is_dense"]
    vals = np.frombuffer(out["data"], dtype="<f4").reshape(50, 5)
    np.testing.assert_array_equal(vals, np.column_stack([xyz, mu, var]).astype(np.float32))
    back = friction_from_cloud(types.decode(types.encode(msg, "sensor_msgs/msg/PointCloud2"),
                                            "sensor_msgs/msg/PointCloud2"))
    for a, b in zip(back, (xyz, mu, var), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)


def test_non_finite_is_not_dense_and_bad_shapes(types):
    msg = friction_cloud(types, np.zeros((2, 3)), [0.5, np.nan], [0.0, 0.0])
    assert msg.is_dense is False
    with pytest.raises(InputError, match="2 points but 3 mu and 2 mu_var"):
        friction_cloud(types, np.zeros((2, 3)), [0.5, 0.1, 0.2], [0.0, 0.0])
    msg = friction_cloud(types, np.zeros((2, 3)), [0.5, 0.1], [0.0, 0.0])
    msg.fields.pop()
    with pytest.raises(InputError, match="no float32 field\\(s\\) mu_var"):
        friction_from_cloud(msg)
