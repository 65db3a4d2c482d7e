"""Benchmark active haptic exploration against random strokes on the library objects.

The active-exploration targets, measured in the pybullet simulator (PybulletBackend):
- active strokes reach the one-stroke error floor with at most half the
  strokes random straight strokes need, on average over the objects;
- on the cork trivet, two or three active strokes bring the unexplored MAE
  under 0.05, where one stroke cannot.

What is measured, and how an estimate is scored (MAE over all object points against
the library's ground truth, the same points for every method; strokes to the
one-stroke floor counted per run within ``--tolerance``, ``budget + 1`` when never or
when the run failed), is :mod:`fgrasp_app.experiment.active_study`'s docstring. The
table printed gives the one-stroke floor refined and colour only, the mean error over
runs after each stroke active and random, strokes to the floor per run (mean, and the
runs that reached it) and every failed run with its reason.

``--grasps`` adds the grasp study on the cork trivet, brush and hammer:
rotate-and-hold success of the top ``lcb:2`` grasps after explore-to-grasp
against those after one library stroke (the paper's colour-only estimate).

The study is the one behind ``fgrasp experiment active``; this script prints its
figures and the targets, and writes the JSON.

Run: .venv/bin/python benchmarks/bench_active.py [--objects a,b] [--seeds 5] [--budget 4]
Writes benchmarks/results/active.json; the grasp study alone:
.venv/bin/python benchmarks/bench_active.py --objects "" --grasps --seeds 2 \
    -o benchmarks/results/active_grasps.json
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import time
import warnings

from fgrasp_app.experiment.active_commands import format_study_table
from fgrasp_app.experiment.active_study import GRASP_OBJECTS, active_targets, run_active_study
from robot_bridge.objects.library import list_objects


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default=",".join(list_objects()))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=4)
    ap.add_argument("--tolerance", type=float, default=0.01,
                    help="error within this of the one-stroke floor counts as reached")
    ap.add_argument("--grasps", action="store_true", help="also run the grasp study")
    ap.add_argument("-o", "--output", default=str(pathlib.Path(__file__).resolve().parent
                                                  / "results" / "active.json"))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    names = [n for n in args.objects.split(",") if n]
    load = list(os.getloadavg())
    t_start = time.perf_counter()
    study = run_active_study(names, seeds=args.seeds, budget=args.budget,
                             grasp_objects=GRASP_OBJECTS if args.grasps else (),
                             tolerance=args.tolerance, progress=True)
    res: dict = {"machine": platform.processor() or platform.machine(),
                 "python": platform.python_version(), "load_average": load, **study}
    print("\n".join(format_study_table(res)))
    for statement, met, measured in active_targets(res):
        print(f"[{'met' if met else 'NOT met'}] {statement}: {measured}")
    res["seconds_total"] = time.perf_counter() - t_start
    out = pathlib.Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {out} ({res['seconds_total']:.0f} s)")
    return res


if __name__ == "__main__":
    main()
