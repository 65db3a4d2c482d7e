"""ROS 2 over rmw_zenoh, with no ROS installation: a ``moveit_msgs/srv/GraspPlanning``
server and a ``sensor_msgs/PointCloud2`` friction-map publisher that ROS 2 nodes
using rmw_zenoh see and call like any other (``fgrasp serve --ros2``; docs/ros2.md).

Modules: ``msgdefs`` (the bundled .msg/.srv definitions), ``typehash`` (REP-2011
RIHS01 hashes), ``graph`` (rmw_zenoh's key expressions, liveliness tokens, GIDs,
attachments), ``cdr`` (CDR through rosbags), ``pointcloud2`` (friction maps),
``grasp_planning`` (one request planned, in a worker), ``server`` (the bridge on a
running GraspService), ``commands`` (the ``--ros-*`` options).
"""

from fgrasp_core.lazy import lazy_exports

# Each public name -> the module defining it, imported on first use (fgrasp_core.lazy):
# ``import grasp_service.ros2`` loads none of them.
_WHERE = {
    "SERVICE": ".grasp_planning",
    "DISTROS": ".msgdefs",
    "Ros2Settings": ".grasp_planning",
    "Ros2Bridge": ".server",
    "answer_request": ".grasp_planning",
    "error_codes": ".grasp_planning",
    "data_key": ".graph",
    "decode_attachment": ".graph",
    "encode_attachment": ".graph",
    "gid_of": ".graph",
    "liveliness_token": ".graph",
    "load_library": ".msgdefs",
    "rihs01": ".typehash",
    "type_hash_for": ".typehash",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
