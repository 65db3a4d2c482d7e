"""Benchmark of the hardware backend's wire overhead (zenoh over loopback).

Each operation is timed through HardwareBackend -> driver -> a recorded robot
(answers computed once, returned instantly), against the baseline of the same
answer encoded and decoded in-process with the same codec (PLY for the cloud,
JSON for the rest) but no zenoh: the ratio is what the transport, the driver's
queue and worker hand-off add on top of the codec.

Run:  .venv/bin/python benchmarks/bench_robot_wire.py [--quick]
Writes benchmarks/results/robot_wire.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from friction_model.haptics import HapticTrace  # noqa: E402
from friction_model.pointcloud import PointCloud  # noqa: E402
from grasp_service.grasp import Grasp, pose_from_msg, pose_to_msg  # noqa: E402
from robot_bridge.backend import FailureStage, RobotBackend, TrialResult  # noqa: E402
from robot_bridge.driver import serve_driver  # noqa: E402
from robot_bridge.hardware import HardwareBackend  # noqa: E402
from robot_bridge.wire import encode_json  # noqa: E402

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "robot_wire.json")


class RecordedRobot(RobotBackend):
    """Returns a prepared cloud, trace and result at once (no simulation)."""

    def __init__(self, n_points: int, n_samples: int, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.cloud = PointCloud(rng.uniform(-0.3, 0.3, (n_points, 3)),
                                rng.integers(0, 256, (n_points, 3)) / 255.0)
        fn = 5.0 + rng.normal(0, 0.05, n_samples)
        self.trace = HapticTrace(rng.uniform(0, 0.1, (n_samples, 3)), 0.3 * fn, fn,
                                 np.arange(n_samples) / 1000.0)
        self.pose = np.eye(4)

    def reset(self, seed=None):
        return None

    def object_pose(self):
        return self.pose

    def capture(self, views=3):
        return self.cloud

    def explore(self, start, end, *, normal_force=5.0):
        return self.trace

    def execute(self, grasp, *, grasp_force=20.0):
        return TrialResult(grasp, True, FailureStage.NONE, 0.0)

    def close(self):
        return None


def grasp() -> Grasp:
    return Grasp(np.eye(4), 0.04, np.zeros((2, 3)), np.array([[0, 1.0, 0], [0, -1.0, 0]]),
                 np.array([0.5, 0.5]), np.zeros(2), 0.1, "estimated")


def timed(fn, repeat: int) -> float:
    """Return the median wall time (s) of ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, smaller cloud")
    args = ap.parse_args()
    n_points = 50_000 if args.quick else 300_000
    repeat = 5 if args.quick else 20
    robot = RecordedRobot(n_points, 2000)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ep = f"tcp/127.0.0.1:{port}"
    start, end = np.array([0.0, 0.0, 0.1]), np.array([0.05, 0.0, 0.1])
    g = grasp()
    rows = {}
    with serve_driver(robot, name="bench", listen=[ep]), \
            HardwareBackend("bench", connect=[ep]) as hw:
        state = hw.state()

        def codec(body):
            return json.loads(encode_json(body))

        cases = {
            "state": (hw.state, lambda: codec(state)),
            "object_pose": (hw.object_pose, lambda: pose_from_msg(
                codec({"pose": pose_to_msg(robot.pose)})["pose"])),
            f"capture_{n_points}_points": (lambda: hw.capture(3),
                                           lambda: PointCloud.from_ply(robot.cloud.to_ply())),
            "explore_2000_samples": (lambda: hw.explore(start, end),
                                     lambda: HapticTrace.from_dict(
                                         codec({"trace": robot.trace.to_dict()})["trace"])),
            "execute": (lambda: hw.execute(g), lambda: TrialResult.from_dict(
                codec({"result": robot.execute(g).to_dict()})["result"])),
        }
        for name, (wire, local) in cases.items():
            wire()  # warm up
            t_wire, t_local = timed(wire, repeat), timed(local, repeat)
            rows[name] = {"wire_s": t_wire, "codec_only_s": t_local,
                          "transport_s": t_wire - t_local, "ratio_to_codec": t_wire / t_local}
    ply_bytes = len(robot.cloud.to_ply())
    print(f"{'operation':<28} {'wire ms':>9} {'codec-only ms':>14} {'transport ms':>13} "
          f"{'ratio':>7}")
    for name, r in rows.items():
        print(f"{name:<28} {1e3 * r['wire_s']:9.2f} {1e3 * r['codec_only_s']:14.3f} "
              f"{1e3 * r['transport_s']:13.2f} {r['ratio_to_codec']:7.1f}")
    cap = rows[f"capture_{n_points}_points"]
    print(f"capture payload {ply_bytes / 1e6:.1f} MB -> {ply_bytes / cap['wire_s'] / 1e6:.0f} MB/s "
          f"end to end (incl. PLY encode/decode)")
    out = {"machine": platform.platform(), "python": platform.python_version(),
           "cpus": os.cpu_count(), "quick": args.quick, "repeat": repeat,
           "capture_ply_bytes": ply_bytes, "operations": rows}
    os.makedirs(os.path.dirname(RESULTS), exist_ok=True)
    with open(RESULTS, "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"wrote {RESULTS}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
