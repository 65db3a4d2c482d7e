"""``fgrasp experiment paper``: the paper's experiments end to end, one report."""

from __future__ import annotations

import contextlib
import json
import socket
import tempfile

from fgrasp_core.errors import InputError

__all__ = ["COMMANDS", "register", "local_service", "study_service", "free_port"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("experiment",)


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def local_service(*, workers: int = 2, prefix: str = "fgrasp/experiment"):
    """Start a grasp service replica on a free loopback port; yield a client of it.

    The service and the client are stopped and closed on every path.
    """
    from grasp_service.client import GraspClient
    from grasp_service.service import GraspService
    from grasp_service.service_config import ServiceConfig

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with tempfile.TemporaryDirectory(prefix="fgrasp-exp-") as data_dir:
        service = GraspService(ServiceConfig(prefix=prefix, listen=(endpoint,),
                                             workers=workers, data_dir=data_dir)).start()
        try:
            with GraspClient(prefix=prefix, connect=[endpoint], timeout=300.0,
                             discover_timeout=5.0) as client:
                yield client
        finally:
            service.stop()


def study_service(args):
    """Return the grasp service a study runs against, as a context manager yielding a
    client: the ``--remote`` replicas (``--prefix``, ``--connect``), else a local
    replica of ``--workers`` worker processes on a free loopback port."""
    if args.remote:
        from grasp_service.client import GraspClient

        return GraspClient(prefix=args.prefix, connect=args.connect, timeout=300.0)
    return local_service(workers=args.workers)


def register(subparsers) -> None:
    """Add ``experiment`` to the ``fgrasp`` sub-commands."""
    from fgrasp_core.cli_support import with_examples

    p = subparsers.add_parser(
        "experiment", help="run the paper's experiments, write a report",
        description="Run an experiment set in the pybullet simulator and write "
                    "OUT/report.html (self-contained), OUT/metrics.json and the PNGs. "
                    "'paper': every library object through the loopback service (capture, "
                    "one stroke, estimate, mesh, plan uniform / estimated / lcb, grasp "
                    "trials), five runs each; --quick: the case-study pair. 'active': "
                    "active strokes against random ones and explore-to-grasp against one "
                    "stroke; the report is rewritten after each object, so a stopped run "
                    "leaves what it measured. 'grasps': the hold margin calibrated against "
                    "trials over the whole quality range, and the top five of each ranking "
                    "(uniform, estimated, lcb:2, p_hold) on every graspable object. "
                    "'generalise': held-out generated objects nobody tuned for, explored "
                    "(active, budget 2), estimated and scored against their truth. All "
                    "print their duration at the end.",
        **with_examples("fgrasp experiment paper --quick -o demo-out   # what 'make demo' runs",
                        "fgrasp experiment paper -o out --objects yellow_mug black_cup --runs 3",
                        "fgrasp experiment paper --quick -o out-old --meshing first-release",
                        "fgrasp experiment active --quick -o out-active",
                        "fgrasp experiment active -o out-active --objects cork_trivet "
                        "--grasp-objects brush",
                        "fgrasp experiment grasps --quick -o out-grasps",
                        "fgrasp experiment grasps -o out-grasps --objects hammer brush "
                        "--seeds 2",
                        "fgrasp experiment generalise -o out-gen --n 10"))
    p.add_argument("which", choices=("paper", "active", "grasps", "generalise"),
                   help="the experiment set: 'paper' (the paper's experiments), 'active' "
                        "(active exploration against random strokes), 'grasps' (the hold "
                        "margin's calibration and the comparison of rankings) or 'generalise' "
                        "(held-out generated objects)")
    p.add_argument("-o", "--out", required=True, help="output directory for the report")
    p.add_argument("--force", action="store_true",
                   help="write into an output directory that is not empty")
    p.add_argument("--quick", action="store_true",
                   help="the case-study pair (black cup, yellow mug), two runs each")
    p.add_argument("--objects", nargs="+",
                   help="library object names or object JSON files (default: all fifteen)")
    p.add_argument("--seed", type=int, default=None,
                   help="paper: seed of the first run (default 0); generalise: seed of the "
                        "first generated object (default: the held-out range's first)")
    p.add_argument("--runs", type=int, default=None,
                   help="runs per object for repeatability (default 5; --quick 2)")
    p.add_argument("--candidates", type=int, default=1000, help="grasp candidates per mode")
    p.add_argument("--top", type=int, default=5, help="grasps executed per mode")
    p.add_argument("--no-grasps", action="store_true", help="estimation only")
    p.add_argument("--meshing", choices=("fast", "first-release"), default="fast",
                   help="paper: 'fast' (default: FFT Poisson sized to the object, "
                        "decimated) or 'first-release' (screened Poisson at depth 8, "
                        "no decimation) meshes for the grasp study")
    p.add_argument("--workers", type=int, default=2, help="service workers (local service)")
    p.add_argument("--remote", action="store_true", help="use a running fgrasp service")
    p.add_argument("--connect", action="append", default=None,
                   help="zenoh endpoint of the service for --remote")
    p.add_argument("--prefix", default="fgrasp/default", help="service key prefix (--remote)")
    p.add_argument("--json", action="store_true", help="print metrics.json to stdout")
    p.set_defaults(func=run_experiment)
    from .active_commands import add_arguments as add_active_arguments
    from .generalise_commands import add_arguments as add_generalise_arguments
    from .grasp_commands import add_arguments as add_grasp_arguments

    add_active_arguments(p)
    add_grasp_arguments(p)
    add_generalise_arguments(p)


def run_experiment(args) -> int:
    """Handle ``fgrasp experiment paper`` (and dispatch ``experiment active``)."""
    if args.which == "active":
        from .active_commands import run_active

        return run_active(args)
    if args.which == "generalise":
        from .generalise_commands import run_generalise_command

        return run_generalise_command(args)
    if args.which == "grasps":
        from .grasp_commands import run_grasps

        return run_grasps(args)
    from fgrasp_core.fileio import check_output_dir, removing_new_dirs
    from meshing.reconstruct import LEGACY_OPTIONS
    from robot_bridge.objects.library import list_objects
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    from .paper import run_paper
    from .runner import RunConfig

    check_output_dir(args.out, force=args.force, option="-o")
    runs = args.runs if args.runs is not None else (2 if args.quick else 5)
    if runs < 1 or runs > 20:
        raise InputError(f"--runs must be in [1, 20], got {runs}", field="runs", code="range")
    if args.objects:
        known = set(list_objects())
        for name in args.objects:
            if name not in known and not name.endswith(".json"):
                raise InputError(f"--objects: unknown object {name!r}; known: "
                                 f"{', '.join(sorted(known))}", field="objects",
                                 code="missing")
    mesh_options = dict(LEGACY_OPTIONS) if args.meshing == "first-release" else {}
    # the trials in two pybullet worlds at once: same outcomes, about half the time
    config = RunConfig(n_candidates=args.candidates, top=args.top, mesh_options=mesh_options,
                       trial_processes=2)

    def backend(name, seed):
        return PybulletBackend(name, seed=seed)

    with removing_new_dirs(args.out), study_service(args) as client:
        metrics = run_paper(client, backend, args.out, objects=args.objects,
                            seed=0 if args.seed is None else args.seed,
                            runs=runs, quick=args.quick,
                            grasp_objects=[] if args.no_grasps else None, config=config)
    if args.json:
        print(json.dumps(metrics))
    else:
        print(format_summary(metrics))
    return 0


def format_summary(metrics: dict) -> str:
    """Return the short table printed at the end of a run."""
    lines = [f"{'object':<22} {'mat t/f':>7} {'MAE expl':>8} {'MAE unexpl':>10} "
             f"{'in 2SD':>6} {'SD u/t':>6}  grasps (uniform / low side / estimated / lcb)"]
    study = metrics.get("grasp_study", {})

    def f(v, d=3):
        return "-" if v is None else f"{v:.{d}f}"

    for name, m in metrics["objects"].items():
        if m.get("failed"):
            lines.append(f"{name:<22} first run failed: {m['error']}")
            continue
        s = study.get(name, {})
        g = " / ".join(f"{s[k]['success']}/{max(s[k].get('requested', 0), s[k]['trials'])}"
                       if k in s else "-"
                       for k in ("uniform", "uniform_low_side", "estimated", "lcb"))
        lines.append(f"{name:<22} {m['materials_true']:>3}/{m['materials_found']:<3} "
                     f"{f(m['mae_explored']):>8} {f(m['mae_unexplored']):>10} "
                     f"{f(m['within_2sd'], 2):>6} {f(m['sd_untouched_over_touched'], 2):>6}  "
                     f"{g if s else '-'}")
    for t in metrics.get("targets", []):
        lines.append(f"[{'met' if t['met'] else 'NOT met'}] {t['target']}: {t['measured']}")
    lines.append(f"report: {metrics.get('report')}")
    if metrics.get("seconds_total") is not None:
        lines.append(f"took {metrics['seconds_total']:.0f} s")
    return "\n".join(lines)


