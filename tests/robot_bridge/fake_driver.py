"""A scripted robot for the driver tests (test_driver_protocol.py, test_hardware.py):
FakeBackend with exact, known answers, the answers it gives, and a ``python -m
robot_bridge.driver`` child process to serve it from.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from grasp_service.grasp import Grasp
from robot_bridge.backend import FailureStage, RobotBackend, TrialResult

#: This file: ``--backend FILE:CALLABLE`` loads FakeBackend or slow_fake from it.
FAKE_DRIVER_FILE = Path(__file__).resolve()
REPO = FAKE_DRIVER_FILE.parents[2]
SPEC = f"{FAKE_DRIVER_FILE}:FakeBackend"


# -- a scripted robot ------------------------------------------------------------------

class FakeBackend(RobotBackend):
    """A robot with exact, known answers; records every call and its thread.

    ``explore`` with start == end raises InputError (field ``path``); a normal
    force of exactly 13 N raises RuntimeError (an unexpected driver failure), of
    14 N an InputError with a code the protocol does not know;
    ``execute`` succeeds when both contacts' mu >= 0.3, else fails at ROTATE.
    """

    def __init__(self, object_name: str = "box", *, seed: int = 0, delay: float = 0.0):
        self.object_name, self.seed, self.delay = object_name, seed, delay
        self.calls: list[tuple[str, tuple, int]] = []
        self.max_active = 0
        self.closed = False
        self._active = 0
        self._lock = threading.Lock()

    @contextlib.contextmanager
    def _motion(self, op, *args):
        with self._lock:
            self.calls.append((op, args, threading.get_ident()))
            self._active += 1
            self.max_active = max(self.max_active, self._active)
        try:
            if self.delay:
                time.sleep(self.delay)
            yield
        finally:
            with self._lock:
                self._active -= 1

    def reset(self, seed=None):
        with self._motion("reset", seed):
            if seed is not None:
                self.seed = seed

    def object_pose(self):
        with self._motion("object_pose"):
            return expected_pose()

    def capture(self, views=3):
        with self._motion("capture", views):
            return expected_cloud(views, self.seed)

    def explore(self, start, end, *, normal_force=5.0):
        with self._motion("explore", tuple(start), tuple(end), normal_force):
            if np.allclose(start, end):
                raise InputError("path: start and end coincide", field="path", code="range")
            if normal_force == 13.0:
                raise RuntimeError("sensor cable unplugged")
            if normal_force == 14.0:
                raise InputError("surface too soft to press", field="start", code="squishy")
            return expected_trace(start, end, normal_force)

    def execute(self, grasp, *, grasp_force=20.0):
        with self._motion("execute", grasp_force):
            ok = bool(np.min(grasp.contact_mu) >= 0.3)
            return TrialResult(grasp, ok, FailureStage.NONE if ok else FailureStage.ROTATE,
                               0.0 if ok else 0.02, "" if ok else "slipped while rotating",
                               0.25)

    def close(self):
        self.closed = True


def slow_fake(object_name: str = "box", *, seed: int = 0) -> FakeBackend:
    """A FakeBackend whose motions take 3 s (for timeouts and kills)."""
    return FakeBackend(object_name, seed=seed, delay=3.0)


def expected_pose() -> np.ndarray:
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [0.5, 0.1, 0.05]
    return T


def expected_cloud(views: int, seed: int) -> PointCloud:
    rng = np.random.default_rng(seed)
    n = 400 * views
    xyz = rng.uniform([0.4, 0.0, 0.0], [0.6, 0.2, 0.1], (n, 3))
    rgb = np.round(rng.uniform(0, 1, (n, 3)) * 255) / 255
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    return PointCloud(xyz, rgb, normals)


def expected_trace(start, end, normal_force) -> HapticTrace:
    s = np.linspace(0.0, 1.0, 40)[:, None]
    xyz = np.asarray(start) + (np.asarray(end) - np.asarray(start)) * s
    fn = np.full(40, float(normal_force)) + 0.01 * np.sin(np.arange(40))
    return HapticTrace(xyz, 0.4 * fn, fn, np.arange(40) * 0.01)


def make_grasp(mu: float = 0.5) -> Grasp:
    pose = np.eye(4)
    pose[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]  # approach straight down
    pose[:3, 3] = [0.5, 0.1, 0.15]
    return Grasp(pose, 0.05, np.array([[0.5, 0.075, 0.05], [0.5, 0.125, 0.05]]),
                 np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]), np.array([mu, mu]),
                 np.array([0.01, 0.02]), 0.12, "estimated")


class DriverProcess:
    """A ``python -m robot_bridge.driver`` child: stdout lines drained by a thread
    (so a chatty backend never blocks on a full pipe), stderr to a file."""

    def __init__(self, args, stderr_path: Path):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.stderr_path = stderr_path
        self._err = open(stderr_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([sys.executable, "-m", "robot_bridge.driver", *args],
                                     cwd=REPO, env=env, stdout=subprocess.PIPE,
                                     stderr=self._err)
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put(None)

    def stderr(self) -> str:
        self._err.flush()
        return self.stderr_path.read_text(errors="replace")[-3000:]

    def next_event(self, timeout: float) -> dict:
        """Return the next JSON event line on stdout (other lines, e.g. pybullet's
        banner, are skipped); fail after ``timeout`` s or if the process ends."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                pytest.fail(f"driver printed no event within {timeout} s: {self.stderr()}")
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            if line is None:
                self.proc.wait(5)
                pytest.fail(f"driver exited with {self.proc.returncode}: {self.stderr()}")
            with contextlib.suppress(ValueError):
                event = json.loads(line)
                if isinstance(event, dict) and "event" in event:
                    return event

    def stop(self, timeout: float = 10.0) -> int:
        proc = self.proc
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        self._err.close()
        return proc.returncode


@contextlib.contextmanager
def driver_process(*args: str, tmp_path: Path, ready_timeout: float = 30.0):
    """Run ``python -m robot_bridge.driver ARGS``; yield (DriverProcess, ready event).

    The process is stopped (SIGTERM, then SIGKILL) on exit, also on failure.
    """
    dp = DriverProcess(args, tmp_path / f"driver-{time.monotonic_ns()}.stderr")
    try:
        ready = dp.next_event(ready_timeout)
        assert ready["event"] == "ready", ready
        yield dp, ready
    finally:
        dp.stop()
