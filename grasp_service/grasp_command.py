"""``fgrasp grasp CLOUD.ply TRACE.json``: the main job in one command.

Estimate the friction map from the scene cloud and the stroke, mesh it and plan,
in this process (or, with ``--remote``, in one request to the service's ``grasp``
queryable), and print the ranked grasps; ``--json`` prints them with the
per-stage timings, ``-o MESH.ply`` also writes the friction mesh.
"""

from __future__ import annotations

import json
import sys
import time

from fgrasp_core.cli_support import with_examples
from fgrasp_core.errors import InputError
from meshing.params import MESHING

from .params import SAMPLER

__all__ = ["COMMANDS", "register", "run_grasp"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("grasp",)


def register(subparsers) -> None:
    """Add ``grasp`` to the ``fgrasp`` sub-commands."""
    p = subparsers.add_parser(
        "grasp", help="scene cloud + stroke -> ranked grasps (estimate, mesh, plan in one go)",
        description="Estimate friction and its uncertainty from the scene cloud and one haptic "
                    "stroke, reconstruct a friction mesh sized to the hand, and plan "
                    "parallel-jaw grasps with per-contact friction; prints the best grasps "
                    "with their Ferrari-Canny quality, hold margin and p_hold (ranked by "
                    "--rank).",
        **with_examples("fgrasp grasp cloud.ply trace.json",
                        "fgrasp grasp cloud.ply trace.json --top 3 --friction estimated --json",
                        "fgrasp grasp cloud.ply trace.json -o mesh.ply --max-tilt 35",
                        "fgrasp grasp cloud.ply trace.json --rank p_hold --object-mass 0.3   "
                        "# grasps that hold first",
                        "fgrasp grasp cloud.ply trace.json --remote   # one request to the service",
                        note="cloud.ply and trace.json come from 'fgrasp explore' (or a robot: "
                             "'fgrasp cloud from-bag', 'fgrasp trace from-bag')."))
    p.add_argument("cloud", help="scene point cloud PLY (robot base frame, m; table at z = 0)")
    p.add_argument("trace", help="haptic trace JSON {contact_xyz, f_tangential, f_normal, t}")
    p.add_argument("--friction", default="lcb:2",
                   help="uniform:<mu> | estimated | lcb:<k> (default lcb:2)")
    p.add_argument("--top", type=int, default=SAMPLER.top_k,
                   help=f"grasps returned (default {SAMPLER.top_k})")
    p.add_argument("--samples", type=int, default=SAMPLER.n_samples,
                   help=f"candidates sampled (default {SAMPLER.n_samples})")
    p.add_argument("--seed", type=int, default=0, help="seed of the estimate and the sampler")
    p.add_argument("--materials", type=int, default=None, metavar="N",
                   help="number of materials (default: chosen by BIC)")
    p.add_argument("--max-tilt", type=float, default=None, metavar="DEG",
                   help="largest angle between the approach and straight down (default: any)")
    from .commands import add_hold_arguments

    add_hold_arguments(p)
    p.add_argument("--method", choices=("grid", "screened"), default=MESHING.method,
                   help=f"meshing: grid (FFT Poisson) or screened (open3d); default "
                        f"{MESHING.method}")
    p.add_argument("--depth", type=int, default=None,
                   help="Poisson depth (default: from the object's size and the finger pad)")
    p.add_argument("-o", "--output", default=None, metavar="MESH.ply",
                   help="also write the friction mesh")
    p.add_argument("--force", action="store_true", help="overwrite MESH.ply if it exists")
    p.add_argument("--json", action="store_true",
                   help="print the grasps, materials, mesh size and per-stage timings as JSON")
    p.add_argument("--remote", action="store_true",
                   help="run the whole job in one request to a running fgrasp service")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="zenoh endpoint of the service for --remote (default tcp/127.0.0.1:7447)")
    p.add_argument("--prefix", default="fgrasp/default", help="service key prefix for --remote")
    p.add_argument("--config", default=None, help="zenoh JSON5 config for the --remote session")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds to wait with --remote")
    p.set_defaults(func=run_grasp)


def _options(args) -> tuple[dict, dict]:
    import math

    mesh = {"method": getattr(args, "method", "grid")}
    if getattr(args, "depth", None) is not None:
        mesh["depth"] = args.depth
    plan = {}
    if getattr(args, "max_tilt", None) is not None:
        plan["max_tilt"] = math.radians(args.max_tilt)
    return mesh, plan


def _summary_lines(doc: dict) -> list[str]:
    mats = ", ".join(f"{m['mu']:.2f} +/- {m['sd']:.2f}" for m in doc.get("materials", []))
    m, t = doc.get("mesh", {}), doc.get("timing", {})
    times = "  ".join(f"{k} {v:.3f}" for k, v in t.items())
    return [f"materials: {mats or 'none'}  ({doc.get('n_object_points')} object points)",
            f"mesh: {m.get('n_faces')} faces ({m.get('method')} Poisson, depth {m.get('depth')})",
            f"time (s): {times}"]


def run_grasp(args) -> int:
    """Handle ``fgrasp grasp``; return the exit status (InputError propagates: exit 2)."""
    t0 = time.perf_counter()
    from fgrasp_core.fileio import check_output
    from friction_model.haptics import read_trace

    from .commands import format_plan_table, hold_options, warn_if_none_holds
    from .grasp import FrictionMode

    output, force = getattr(args, "output", None), getattr(args, "force", False)
    if output is not None:
        check_output(output, force=force, option="-o")
    mode = str(FrictionMode.parse(getattr(args, "friction", "lcb:2")))
    for name in ("top", "samples"):
        if getattr(args, name) < 1:
            raise InputError(f"--{name}: must be >= 1, got {getattr(args, name)}",
                             field=name, code="range")
    mesh_opts, plan_opts = _options(args)
    plan_opts.update(hold_options(args))
    timing: dict[str, float] = {}
    trace = read_trace(args.trace)
    t = time.perf_counter()
    if getattr(args, "remote", False):
        doc = _remote(args, trace, mode, mesh_opts, plan_opts, output, timing)
        if doc is None:
            return 1
    else:
        from friction_model.pointcloud import read_cloud

        from .grasp_pipeline import grasp_from_cloud

        cloud = read_cloud(args.cloud)
        timing["read"] = time.perf_counter() - t
        res = grasp_from_cloud(cloud, trace, friction=mode, n_samples=args.samples,
                               top_k=args.top, seed=args.seed, n_materials=args.materials,
                               mesh_options=mesh_opts, plan_options=plan_opts)
        doc = res.to_dict()
        timing.update(res.timing)
        timing.pop("total")
        if output:
            t = time.perf_counter()
            res.mesh.to_ply(output)
            timing["write"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t0
    doc["timing"] = {**doc.get("timing", {}), **{k: round(v, 6) for k, v in timing.items()}}
    doc["output"] = output
    warn_if_none_holds(doc)
    if args.json:
        print(json.dumps(doc))
    else:
        print(format_plan_table({**doc, "timing": {}}))
        print("\n".join(_summary_lines(doc)))
        if output:
            print(f"wrote {output}", file=sys.stderr)
    return 0


def _remote(args, trace, mode, mesh_opts, plan_opts, output, timing) -> dict | None:
    """Run the job on the service; return the reply document (None: service failure shown)."""
    from fgrasp_core.fileio import atomic_write

    from .schema import ServiceError
    from .service_commands import make_client, read_cloud_bytes, service_failure

    t = time.perf_counter()
    cloud_ply = read_cloud_bytes(args.cloud)
    timing["read"] = time.perf_counter() - t
    t = time.perf_counter()
    try:
        with make_client(args) as client:
            reply = client.grasp(cloud_ply, trace, friction=mode, n_samples=args.samples,
                                 top_k=args.top, seed=args.seed, n_materials=args.materials,
                                 return_mesh=output is not None, **mesh_opts, **plan_opts)
    except ServiceError as exc:
        service_failure("grasp", exc)
        return None
    timing["request"] = time.perf_counter() - t
    doc = dict(reply.header)
    if output:
        atomic_write(output, reply.data)
    return doc
