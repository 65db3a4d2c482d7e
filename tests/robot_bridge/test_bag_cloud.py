"""Clouds from PointCloud2 messages in rosbag2 recordings (written by rosbags)."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgrasp_app.cli import main
from fgrasp_core.checks import InputError
from friction_model.pointcloud import read_cloud
from robot_bridge.recordings.bag_cloud import cloud_from_bag, decode_pointcloud2
from tests.robot_bridge.bag_fixtures import pointcloud2, typestore, write_cloud_bag

pytest.importorskip("rosbags")


def _scene(seed=7, n=200):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-0.2, 0.2, size=(n, 3)) + [0.0, 0.0, 0.8]
    rgb = rng.integers(0, 256, size=(n, 3)) / 255.0
    return xyz, rgb


def _camera_pose():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [-150, 5, 80], degrees=True).as_matrix()
    T[:3, 3] = [0.3, -0.5, 0.6]
    return T


def test_decode_packed_rgb_and_drop_nan_points():
    xyz, rgb = _scene()
    cloud = decode_pointcloud2(pointcloud2(typestore(), xyz, rgb, frame="cam", t=1.0,
                                           nan_rows=7))
    assert len(cloud) == len(xyz)
    np.testing.assert_allclose(cloud.xyz, xyz, atol=1e-6)  # float32 on the wire
    np.testing.assert_array_equal(np.rint(cloud.rgb * 255), np.rint(rgb * 255))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_cloud_into_the_base_frame_by_tf(tmp_path, storage):
    xyz, rgb = _scene()
    T = _camera_pose()
    bag = tmp_path / "cam"
    write_cloud_bag(bag, xyz, rgb, storage=storage, base_from_camera=T)
    r = cloud_from_bag(bag, topic="/camera/depth/points", index=1, base_frame="base")
    assert (r.frame, r.source_frame, r.index, r.messages) == ("base", "camera_optical", 1, 2)
    expected = (xyz + [0.0, 0.0, 0.01]) @ T[:3, :3].T + T[:3, 3]  # message 1 is shifted 1 cm
    np.testing.assert_allclose(r.cloud.xyz, expected, atol=1e-6)
    own = cloud_from_bag(bag, topic="camera/depth/points", index=-2)
    assert own.frame == "camera_optical"
    assert own.index == 0
    np.testing.assert_allclose(own.cloud.xyz, xyz, atol=1e-6)


def test_bad_clouds(tmp_path):
    xyz, rgb = _scene()
    bag = tmp_path / "cam"
    write_cloud_bag(bag, xyz, rgb)
    with pytest.raises(InputError, match="no topic '/points'; the bag has /camera/depth/points"):
        cloud_from_bag(bag, topic="/points")
    with pytest.raises(InputError, match="--index 5 but '/camera/depth/points' holds 2"):
        cloud_from_bag(bag, topic="/camera/depth/points", index=5)
    with pytest.raises(InputError, match="no /tf or /tf_static topic"):
        cloud_from_bag(bag, topic="/camera/depth/points", base_frame="base")
    msg = pointcloud2(typestore(), xyz, rgb, frame="cam", t=1.0)
    msg.fields = msg.fields[:3]
    with pytest.raises(InputError, match="no colour .* it has x, y, z"):
        decode_pointcloud2(msg)
    msg = pointcloud2(typestore(), xyz, rgb, frame="cam", t=1.0)
    msg.data = msg.data[:-32]
    with pytest.raises(InputError, match="data bytes for height 1"):
        decode_pointcloud2(msg)


def test_command_writes_ply(tmp_path, capsys):
    xyz, rgb = _scene()
    bag = tmp_path / "cam"
    write_cloud_bag(bag, xyz, rgb, storage="mcap", base_from_camera=_camera_pose())
    out = tmp_path / "cloud.ply"
    argv = ["cloud", "from-bag", str(bag), "--topic", "/camera/depth/points", "--base-frame",
            "base", "-o", str(out), "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["points"] == len(read_cloud(str(out))) == len(xyz)
    assert main(argv) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    missing = tmp_path / "other.ply"
    assert main(["cloud", "from-bag", str(bag), "--topic", "/nope", "-o", str(missing)]) == 2
    assert "no topic '/nope'" in capsys.readouterr().err
    assert not missing.exists()
