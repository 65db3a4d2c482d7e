"""``fgrasp plan``: ranked grasps on a friction mesh, as a table or JSON."""

from __future__ import annotations

import json
import os
import sys

from friction_model.checks import InputError

__all__ = ["register", "format_plan_table"]


def _support_z(text: str) -> float | None:
    if text.lower() in ("none", "off"):
        return None
    try:
        return float(text)
    except ValueError:
        raise InputError(f"--support-z: expected a height in metres or 'none', got {text!r}",
                         field="support_z", code="format") from None


def register(subparsers) -> None:
    """Add ``plan`` to the ``fgrasp`` sub-commands."""
    p = subparsers.add_parser(
        "plan", help="plan ranked grasps on a friction mesh",
        description="Plan parallel-jaw grasps (Franka Panda hand) on MESH.ply whose faces carry "
                    "mu and mu_var. Quality is Ferrari-Canny L1 with per-contact friction and "
                    "soft-finger contacts.")
    p.add_argument("mesh", help="friction mesh PLY (face properties mu, mu_var)")
    p.add_argument("--friction", default="estimated",
                   help="uniform:<mu> | estimated | lcb:<k> (default: estimated)")
    p.add_argument("--samples", type=int, default=1000, help="candidates sampled (default 1000)")
    p.add_argument("--top", type=int, default=5, help="grasps returned (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--approaches", type=int, default=8,
                   help="approach directions tried about each closing axis (default 8)")
    p.add_argument("--edges", type=int, default=8, help="friction-cone edges (default 8)")
    p.add_argument("--contact-radius", type=float, default=0.005,
                   help="soft-finger contact patch radius in m (default 0.005)")
    p.add_argument("--support-z", type=_support_z, default=0.0,
                   help="height of the table plane in m, or 'none' (default 0)")
    p.add_argument("--max-tilt", type=float, default=None, metavar="DEG",
                   help="largest angle between the approach and straight down (default: any)")
    p.add_argument("--default-mu", type=float, default=None,
                   help="friction for a mesh without a 'mu' face property")
    p.add_argument("--json", action="store_true", help="print JSON to stdout")
    p.add_argument("--png", help="draw the mesh, coloured by friction, with the grasps")
    p.add_argument("--export", choices=("moveit", "graspnet"),
                   help="also write the grasps as moveit_msgs/Grasp JSON or graspnet rows")
    p.add_argument("--export-out", help="file for --export (JSON for moveit, .npy for graspnet)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("--remote", action="store_true",
                   help="plan through a running fgrasp service instead of in-process")
    p.add_argument("--connect", action="append", default=None,
                   help="zenoh endpoint of the service for --remote (default tcp/127.0.0.1:7447)")
    p.add_argument("--prefix", default="fgrasp/default", help="service key prefix for --remote")
    p.add_argument("--config", help="zenoh JSON5 config for the --remote client session")
    p.add_argument("--timeout", type=float, default=30.0, help="seconds to wait with --remote")
    p.set_defaults(func=run_plan)


def format_plan_table(result_dict: dict) -> str:
    """Return the human-readable table of a plan result's JSON document."""
    lines = [f"friction mode: {result_dict['friction_mode']}",
             f"{'rank':>4} {'quality':>9} {'width(m)':>8} {'mu1':>5} {'mu2':>5} "
             f"{'sd1':>5} {'sd2':>5}  position (m)"]
    for i, g in enumerate(result_dict["grasps"]):
        mu, var = g["contact_mu"], g["contact_mu_var"]
        pos = ", ".join(f"{v:+.3f}" for v in g["pose"]["position"])
        lines.append(f"{i + 1:>4} {g['quality']:>9.5f} {g['width']:>8.4f} {mu[0]:>5.2f} "
                     f"{mu[1]:>5.2f} {var[0] ** 0.5:>5.2f} {var[1] ** 0.5:>5.2f}  [{pos}]")
    if not result_dict["grasps"]:
        lines.append("   no grasp found")
    rej = ", ".join(f"{k}={v}" for k, v in result_dict["rejections"].items() if v)
    lines.append(f"rejected: {rej or 'none'}")
    total = result_dict.get("timing", {}).get("total")
    if total is not None:
        lines.append(f"time: {total:.3f} s")
    return "\n".join(lines)


def _refuse_overwrite(path: str | None, force: bool, option: str) -> None:
    if path and os.path.exists(path) and not force:
        raise InputError(f"{option} {path}: file exists (pass --force to overwrite)",
                         field=option.lstrip("-"), code="exists")


def run_plan(args) -> int:
    """Handle ``fgrasp plan``."""
    import numpy as np

    from meshing.friction_mesh import FrictionMesh

    from .grasp import FrictionMode, grasps_from_dicts

    _refuse_overwrite(args.png, args.force, "--png")
    _refuse_overwrite(args.export_out, args.force, "--export-out")
    if args.export and not args.export_out:
        raise InputError("--export needs --export-out FILE", field="export_out",
                         code="missing")
    mode = FrictionMode.parse(args.friction)
    default_mu = args.default_mu
    if default_mu is None and mode.kind == "uniform":
        default_mu = mode.value
    mesh = FrictionMesh.from_ply(args.mesh, default_mu=default_mu)
    params = dict(friction=str(mode), n_samples=args.samples, top_k=args.top, seed=args.seed,
                  n_approaches=args.approaches, num_edges=args.edges,
                  contact_radius=args.contact_radius, support_z=args.support_z,
                  max_tilt=None if args.max_tilt is None else float(np.radians(args.max_tilt)))
    if args.remote:
        from .schema import ServiceError
        from .service_commands import make_client, service_failure

        try:
            with make_client(args) as client:
                doc = client.plan(mesh, **params)
        except ServiceError as exc:
            return service_failure("plan", exc)
    else:
        from .planner import plan

        doc = plan(mesh, progress=True, **params).to_dict()
    grasps = grasps_from_dicts(doc)
    if args.png:
        from .plots import plot_grasps

        plot_grasps(mesh, {str(mode): grasps}, args.png)
        print(f"wrote {args.png}", file=sys.stderr)
    if args.export == "moveit":
        from .exports import to_moveit

        with open(args.export_out, "w") as fh:
            json.dump(to_moveit(grasps), fh, indent=1)
    elif args.export == "graspnet":
        from .exports import to_graspnet

        np.save(args.export_out, to_graspnet(grasps))
    if args.json:
        print(json.dumps(doc))
    else:
        print(format_plan_table(doc))
    return 0
