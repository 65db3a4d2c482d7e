"""``fgrasp plan``: ranked grasps on a friction mesh, as a table or JSON."""

from __future__ import annotations

import argparse
import json
import sys

from fgrasp_core.cli_support import check_output_suffix, with_examples
from fgrasp_core.errors import InputError
from fgrasp_core.fileio import check_output

from .params import METRIC, SAMPLER

__all__ = ["COMMANDS", "register", "run_plan", "format_plan_table", "add_hold_arguments",
           "hold_options", "warn_if_none_holds"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("plan",)


def _support_z(text: str) -> float | None:
    if text.lower() in ("none", "off"):
        return None
    try:
        return float(text)
    except ValueError:
        # argparse words the message as "argument --support-z: <this>"
        raise argparse.ArgumentTypeError(f"expected a height in metres or 'none', got "
                                         f"{text!r}") from None


def register(subparsers) -> None:
    """Add ``plan`` to the ``fgrasp`` sub-commands."""
    p = subparsers.add_parser(
        "plan", help="plan ranked grasps on a friction mesh",
        description="Plan parallel-jaw grasps (Franka Panda hand) on MESH.ply whose faces carry "
                    "mu and mu_var. Quality is Ferrari-Canny L1 with per-contact friction and "
                    "soft-finger contacts; every grasp also carries its hold margin (the "
                    "multiple of the object's weight the grip carries through the "
                    "rotate-and-hold test) and the probability that it is >= 1.",
        **with_examples("fgrasp plan mug.ply --friction estimated --samples 1000 --top 5",
                        "fgrasp plan mug.ply --friction lcb:2 --json > grasps.json",
                        "fgrasp plan mug.ply --friction uniform:0.5 --png grasps.png",
                        "fgrasp plan mug.ply --max-tilt 35 --export moveit --export-out "
                        "moveit.json",
                        "fgrasp plan mug.ply --rank p_hold --object-mass 0.3   # grasps that "
                        "hold first",
                        "fgrasp plan --object-id mug --remote   # an object stored on the "
                        "service",
                        note="mug.ply: 'fgrasp example mug -o mug.ply', or 'fgrasp mesh' of an "
                             "estimate."))
    p.add_argument("mesh", nargs="?", help="friction mesh PLY (face properties mu, mu_var)")
    p.add_argument("--object-id", default=None,
                   help="with --remote: plan an object stored on the service (MESH is then "
                        "not read)")
    p.add_argument("--friction", default="estimated",
                   help="uniform:<mu> | estimated | lcb:<k> (default: estimated)")
    p.add_argument("--samples", type=int, default=SAMPLER.n_samples,
                   help=f"candidates sampled (default {SAMPLER.n_samples})")
    p.add_argument("--top", type=int, default=SAMPLER.top_k,
                   help=f"grasps returned (default {SAMPLER.top_k})")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    p.add_argument("--approaches", type=int, default=SAMPLER.n_approaches,
                   help="approach directions tried about each closing axis (default "
                        f"{SAMPLER.n_approaches})")
    p.add_argument("--edges", type=int, default=METRIC.num_edges,
                   help=f"friction-cone edges (default {METRIC.num_edges})")
    p.add_argument("--contact-radius", type=float, default=METRIC.contact_radius,
                   help="soft-finger contact patch radius in m (default "
                        f"{METRIC.contact_radius:g})")
    p.add_argument("--support-z", type=_support_z, default=0.0,
                   help="height of the table plane in m, or 'none' (default 0)")
    p.add_argument("--max-tilt", type=float, default=None, metavar="DEG",
                   help="largest angle in degrees (0-180) between the approach and straight "
                        "down (default: any)")
    p.add_argument("--default-mu", type=float, default=None,
                   help="friction for a mesh without a 'mu' face property")
    add_hold_arguments(p, torsion_default="--contact-radius")
    p.add_argument("--json", action="store_true", help="print JSON to stdout")
    p.add_argument("--png", help="draw the mesh, coloured by friction, with the grasps")
    p.add_argument("--export", choices=("moveit", "graspnet"),
                   help="also write the grasps as moveit_msgs/Grasp JSON or graspnet rows")
    p.add_argument("--export-out", metavar="FILE",
                   help="file for --export (FILE.json for moveit, FILE.npy for graspnet)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("--remote", action="store_true",
                   help="plan through a running fgrasp service instead of in-process")
    p.add_argument("--connect", action="append", default=None,
                   help="zenoh endpoint of the service for --remote (default $FGRASP_ENDPOINT, "
                        "else tcp/127.0.0.1:7447)")
    p.add_argument("--prefix", default="fgrasp/default", help="service key prefix for --remote")
    p.add_argument("--config", help="zenoh JSON5 config for the --remote client session")
    p.add_argument("--timeout", type=float, default=30.0, help="seconds to wait with --remote")
    p.set_defaults(func=run_plan)


def add_hold_arguments(p, *, torsion_default: str = "the contact radius, "
                                                   f"{METRIC.contact_radius:g}") -> None:
    """Add the ranking and hold-margin options (``--rank``, ``--object-mass``,
    ``--density``, ``--grip-force``, ``--torsion-radius``, ``--patch-radius``,
    ``--torsion-model``) to the
    parser ``p`` of ``fgrasp plan`` or ``fgrasp grasp``; :func:`hold_options` reads them."""
    p.add_argument("--rank", choices=("quality", "hold", "p_hold"), default="quality",
                   help="order the grasps by Ferrari-Canny quality, by the hold margin "
                        "(times the weight the grip carries through the rotate-and-hold test) "
                        "or by the probability that it is >= 1 (default quality); every grasp "
                        "carries all three")
    p.add_argument("--object-mass", type=float, default=None, metavar="KG",
                   help="the object's mass for the hold margin (default: mesh volume x "
                        "--density)")
    p.add_argument("--density", type=float, default=None, metavar="KG_M3",
                   help="density for the mass when --object-mass is not given (default 1000)")
    p.add_argument("--grip-force", type=float, default=20.0, metavar="N",
                   help="largest normal force of each finger for the hold margin (default 20)")
    p.add_argument("--torsion-radius", type=float, default=None, metavar="M",
                   help=f"soft-finger radius of the hold margin's torsion (default "
                        f"{torsion_default})")
    p.add_argument("--patch-radius", type=float, default=None, metavar="M",
                   help="finger-pad half-size: the hold margin's fingers also resist tilting "
                        "moments up to this times the normal force (default 0)")
    p.add_argument("--torsion-model", choices=("uniform", "patch"), default=None,
                   help="the hold margin's torsion levers: uniform (--torsion-radius at every "
                        "contact) or patch (each contact's from the patch its pad gets on the "
                        "mesh, --torsion-radius the full pad's, and its friction that of the "
                        "faces the pad bears on); default uniform")


def format_plan_table(result_dict: dict) -> str:
    """Return the human-readable table of a plan result's JSON document.

    The SD columns show the map's standard deviation at each contact for the
    modes that use the map; a uniform guess carries none, so they show ``-``.
    """
    uniform = str(result_dict["friction_mode"]).startswith("uniform")
    lines = [f"friction mode: {result_dict['friction_mode']}, ranked by "
             f"{result_dict.get('rank', 'quality')}"]
    mass = result_dict.get("object_mass")
    if mass:
        how = ("given" if mass["source"] == "object_mass" else
               f"mesh volume {mass['volume_m3'] * 1e6:.0f} cm^3 x {mass['density']:g} kg/m^3"
               + (" (default density)" if mass["source"] == "default_density" else ""))
        lines.append(f"object mass: {mass['kg']:.3f} kg ({how})")
    lines.append(f"{'rank':>4} {'quality':>9} {'hold':>6} {'p_hold':>6} {'width(m)':>8} "
                 f"{'mu1':>5} {'mu2':>5} {'sd1':>5} {'sd2':>5}  position (m)")

    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    for i, g in enumerate(result_dict["grasps"]):
        mu, var = g["contact_mu"], g["contact_mu_var"]
        sd = f"{'-':>5} {'-':>5}" if uniform else f"{var[0] ** 0.5:>5.2f} {var[1] ** 0.5:>5.2f}"
        pos = ", ".join(f"{v:+.3f}" for v in g["pose"]["position"])
        lines.append(f"{i + 1:>4} {g['quality']:>9.5f} {num(g.get('hold'), '6.2f'):>6} "
                     f"{num(g.get('p_hold'), '6.2f'):>6} {g['width']:>8.4f} {mu[0]:>5.2f} "
                     f"{mu[1]:>5.2f} {sd}  [{pos}]")
    if not result_dict["grasps"]:
        lines.append("   no grasp found")
    rej = ", ".join(f"{k}={v}" for k, v in result_dict["rejections"].items() if v)
    lines.append(f"rejected: {rej or 'none'}")
    summary = result_dict.get("hold_summary")
    if summary and result_dict["grasps"]:
        lines.append(f"hold: {summary['message']}")
    total = result_dict.get("timing", {}).get("total")
    if total is not None:
        lines.append(f"time: {total:.3f} s")
    return "\n".join(lines)


def warn_if_none_holds(result_dict: dict) -> None:
    """Print ``warning: ...`` on stderr when the reply says no returned grasp is
    predicted to hold (``hold_summary.none_predicted_to_hold``)."""
    summary = result_dict.get("hold_summary") or {}
    if summary.get("none_predicted_to_hold"):
        print(f"warning: {summary['warning']}", file=sys.stderr)


#: Keys of the plan document, the same in-process and through the service.
PLAN_KEYS = ("grasps", "rejections", "timing", "friction_mode", "n_samples", "n_candidates",
             "n_valid", "rank", "object_mass", "hold_summary")


def hold_options(args) -> dict:
    """Return the hold options of ``fgrasp plan`` / ``fgrasp grasp`` that differ from the
    defaults (so a plain request stays ``fgrasp/1``), checked here so a bad value fails
    before any work."""
    import math

    out = {}
    rank = getattr(args, "rank", "quality") or "quality"
    if rank != "quality":
        out["rank"] = rank
    for name, flag, unit in (("object_mass", "--object-mass", "kg"),
                             ("density", "--density", "kg/m^3"),
                             ("grip_force", "--grip-force", "N")):
        value = getattr(args, name, None)
        if value is None or (name == "grip_force" and value == 20.0):
            continue
        from .hold import MAX_GRIP_FORCE  # the hold model loads only when an option is given
        from .object_mass import MAX_DENSITY, MAX_MASS, check_mass_value

        upper = {"object_mass": MAX_MASS, "density": MAX_DENSITY,
                 "grip_force": MAX_GRIP_FORCE}[name]
        try:
            out[name] = check_mass_value(value, name, unit, upper)
        except InputError as exc:
            raise InputError(f"{flag}: {exc}", field=name, code=exc.code) from None
    for name, flag in (("torsion_radius", "--torsion-radius"), ("patch_radius", "--patch-radius")):
        value = getattr(args, name, None)
        if value is None:
            continue
        if not (math.isfinite(value) and 0.0 <= value <= 0.05):
            raise InputError(f"{flag}: must be a length in [0, 0.05] m, got {value!r}",
                             field=name, code="range")
        out[name] = float(value)
    if getattr(args, "torsion_model", None) is not None:
        out["torsion_model"] = args.torsion_model
    return out


def run_plan(args) -> int:
    """Handle ``fgrasp plan`` (in-process, or through the service with ``--remote``).

    ``args`` is the parsed command line; attributes it lacks take the defaults
    of ``fgrasp plan``, so callers may pass a partial namespace.
    """
    import numpy as np

    from meshing.friction_mesh import FrictionMesh

    from .grasp import FrictionMode, grasps_from_dicts

    def opt(name, default=None):
        return getattr(args, name, default)

    png, export, export_out, force = opt("png"), opt("export"), opt("export_out"), opt("force")
    remote, object_id = opt("remote", False), opt("object_id")
    if export and not export_out:
        raise InputError("--export needs --export-out FILE", field="export_out",
                         code="missing")
    if export_out and not export:
        raise InputError("--export-out needs --export moveit|graspnet", field="export",
                         code="missing")
    # names that say another format are refused (np.save would add .npy to g.json)
    check_output_suffix(png, (".png",), "--png", "a PNG picture")
    if export == "moveit":
        check_output_suffix(export_out, (".json",), "--export-out", "moveit_msgs/Grasp JSON")
    elif export == "graspnet":
        check_output_suffix(export_out, (".npy",), "--export-out", "a numpy .npy array")
    if png:
        check_output(png, force=bool(force), option="--png")
    if export_out:
        check_output(export_out, force=bool(force), option="--export-out")
    if object_id is not None and not remote:
        raise InputError("--object-id plans a stored object: it needs --remote",
                         field="object_id", code="missing")
    if object_id is None and opt("mesh") is None:
        raise InputError("plan: give MESH.ply, or --object-id ID with --remote",
                         field="mesh", code="missing")
    mode = FrictionMode.parse(opt("friction", "estimated"))
    default_mu = opt("default_mu")
    if default_mu is None and mode.kind == "uniform":
        default_mu = mode.value
    mesh = None if object_id is not None else FrictionMesh.from_ply(args.mesh,
                                                                    default_mu=default_mu)
    max_tilt = opt("max_tilt")
    if max_tilt is not None and not (np.isfinite(max_tilt) and 0.0 <= max_tilt <= 180.0):
        raise InputError(f"--max-tilt: must be an angle in [0, 180] degrees, got {max_tilt:g}",
                         field="max_tilt", code="range")
    params = dict(friction=str(mode), n_samples=opt("samples", SAMPLER.n_samples),
                  top_k=opt("top", SAMPLER.top_k), seed=opt("seed", 0),
                  n_approaches=opt("approaches", SAMPLER.n_approaches),
                  num_edges=opt("edges", METRIC.num_edges),
                  contact_radius=opt("contact_radius", METRIC.contact_radius),
                  support_z=opt("support_z", 0.0),
                  max_tilt=None if max_tilt is None else float(np.radians(max_tilt)))
    params.update(hold_options(args))
    if remote:
        from .schema import ServiceError
        from .service_commands import make_client, service_failure

        try:
            with make_client(args) as client:
                doc = client.plan(mesh, object_id=object_id, **params)
                if mesh is None and (png or export):
                    mesh = client.get_object(object_id)
        except ServiceError as exc:
            return service_failure("plan", exc)
        doc = {k: doc[k] for k in PLAN_KEYS if k in doc}
    else:
        from .planner import plan

        doc = plan(mesh, progress=True, **params).to_dict()
    grasps = grasps_from_dicts(doc)
    if png:
        from .plots import plot_grasps

        plot_grasps(mesh, {str(mode): grasps}, png)
        print(f"wrote {png}", file=sys.stderr)
    if export == "moveit":
        from .exports import to_moveit

        with open(export_out, "w") as fh:
            json.dump(to_moveit(grasps), fh, indent=1)
    elif export == "graspnet":
        from .exports import to_graspnet

        np.save(export_out, to_graspnet(grasps))
    warn_if_none_holds(doc)
    if opt("json", False):
        print(json.dumps(doc))
    else:
        print(format_plan_table(doc))
    return 0
