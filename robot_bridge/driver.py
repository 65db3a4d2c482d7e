"""A robot driver: any RobotBackend served over zenoh (``fgrasp.robot/1``).

The driver declares one queryable on ``<prefix>/robot/<name>/*`` and answers
the operations of ``docs/robot-driver-protocol.md``. Robot motions take
seconds and a robot does one at a time, so the zenoh callback only decodes and
validates a request, answers ``state`` at once, and hands every other
operation to one worker thread, which is the only thread that touches the
backend. When more than ``limits.queue_limit`` motions already wait, a request
gets a ``busy`` error instead of queueing without bound. A bad request gets an
error reply and the driver keeps serving.

Run one as a process (wrapping the pybullet backend)::

    python -m robot_bridge.driver --backend pybullet --object mug --name sim \\
        --listen tcp/127.0.0.1:7448

or in-process with :func:`serve_driver`.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import inspect
import json
import logging
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from fgrasp_core.checks import InputError
from fgrasp_core.zenoh import check_endpoints, open_session
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from grasp_service.grasp import pose_to_msg

from .backend import (
    DEFAULT_GRASP_FORCE,
    DEFAULT_NORMAL_FORCE,
    DEFAULT_PRESS_DIRECTION,
    RobotBackend,
    TrialResult,
)
from .wire import (
    DEFAULT_DRIVER_ENDPOINT,
    DEFAULT_PREFIX,
    INPUT_CODES,
    JSON_ENCODING,
    OPS,
    PLY_ENCODING,
    SCHEMA,
    DriverLimits,
    check_name,
    check_prefix,
    decode_request,
    encode_json,
    error_body,
    op_key,
    parse_capture,
    parse_execute,
    parse_explore,
    parse_reset,
)

__all__ = ["RobotDriver", "serve_driver", "load_backend", "main", "BACKEND_ALIASES",
           "add_driver_arguments", "driver_process"]

log = logging.getLogger("robot_bridge.driver")

#: Short names for ``--backend``; anything else is ``module:factory``.
BACKEND_ALIASES = {"pybullet": "robot_bridge.sim.pybullet_backend:PybulletBackend"}

_STOP = object()


class RobotDriver:
    """Serves one RobotBackend under ``<prefix>/robot/<name>/*``.

    Parameters
    ----------
    backend : RobotBackend
        The robot. Only the driver's worker thread calls it; the driver does
        not close it (its owner does).
    name : str
        The robot's name, one key chunk.
    prefix : str
        The namespace (default ``fgrasp/default``).
    listen, connect : sequence of str
        zenoh endpoints (loopback by default: listen on ``tcp/127.0.0.1:7448``).
    config : str, path, dict or None
        A zenoh JSON5 config to start from (see :func:`robot_bridge.wire.zenoh_config`).
    limits : DriverLimits or None
        Queue bound and request bounds.
    session : zenoh.Session or None
        Serve on this session instead of opening one (it is then not closed here).
    """

    def __init__(self, backend: RobotBackend, *, name: str, prefix: str = DEFAULT_PREFIX,
                 listen=(DEFAULT_DRIVER_ENDPOINT,), connect=(), config=None,
                 limits: DriverLimits | None = None, session=None):
        if not isinstance(backend, RobotBackend):
            raise InputError(f"backend: expected a RobotBackend, got {type(backend).__name__}",
                             field="backend", code="format")
        self.backend = backend
        # a backend written before press_direction existed presses straight down only
        self._takes_press = "press_direction" in inspect.signature(backend.explore).parameters
        self.name = check_name(name)
        self.prefix = check_prefix(prefix)
        self.limits = limits if limits is not None else DriverLimits()
        self.listen = tuple(check_endpoints(listen, "listen"))
        self.connect = tuple(check_endpoints(connect, "connect"))
        self._config = config
        self._session = session
        self._own_session = session is None
        self._queryable = None
        self._queue: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self._inflight = 0  # queued + running motions
        self._current: str | None = None
        self._served = 0
        self._failed = 0
        self._closing = False
        self._closed = threading.Event()
        self._worker: threading.Thread | None = None
        self._started = 0.0
        self._zenoh = None

    # -- life cycle ---------------------------------------------------------------------

    @property
    def key(self) -> str:
        """The key expression the driver serves, ``<prefix>/robot/<name>/*``."""
        return op_key(self.prefix, self.name, "*")

    def start(self) -> RobotDriver:
        """Open the session, start the worker and declare the queryable; return self."""
        import zenoh

        self._zenoh = zenoh
        if self._session is None:
            self._session = open_session(self._config, listen=list(self.listen) or None,
                                         connect=list(self.connect) or None)
        self._started = time.monotonic()
        self._worker = threading.Thread(target=self._work, name=f"driver-{self.name}",
                                        daemon=True)
        self._worker.start()
        try:
            self._queryable = self._session.declare_queryable(self.key, self._on_query)
        except Exception:
            self.close()
            raise
        log.info("driver %r serving %s (listen %s, connect %s)", self.name, self.key,
                 list(self.listen), list(self.connect))
        return self

    def close(self, join_timeout: float = 120.0) -> None:
        """Stop serving: refuse new requests, answer queued ones ``closed``, let the
        running motion finish (up to ``join_timeout`` s), close the session. Idempotent."""
        with self._lock:
            if self._closing:
                already = True
            else:
                already, self._closing = False, True
        if already:
            self._closed.wait(join_timeout)
            return
        if self._queryable is not None:
            try:
                self._queryable.undeclare()
            except Exception as exc:  # the session may already be gone
                log.debug("undeclare failed: %s", exc)
        # Answer whatever still waits, then stop the worker after the running motion.
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not _STOP:
                self._reply_error(item[0], "closed", "the driver is shutting down")
        self._queue.put(_STOP)
        if self._worker is not None:
            self._worker.join(join_timeout)
            if self._worker.is_alive():
                log.warning("driver %r: a motion still runs after %.0f s; closing anyway",
                            self.name, join_timeout)
        if self._own_session and self._session is not None:
            self._session.close()
        self._closed.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the driver is closed (True) or ``timeout`` s pass (False)."""
        return self._closed.wait(timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def state(self) -> dict:
        """Return the ``state`` reply body (no backend call)."""
        with self._lock:
            queued = self._inflight - (1 if self._current is not None else 0)
            return {
                "name": self.name, "prefix": self.prefix, "ops": list(OPS),
                "backend": type(self.backend).__name__,
                "busy": self._current is not None, "current": self._current,
                "queued": max(queued, 0), "served": self._served, "failed": self._failed,
                "uptime": time.monotonic() - self._started if self._started else 0.0,
                "closing": self._closing, "limits": self.limits.to_dict(),
            }

    # -- the zenoh callback (must not block) --------------------------------------------

    def _op_of(self, key: str) -> str:
        """Return the operation a query key asks for; raise InputError for none."""
        base = op_key(self.prefix, self.name, "")
        if key.startswith(base) and "/" not in key[len(base):]:
            op = key[len(base):]
            if op in OPS:
                return op
            if not any(c in op for c in "*$"):
                raise InputError(f"unknown operation {op!r}; this driver answers "
                                 f"{', '.join(OPS)}", field="key", code="unknown_op")
        state_key = self._zenoh.KeyExpr(op_key(self.prefix, self.name, "state"))
        if self._zenoh.KeyExpr(key).intersects(state_key):
            return "state"  # a wildcard query (discovery) is answered with the state only
        raise InputError(f"key {key!r}: wildcard queries are answered for 'state' only",
                         field="key", code="unknown_op")

    def _on_query(self, query) -> None:
        op = "?"
        try:
            op = self._op_of(str(query.key_expr))
            payload = query.payload.to_bytes() if query.payload is not None else b""
            body = decode_request(payload, max_bytes=self.limits.max_request_bytes)
            if op == "state":
                self._reply_json(query, op, self.state())
                return
            args = self._parse(op, body)
            with self._lock:
                if self._closing:
                    refused = ("closed", "the driver is shutting down")
                elif self._inflight >= self.limits.queue_limit + 1:
                    refused = ("busy", f"robot {self.name!r} is running {self._current!r} "
                                       f"with {self._inflight - 1} request(s) queued "
                                       f"(limit {self.limits.queue_limit}); retry later")
                else:
                    refused = None
                    self._inflight += 1
                    # under the lock, so close() cannot miss it when it drains the queue
                    self._queue.put((query, op, args))
            if refused is not None:
                self._reply_error(query, *refused)
        except InputError as exc:
            with self._lock:
                self._failed += 1
            self._reply_error(query, _input_code(exc), str(exc), exc.field)
        except Exception as exc:  # a callback must answer; exceptions here are only logged
            log.exception("driver %r: %s request failed", self.name, op)
            self._reply_error(query, "internal", f"{type(exc).__name__}: {exc}")

    def _parse(self, op: str, body: dict):
        if op == "reset":
            return (parse_reset(body),)
        if op == "capture":
            return (parse_capture(body, self.limits),)
        if op == "explore":
            return parse_explore(body, self.limits, DEFAULT_NORMAL_FORCE)
        if op == "execute":
            return parse_execute(body, self.limits, DEFAULT_GRASP_FORCE)
        return ()

    # -- the worker: the one thread that moves the robot --------------------------------

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            query, op, args = item
            with self._lock:
                self._current = op
            error = None
            try:
                payload, encoding = self._run(op, args)
            except InputError as exc:
                error = (_input_code(exc), str(exc), exc.field)
            except Exception as exc:
                log.exception("driver %r: backend failed in %s", self.name, op)
                error = ("internal", f"{type(exc).__name__}: {exc}", "")
            # Book-keep before replying: a caller holding the reply sees the robot
            # idle in `state`, and its next motion is never refused as busy.
            with self._lock:
                self._current = None
                self._inflight -= 1
                self._served += 1
                self._failed += 0 if error is None else 1
            if error is None:
                self._reply(query, op, payload, encoding)
            else:
                self._reply_error(query, *error)

    def _run(self, op: str, args: tuple) -> tuple[bytes, str]:
        """Run one motion on the backend; return the reply payload and its encoding."""
        b = self.backend
        if op == "reset":
            b.reset(args[0])
            return encode_json({"ok": True, "seed": args[0]}), JSON_ENCODING
        if op == "object_pose":
            return encode_json({"pose": pose_to_msg(b.object_pose())}), JSON_ENCODING
        if op == "capture":
            cloud = b.capture(args[0])
            if not isinstance(cloud, PointCloud):
                raise TypeError(f"backend capture returned {type(cloud).__name__}, "
                                f"not PointCloud")
            return cloud.to_ply(), PLY_ENCODING
        if op == "explore":
            start, end, force, press = args
            if self._takes_press:
                trace = b.explore(start, end, normal_force=force, press_direction=press)
            elif float(press @ DEFAULT_PRESS_DIRECTION) > 1.0 - 1e-9:
                trace = b.explore(start, end, normal_force=force)
            else:
                raise InputError(f"press_direction: backend {type(b).__name__} presses "
                                 f"straight down only (its explore takes no press_direction)",
                                 field="press_direction", code="invalid")
            if not isinstance(trace, HapticTrace):
                raise TypeError(f"backend explore returned {type(trace).__name__}, "
                                f"not HapticTrace")
            return encode_json({"trace": trace.to_dict()}), JSON_ENCODING
        grasp, force = args  # execute
        result = b.execute(grasp, grasp_force=force)
        if not isinstance(result, TrialResult):
            raise TypeError(f"backend execute returned {type(result).__name__}, "
                            f"not TrialResult")
        return encode_json({"result": result.to_dict()}), JSON_ENCODING

    # -- replies ------------------------------------------------------------------------

    def _reply(self, query, op: str, payload: bytes, encoding: str) -> None:
        try:
            query.reply(op_key(self.prefix, self.name, op), payload,
                        encoding=self._zenoh.Encoding(encoding))
        except self._zenoh.ZError as exc:  # the caller went away; nothing to tell
            log.debug("driver %r: reply to %s not sent: %s", self.name, op, exc)
        finally:
            _finalise(query)

    def _reply_json(self, query, op: str, body: dict) -> None:
        self._reply(query, op, encode_json(body), JSON_ENCODING)

    def _reply_error(self, query, code: str, message: str, field: str = "") -> None:
        try:
            query.reply_err(error_body(code, message, field),
                            encoding=self._zenoh.Encoding(JSON_ENCODING))
        except Exception as exc:
            log.debug("driver %r: error reply not sent: %s", self.name, exc)
        finally:
            _finalise(query)


def _input_code(exc: InputError) -> str:
    """Return the wire code of a backend's InputError: its own when the protocol
    knows it as an input error, else ``invalid`` (so the client still raises InputError)."""
    return exc.code if exc.code in INPUT_CODES else "invalid"


def _finalise(query) -> None:
    """Finalise a query at once so the caller is not left waiting for its timeout."""
    try:
        query.drop()
    except Exception as exc:  # already finalised
        log.debug("query drop: %s", exc)


def serve_driver(backend: RobotBackend, *, name: str, prefix: str = DEFAULT_PREFIX,
                 listen=(DEFAULT_DRIVER_ENDPOINT,), connect=(), config=None,
                 limits: DriverLimits | None = None, session=None) -> RobotDriver:
    """Return a started :class:`RobotDriver` serving ``backend`` (non-blocking).

    Close it (or use it as a context manager) to stop; :meth:`RobotDriver.wait`
    blocks until it is closed. See :class:`RobotDriver` for the parameters.
    """
    return RobotDriver(backend, name=name, prefix=prefix, listen=listen, connect=connect,
                       config=config, limits=limits, session=session).start()


def load_backend(spec: str) -> Callable[..., RobotBackend]:
    """Return the backend factory named by ``spec``.

    ``spec`` is an alias (``pybullet``), ``package.module:callable``, or
    ``path/to/file.py:callable`` (a driver author's backend in a plain file).
    """
    target = BACKEND_ALIASES.get(spec, spec)
    module_name, sep, attr = target.rpartition(":")
    if not sep or not module_name or not attr:
        raise InputError(f"--backend {spec!r}: expected one of {sorted(BACKEND_ALIASES)}, "
                         f"'module:factory' or 'file.py:factory'", field="backend",
                         code="format")
    if module_name.endswith(".py"):
        path = Path(module_name)
        if not path.is_file():
            raise InputError(f"--backend {spec!r}: no file {module_name}", field="backend",
                             code="missing")
        mod_spec = importlib.util.spec_from_file_location(f"_fgrasp_backend_{path.stem}", path)
        module = importlib.util.module_from_spec(mod_spec)
        mod_spec.loader.exec_module(module)
    else:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            raise InputError(f"--backend {spec!r}: cannot import {module_name!r} ({exc})",
                             field="backend", code="missing") from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise InputError(f"--backend {spec!r}: {module_name} has no callable {attr!r}",
                         field="backend", code="missing")
    return factory


def add_driver_arguments(p: argparse.ArgumentParser) -> None:
    """Add what every driver process is started with: ``--name``, ``--prefix``,
    ``--listen`` and ``--connect`` (the pybullet/module driver and the Franka driver)."""
    p.add_argument("--name", required=True, help="robot name: the <name> key chunk")
    p.add_argument("--prefix", default=DEFAULT_PREFIX, help=f"namespace (default {DEFAULT_PREFIX})")
    p.add_argument("--listen", action="append", default=None,
                   help="zenoh endpoint to listen on, repeatable "
                        f"(default {DEFAULT_DRIVER_ENDPOINT})")
    p.add_argument("--connect", action="append", default=[],
                   help="zenoh endpoint to connect to, repeatable")


def _parser() -> argparse.ArgumentParser:
    from fgrasp_core.cli_support import with_examples

    p = argparse.ArgumentParser(
        prog="python -m robot_bridge.driver",
        description="Serve a robot backend over zenoh (protocol fgrasp.robot/1, see "
                    "docs/robot-driver-protocol.md). Prints one JSON line "
                    '{"event": "ready", ...} to stdout once it serves; stops on SIGINT/SIGTERM.',
        **with_examples("python -m robot_bridge.driver --backend pybullet --object yellow_mug "
                        "--name sim &",
                        "fgrasp trial --robot sim --grasps grasps.json   # runs on that driver",
                        "python -m robot_bridge.driver --backend my_arm.py:make_backend --name "
                        "panda --listen tcp/0.0.0.0:7448"))
    p.add_argument("--backend", default="pybullet",
                   help="'pybullet', module:factory or file.py:factory; the factory is called as "
                        "factory(OBJECT, seed=SEED) (or factory(seed=SEED) without --object)")
    p.add_argument("--object", help="object name passed to the backend factory")
    p.add_argument("--seed", type=int, default=0, help="backend seed (default 0)")
    add_driver_arguments(p)
    p.add_argument("--config", "--zenoh-config", dest="zenoh_config", metavar="ZENOH.json5",
                   help="a zenoh JSON5 config file to start from, as fgrasp's --config "
                        "(--zenoh-config: the same, the older spelling)")
    d = DriverLimits()
    p.add_argument("--queue-limit", type=int, default=d.queue_limit,
                   help=f"motions allowed to wait behind the running one (default {d.queue_limit})")
    p.add_argument("--max-views", type=int, default=d.max_views, metavar="N",
                   help=f"most camera views one capture may ask for (default {d.max_views})")
    p.add_argument("--max-normal-force", type=float, default=d.max_normal_force, metavar="N",
                   help=f"largest stroke normal force in newtons a request may ask for "
                        f"(default {d.max_normal_force:g})")
    p.add_argument("--max-grasp-force", type=float, default=d.max_grasp_force, metavar="N",
                   help=f"largest grasp force in newtons a request may ask for (default "
                        f"{d.max_grasp_force:g})")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    return p


@contextlib.contextmanager
def driver_process(verbose: bool = False):
    """Run the body as a driver process: log to stderr (debug when ``verbose``) and yield
    a ``threading.Event`` that SIGINT and SIGTERM set; the caller's own signal handlers
    are back afterwards (so a test can call a driver's ``main`` in its process)."""
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    stop = threading.Event()
    old_handlers = {sig: signal.signal(sig, lambda *_: stop.set())
                    for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)


def main(argv: list[str] | None = None) -> int:
    """Run the driver process; return its exit status (2 on bad input)."""
    args = _parser().parse_args(argv)
    backend = None
    try:
        limits = DriverLimits(queue_limit=args.queue_limit, max_views=args.max_views,
                              max_normal_force=args.max_normal_force,
                              max_grasp_force=args.max_grasp_force)
        check_name(args.name, "--name")
        check_prefix(args.prefix)
        factory = load_backend(args.backend)
        backend = (factory(args.object, seed=args.seed) if args.object is not None
                   else factory(seed=args.seed))
        listen = args.listen if args.listen is not None else [DEFAULT_DRIVER_ENDPOINT]
        with driver_process(args.verbose) as stop, \
                serve_driver(backend, name=args.name, prefix=args.prefix, listen=listen,
                             connect=args.connect, config=args.zenoh_config,
                             limits=limits) as driver:
            print(json.dumps({"event": "ready", "schema": SCHEMA, "name": driver.name,
                              "prefix": driver.prefix, "key": driver.key, "listen": listen,
                              "connect": args.connect, "backend": type(backend).__name__}),
                  flush=True)
            while not stop.wait(0.2):
                pass
            served = driver.state()["served"]
        print(json.dumps({"event": "stopped", "name": args.name, "served": served}), flush=True)
        return 0
    except InputError as exc:
        print(f"robot_bridge.driver: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if backend is not None:
            backend.close()


if __name__ == "__main__":
    sys.exit(main())
