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
import sys
import time
import warnings

import numpy as np

from friction_model import estimate_friction
from friction_model.spatial import spatial_update
from robot_bridge.active import active_estimate, explore_to_grasp, random_strokes_estimate
from robot_bridge.objects.library import list_objects, true_friction
from robot_bridge.objects.strokes import choose_stroke
from robot_bridge.sim.pybullet_backend import PybulletBackend

GRASP_OBJECTS = ("cork_trivet", "brush", "hammer")


def score(spec, T, est) -> dict:
    """Return the unexplored / overall MAE and within-2-SD fraction of ``est``."""
    truth = true_friction(spec, est.cloud.xyz, world_from_object=T, max_distance=0.01)
    ok = np.isfinite(truth)
    err = np.abs(est.mu - truth)
    un = ok & ~est.explored
    overall = float(err[ok].mean())
    return {"mae_unexplored": float(err[un].mean()) if un.any() else None,
            "mae": overall, "error": float(err[un].mean()) if un.any() else overall,
            "within_2sd": float(np.mean(err[ok] <= 2 * est.mu_sd[ok]))}


def one_stroke(robot, cloud, spec, T, seed):
    start, end = choose_stroke(spec, T)
    trace = robot.explore(start, end)
    est, _ = estimate_friction(cloud, trace, seed=seed)
    return est, spatial_update(est, trace), (start, end)


def run_object(name: str, seeds: int, budget: int) -> dict:
    out = {"seeds": []}
    for seed in range(seeds):
        t0 = time.perf_counter()
        with PybulletBackend(name, seed=seed) as robot:
            spec, T = robot.spec, robot.object_pose()
            cloud = robot.capture(3)
            plain, refined, _ = one_stroke(robot, cloud, spec, T, seed)
            row = {"seed": seed, "one_stroke": score(spec, T, refined),
                   "one_stroke_colour_only": score(spec, T, plain)}
            for method, fn in (("active", active_estimate), ("random", random_strokes_estimate)):
                robot.reset(seed)
                kw = {"sd_threshold": None} if method == "active" else {}
                try:
                    res = fn(robot, budget=budget, seed=seed, cloud=cloud, **kw)
                except Exception as exc:  # a failed run is reported, the benchmark goes on
                    row[method] = {"error": f"{type(exc).__name__}: {exc}"}
                    continue
                row[method] = {"per_stroke": [score(spec, T, s.estimated) for s in res.steps],
                               "area_weighted_sd": res.area_weighted_sds,
                               "stop_reason": res.stop_reason.value,
                               "failed_strokes": len(res.failed)}
        row["seconds"] = time.perf_counter() - t0
        out["seeds"].append(row)
        print(f"  {name} seed {seed}: {row['seconds']:.1f} s", file=sys.stderr, flush=True)
    return out


def curve(rows, method, budget, key="error"):
    """Return the seed-mean of ``key`` after 1..budget strokes (a stroke count missing
    in a run - it stopped early - carries its last value forward)."""
    vals = []
    for r in rows:
        ps = r.get(method, {}).get("per_stroke")
        if not ps:
            continue
        v = [p[key] for p in ps]
        vals.append(v + [v[-1]] * (budget - len(v)))
    return np.mean(vals, axis=0) if vals else np.full(budget, np.nan)


def strokes_to(c: np.ndarray, target: float) -> tuple[int, bool]:
    hit = np.flatnonzero(c <= target)
    return (int(hit[0]) + 1, False) if len(hit) else (len(c) + 1, True)


def grasp_study(seeds: int, budget: int) -> dict:
    """Return rotate-and-hold success of explore-to-grasp vs one stroke per object."""
    from grasp_service.planner import plan
    from meshing import reconstruct

    out = {}
    for name in GRASP_OBJECTS:
        tallies = {"one_stroke": [0, 0], "explore_to_grasp": [0, 0], "strokes": []}
        for seed in range(seeds):
            with PybulletBackend(name, seed=seed) as robot:
                spec, T = robot.spec, robot.object_pose()
                cloud = robot.capture(3)
                plain, _, _ = one_stroke(robot, cloud, spec, T, seed)
                g1 = plan(reconstruct(plain, seed=seed), friction="lcb:2", n_samples=1000,
                          top_k=5, seed=seed).grasps
                robot.reset(seed)
                e2g = explore_to_grasp(robot, budget=budget, top=5, seed=seed, cloud=cloud)
                tallies["strokes"].append(len(e2g.steps))
                for key, grasps in (("one_stroke", g1), ("explore_to_grasp", e2g.grasps)):
                    for g in grasps:
                        t = robot.execute(g)
                        tallies[key][0] += int(t.success)
                        tallies[key][1] += 1
            print(f"  grasps {name} seed {seed}", file=sys.stderr, flush=True)
        out[name] = {k: ({"success": v[0], "trials": v[1]} if k != "strokes" else v)
                     for k, v in tallies.items()}
    return out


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
    t_start = time.perf_counter()
    res: dict = {"machine": platform.processor() or platform.machine(),
                 "python": platform.python_version(), "backend": "pybullet",
                 "seeds": args.seeds, "budget": args.budget, "tolerance": args.tolerance,
                 "load_average": list(os.getloadavg()), "objects": {}}
    print(f"{'object':20s} {'floor':>6s} {'colour':>6s} | active error after 1..{args.budget} "
          f"| random error after 1..{args.budget} | strokes to floor A / R")
    ratios, n_act, n_rnd = [], [], []
    for name in names:
        data = run_object(name, args.seeds, args.budget)
        rows = data["seeds"]
        floor = float(np.mean([r["one_stroke"]["error"] for r in rows]))
        colour = float(np.mean([r["one_stroke_colour_only"]["error"] for r in rows]))
        ca, cr = curve(rows, "active", args.budget), curve(rows, "random", args.budget)
        na, ca_cens = strokes_to(ca, floor + args.tolerance)
        nr, cr_cens = strokes_to(cr, floor + args.tolerance)
        summary = {"floor_error": floor, "floor_error_colour_only": colour,
                   "active_error": ca.tolist(), "random_error": cr.tolist(),
                   "active_within_2sd": curve(rows, "active", args.budget, "within_2sd").tolist(),
                   "random_within_2sd": curve(rows, "random", args.budget, "within_2sd").tolist(),
                   "active_strokes_to_floor": na, "active_censored": ca_cens,
                   "random_strokes_to_floor": nr, "random_censored": cr_cens,
                   "ratio": na / nr}
        data["summary"] = summary
        res["objects"][name] = data
        ratios.append(na / nr)
        n_act.append(na)
        n_rnd.append(nr)
        fmt = " ".join(f"{x:.3f}" for x in ca)
        fmr = " ".join(f"{x:.3f}" for x in cr)
        print(f"{name:20s} {floor:6.3f} {colour:6.3f} | {fmt} | {fmr} | "
              f"{na}{'+' if ca_cens else ''} / {nr}{'+' if cr_cens else ''}", flush=True)
    if names:
        _strokes_summary(res, args, ratios, n_act, n_rnd)
    if args.grasps:
        res["grasps"] = grasp_study(args.seeds, args.budget)
        for name, g in res["grasps"].items():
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


def _strokes_summary(res, args, ratios, n_act, n_rnd) -> None:
    mean_ratio = float(np.mean(ratios)) if ratios else float("nan")
    ratio_of_means = float(np.mean(n_act) / np.mean(n_rnd)) if n_rnd else float("nan")
    res["strokes_to_floor"] = {"active_mean": float(np.mean(n_act)),
                               "random_mean": float(np.mean(n_rnd)),
                               "ratio_of_means": ratio_of_means,
                               "mean_of_ratios": mean_ratio, "target": 0.5,
                               "met": bool(ratio_of_means <= 0.5)}
    print(f"strokes to the one-stroke floor (+{args.tolerance}): active "
          f"{np.mean(n_act):.2f}, random {np.mean(n_rnd):.2f}, ratio {ratio_of_means:.2f} "
          f"(mean of per-object ratios {mean_ratio:.2f}; target <= 0.5)")
    if "cork_trivet" in res["objects"]:
        rows = res["objects"]["cork_trivet"]["seeds"]
        per_seed = [[p["mae_unexplored"] for p in r["active"]["per_stroke"]]
                    for r in rows if "per_stroke" in r.get("active", {})]
        act = curve(rows, "active", args.budget, "error")
        one = [r["one_stroke"]["mae_unexplored"] for r in rows]
        one_c = [r["one_stroke_colour_only"]["mae_unexplored"] for r in rows]
        best23 = float(np.min(act[1:3])) if len(act) >= 3 else float("nan")
        res["cork_trivet"] = {"active_unexplored_mae": act.tolist(),
                              "active_unexplored_mae_per_seed": per_seed,
                              "one_stroke_unexplored_mae": one,
                              "one_stroke_colour_only_unexplored_mae": one_c,
                              "best_of_2_3_active": best23, "target": 0.05,
                              "met": bool(best23 < 0.05 and np.nanmean(
                                  [x for x in one_c if x is not None]) >= 0.05)}
        print(f"cork trivet unexplored MAE: active after 1..{args.budget} strokes "
              f"{' '.join(f'{x:.3f}' for x in act)}; one library stroke "
              f"{np.nanmean([x for x in one if x is not None]):.3f} (colour only "
              f"{np.nanmean([x for x in one_c if x is not None]):.3f}); target < 0.05 at 2-3 "
              f"strokes: {'met' if res['cork_trivet']['met'] else 'not met'}")


if __name__ == "__main__":
    main()
