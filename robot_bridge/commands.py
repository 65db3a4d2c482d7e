"""``fgrasp objects``, ``fgrasp explore`` and ``fgrasp trial``.

``explore`` and ``trial`` run on the pybullet world by default; ``--robot NAME``
runs them on a robot driver of that name on the zenoh network instead
(:class:`robot_bridge.hardware.HardwareBackend`, docs/robot-driver-protocol.md).
"""

from __future__ import annotations

import json
import os
import sys

from fgrasp_core.cli_support import with_examples
from fgrasp_core.errors import InputError
from fgrasp_core.fileio import atomic_write, check_output

__all__ = ["COMMANDS", "register"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("objects", "explore", "trial")


def register(subparsers) -> None:
    """Add the robot sub-commands to ``fgrasp``."""
    from grasp_service.object_commands import STORE_EXAMPLES, add_store_arguments

    p = subparsers.add_parser(
        "objects", help="list the object library and its ground truth; "
        "'objects validate FILE' checks an object file; 'objects put|get|list|delete "
        "--remote' manage the service's stored meshes",
        description="Without NAME: the library. NAME (a library name or an object JSON "
        "file): its parts and true friction. 'fgrasp objects validate FILE': check an "
        "object file before any simulation (exit 1 and one line per problem on stderr, "
        "else 'ok'). 'fgrasp objects put ID MESH.ply --remote', 'get ID [-o MESH.ply]', "
        "'list', 'delete ID': the friction meshes a running fgrasp service stores, which "
        "'fgrasp plan --object-id ID --remote' plans.",
        **with_examples("fgrasp objects", "fgrasp objects yellow_mug",
                        "fgrasp objects validate my_object.json", *STORE_EXAMPLES))
    p.add_argument("name", nargs="?", help="one object (name or JSON file), 'validate', or "
                   "a store action: put, get, list, delete")
    p.add_argument("file", nargs="?", help="with 'validate': the object JSON file; with "
                   "put / get / delete: the stored object's ID")
    p.add_argument("path", nargs="?", help="with 'put': the friction mesh PLY to store")
    p.add_argument("--object", dest="object_path", metavar="NAME_OR_FILE",
                   help="one object, as NAME")
    p.add_argument("--json", action="store_true", help="machine output on stdout")
    add_store_arguments(p)
    p.set_defaults(func=_objects)

    p = subparsers.add_parser(
        "explore", help="capture a cloud and run one haptic stroke "
        "(in the simulator, or on --robot)",
        description="Capture a coloured point cloud of the object (robot base frame, metres) "
                    "and slide the finger once along a straight stroke, recording the wrist "
                    "force/torque; write the cloud (PLY) and the haptic trace (JSON) that "
                    "'fgrasp estimate' takes. Without --start/--end the stroke is the "
                    "object's own (across its materials). --active strokes, estimates and "
                    "strokes again where the estimate is least certain.",
        **with_examples("fgrasp explore --object yellow_mug -o trace.json --cloud cloud.ply",
                        "fgrasp explore --object yellow_mug -o trace.json --cloud cloud.ply "
                        "--start 0.467 0.007 0.056 --end 0.467 0.007 0.099",
                        "fgrasp explore --object cork_trivet --active --budget 3 -o trace.json "
                        "--cloud cloud.ply --estimate est.ply",
                        "fgrasp explore --robot sim --start 0.467 0.007 0.056 --end 0.467 "
                        "0.007 0.099 -o trace.json --cloud cloud.ply   # on a driver",
                        note="'fgrasp objects' lists the object names."))
    p.add_argument("--object",
                   help="library object name or object JSON file (fgrasp objects validate); "
                        "required in the simulator")
    p.add_argument("-o", "--output", required=True, help="trace JSON to write")
    p.add_argument("--cloud", required=True, help="point cloud PLY to write")
    p.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="stroke start in the base frame, m (default: chosen across materials)")
    p.add_argument("--end", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="stroke end in the base frame, m (with --start)")
    p.add_argument("--press", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="direction the finger presses along with --start/--end, base frame "
                        "(default straight down: 0 0 -1; e.g. 1 0 0 on a face looking back "
                        "at the robot); f_n and f_t are split about it")
    p.add_argument("--views", type=int, default=3, help="camera views merged (default 3)")
    p.add_argument("--normal-force", type=float, default=5.0, help="N (default 5)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the simulator's sensor noise and of --active (default 0)")
    p.add_argument("--active", action="store_true",
                   help="active exploration: stroke, estimate, stroke where the estimate is "
                        "least certain, until the SD is small or --budget strokes are spent")
    p.add_argument("--budget", type=int, default=4, help="strokes for --active (default 4)")
    p.add_argument("--sd-threshold", type=float, default=0.05,
                   help="stop --active when the area-weighted SD of mu falls below this")
    p.add_argument("--estimate", metavar="EST.ply",
                   help="with --active: also write the final estimated cloud")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    _robot_arguments(p)
    p.add_argument("--json", action="store_true", help="machine output on stdout")
    p.set_defaults(func=_explore)

    p = subparsers.add_parser(
        "trial", help="execute grasps with the rotate-and-hold test "
        "(in the simulator, or on --robot)",
        description="Execute each grasp of GRASPS.json (the output of 'fgrasp plan --json', "
                    "world frame): approach, close at the grasp force, lift back to the "
                    "start pose, rotate the last joint, hold. Prints per grasp whether it "
                    "held or the stage that failed, and how far the object slipped in the "
                    "hand.",
        **with_examples("fgrasp trial --object yellow_mug --grasps grasps.json",
                        "fgrasp trial --object yellow_mug --grasps grasps.json --json -o "
                        "trials.json",
                        "fgrasp trial --robot sim --grasps grasps.json   # on a driver"))
    p.add_argument("--object",
                   help="library object name or object JSON file (fgrasp objects validate); "
                        "required in the simulator")
    p.add_argument("--grasps", required=True, help="GRASPS.json ({'grasps': [...]}, world frame)")
    p.add_argument("--grasp-force", type=float, default=20.0, help="N, at most 20 (default 20)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the simulator's noise (default 0)")
    p.add_argument("-o", "--output", help="write the results JSON here too")
    p.add_argument("--force", action="store_true", help="overwrite the -o file if it exists")
    _robot_arguments(p)
    p.add_argument("--json", action="store_true", help="machine output on stdout")
    p.set_defaults(func=_trial)


def _robot_arguments(p) -> None:
    from .endpoints import DEFAULT_DRIVER_ENDPOINT, DEFAULT_PREFIX

    p.add_argument("--robot", metavar="NAME",
                   help="run on the robot driver NAME (docs/robot-driver-protocol.md) instead "
                        "of the simulator")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help=f"zenoh endpoint of the driver (repeatable; default "
                        f"{DEFAULT_DRIVER_ENDPOINT})")
    p.add_argument("--prefix", default=DEFAULT_PREFIX,
                   help=f"key prefix of the driver (default {DEFAULT_PREFIX})")


def _backend(args, spec):
    """Return the backend the command runs on: the driver ``--robot`` names, else the
    pybullet world with ``spec`` (then ``--object`` is required)."""
    if args.robot is not None:
        from .hardware import HardwareBackend
        from .wire import DEFAULT_DRIVER_ENDPOINT

        return HardwareBackend(args.robot, prefix=args.prefix,
                               connect=args.connect or [DEFAULT_DRIVER_ENDPOINT])
    if args.connect:
        raise InputError("--connect needs --robot NAME (the simulator runs in-process)",
                         field="connect", code="missing")
    if spec is None:
        raise InputError("--object is required in the simulator (or give --robot NAME)",
                         field="object", code="missing")
    from .sim.pybullet_backend import PybulletBackend

    return PybulletBackend(spec, seed=args.seed)


def _validate(path: str, as_json: bool) -> int:
    from .objects.validate import validate_object

    result = validate_object(path)
    if as_json:
        print(json.dumps(result.to_dict()))
    elif result.ok:
        print("ok")
    else:  # problems are diagnostics: stderr, and a non-zero status
        for problem in result.problems:
            print(f"{path}: {problem.message}", file=sys.stderr)
    return 0 if result.ok else 1


def _objects(args) -> int:
    from grasp_service.object_commands import STORE_ACTIONS, run_store_action

    from .objects.library import list_objects, load_object

    if args.name in STORE_ACTIONS:
        return run_store_action(args)
    if args.path:
        raise InputError(f"objects: unexpected argument {args.path!r} (only 'put' takes a "
                         f"MESH.ply)", field="path", code="format")
    if args.name == "validate":
        if not args.file:
            raise InputError("objects validate: give the object FILE to check", field="file",
                             code="missing")
        return _validate(args.file, args.json)
    if args.file:
        raise InputError(f"objects: unexpected argument {args.file!r} (only 'validate' takes "
                         f"a FILE)", field="file", code="format")
    if args.name and args.object_path:
        raise InputError("objects: give NAME or --object, not both", field="object",
                         code="format")
    name = args.name or args.object_path
    if name:
        summary = load_object(name).summary()
        if args.json:
            print(json.dumps(summary, indent=1))
            return 0
        print(f"{summary['name']}: {summary['title']} ({summary['mass']:.3f} kg)")
        print(f"  {summary['description']}")
        for part in summary["parts"]:
            print(f"  {part['name']:16s} {part['material']:28s} mu={part['mu']:.2f}  "
                  f"mass={part['mass']:.3f} kg  rgb={[round(c, 2) for c in part['rgb']]}")
            print(f"  {'':16s} source: {part['mu_source']}")
            if part.get("mass_source"):
                print(f"  {'':16s} mass: {part['mass_source']}")
        return 0
    specs = [load_object(n) for n in list_objects()]
    if args.json:
        print(json.dumps({"objects": [s.summary() for s in specs]}, indent=1))
        return 0
    for s in specs:
        mus = ", ".join(f"{p.name} {p.mu:g}" for p in s.parts)
        print(f"{s.name:20s} {s.title:42s} {mus}")
    return 0


def _explore(args) -> int:
    import numpy as np

    from .objects.library import load_object
    from .objects.strokes import check_stroke, choose_stroke, hand_press_direction

    for path, option in ((args.output, "-o"), (args.cloud, "--cloud"),
                         (args.estimate, "--estimate")):
        if path:
            check_output(path, force=args.force, option=option)
    if len({os.path.abspath(p) for p in (args.output, args.cloud, args.estimate) if p}) < len(
            [p for p in (args.output, args.cloud, args.estimate) if p]):
        raise InputError("explore: -o, --cloud and --estimate must be different files",
                         field="output", code="format")
    spec = None if args.object is None else load_object(args.object)
    if (args.start is None) != (args.end is None):
        raise InputError("explore: give both --start and --end, or neither", field="start",
                         code="missing")
    if args.robot is not None and args.start is None and not args.active:
        raise InputError("explore --robot: give --start and --end (the stroke is chosen from "
                         "an object model only in the simulator), or --active",
                         field="start", code="missing")
    if args.press is not None and args.start is None:
        raise InputError("explore: --press goes with --start and --end", field="press",
                         code="missing")
    if args.active:
        return _explore_active(args, spec)
    with _backend(args, spec) as robot:
        if args.start is None:
            # in the simulator only: placed by hand from the object model, as a person would
            start, end = choose_stroke(spec, robot.object_pose())
            press = hand_press_direction(spec, start, end, robot.object_pose())
            print(f"stroke chosen: {np.round(start, 3).tolist()} -> "
                  f"{np.round(end, 3).tolist()} m, pressed along "
                  f"{np.round(press, 3).tolist()}", file=sys.stderr)
        else:
            start, end = np.array(args.start), np.array(args.end)
            press = None if args.press is None else np.array(args.press)
        parts = None if args.robot is not None else sorted(
            {spec.parts[i].name for i in check_stroke(spec, start, end,
                                                      robot.object_pose()).part if i >= 0})
        cloud = robot.capture(args.views)
        trace = robot.explore(start, end, normal_force=args.normal_force,
                              press_direction=press)
    cloud.to_ply(args.cloud)
    trace.to_json(args.output)
    name = spec.name if args.robot is None else f"robot {args.robot}"
    out = {"object": None if spec is None else spec.name, "robot": args.robot,
           "start": [float(v) for v in start], "end": [float(v) for v in end],
           "parts_crossed": parts, "samples": len(trace), "points": len(cloud),
           "trace": args.output, "cloud": args.cloud}
    if args.json:
        print(json.dumps(out))
    else:
        over = "" if parts is None else f" over {', '.join(parts)}"
        print(f"{name}: {len(cloud)} points -> {args.cloud}; {len(trace)} samples{over} -> "
              f"{args.output}")
    return 0


def _explore_active(args, spec) -> int:
    """``fgrasp explore --active``: the active-estimation loop of
    :mod:`robot_bridge.active_exploration`."""
    from .active_exploration import active_estimate
    from .progress import StageProgress

    first = None if args.start is None else (args.start, args.end, args.press)
    with _backend(args, spec) as robot, \
            StageProgress(args.budget, "explore --active", "stroke") as bar:
        result = active_estimate(robot, budget=args.budget, sd_threshold=args.sd_threshold,
                                 seed=args.seed, first_stroke=first, views=args.views,
                                 normal_force=args.normal_force,
                                 on_stage=bar.callback(budget=args.budget, counts_strokes=True))
        bar.set_done(len(result.steps))
        bar.stage(f"done in {bar.seconds:.0f} s")
    result.cloud.to_ply(args.cloud)
    result.trace.to_json(args.output)
    if args.estimate:
        result.estimated.to_ply(args.estimate)
    name = spec.name if args.robot is None else f"robot {args.robot}"
    doc = {"object": None if spec is None else spec.name, "robot": args.robot,
           "trace": args.output, "cloud": args.cloud, "estimate": args.estimate,
           **result.to_dict()}
    if args.json:
        print(json.dumps(doc))
    else:
        sds = ", ".join(f"{s.area_weighted_sd:.3f}" for s in result.steps)
        print(f"{name}: {len(result.steps)} strokes (stopped: "
              f"{doc.get('stop_reason', '')}); area-weighted SD after each: {sds}; "
              f"trace -> {args.output}, cloud -> {args.cloud}")
    return 0


def _trial(args) -> int:
    from fgrasp_core.jsonio import read_json
    from grasp_service.grasp import grasps_from_dicts

    from .objects.library import load_object
    from .sim.execution import check_grasp_force

    check_grasp_force(args.grasp_force)
    if args.output:
        check_output(args.output, force=args.force, option="-o")
    grasps = grasps_from_dicts(read_json(args.grasps, "grasps"))
    if not grasps:
        raise InputError(f"{args.grasps}: holds no grasps", field="grasps", code="empty")
    results = []
    spec = None if args.object is None else load_object(args.object)
    with _backend(args, spec) as robot:
        for i, g in enumerate(grasps):
            r = robot.execute(g, grasp_force=args.grasp_force)
            results.append(r)
            print(f"grasp {i + 1}/{len(grasps)}: {_trial_line(r)}", file=sys.stderr)
    doc_out = {"object": args.object, "robot": args.robot, "grasp_force": args.grasp_force,
               "successes": sum(r.success for r in results),
               "trials": [r.to_dict() for r in results]}
    if args.output:
        atomic_write(args.output, json.dumps(doc_out))
    if args.json:
        print(json.dumps(doc_out))
    else:
        print(f"{'grasp':>5} {'quality':>8}  {'slip (mm)':>9}  result")
        for i, r in enumerate(results):
            print(f"{i + 1:>5} {r.grasp.quality:>8.4f}  {1000 * r.displacement:>9.1f}  "
                  f"{_trial_line(r, slip=False)}")
        print(f"{doc_out['successes']} of {len(results)} grasps held")
    return 0


def _trial_line(r, *, slip: bool = True) -> str:
    """Return one trial's outcome in words: held, or the failed stage and why; the
    object's slip in the hand (mm) and the trial's time."""
    what = "held" if r.success else f"failed at {r.stage.value}"
    why = f" - {r.reason}" if r.reason else ""
    extra = f", slip {1000 * r.displacement:.1f} mm" if slip else ""
    return f"{what}{why} ({r.seconds:.1f} s{extra})"
