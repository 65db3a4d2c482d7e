"""``fgrasp estimate CLOUD.ply TRACE.json -o OUT.ply``: the friction map, in this process
(:func:`friction_model.commands.run_estimate`) or, with ``--remote``, on a running service
(:func:`remote_estimate`), which prints the same.

The sub-command lives here, in the package that runs both paths, so every option it has
is declared in one place.
"""

from __future__ import annotations

import json
import sys

from fgrasp_core.cli_support import with_examples
from fgrasp_core.fileio import atomic_write
from friction_model.commands import add_estimate_arguments

from .service_commands import (
    add_service_arguments,
    make_client,
    read_cloud_bytes,
    service_failure,
)

__all__ = ["COMMANDS", "register", "run_estimate", "remote_estimate",
           "remote_estimate_summary"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("estimate",)


def register(subparsers) -> None:
    """Add ``estimate`` to the ``fgrasp`` sub-commands."""
    p = subparsers.add_parser(
        "estimate", help="estimate friction and its uncertainty on a cloud from one stroke",
        description="Filter the scene cloud, split it into supervoxels, fit the visuo-haptic "
                    "mixture to the stroke and write the object points with mu and mu_var. "
                    "The cloud is in the robot base frame (metres) with the table at z = 0 "
                    "unless --plane says otherwise.",
        **with_examples("fgrasp estimate cloud.ply trace.json -o est.ply --png est",
                        "fgrasp estimate cloud.ply trace.json -o est.ply --materials 2 --json",
                        "fgrasp estimate cloud.ply trace.json -o est.ply --remote   "
                        "# on a running fgrasp serve",
                        note="cloud.ply and trace.json come from 'fgrasp explore'."))
    add_estimate_arguments(p)
    p.add_argument("--remote", action="store_true",
                   help="estimate through a running fgrasp service instead of in-process")
    add_service_arguments(p, serve=False)
    p.add_argument("--timeout", type=float, default=60.0,
                   help="seconds to wait for the service with --remote (default 60)")
    p.set_defaults(func=run_estimate)


def run_estimate(args) -> int:
    """Handle ``fgrasp estimate``: on the service with ``--remote``, else in this process."""
    if getattr(args, "remote", False):
        return remote_estimate(args)
    from friction_model.commands import run_estimate as run_in_process

    return run_in_process(args)


def remote_estimate_summary(args) -> dict:
    """Estimate through the service, write ``args.output`` atomically; return the summary.

    Takes the arguments of ``fgrasp estimate`` (see :func:`remote_estimate`).
    """
    from friction_model.commands import check_estimate_outputs, parse_plane
    from friction_model.haptics import read_trace

    output = getattr(args, "output", None)
    check_estimate_outputs(args)  # -o must end in .ply, and is not overwritten unasked
    cloud_ply = read_cloud_bytes(args.cloud)
    trace = read_trace(args.trace)
    n_materials = getattr(args, "n_materials", None)
    if n_materials is None:
        n_materials = getattr(args, "materials", None)
    params = dict(getattr(args, "params", None) or {})
    text = getattr(args, "plane", None)
    if text not in (None, "table"):  # table (z = 0) is the estimator's default
        plane = parse_plane(text)
        params["plane"] = list(plane) if isinstance(plane, tuple) else plane
    if getattr(args, "max_distance", None) is not None:
        params["max_distance"] = float(args.max_distance)
    with make_client(args) as client:
        reply = client.estimate(cloud_ply, trace, n_materials=n_materials,
                                seed=getattr(args, "seed", 0), **params)
    if output:
        atomic_write(output, reply.data)
    summary = dict(reply.header.get("summary") or {})
    summary["output"] = output
    summary["replica"] = reply.replica
    png = getattr(args, "png", None)
    if png:
        from friction_model.estimated_cloud import EstimatedCloud
        from friction_model.plots import save_pngs

        summary["png"] = save_pngs(EstimatedCloud.from_ply(reply.data), trace, png)
    return summary


def remote_estimate(args) -> int:
    """Run ``fgrasp estimate --remote``: estimate through the service, print what
    ``fgrasp estimate`` prints.

    ``args`` needs ``cloud`` (PLY path), ``trace`` (JSON path) and ``output``
    (``-o``, PLY path of the estimated cloud, written atomically), and takes
    ``materials`` or ``n_materials`` (None: chosen by BIC), ``seed`` (0),
    ``plane`` (``table`` | ``ransac`` | ``none`` | ``a,b,c,d``), ``max_distance``,
    ``params`` (dict of further ``estimate_friction`` keywords), ``force``
    (overwrite ``output``), ``png`` (prefix: draw the maps locally from the
    answer), ``json`` (the summary as JSON on stdout), and ``prefix``,
    ``connect``, ``config``, ``timeout`` as for
    :func:`grasp_service.service_commands.remote_plan`. Returns 0, or 1 on busy /
    timeout / unavailable / internal errors (request errors raise InputError: exit 2).
    """
    from .schema import ServiceError

    try:
        summary = remote_estimate_summary(args)
    except ServiceError as exc:
        return service_failure("estimate", exc)
    if getattr(args, "json", False):
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    from friction_model.commands import format_estimate_summary

    print(format_estimate_summary(summary))
    return 0
