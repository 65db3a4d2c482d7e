"""The paper study's grasp outcomes and the friction transfer, old vs new meshing, same seeds.

For every library object and seed: one capture (3 views) and one stroke (the
experiment's, jittered per seed), one estimate, then the mesh twice, with the
first release's settings (``meshing.reconstruct.LEGACY_OPTIONS``: open3d
screened Poisson at depth 8, tangent-plane normals, no decimation) and with the
new defaults (FFT Poisson at a depth sized to the object and the finger pad,
normals towards the cameras, decimated). Per mesh:

- friction transfer: the area-weighted mean |face mu - true mu| at the face
  centroids (faces within 1 cm of the true surface), and the area fraction whose
  true mu lies within two predicted SDs;
- on the first seed only (as ``fgrasp experiment paper`` does), the grasp study:
  the top five grasps planned with ``uniform:<highest estimated mu>``,
  ``estimated`` and ``lcb:2`` (1000 candidates, 34-degree cone) and the five best
  uniform grasps on the low-friction part, each executed in the simulator (the
  same trial settings for both meshes); success counts per mode.

Writes benchmarks/results/meshing_study.json.

Run:  .venv/bin/python benchmarks/bench_meshing_study.py [--seeds 3] [--objects a,b]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

RESULTS = os.path.join(ROOT, "benchmarks", "results", "meshing_study.json")
MODES = ("uniform", "uniform_low_side", "estimated", "lcb")


def transfer_accuracy(spec, T, fm) -> dict:
    from robot_bridge.objects import true_friction

    m = fm.mesh
    truth = true_friction(spec, m.triangles_center, world_from_object=T, max_distance=0.01)
    ok = np.isfinite(truth)
    a = m.area_faces[ok]
    err = np.abs(fm.face_mu[ok] - truth[ok])
    within = err <= 2.0 * np.sqrt(fm.face_mu_var[ok])
    return {"mae": float(err @ a / a.sum()), "within_2sd": float(within @ a / a.sum()),
            "faces": int(fm.n_faces), "faces_on_surface": float(ok.mean())}


def grasp_study(robot, spec, T, fm, summary, seed) -> dict:
    from grasp_service.planner import plan
    from robot_bridge.experiment.runner import select_low_side

    mus = [m["mu"] for m in summary.get("materials", [])]
    high = float(max(mus)) if mus else float(np.max(spec.mu))
    plans = {}
    for key, mode in (("uniform", f"uniform:{high:.4f}"), ("estimated", "estimated"),
                      ("lcb", "lcb:2")):
        res = plan(fm, friction=mode, n_samples=1000, top_k=200 if key == "uniform" else 5,
                   seed=seed, max_tilt=0.6)
        grasps = list(res.grasps)
        if key == "uniform":
            plans["uniform_low_side"] = select_low_side(spec, T, grasps, 5)
            grasps = grasps[:5]
        plans[key] = grasps
    out = {}
    for mode in MODES:
        ok = 0
        for g in plans[mode]:
            robot.reset(seed)
            ok += robot.execute(g).success
        out[mode] = {"success": int(ok), "trials": len(plans[mode])}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    ap.add_argument("--objects", default=None, help="comma-separated (default: all)")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    from friction_model.checks import InputError
    from friction_model.pipeline import estimate_friction
    from meshing.reconstruct import LEGACY_OPTIONS, reconstruct_with_report
    from robot_bridge.experiment.runner import shifted_stroke
    from robot_bridge.objects.library import list_objects, load_object
    from robot_bridge.objects.strokes import hand_placed_stroke, hand_press_direction
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    names = args.objects.split(",") if args.objects else list_objects()
    settings = {"old": LEGACY_OPTIONS, "new": {}}
    rows: dict = {}
    t_all = time.perf_counter()
    for name in names:
        spec = load_object(name)
        rows[name] = {"seeds": {}}
        for seed in range(args.seeds):
            with PybulletBackend(name, seed=seed) as robot:
                T = robot.object_pose()
                cloud = robot.capture(3)
                start, end = shifted_stroke(spec, T, seed)
                try:
                    trace = robot.explore(start, end, press_direction=hand_press_direction(
                        spec, start, end, T))
                except InputError:
                    start, end, press = hand_placed_stroke(spec, T)
                    trace = robot.explore(start, end, press_direction=press)
                try:
                    est, summary = estimate_friction(cloud, trace, seed=seed)
                except InputError as exc:
                    rows[name]["seeds"][seed] = {"error": str(exc)}
                    continue
                entry = {}
                for label, opts in settings.items():
                    t = time.perf_counter()
                    fm, rep = reconstruct_with_report(est, seed=seed, **opts)
                    entry[label] = {"mesh_s": time.perf_counter() - t,
                                    **transfer_accuracy(spec, T, fm)}
                    if seed == 0:
                        entry[label]["grasps"] = grasp_study(robot, spec, T, fm, summary, seed)
                rows[name]["seeds"][seed] = entry
            e = rows[name]["seeds"].get(0, {})
            msg = "  ".join(f"{k}: mae {e[k]['mae']:.3f}" + (
                "  " + " ".join(f"{m}={v['success']}/{v['trials']}"
                                for m, v in e[k].get("grasps", {}).items()) if "grasps" in e[k]
                else "") for k in settings if k in e)
            print(f"{name} seed {seed}: {msg}", file=sys.stderr, flush=True)
    agg = {}
    for label in settings:
        maes = [s[label]["mae"] for r in rows.values() for s in r["seeds"].values()
                if label in s]
        w2 = [s[label]["within_2sd"] for r in rows.values() for s in r["seeds"].values()
              if label in s]
        study = {m: [0, 0] for m in MODES}
        for r in rows.values():
            g = r["seeds"].get(0, {}).get(label, {}).get("grasps", {})
            for m, v in g.items():
                study[m][0] += v["success"]
                study[m][1] += v["trials"]
        agg[label] = {"transfer_mae_mean": float(np.mean(maes)),
                      "within_2sd_mean": float(np.mean(w2)),
                      "mesh_s_mean": float(np.mean([s[label]["mesh_s"] for r in rows.values()
                                                    for s in r["seeds"].values()
                                                    if label in s])),
                      "grasp_study": {m: {"success": a, "trials": b}
                                      for m, (a, b) in study.items()}}
    load = os.getloadavg()
    result = {"benchmark": "paper study grasps and friction transfer, old vs new meshing",
              "command": "python benchmarks/bench_meshing_study.py"
                         + (f" --seeds {args.seeds}" if args.seeds != 3 else ""),
              "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "load_average_1_5_15": [round(x, 2) for x in load]},
              "objects": names, "seeds": args.seeds, "aggregate": agg, "rows": rows,
              "seconds": round(time.perf_counter() - t_all, 1)}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=1)
    for label, a in agg.items():
        gs = "  ".join(f"{m} {v['success']}/{v['trials']}" for m, v in a["grasp_study"].items())
        print(f"{label}: transfer MAE {a['transfer_mae_mean']:.4f}, within 2 SD "
              f"{a['within_2sd_mean']:.3f}, mesh {a['mesh_s_mean']:.2f} s; grasps {gs}")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
