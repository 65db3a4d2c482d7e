"""The Franka driver process: a Franka arm served over zenoh as ``fgrasp.robot/1``.

Run it beside the arm (any machine that reaches the FCI address)::

    python -m robot_bridge.franka.driver --host 172.16.0.2 --name panda \\
        --listen tcp/0.0.0.0:7448 [--wrench-key 0/ft_sensor/wrench/** --wrench-connect EP]

or against franky-sim on loopback, with a library object in its MuJoCo scene
and the scene's F/T sensor as the wrench topic (nothing to install but the
``dev`` extras)::

    python -m robot_bridge.franka.driver --sim yellow_mug --name sim

It prints one JSON line ``{"event": "ready", ...}`` once it serves and stops
on SIGINT/SIGTERM, like ``python -m robot_bridge.driver``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys

from fgrasp_core.checks import InputError
from fgrasp_core.zenoh import open_session

from ..driver import add_driver_arguments, driver_process, serve_driver
from ..wire import (
    DEFAULT_DRIVER_ENDPOINT,
    SCHEMA,
    DriverLimits,
    RobotUnavailable,
    check_name,
    check_prefix,
)

__all__ = ["main", "open_franka"]


@contextlib.contextmanager
def open_franka(*, host: str | None = None, sim: str | None = None, wrench_key=None,
                wrench_connect=(), arm: str = "fr3", realtime: bool = False):
    """Yield a connected :class:`~robot_bridge.franka.backend.FrankaBackend`; close all after.

    Exactly one of ``host`` (a real arm's FCI address) and ``sim`` (a library
    object to put in franky-sim's scene on loopback) is given. ``wrench_key``
    names a zenoh key of WrenchStamped CDR (reached through ``wrench_connect``);
    default: the robot's external wrench estimate, or with ``sim`` the scene's
    F/T sensor.
    """
    from .backend import FrankaBackend
    from .kinematics import FR3_LIMITS, PANDA_LIMITS
    from .wrench import WrenchTopic

    if (host is None) == (sim is None):
        raise InputError("give --host ADDRESS (a Franka) or --sim OBJECT (franky-sim), "
                         "one of them", field="host", code="missing")
    limits = {"fr3": FR3_LIMITS, "panda": PANDA_LIMITS}[arm]
    with contextlib.ExitStack() as stack:
        observer = None
        if sim is not None:
            from .sim_world import FrankySimWorld

            world = stack.enter_context(FrankySimWorld(sim))
            host, observer = world.hostname, world.observer()
            if wrench_key is None:
                wrench_key, wrench_connect = world.ft_key, [world.ft_endpoint]
        wrench = None
        if wrench_key is not None:
            session = open_session(connect=list(wrench_connect), listen=[])
            stack.callback(session.close)
            wrench = WrenchTopic(wrench_key, session)
        backend = FrankaBackend(host, wrench=wrench, observer=observer, limits=limits,
                                realtime=realtime)
        stack.callback(backend.close)
        yield backend


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m robot_bridge.franka.driver",
        description="Serve a Franka arm (franky-control) over zenoh, protocol fgrasp.robot/1 "
                    "(docs/robot-driver-protocol.md). Prints {\"event\": \"ready\", ...} once "
                    "it serves; stops on SIGINT/SIGTERM.")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--host", help="the arm's FCI address")
    where.add_argument("--sim", metavar="OBJECT",
                       help="run franky-sim on loopback with this library object (or object "
                            "file) instead of a real arm")
    add_driver_arguments(p)
    p.add_argument("--wrench-key", metavar="KEY",
                   help="zenoh key of a geometry_msgs/WrenchStamped (CDR) F/T topic (default: "
                        "the arm's O_F_ext_hat_K; with --sim the scene's F/T sensor)")
    p.add_argument("--wrench-connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint of the F/T publisher (repeatable)")
    p.add_argument("--arm", choices=("fr3", "panda"), default="fr3",
                   help="joint limits for IK (default fr3)")
    p.add_argument("--realtime", action="store_true",
                   help="enforce libfranka's real-time scheduling (PREEMPT_RT kernel)")
    p.add_argument("--max-grasp-force", type=float, default=70.0,
                   help="largest grasp force accepted, N (default 70, the hand's continuous)")
    p.add_argument("--max-normal-force", type=float, default=15.0,
                   help="largest stroke force accepted, N (default 15)")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the Franka driver; return its exit status (2 on bad input or no robot)."""
    args = _parser().parse_args(argv)
    logging.getLogger("franky_sim").setLevel(logging.WARNING)
    try:
        check_name(args.name, "--name")
        check_prefix(args.prefix)
        limits = DriverLimits(max_grasp_force=args.max_grasp_force,
                              max_normal_force=args.max_normal_force)
        listen = args.listen if args.listen is not None else [DEFAULT_DRIVER_ENDPOINT]
        with driver_process(args.verbose) as stop, \
                open_franka(host=args.host, sim=args.sim, wrench_key=args.wrench_key,
                            wrench_connect=args.wrench_connect, arm=args.arm,
                            realtime=args.realtime) as backend, \
                serve_driver(backend, name=args.name, prefix=args.prefix, listen=listen,
                             connect=args.connect, limits=limits) as driver:
            print(json.dumps({"event": "ready", "schema": SCHEMA, "name": driver.name,
                              "prefix": driver.prefix, "key": driver.key, "listen": listen,
                              "robot": backend.host, "wrench": backend.wrench.name,
                              "backend": "FrankaBackend"}), flush=True)
            while not stop.wait(0.2):
                pass
        print(json.dumps({"event": "stopped", "name": args.name}), flush=True)
        return 0
    except (InputError, RobotUnavailable) as exc:
        print(f"robot_bridge.franka.driver: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
