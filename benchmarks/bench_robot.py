"""Benchmark the pybullet robot: one grasp trial, one exploration stroke, one 3-view capture.

Targets: trial <= 3 s, stroke <= 5 s, capture of three views <= 2 s
(wall time, headless, this machine). Each figure is printed with the ratio to
a baseline measured in the same process:
- trial and stroke: the same number of bare physics steps of the idle scene
  (no IK, no control, no contacts), so the ratio is the cost of control,
  sensing and contact physics; the simulated time is printed too (how much
  faster than real time the trial runs);
- capture: one view, so the ratio says how the cost grows with the views.
Writes benchmarks/results/robot.json.

Run: .venv/bin/python benchmarks/bench_robot.py
"""

from __future__ import annotations

import json
import pathlib
import platform
import time

import numpy as np
import pybullet as pb

from grasp_service.grasp import Grasp
from robot_bridge.sim.pybullet_backend import PybulletBackend

REPEATS = 3


def top_grasp(x, y, z, width=0.07):
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[-1, 0, 0], [0, 1, 0], [0, 0, -1]])
    T[:3, 3] = [x, y, z]
    return Grasp(T, width, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2), np.zeros(2), 0.0,
                 "bench")


def best_of(fn, n=REPEATS):
    times, out = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times)), out


def bare_steps(backend: PybulletBackend, n: int) -> float:
    backend.reset()
    cid = backend.scene.client
    t0 = time.perf_counter()
    for _ in range(n):
        pb.stepSimulation(physicsClientId=cid)
    return time.perf_counter() - t0


def main() -> dict:
    res: dict = {"machine": platform.processor() or platform.machine(),
                 "python": platform.python_version(), "repeats": REPEATS}
    with PybulletBackend("yellow_mug", seed=0) as mug:
        t_best, t_med, r = best_of(lambda: mug.execute(top_grasp(0.5, 0.0, 0.075)))
        # every trial runs in a fresh world: its Panda counts the trial's steps
        # (after the 0.2 s the new world settles)
        n_steps = mug.panda.steps - 48
        base = bare_steps(mug, n_steps)
        res["trial"] = {"seconds_best": t_best, "seconds_median": t_med, "target": 3.0,
                        "success": bool(r.success), "physics_steps": int(n_steps),
                        "simulated_s": n_steps / 240.0,
                        "baseline_bare_steps_s": base, "ratio": t_best / base}
        t1, _, _ = best_of(lambda: mug.capture(1))
        t3, t3m, cloud = best_of(lambda: mug.capture(3))
        res["capture"] = {"views": 3, "seconds_best": t3, "seconds_median": t3m, "target": 2.0,
                          "points": len(cloud), "baseline_one_view_s": t1, "ratio": t3 / t1}
    with PybulletBackend("sandpaper_board", seed=0) as board:
        start, end = np.array([0.43, 0.0, 0.013]), np.array([0.57, 0.0, 0.013])
        counted = []

        def stroke():
            k0 = board.panda.steps
            out = board.explore(start, end)
            counted.append(board.panda.steps - k0)
            return out

        s_best, s_med, tr = best_of(stroke)
        n_steps = counted[-1]
        base = bare_steps(board, n_steps)
        res["stroke"] = {"seconds_best": s_best, "seconds_median": s_med, "target": 5.0,
                         "length_m": 0.14, "samples": len(tr), "physics_steps": int(n_steps),
                         "simulated_s": n_steps / 240.0,
                         "baseline_bare_steps_s": base, "ratio": s_best / base}
    for k in ("trial", "stroke", "capture"):
        v = res[k]
        ok = "ok" if v["seconds_best"] <= v["target"] else "OVER TARGET"
        base_key = [b for b in v if b.startswith("baseline")][0]
        print(f"{k:8s} {v['seconds_best']:6.2f} s (median {v['seconds_median']:.2f} s, target "
              f"<= {v['target']:g} s, {ok}); {base_key} {v[base_key]:.3f} s, "
              f"ratio {v['ratio']:.1f}"
              + (f"; simulates {v['simulated_s']:.1f} s" if "simulated_s" in v else ""))
    out = pathlib.Path(__file__).resolve().parent / "results" / "robot.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {out}")
    return res


if __name__ == "__main__":
    main()
