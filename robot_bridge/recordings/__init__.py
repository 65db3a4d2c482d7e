"""Recorded data in: strokes and clouds from rosbag2 recordings, clouds from RGB-D images.

Nothing here needs a ROS installation: bags are read with the ``rosbags``
library, images with open3d. Names load lazily (rosbags and open3d are heavy).
"""

from importlib import import_module

__all__ = ["trace_from_bag", "BagTrace", "cloud_from_bag", "BagCloud", "decode_pointcloud2",
           "cloud_from_rgbd", "RgbdView", "Intrinsics", "read_intrinsics", "read_extrinsics",
           "TfTree", "open_bag", "read_topic", "read_tf"]

_WHERE = {
    "trace_from_bag": "bag_trace", "BagTrace": "bag_trace",
    "cloud_from_bag": "bag_cloud", "BagCloud": "bag_cloud", "decode_pointcloud2": "bag_cloud",
    "cloud_from_rgbd": "rgbd", "RgbdView": "rgbd", "Intrinsics": "rgbd",
    "read_intrinsics": "rgbd", "read_extrinsics": "rgbd",
    "TfTree": "bags", "open_bag": "bags", "read_topic": "bags", "read_tf": "bags",
}


def __getattr__(name):
    if name in _WHERE:
        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module 'robot_bridge.recordings' has no attribute {name!r}")
