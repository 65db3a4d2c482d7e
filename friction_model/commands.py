"""``fgrasp estimate CLOUD.ply TRACE.json -o OUT.ply`` in this process: its options and its run.

Writes the object points (support plane and far points removed) as PLY with
per-vertex ``mu``, ``mu_var`` (float), ``region`` (int) and ``explored``
(uchar). ``--json`` prints the summary of :func:`estimate_friction` on stdout;
``--png PREFIX`` draws the maps and the density plot.

The ``estimate`` sub-command itself is defined by :mod:`grasp_service.estimate_command`,
which runs it here or, with ``--remote``, on the service; it takes its in-process options
from :func:`add_estimate_arguments` and runs :func:`run_estimate`.
"""

from __future__ import annotations

import json
import sys

from fgrasp_core.cli_support import check_output_suffix
from fgrasp_core.errors import InputError
from fgrasp_core.fileio import check_output

from .params import FILTER

__all__ = ["add_estimate_arguments", "run_estimate", "check_estimate_outputs",
           "format_estimate_summary", "parse_plane"]


def parse_plane(text: str):
    """Return the ``plane`` keyword of :func:`estimate_friction` for ``--plane`` text:
    ``(0, 0, 1, 0)`` for ``table``, ``"ransac"``, ``None`` for ``none``, else the four
    floats of ``a,b,c,d``.

    Raises
    ------
    InputError
        Any other text (field ``plane``, code ``format``).
    """
    if text == "table":
        return (0.0, 0.0, 1.0, 0.0)
    if text == "ransac":
        return "ransac"
    if text == "none":
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise InputError(f"--plane: expected 'table', 'ransac', 'none' or a,b,c,d; got {text!r}",
                         field="plane", code="format")
    return values


def add_estimate_arguments(p) -> None:
    """Add the in-process options of ``fgrasp estimate`` (inputs, ``-o``, the estimator's
    settings, ``--png``, ``--force``, ``--json``) to its parser ``p``."""
    p.add_argument("cloud", help="scene point cloud (PLY with x y z red green blue)")
    p.add_argument("trace", help="haptic trace JSON {contact_xyz, f_tangential, f_normal, t}")
    p.add_argument("-o", "--output", required=True, help="estimated cloud to write (PLY)")
    p.add_argument("--materials", type=int, default=None, metavar="N",
                   help="number of materials (default: chosen by BIC)")
    p.add_argument("--plane", default="table",
                   help="support plane: 'table' (z = 0, default), 'ransac', 'none' or a,b,c,d")
    p.add_argument("--plane-distance", type=float, default=FILTER.plane_distance, metavar="M",
                   help="drop points within this height of the plane (default "
                        f"{FILTER.plane_distance:g} m)")
    p.add_argument("--max-distance", type=float, default=FILTER.max_distance, metavar="M",
                   help="drop points farther than this from the base origin (default "
                        f"{FILTER.max_distance:g} m)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--png", metavar="PREFIX", default=None,
                   help="also write PREFIX_maps.png and PREFIX_density.png")
    p.add_argument("--force", action="store_true",
                   help="overwrite OUT.ply and the --png pictures if they exist")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")


def check_estimate_outputs(args) -> None:
    """Refuse ``-o`` and the ``--png`` pictures (``PREFIX_maps.png``, ``PREFIX_density.png``,
    see :func:`friction_model.plots.save_pngs`) before any work, unless ``--force``."""
    force = bool(getattr(args, "force", False))
    if getattr(args, "output", None):
        check_output_suffix(args.output, (".ply",), "-o", "a PLY point cloud")
        check_output(args.output, force=force, option="-o")
    png = getattr(args, "png", None)
    if png:
        for path in (f"{png}_maps.png", f"{png}_density.png"):
            check_output(path, force=force, option="--png")


def run_estimate(args) -> int:
    """Handle ``fgrasp estimate`` in this process; return the exit status (InputError
    propagates)."""
    from .haptics import read_trace
    from .pipeline import estimate_friction
    from .pointcloud import read_cloud

    check_estimate_outputs(args)
    if args.materials is not None and args.materials < 1:
        raise InputError(f"--materials: must be >= 1, got {args.materials}",
                         field="n_materials", code="range")
    cloud = read_cloud(args.cloud)
    trace = read_trace(args.trace)
    estimated, summary = estimate_friction(cloud, trace, n_materials=args.materials,
                                           seed=args.seed, plane=parse_plane(args.plane),
                                           plane_distance=args.plane_distance,
                                           max_distance=args.max_distance)
    estimated.to_ply(args.output)
    summary["output"] = args.output
    if args.png:
        from .plots import save_pngs

        summary["png"] = save_pngs(estimated, trace, args.png)
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_estimate_summary(summary))
    return 0


def format_estimate_summary(summary: dict) -> str:
    """Return the lines ``fgrasp estimate`` prints for a summary of
    :func:`friction_model.estimate_friction` (in-process or from the service)."""
    d = summary.get("dropped", {})
    lines = [f"{summary.get('output')}: {summary.get('n_object_points')} object points of "
             f"{summary.get('n_points')} (dropped: plane {d.get('plane')}, distance "
             f"{d.get('distance')}, outliers {d.get('outliers')}); "
             f"{summary.get('n_regions')} regions, {summary.get('n_explored_regions')} explored",
             f"samples: {summary.get('n_samples_used')} used of {summary.get('n_samples')} "
             f"(low force {d.get('samples_low_force')}, transient {d.get('samples_transient')}, "
             f"implausible {d.get('samples_implausible')}, far {d.get('samples_far')}, "
             f"at a colour edge {d.get('samples_edge')})"]
    for i, m in enumerate(summary.get("materials", [])):
        lines.append(f"material {i}: mu {m['mu']:.3f} +/- {m['sd']:.3f}  weight "
                     f"{m['weight']:.2f}  rgb {', '.join(f'{c:.2f}' for c in m['rgb'])}")
    if summary.get("replica"):
        lines.append(f"estimated by replica {summary['replica']}")
    lines += [f"wrote {path}" for path in summary.get("png", [])]
    return "\n".join(lines)
