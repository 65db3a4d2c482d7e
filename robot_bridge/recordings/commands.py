"""``fgrasp trace from-bag``, ``fgrasp cloud from-bag`` and ``fgrasp cloud from-rgbd``.

Recorded data in, the project's files out: a HapticTrace JSON (``fgrasp
estimate``'s TRACE.json) and a PLY cloud (its CLOUD.ply). Outputs are written
atomically and an existing one is kept unless ``--force``. Formats and
conventions: docs/recorded-inputs.md.
"""

from __future__ import annotations

import json
import os

from fgrasp_core.cli_support import check_output_suffix, with_examples
from fgrasp_core.errors import InputError

__all__ = ["COMMANDS", "register"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("trace", "cloud")


def _refuse_overwrite(path: str, force: bool, suffix: str = ".ply") -> None:
    what = "a haptic trace JSON" if suffix == ".json" else "a PLY point cloud"
    check_output_suffix(path, (suffix,), "-o", what)
    if os.path.exists(path) and not force:
        raise InputError(f"{path}: exists; pass --force to overwrite it", field="output",
                         code="invalid")


def register(subparsers) -> None:
    """Add ``trace`` and ``cloud`` to the ``fgrasp`` sub-commands."""
    bag_trace = ("fgrasp trace from-bag stroke_bag --wrench /ft_sensor/wrench --pose /tf "
                 "--tip-frame fingertip -o trace.json")
    p = subparsers.add_parser(
        "trace", help="make a haptic trace from recorded data ('trace from-bag')",
        description="Turn a recorded stroke into the haptic trace JSON 'fgrasp estimate' "
                    "takes. SOURCE 'from-bag': a rosbag2 with a WrenchStamped topic and the "
                    "fingertip pose; 'fgrasp trace from-bag --help' gives its options.",
        **with_examples(bag_trace))
    sub = p.add_subparsers(dest="source", required=True, metavar="SOURCE",
                           help="where the recording comes from: from-bag")
    b = sub.add_parser(
        "from-bag", help="a stroke recorded in a rosbag2 -> TRACE.json",
        description="Read a WrenchStamped topic and the fingertip pose (a /tf frame or a "
                    "PoseStamped topic) from a rosbag2 (sqlite3 or mcap; no ROS install "
                    "needed) and write the haptic trace: contact points in the base frame, "
                    "f_normal and f_tangential split about the surface normal. The normal is "
                    "-PRESS_DIRECTION when given, else the mean contact force with its "
                    "component along the stroke removed (docs/recorded-inputs.md).",
        **with_examples(bag_trace,
                        "fgrasp trace from-bag stroke_bag --wrench /ft_sensor/wrench --pose "
                        "/tip_pose --press-direction 0 0 -1 --tare 0.5 -o trace.json"))
    b.add_argument("bag", help="rosbag2 directory (or a rosbag1 .bag file)")
    b.add_argument("--wrench", required=True, metavar="TOPIC",
                   help="geometry_msgs/msg/WrenchStamped topic of the F/T sensor")
    b.add_argument("--pose", required=True, metavar="TOPIC",
                   help="/tf (with --tip-frame) or a geometry_msgs/msg/PoseStamped topic of "
                        "the fingertip")
    b.add_argument("--tip-frame", metavar="FRAME", help="the fingertip's tf frame")
    b.add_argument("--base-frame", metavar="FRAME",
                   help="frame of the trace (default: the tf root above the tip, or the "
                        "PoseStamped's frame_id)")
    b.add_argument("--press-direction", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="the commanded press direction in the base frame, e.g. 0 0 -1 for a "
                        "stroke on a top face (default: derived from the forces and the path)")
    b.add_argument("--tare", type=float, default=0.0, metavar="SECONDS",
                   help="subtract the mean force of the first SECONDS (finger in free space; "
                        "default 0: the sensor was tared)")
    b.add_argument("--tip-offset", nargs=3, type=float, default=(0.0, 0.0, 0.0),
                   metavar=("X", "Y", "Z"), help="contact point in the tip frame, m (default 0)")
    b.add_argument("--wrench-in-tip-frame", action="store_true",
                   help="the wrench's frame is aligned with the fingertip pose (when tf does "
                        "not hold the sensor frame)")
    b.add_argument("-o", "--output", required=True, help="trace JSON to write")
    b.add_argument("--force", action="store_true", help="overwrite OUTPUT if it exists")
    b.add_argument("--json", action="store_true", help="print the summary as JSON")
    b.set_defaults(func=_trace_from_bag)

    bag_cloud = ("fgrasp cloud from-bag scene_bag --topic /camera/depth/points "
                 "--base-frame panda_link0 -o cloud.ply")
    rgbd = ("fgrasp cloud from-rgbd color.png depth.png --intrinsics K.json --extrinsics "
            "T.json -o cloud.ply")
    p = subparsers.add_parser(
        "cloud", help="make a point cloud from recorded data ('cloud from-bag', "
        "'cloud from-rgbd')",
        description="Turn recorded camera data into the PLY cloud 'fgrasp estimate' takes. "
                    "SOURCE 'from-bag': a PointCloud2 message in a rosbag2; 'from-rgbd': "
                    "colour and depth images with their intrinsics. 'fgrasp cloud SOURCE "
                    "--help' gives the options of each.",
        **with_examples(bag_cloud, rgbd))
    sub = p.add_subparsers(dest="source", required=True, metavar="SOURCE",
                           help="where the recording comes from: from-bag, from-rgbd")
    c = sub.add_parser(
        "from-bag", help="a sensor_msgs/PointCloud2 message in a rosbag2 -> CLOUD.ply",
        description="Read one PointCloud2 message (x y z float, packed rgb) from a rosbag2 "
                    "and write it as PLY, moved into --base-frame by the bag's tf when given.",
        **with_examples(bag_cloud,
                        "fgrasp cloud from-bag scene_bag --topic /camera/depth/points --index "
                        "-1 -o last.ply"))
    c.add_argument("bag", help="rosbag2 directory (or a rosbag1 .bag file)")
    c.add_argument("--topic", required=True, help="PointCloud2 topic, e.g. /camera/depth/points")
    c.add_argument("--index", type=int, default=0,
                   help="which message (0-based, negative from the end; default 0)")
    c.add_argument("--base-frame", metavar="FRAME",
                   help="transform into this frame by tf at the message's stamp")
    c.add_argument("-o", "--output", required=True, help="PLY to write")
    c.add_argument("--force", action="store_true", help="overwrite OUTPUT if it exists")
    c.add_argument("--json", action="store_true", help="print the summary as JSON")
    c.set_defaults(func=_cloud_from_bag)

    r = sub.add_parser(
        "from-rgbd", help="colour + depth images (one or more views) -> CLOUD.ply",
        description="Back-project registered colour and 16-bit depth images with their "
                    "pinhole intrinsics (open3d) and merge the views in the base frame. "
                    "Images come in COLOR DEPTH pairs; give --intrinsics once for all views "
                    "or once per view, and --extrinsics (base_from_camera) once per view "
                    "(required for several views). Formats: docs/recorded-inputs.md.",
        **with_examples(rgbd,
                        "fgrasp cloud from-rgbd c1.png d1.png c2.png d2.png --intrinsics "
                        "K.json --extrinsics T1.json --extrinsics T2.json -o merged.ply"))
    r.add_argument("images", nargs="+", metavar="COLOR DEPTH",
                   help="colour image and depth PNG of each view, in pairs")
    r.add_argument("--intrinsics", action="append", required=True, metavar="K.json",
                   help="pinhole intrinsics (repeat once per view, or once for all)")
    r.add_argument("--extrinsics", action="append", metavar="T.json",
                   help="base_from_camera of each view (repeat once per view)")
    r.add_argument("--depth-scale", type=float, default=1000.0,
                   help="depth units per metre (default 1000: millimetres)")
    r.add_argument("--depth-trunc", type=float, default=3.0,
                   help="drop readings farther than this, m (default 3)")
    r.add_argument("-o", "--output", required=True, help="PLY to write")
    r.add_argument("--force", action="store_true", help="overwrite OUTPUT if it exists")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.set_defaults(func=_cloud_from_rgbd)


def _trace_from_bag(args) -> int:
    from .bag_trace import trace_from_bag

    _refuse_overwrite(args.output, args.force, ".json")
    result = trace_from_bag(args.bag, wrench_topic=args.wrench, pose_topic=args.pose,
                            tip_frame=args.tip_frame, base_frame=args.base_frame,
                            press_direction=args.press_direction, tare_seconds=args.tare,
                            tip_offset=args.tip_offset,
                            wrench_in_tip_frame=args.wrench_in_tip_frame)
    result.trace.to_json(args.output)
    summary = {**result.summary(), "trace": args.output}
    if args.json:
        print(json.dumps(summary))
    else:
        mu = summary["mu_median"]
        print(f"{summary['samples']} samples ({summary['dropped']} outside the poses) in "
              f"{summary['base_frame']!r}, normal {[round(v, 3) for v in summary['normal']]} "
              f"({summary['normal_from']}), median mu "
              f"{'-' if mu is None else f'{mu:.3f}'} -> {args.output}")
    return 0


def _cloud_summary(args, cloud, extra: dict) -> None:
    doc = {"points": len(cloud), "cloud": args.output, **extra}
    if args.json:
        print(json.dumps(doc))
    else:
        views = f" from {extra['views']} view(s)" if "views" in extra else ""
        print(f"{len(cloud)} points{views} in the {extra['frame']!r} frame -> {args.output}")


def _cloud_from_bag(args) -> int:
    from .bag_cloud import cloud_from_bag

    _refuse_overwrite(args.output, args.force)
    result = cloud_from_bag(args.bag, topic=args.topic, index=args.index,
                            base_frame=args.base_frame)
    result.cloud.to_ply(args.output)
    _cloud_summary(args, result.cloud, result.summary())
    return 0


def _cloud_from_rgbd(args) -> int:
    from .rgbd import RgbdView, cloud_from_rgbd, read_extrinsics, read_intrinsics

    if len(args.images) % 2:
        raise InputError(f"images: give COLOR DEPTH pairs; got {len(args.images)} file(s)",
                         field="images", code="shape")
    n = len(args.images) // 2
    intr = args.intrinsics
    if len(intr) not in (1, n):
        raise InputError(f"--intrinsics: give one for all {n} views or one per view; got "
                         f"{len(intr)}", field="intrinsics", code="shape")
    extr = args.extrinsics or []
    if extr and len(extr) != n:
        raise InputError(f"--extrinsics: give one per view ({n}); got {len(extr)}",
                         field="extrinsics", code="shape")
    _refuse_overwrite(args.output, args.force)
    Ks = [read_intrinsics(k) for k in intr]
    views = [RgbdView(args.images[2 * i], args.images[2 * i + 1], Ks[i % len(Ks)],
                      read_extrinsics(extr[i]) if extr else None) for i in range(n)]
    cloud = cloud_from_rgbd(views, depth_scale=args.depth_scale, depth_trunc=args.depth_trunc)
    cloud.to_ply(args.output)
    _cloud_summary(args, cloud, {"views": n, "frame": "base" if extr else "camera"})
    return 0
