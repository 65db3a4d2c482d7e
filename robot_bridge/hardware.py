"""The hardware backend: a RobotBackend whose robot is a driver reached over zenoh.

Every call is one zenoh query to ``<prefix>/robot/<name>/<op>`` (protocol
``fgrasp.robot/1``, see ``docs/robot-driver-protocol.md``); the driver may be
:mod:`robot_bridge.driver` wrapping the pybullet backend, or a Franka driver
speaking the same protocol. Nothing here waits without a bound: a missing
driver is reported at once (or after ``Timeouts.connect`` s while the zenoh
link comes up), a driver that does not answer after the operation's timeout.

Errors
------
InputError
    The driver refused the request's content (field and code as it reported).
RobotBusy
    The driver's motion queue is full.
RobotUnavailable
    No driver under that key, no zenoh peer, a timeout, or the driver shuts down.
RobotDriverError
    The driver answered with an internal failure or an unreadable reply.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from fgrasp_core.zenoh import check_endpoints, open_session
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from grasp_service.grasp import Grasp, pose_from_msg

from .backend import (
    DEFAULT_GRASP_FORCE,
    DEFAULT_NORMAL_FORCE,
    RobotBackend,
    TrialResult,
    check_press_direction,
)
from .wire import (
    DEFAULT_DRIVER_ENDPOINT,
    DEFAULT_PREFIX,
    JSON_ENCODING,
    SCHEMA,
    RobotBusy,
    RobotDriverError,
    RobotUnavailable,
    check_name,
    check_prefix,
    encode_json,
    op_key,
    raise_for_error,
)

__all__ = ["HardwareBackend", "Timeouts", "list_drivers", "RobotUnavailable", "RobotBusy",
           "RobotDriverError"]


@dataclass(frozen=True)
class Timeouts:
    """How long (s) the hardware backend waits for each operation's reply.

    ``connect`` bounds the wait for the driver to appear when the backend is
    created (the zenoh link and the driver's declarations take a moment).
    Motions on a real arm are slow; the defaults leave room for them.
    """

    connect: float = 3.0
    state: float = 2.0
    reset: float = 30.0
    object_pose: float = 5.0
    capture: float = 30.0
    explore: float = 60.0
    execute: float = 120.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > 0):
                raise InputError(f"timeouts.{f.name}: expected a finite number of seconds "
                                 f"> 0, got {v!r}", field=f"timeouts.{f.name}", code="range")

    @classmethod
    def coerce(cls, value) -> Timeouts:
        """Return Timeouts from ``None`` (defaults), a Timeouts, a dict of some
        fields, or one number (every operation, not ``connect``)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            names = {f.name for f in dataclasses.fields(cls)}
            unknown = sorted(set(value) - names)
            if unknown:
                raise InputError(f"timeouts: unknown field(s) {', '.join(unknown)}; known: "
                                 f"{', '.join(sorted(names))}", field="timeouts",
                                 code="format")
            return cls(**value)
        if isinstance(value, int | float) and not isinstance(value, bool):
            return cls(**{f.name: float(value) for f in dataclasses.fields(cls)
                          if f.name != "connect"})
        raise InputError(f"timeouts: expected Timeouts, a dict or a number, got "
                         f"{type(value).__name__}", field="timeouts", code="format")


class _NoDriver(RobotUnavailable):
    """Nothing answered the query at once: no queryable matches its key."""


def list_drivers(session, prefix: str = DEFAULT_PREFIX, timeout: float = 1.0) -> list[dict]:
    """Return the ``state`` of every driver answering under ``prefix``, by name.

    Parameters
    ----------
    session : zenoh.Session
    prefix : str
    timeout : float
        Seconds to wait for the drivers' answers.
    """
    import zenoh

    prefix = check_prefix(prefix)
    states = []
    replies = session.get(op_key(prefix, "*", "state"), payload=encode_json({}),
                          encoding=zenoh.Encoding(JSON_ENCODING), timeout=timeout,
                          target=zenoh.QueryTarget.ALL)
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            body = json.loads(reply.ok.payload.to_bytes())
        except (UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(body, dict) and body.get("schema") == SCHEMA and "name" in body:
            states.append(body)
    return sorted(states, key=lambda s: str(s["name"]))


class HardwareBackend(RobotBackend):
    """A robot reached through its driver over zenoh.

    Parameters
    ----------
    name : str
        The robot's name (the ``<name>`` chunk of the driver's keys).
    prefix : str
        The namespace (default ``fgrasp/default``).
    connect, listen : sequence of str
        zenoh endpoints; by default connect to ``tcp/127.0.0.1:7448``.
    config : str, path, dict or None
        A zenoh JSON5 config to start from.
    session : zenoh.Session or None
        Use this open session (not closed by :meth:`close`) instead of opening one.
    timeouts : Timeouts, dict, float or None
        Reply timeouts per operation, s (see :class:`Timeouts`).
    wait : bool
        Check at once that the driver answers (raising RobotUnavailable if not).

    Raises
    ------
    RobotUnavailable
        ``wait`` and the driver does not answer within ``timeouts.connect``;
        when other drivers answer under the prefix, at once, naming them.
    """

    def __init__(self, name: str, *, prefix: str = DEFAULT_PREFIX,
                 connect=(DEFAULT_DRIVER_ENDPOINT,), listen=(), config=None, session=None,
                 timeouts=None, wait: bool = True):
        import zenoh

        self._zenoh = zenoh
        self.name = check_name(name)
        self.prefix = check_prefix(prefix)
        self.timeouts = Timeouts.coerce(timeouts)
        self.connect = tuple(check_endpoints(connect, "connect"))
        self.listen = tuple(check_endpoints(listen, "listen"))
        self._own_session = session is None
        self._session = session if session is not None else open_session(
            config, listen=list(self.listen) or None, connect=list(self.connect) or None)
        self._closed = False
        if wait:
            try:
                self.wait_for_driver()
            except BaseException:
                self.close()
                raise

    # -- connection ---------------------------------------------------------------------

    def _where(self, op: str) -> str:
        return f"robot {self.name!r} {op} ({op_key(self.prefix, self.name, op)})"

    def wait_for_driver(self, timeout: float | None = None) -> dict:
        """Return the driver's state once it answers; raise RobotUnavailable after
        ``timeout`` s (default ``timeouts.connect``), or at once when other drivers
        answer under the prefix and this one does not."""
        timeout = self.timeouts.connect if timeout is None else float(timeout)
        deadline = time.monotonic() + timeout
        while True:
            state = self._state_or_none()
            if state is not None:
                return state
            others = [s["name"] for s in list_drivers(self._session, self.prefix,
                                                      timeout=min(1.0, self.timeouts.state))]
            if others:
                raise RobotUnavailable(
                    f"no driver named {self.name!r} under {self.prefix!r}; drivers answering "
                    f"there: {', '.join(map(str, others))}")
            if time.monotonic() >= deadline:
                break
            time.sleep(0.05)
        info = self._session.info
        if not (list(info.peers_zid()) or list(info.routers_zid())):
            raise RobotUnavailable(
                f"no zenoh peer reachable within {timeout:g} s (connect "
                f"{list(self.connect)}, listen {list(self.listen)}); is the driver running?")
        raise RobotUnavailable(
            f"no driver answers on {op_key(self.prefix, self.name, 'state')} within "
            f"{timeout:g} s (check the robot name and prefix)")

    def _state_or_none(self) -> dict | None:
        try:
            return self.state()
        except _NoDriver:
            return None

    def _call(self, op: str, body: dict, timeout: float) -> tuple[bytes, str]:
        """Send one request; return the reply's payload and encoding, or raise."""
        if self._closed:
            raise RobotUnavailable(f"{self._where(op)}: the hardware backend is closed")
        zenoh = self._zenoh
        key = op_key(self.prefix, self.name, op)
        t0 = time.monotonic()
        try:
            replies = self._session.get(key, payload=encode_json(body),
                                        encoding=zenoh.Encoding(JSON_ENCODING), timeout=timeout)
            for reply in replies:
                if reply.ok is not None:
                    return reply.ok.payload.to_bytes(), str(reply.ok.encoding)
                payload = reply.err.payload.to_bytes()
                if payload.strip() == b"Timeout":
                    raise RobotUnavailable(
                        f"{self._where(op)}: no reply within {timeout:g} s; a motion may "
                        f"still be running (see state())")
                raise_for_error(payload, self._where(op))
        except zenoh.ZError as exc:
            raise RobotUnavailable(f"{self._where(op)}: zenoh error {exc}") from None
        if time.monotonic() - t0 >= 0.9 * timeout:
            raise RobotUnavailable(f"{self._where(op)}: no reply within {timeout:g} s")
        raise _NoDriver(f"{self._where(op)}: no driver answers (is it running, under "
                               f"the same prefix and name, reachable at {list(self.connect)}?)")

    def _json(self, op: str, body: dict, timeout: float) -> dict:
        payload, _ = self._call(op, body, timeout)
        try:
            reply = json.loads(payload.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise RobotDriverError(f"{self._where(op)}: reply is not JSON ({exc})") from None
        if not isinstance(reply, dict) or reply.get("schema") != SCHEMA:
            got = reply.get("schema") if isinstance(reply, dict) else type(reply).__name__
            raise RobotDriverError(f"{self._where(op)}: reply schema {got!r}, expected "
                                   f"{SCHEMA!r}")
        return reply

    # -- the RobotBackend interface ------------------------------------------------------

    def state(self) -> dict:
        """Return the driver's state (busy, current operation, queue, limits)."""
        return self._json("state", {}, self.timeouts.state)

    def reset(self, seed: int | None = None) -> None:
        """Put the robot at home and the object at its start pose (on the driver)."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                                 or seed < 0):
            raise InputError(f"seed: expected an integer >= 0 or None, got {seed!r}",
                             field="seed", code="format")
        self._json("reset", {"seed": None if seed is None else int(seed)},
                   self.timeouts.reset)

    def object_pose(self) -> np.ndarray:
        """Return the (4, 4) ``world_from_object`` pose the driver reports."""
        reply = self._json("object_pose", {}, self.timeouts.object_pose)
        try:
            return pose_from_msg(reply.get("pose"), "pose")
        except InputError as exc:
            raise RobotDriverError(f"{self._where('object_pose')}: bad pose in reply: "
                                   f"{exc}") from None

    def capture(self, views: int = 3) -> PointCloud:
        """Return the driver's merged cloud of ``views`` viewpoints (base frame)."""
        if isinstance(views, bool) or not isinstance(views, int | np.integer):
            raise InputError(f"views: expected an integer, got {views!r}", field="views",
                             code="format")
        payload, _ = self._call("capture", {"views": int(views)}, self.timeouts.capture)
        if not payload.startswith(b"ply"):
            raise RobotDriverError(f"{self._where('capture')}: reply is not a PLY cloud "
                                   f"(starts {payload[:16]!r})")
        try:
            return PointCloud.from_ply(payload)
        except InputError as exc:
            raise RobotDriverError(f"{self._where('capture')}: bad PLY in reply: {exc}") from None

    def explore(self, start: np.ndarray, end: np.ndarray, *,
                normal_force: float = DEFAULT_NORMAL_FORCE,
                press_direction: np.ndarray | None = None) -> HapticTrace:
        """Slide the finger from ``start`` to ``end`` ((3,) m, base frame) pressing
        ``normal_force`` N along ``press_direction`` (default straight down); return the
        trace the driver measured (forces split about the press direction)."""
        start = check_vector(start, "start", 3)
        end = check_vector(end, "end", 3)
        force = _finite(normal_force, "normal_force")
        press = check_press_direction(press_direction, start, end)
        reply = self._json("explore", {"start": start.tolist(), "end": end.tolist(),
                                       "normal_force": force,
                                       "press_direction": press.tolist()},
                           self.timeouts.explore)
        try:
            return HapticTrace.from_dict(reply.get("trace"), "reply trace")
        except InputError as exc:
            raise RobotDriverError(f"{self._where('explore')}: {exc}") from None

    def execute(self, grasp: Grasp, *, grasp_force: float = DEFAULT_GRASP_FORCE) -> TrialResult:
        """Execute ``grasp`` with the rotate-and-hold test on the driver; return the
        result (carrying the caller's ``grasp`` object)."""
        if not isinstance(grasp, Grasp):
            raise InputError(f"grasp: expected a Grasp, got {type(grasp).__name__}",
                             field="grasp", code="format")
        force = _finite(grasp_force, "grasp_force")
        reply = self._json("execute", {"grasp": grasp.to_dict(), "grasp_force": force},
                           self.timeouts.execute)
        try:
            result = TrialResult.from_dict(reply["result"])
        except (KeyError, TypeError, ValueError) as exc:
            raise RobotDriverError(f"{self._where('execute')}: bad result in reply: "
                                   f"{exc!r}") from None
        return dataclasses.replace(result, grasp=grasp)

    def drivers(self) -> list[dict]:
        """Return the state of every driver answering under this backend's prefix."""
        return list_drivers(self._session, self.prefix, timeout=self.timeouts.state)

    def close(self) -> None:
        """Close the zenoh session (when this backend opened it); safe to call twice."""
        if getattr(self, "_closed", True):
            return
        self._closed = True
        if self._own_session:
            self._session.close()

    def __del__(self):
        # a forgotten session can stall interpreter exit; close() is the real way out
        with contextlib.suppress(Exception):
            self.close()


def _finite(value, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InputError(f"{field}: expected a number (N), got {type(value).__name__}",
                         field=field, code="format")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{field}: must be finite, got {v}", field=field, code="nan")
    return v
