"""``fgrasp serve`` (the zenoh service) and ``fgrasp compare``, the options and client every
``--remote`` path shares (:func:`add_service_arguments`, :func:`make_client`,
:func:`service_failure`), and ``fgrasp plan --remote`` as a function (:func:`remote_plan`).

Run without the ``fgrasp`` entry point as ``python -m grasp_service.service_commands serve ...``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys

from fgrasp_core.cli_support import with_examples
from fgrasp_core.errors import InputError
from fgrasp_core.fileio import removing_new_dirs

from .params import COMPARE, SAMPLER

__all__ = ["COMMANDS", "register", "add_service_arguments", "run_serve", "run_compare",
           "remote_plan", "format_compare_table", "make_client", "read_cloud_bytes",
           "service_failure", "main"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("serve", "compare")

#: How the help names the default endpoint (see fgrasp_core.zenoh).
DEFAULT_ENDPOINT_HELP = "$FGRASP_ENDPOINT, else tcp/127.0.0.1:7447"


def add_service_arguments(p, *, serve: bool) -> None:
    """Add ``--prefix``, ``--connect`` and ``--config`` (and, with ``serve``, ``--listen``)
    to the parser ``p`` of ``fgrasp serve`` or of a command's ``--remote`` path."""
    p.add_argument("--prefix", default="fgrasp/default", help="key prefix (default fgrasp/default)")
    if serve:
        p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                       help=f"zenoh endpoint to listen on (repeatable; default "
                            f"{DEFAULT_ENDPOINT_HELP}, or what --config says)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="zenoh endpoint to connect to (repeatable)" + (
                       "" if serve else f"; default {DEFAULT_ENDPOINT_HELP}"))
    p.add_argument("--config", default=None, metavar="ZENOH.json5",
                   help="zenoh config file, passed through unchanged (client mode, TLS, "
                        "access control ...)")


def register(subparsers) -> None:
    """Add ``serve`` and ``compare`` to the ``fgrasp`` sub-commands."""
    p = subparsers.add_parser(
        "serve", help="serve plan / estimate / mesh / compare / objects over zenoh",
        description="Run one replica of the grasp service. Several replicas on the same "
                    "--prefix (on one or many machines) share the load through the client.",
        **with_examples("fgrasp serve &   # on $FGRASP_ENDPOINT or tcp/127.0.0.1:7447, prefix "
                        "fgrasp/default",
                        "fgrasp serve --listen tcp/0.0.0.0:7447 --workers 4 --data-dir "
                        "/var/lib/fgrasp",
                        "fgrasp serve --config router-client.json5 --prefix lab/fgrasp",
                        note="Protocol, limits and error codes: docs/service.md."))
    add_service_arguments(p, serve=True)
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--threads", type=int, default=None,
                   help="threads per worker (default: cores / workers; 1 = a worker per core)")
    p.add_argument("--queue", type=int, default=None,
                   help="requests that may wait for a worker (default 2 x workers)")
    p.add_argument("--data-dir", default="fgrasp-data",
                   help="directory of stored objects (default ./fgrasp-data)")
    p.add_argument("--replica-id", default=None, help="replica name (default host-pid-random)")
    d = _default_limits()
    for flag, name, what in (
            ("--max-request-bytes", "max_request_bytes", "bytes of one request (JSON plus "
             "attachment)"),
            ("--max-points", "max_points", "points of a cloud sent to estimate or mesh"),
            ("--max-faces", "max_faces", "faces of a mesh sent or stored"),
            ("--max-samples", "max_samples", "n_samples (candidates) of one plan"),
            ("--max-top-k", "max_top_k", "top_k (grasps returned) of one plan"),
            ("--max-trace-samples", "max_trace_samples", "samples of a haptic trace")):
        p.add_argument(flag, type=int, default=None, metavar="N",
                       help=f"limit on the {what} (default {getattr(d, name)}); a request "
                            f"over it is refused with error code too_large")
    p.add_argument("--deadline", type=float, default=None,
                   help="default deadline in s of a request that gives none (default 60)")
    p.add_argument("--max-deadline", type=float, default=None,
                   help="largest deadline in s a request may ask for (default 600)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON line when ready and when stopped")
    from .ros2.commands import add_ros2_args

    add_ros2_args(p)
    p.set_defaults(func=run_serve)

    c = subparsers.add_parser(
        "compare", help="plan with uniform, estimated and lcb friction side by side",
        description="Plan MESH.ply with uniform:<MU>, estimated and lcb:<K> friction and show "
                    "the grasps, their qualities, the top-k overlap between modes and where "
                    "the contacts land (high- or low-friction faces).",
        **with_examples("fgrasp compare mug.ply --uniform 0.5 --lcb 2",
                        "fgrasp compare mug.ply --uniform 0.5 --json > compare.json",
                        "fgrasp compare mug.ply --uniform 0.5 --remote   # on a running "
                        "fgrasp serve"))
    c.add_argument("mesh", help="friction mesh PLY (face properties mu, mu_var)")
    c.add_argument("--uniform", type=float, required=True, metavar="MU",
                   help="friction of the uniform baseline")
    c.add_argument("--lcb", type=float, default=COMPARE.lcb_k, metavar="K",
                   help="standard deviations of the lower confidence bound (default "
                        f"{COMPARE.lcb_k:g})")
    c.add_argument("--samples", type=int, default=SAMPLER.n_samples,
                   help=f"candidates sampled (default {SAMPLER.n_samples})")
    c.add_argument("--top", type=int, default=SAMPLER.top_k,
                   help=f"grasps per mode (default {SAMPLER.top_k})")
    c.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    c.add_argument("--match-tol", type=float, default=COMPARE.match_tol,
                   help="m; grasps whose contacts are this close are the same (default "
                        f"{COMPARE.match_tol:g})")
    c.add_argument("--json", action="store_true", help="print JSON to stdout")
    c.add_argument("--remote", action="store_true",
                   help="compare through a running fgrasp service")
    c.add_argument("--timeout", type=float, default=60.0, help="seconds to wait with --remote")
    add_service_arguments(c, serve=False)
    c.set_defaults(func=run_compare)


def _default_limits():
    from .schema import Limits

    return Limits()


def _limits(args):
    from .schema import Limits

    d = Limits()
    names = {"max_request_bytes": "max_request_bytes", "max_points": "max_points",
             "max_faces": "max_faces", "max_samples": "max_samples", "max_top_k": "max_top_k",
             "max_trace_samples": "max_trace_samples", "deadline": "default_deadline_s",
             "max_deadline": "max_deadline_s"}
    kw = {}
    for arg, name in names.items():
        v = getattr(args, arg, None)
        if v is not None:
            if v <= 0:
                raise InputError(f"--{arg.replace('_', '-')}: must be > 0, got {v}",
                                 field=arg, code="range")
            kw[name] = v
    return Limits(**{**d.to_dict(), **kw})


def run_serve(args) -> int:
    """Handle ``fgrasp serve``: run one replica until SIGINT / SIGTERM."""
    from .service import GraspService
    from .service_config import ServiceConfig

    if args.config and not os.path.isfile(args.config):
        raise InputError(f"--config {args.config}: no such file", field="config", code="missing")
    from .ros2.commands import ZENOH_OVERRIDES, ros2_settings

    limits = _limits(args)
    ros2 = ros2_settings(args, max_faces=limits.max_faces)
    config = ServiceConfig(prefix=args.prefix,
                           listen=tuple(args.listen) if args.listen else None,
                           connect=tuple(args.connect) if args.connect else None,
                           zenoh_config=args.config, workers=args.workers, queue=args.queue,
                           data_dir=args.data_dir, replica_id=args.replica_id,
                           limits=limits, threads_per_worker=args.threads,
                           zenoh_overrides=ZENOH_OVERRIDES if ros2 is not None else ())
    with removing_new_dirs(args.data_dir):  # a replica that fails to start leaves no folder
        service = GraspService(config)
        return _serve(service, config, args, ros2)


def _serve(service, config, args, ros2) -> int:
    bridge = None

    def on_signal(signum, frame):
        service.request_stop()  # stop() itself runs on the main thread, below

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        service.start()
        ready = {"event": "ready", "replica": service.replica_id, "prefix": config.prefix,
                 "workers": config.workers, "capacity": config.capacity,
                 "data_dir": service.data_dir, "pid": os.getpid()}
        if ros2 is not None:
            from .ros2.server import Ros2Bridge

            bridge = Ros2Bridge(service, ros2).start()
            ready["ros2"] = {"service": ros2.name, "key": bridge.service_key,
                             "friction_map": bridge.map_name, "domain": ros2.domain}
        if args.json:
            print(json.dumps(ready), flush=True)
        else:
            print(f"fgrasp serve: replica {service.replica_id} ready on {config.prefix} "
                  f"({config.workers} workers)", file=sys.stderr, flush=True)
        while not service.wait(0.5):
            pass
    finally:
        if bridge is not None:
            bridge.stop()
        service.stop()
        for s, h in old.items():
            signal.signal(s, h)
    if args.json:
        print(json.dumps({"event": "stopped", "replica": service.replica_id,
                          "served": service.health()["served"]}), flush=True)
    return 0


def format_compare_table(doc: dict) -> str:
    """Return the human-readable table of a ``compare_modes`` document."""
    lines = [f"{'mode':<14} {'grasps':>6} {'best q':>9} {'mean q':>9} {'mu@contacts':>11} "
             f"{'on high-mu':>10}"]
    for name in doc["order"]:
        m = doc["modes"][name]
        q = m["qualities"]
        land = m["landing"]
        mean_q = sum(q) / len(q) if q else 0.0
        mu = "-" if land["face_mu_mean"] is None else f"{land['face_mu_mean']:.3f}"
        hi = "-" if land["high_fraction"] is None else f"{100 * land['high_fraction']:.0f} %"
        lines.append(f"{name:<14} {len(q):>6} {m['best_quality']:>9.5f} {mean_q:>9.5f} "
                     f"{mu:>11} {hi:>10}")
    lines.append(f"high friction: face mu >= {doc['mu_split']:.3f} "
                 f"({100 * doc['high_area_fraction']:.0f} % of the surface)")
    for pair, ov in doc["overlap"].items():
        a, b = pair.split("|")
        lines.append(f"top-{doc['params']['top_k']} overlap {a} vs {b}: {ov['matched']} "
                     f"({100 * ov['fraction']:.0f} %)")
    return "\n".join(lines)


def run_compare(args) -> int:
    """Handle ``fgrasp compare``."""
    from meshing.friction_mesh import FrictionMesh

    mesh = FrictionMesh.from_ply(args.mesh)
    kw = dict(uniform_mu=args.uniform, lcb_k=args.lcb, n_samples=args.samples, top_k=args.top,
              seed=args.seed, match_tol=args.match_tol)
    if args.remote:
        from .client import GraspClient

        with GraspClient(prefix=args.prefix, connect=args.connect,
                         config=args.config, timeout=args.timeout) as client:
            doc = client.compare(mesh, **kw)
    else:
        from .compare import compare_modes

        doc = compare_modes(mesh, **kw)
    print(json.dumps(doc) if args.json else format_compare_table(doc))
    return 0


def make_client(args):
    """Return a GraspClient from ``args.prefix``, ``args.connect`` (default
    ``$FGRASP_ENDPOINT``, else ``tcp/127.0.0.1:7447``), ``args.config`` and
    ``args.timeout`` (30 s), each optional."""
    from .client import GraspClient

    return GraspClient(prefix=getattr(args, "prefix", "fgrasp/default"),
                       connect=getattr(args, "connect", None),
                       config=getattr(args, "config", None),
                       timeout=getattr(args, "timeout", 30.0))


def read_cloud_bytes(path: str) -> bytes:
    """Return the bytes of the cloud PLY ``path`` that a ``--remote`` command sends as it is
    (the service parses it).

    Raises
    ------
    InputError
        The file cannot be read (field ``cloud``, code ``missing``).
    """
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})", field="cloud",
                         code="missing") from None


def remote_plan(args) -> int:
    """Run ``fgrasp plan --remote``: plan through the service, print what ``fgrasp plan`` prints.

    ``args`` takes the attributes of ``fgrasp plan`` (``mesh`` or ``object_id``,
    ``friction``, ``samples``, ``top``, ``seed``, ... ``json``) and of the
    service connection (``prefix``, ``connect``, ``config``, ``timeout``); missing
    ones take the command's defaults. Returns 0; service errors about the
    request raise InputError (exit 2), others (busy, timeout, unavailable,
    internal) print one line and return 1.
    """
    from .commands import run_plan

    args.remote = True
    return run_plan(args)


def service_failure(op: str, exc) -> int:
    """Handle a ServiceError of ``fgrasp <op> --remote``: errors in the request raise
    InputError (exit 2); busy / timeout / unavailable / internal print one line, return 1."""
    from .schema import ErrorCode

    if exc.code in (ErrorCode.MALFORMED, ErrorCode.VERSION, ErrorCode.SCHEMA, ErrorCode.INVALID,
                    ErrorCode.TOO_LARGE, ErrorCode.NOT_FOUND):
        raise InputError(f"service: {exc}", field=exc.field, code=exc.code.value) from None
    print(f"fgrasp {op}: service error: {exc}", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
    """Run ``serve`` / ``compare`` without the ``fgrasp`` entry point."""
    parser = argparse.ArgumentParser(prog="python -m grasp_service.service_commands")
    parser.add_argument("-v", "--verbose", action="store_true")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"{args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
