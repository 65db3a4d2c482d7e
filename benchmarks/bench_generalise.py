"""Time of ``fgrasp experiment generalise --n 10`` (target: under 10 minutes).

The machine is shared, so the study's wall time is printed beside a baseline
run in the same process: one capture (3 views) and one library stroke on the
yellow mug (``benchmarks/bench_robot.py`` measured 0.74 s + 1.1 s on an idle
machine). The ratio says how many such baselines the study costs, whatever
the load; the study's time on an idle machine is about that ratio times the
idle baseline.

Run: ``.venv/bin/python benchmarks/bench_generalise.py [--n 10] [--seed 1000] [--out PATH]``
Writes ``benchmarks/results/generalise_time.json``; the study's own metrics go
to a temporary folder (use ``fgrasp experiment generalise`` for the report).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

IDLE_BASELINE_S = 0.74 + 1.1   # bench_robot.py: capture of 3 views + one stroke, idle
TARGET_S = 600.0


def _baseline() -> float:
    from robot_bridge.objects import choose_stroke, hand_press_direction
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend("yellow_mug", seed=0) as robot:
        t = time.perf_counter()
        robot.capture(3)
        T = robot.object_pose()
        start, end = choose_stroke(robot.spec, T)
        robot.explore(start, end, press_direction=hand_press_direction(robot.spec, start,
                                                                       end, T))
        return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--seed", type=int, default=None, help="first object seed (default: "
                                                           "the held-out range)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                         "generalise_time.json"))
    args = ap.parse_args()
    from fgrasp_app.experiment.generalise import run_generalise

    b0 = _baseline()
    with tempfile.TemporaryDirectory(prefix="fgrasp-gen-") as d, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        study = run_generalise(d, n=args.n, first_seed=args.seed, progress=False)
        wall = time.perf_counter() - t
    b1 = _baseline()
    base = 0.5 * (b0 + b1)
    ratio = wall / base
    out = {"n": args.n, "seeds": study["seeds"], "wall_s": wall, "baseline_s": [b0, b1],
           "ratio_to_baseline": ratio, "idle_estimate_s": ratio * IDLE_BASELINE_S,
           "target_s": TARGET_S, "met": wall <= TARGET_S,
           "n_failed": study["summary"]["n_failed"],
           "load_average": os.getloadavg(), "machine": platform.machine(),
           "python": platform.python_version()}
    print(f"generalise --n {args.n}: {wall:.0f} s wall (target {TARGET_S:.0f} s: "
          f"{'met' if out['met'] else 'NOT met'}); baseline (capture + one stroke) "
          f"{b0:.1f} / {b1:.1f} s in this process; ratio {ratio:.0f}; about "
          f"{out['idle_estimate_s']:.0f} s on an idle machine; load {out['load_average']}")
    Path(args.out).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
