"""Benchmark active haptic exploration against random strokes on the library objects.

Issue 6's targets, measured in the pybullet simulator (PybulletBackend):
- active strokes reach the one-stroke error floor with at most half the
  strokes random straight strokes need, on average over the objects;
- on the cork trivet, two or three active strokes bring the unexplored MAE
  under 0.05, where one stroke cannot.

For every object and seed: one capture (shared by all methods), then
- ``one stroke``: the library's stroke across the most materials
  (:func:`robot_bridge.choose_stroke`, chosen from the ground truth, as a
  person would place it) - the one-stroke error floor;
- ``active``: :func:`robot_bridge.active.active_estimate`, the first stroke
  planned from the cloud's geometry alone, the whole budget spent;
- ``random``: :func:`robot_bridge.active.random_strokes_estimate`, same budget.
All three use the same estimator (colour GMM/GMR refined by
:func:`friction_model.spatial.spatial_update`); the colour-only one-stroke
figure is printed beside it. The error of an estimate is its MAE on points of
unexplored regions (scored against the library's ground truth; when no point
is unexplored, the MAE over all points). Strokes-to-floor: the first stroke
count whose seed-averaged error is within ``--tolerance`` of the one-stroke
floor (``budget + 1`` when never, flagged censored).

``--grasps`` adds issue 6's grasp study on the cork trivet, brush and hammer:
rotate-and-hold success of the top ``lcb:2`` grasps after explore-to-grasp
against those after one library stroke (the paper's colour-only estimate).

The study itself is :mod:`robot_bridge.experiment.active_study` (also behind
``fgrasp experiment active``); this script prints its figures and writes the JSON.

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

import numpy as np

from robot_bridge.experiment.active_study import GRASP_OBJECTS, run_active_study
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
    print(f"{'object':20s} {'floor':>6s} {'colour':>6s} | active error after 1..{args.budget} "
          f"| random error after 1..{args.budget} | strokes to floor A / R")
    for name, data in res["objects"].items():
        s = data["summary"]
        fmt = " ".join(_f(x) for x in s["active_error"])
        fmr = " ".join(_f(x) for x in s["random_error"])
        print(f"{name:20s} {s['floor_error']:6.3f} {s['floor_error_colour_only']:6.3f} | "
              f"{fmt} | {fmr} | {s['active_strokes_to_floor']}"
              f"{'+' if s['active_censored'] else ''} / {s['random_strokes_to_floor']}"
              f"{'+' if s['random_censored'] else ''}", flush=True)
    stf = res.get("strokes_to_floor")
    if stf:
        print(f"strokes to the one-stroke floor (+{args.tolerance}): active "
              f"{stf['active_mean']:.2f}, random {stf['random_mean']:.2f}, ratio "
              f"{stf['ratio_of_means']:.2f} (mean of per-object ratios "
              f"{stf['mean_of_ratios']:.2f}; target <= 0.5)")
    ct = res.get("cork_trivet")
    if ct:
        one = [x for x in ct["one_stroke_unexplored_mae"] if x is not None]
        one_c = [x for x in ct["one_stroke_colour_only_unexplored_mae"] if x is not None]
        print(f"cork trivet unexplored MAE: active after 1..{args.budget} strokes "
              f"{' '.join(_f(x) for x in ct['active_unexplored_mae'])}; one library stroke "
              f"{np.mean(one) if one else float('nan'):.3f} (colour only "
              f"{np.mean(one_c) if one_c else float('nan'):.3f}); target < 0.05 at 2-3 "
              f"strokes: {'met' if ct['met'] else 'not met'}")
    for name, g in res.get("grasps", {}).items():
        a, b = g["one_stroke"], g["explore_to_grasp"]
        print(f"grasps {name:14s}: one stroke {a['success']}/{a['trials']}, "
              f"explore-to-grasp {b['success']}/{b['trials']} "
              f"(strokes {g['strokes']})")
    res["seconds_total"] = time.perf_counter() - t_start
    out = pathlib.Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {out} ({res['seconds_total']:.0f} s)")
    return res


def _f(x) -> str:
    return "  -  " if x is None else f"{x:.3f}"


if __name__ == "__main__":
    main()
