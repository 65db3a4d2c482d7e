"""The ``--ros2`` options of ``fgrasp serve`` and the settings they make."""

from __future__ import annotations

import os

from fgrasp_core.errors import InputError

__all__ = ["add_ros2_args", "ros2_settings", "ZENOH_OVERRIDES"]

#: What the bridge needs of the zenoh session: timestamps on samples, for the
#: transient-local friction-map cache (rmw_zenoh's own session config enables it too).
ZENOH_OVERRIDES = (("timestamping/enabled", "true"),)

_OPTIONS = ("ros_domain", "ros_name", "ros_node", "ros_distro", "ros_friction",
            "ros_fallback_mu", "ros_frame", "ros_samples", "ros_top", "ros_seed",
            "ros_tcp_offset", "ros_grasp_force", "ros_rank", "ros_density")


def add_ros2_args(p) -> None:
    """Add ``--ros2`` and the ``--ros-*`` options to the ``serve`` parser."""
    g = p.add_argument_group("ROS 2 (rmw_zenoh) front end; see docs/ros2.md")
    g.add_argument("--ros2", action="store_true",
                   help="also serve moveit_msgs/srv/GraspPlanning and publish friction maps "
                        "as sensor_msgs/PointCloud2, the way rmw_zenoh does (no ROS needed)")
    g.add_argument("--ros-domain", type=int, default=None, metavar="ID",
                   help="ROS domain id (default $ROS_DOMAIN_ID, else 0)")
    g.add_argument("--ros-name", default=None, metavar="NAME",
                   help="service name (default /friction_grasp/plan_grasps); maps go on "
                        "NAME/friction_map")
    g.add_argument("--ros-node", default=None, metavar="NODE",
                   help="node name in the ROS graph (default friction_grasp)")
    g.add_argument("--ros-distro", default=None, choices=("jazzy", "humble"),
                   help="interface definitions and key format: jazzy (also Kilted, Rolling; "
                        "default) or humble")
    g.add_argument("--ros-friction", default=None, metavar="MODE",
                   help="how stored friction maps are used: estimated (default), lcb:<k>, "
                        "or uniform:<mu> to ignore them")
    g.add_argument("--ros-fallback-mu", type=float, default=None, metavar="MU",
                   help="uniform friction for a target mesh with no stored map (default: "
                        "refuse it with INVALID_OBJECT_NAME)")
    g.add_argument("--ros-frame", default=None, metavar="FRAME",
                   help="frame of stored objects and friction maps (default world)")
    g.add_argument("--ros-samples", type=int, default=None, metavar="N",
                   help="candidates sampled per request (default 1000)")
    g.add_argument("--ros-top", type=int, default=None, metavar="K",
                   help="grasps returned per request (default 10)")
    g.add_argument("--ros-seed", type=int, default=None, help="sampler seed (default 0)")
    g.add_argument("--ros-tcp-offset", type=float, default=None, metavar="M",
                   help="grasp_pose frame to fingertip centre along the approach (default "
                        "0.1034 m: panda_hand)")
    g.add_argument("--ros-grasp-force", type=float, default=None, metavar="N",
                   help="finger effort, max_contact_force and the hold margin's grip force "
                        "in newtons (default 20)")
    g.add_argument("--ros-rank", default=None, choices=("quality", "hold", "p_hold"),
                   help="what grasps are ranked by and grasp_quality carries: Ferrari-Canny "
                        "quality (default), the hold margin, or p_hold")
    g.add_argument("--ros-density", type=float, default=None, metavar="KG_M3",
                   help="density for the object's mass in the hold margin (mesh volume x "
                        "density; default 1000)")


def ros2_settings(args, *, max_faces: int | None = None):
    """Return the Ros2Settings of ``fgrasp serve`` arguments, or None without ``--ros2``.

    Raises
    ------
    InputError
        A ``--ros-*`` option without ``--ros2``, or a value out of range.
    """
    given = [o for o in _OPTIONS if getattr(args, o, None) is not None]
    if not getattr(args, "ros2", False):
        if given:
            raise InputError(f"--{given[0].replace('_', '-')} needs --ros2", field=given[0],
                             code="format")
        return None
    from .grasp_planning import Ros2Settings

    kw = {}
    names = {"ros_domain": "domain", "ros_name": "name", "ros_node": "node",
             "ros_distro": "distro", "ros_friction": "friction",
             "ros_fallback_mu": "fallback_mu", "ros_frame": "frame", "ros_samples": "n_samples",
             "ros_top": "top_k", "ros_seed": "seed", "ros_tcp_offset": "tcp_offset",
             "ros_grasp_force": "grasp_force", "ros_rank": "rank", "ros_density": "density"}
    for option, field in names.items():
        value = getattr(args, option, None)
        if value is not None:
            kw[field] = value
    if "domain" not in kw:
        env = os.environ.get("ROS_DOMAIN_ID", "").strip()
        try:
            kw["domain"] = int(env) if env else 0
        except ValueError:
            raise InputError(f"ROS_DOMAIN_ID={env!r} is not an integer; unset it or pass "
                             f"--ros-domain", field="ros_domain", code="format") from None
    for field, label in (("n_samples", "--ros-samples"), ("top_k", "--ros-top")):
        if field in kw and kw[field] < 1:
            raise InputError(f"{label}: must be >= 1, got {kw[field]}", field=field,
                             code="range")
    if max_faces is not None:
        kw["max_faces"] = int(max_faces)
    return Ros2Settings(**kw)
