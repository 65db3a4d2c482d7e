"""The paper study's grasp outcomes and the friction transfer, old vs new meshing, same seeds.

For every object and seed: one capture (3 views) and one stroke (the
experiment's, jittered per seed), one estimate, then the mesh twice, with the
first release's settings (``meshing.reconstruct.LEGACY_OPTIONS``: open3d
screened Poisson at depth 8, tangent-plane normals, no decimation) and with the
new defaults (FFT Poisson at a depth sized to the object and the finger pad,
normals towards the cameras, decimated). Per mesh:

- the meshing time (open3d imported before timing, so neither pays an import);
- friction transfer: the area-weighted mean |face mu - true mu| at the face
  centroids (faces within 1 cm of the true surface), and the area fraction whose
  true mu lies within two predicted SDs; and, since the two keep different
  amounts of the surface far from the cameras and the stroke, the fraction of
  the true surface each covers (within 2 mm) and the MAE of the nearest face's
  mu on the part both cover;
- the mesh's distance to the true surface (area-weighted samples): median and
  95th percentile of |signed distance|, overall and on the top 6 mm of the
  object (a cup's rim, where the palm comes closest);
- on the first ``--grasp-seeds`` seeds, the grasp study of ``fgrasp experiment
  paper``: the top five grasps planned with ``uniform:<highest estimated mu>``,
  ``estimated`` and ``lcb:2`` (1000 candidates, 34-degree cone) and the five best
  uniform grasps on the low-friction part, each executed in the simulator (the
  same trial settings for both meshes), with the stage where each failed.

Counts are totals over objects and seeds with 95 % Wilson score intervals.
``--hand first-release`` plans with the first release's hand model
(:data:`grasp_service.gripper.LEGACY_HAND`, its palm 5 mm farther back than the
simulated Panda's) instead of the default one. ``--mesh-objects`` adds the two
mesh objects of bench_trials.py (pybullet_data's duck and the bundled mug as a
mesh). Writes benchmarks/results/meshing_study.json (and ``.partial`` after
each object).

Run:  nice -n 10 .venv/bin/python benchmarks/bench_meshing_study.py [--seeds 3]
      [--objects a,b] [--grasp-seeds N] [--mesh-objects] [--hand first-release]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

RESULTS = os.path.join(ROOT, "benchmarks", "results", "meshing_study.json")
MODES = ("uniform", "uniform_low_side", "estimated", "lcb")
# Top of the object (m) counted as its rim in the surface-distance figures.
_RIM_BAND = 0.006
# A true-surface point is covered by a mesh within this distance (m).
_COVER = 0.002


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Return the Wilson score interval (lo, hi) of ``k`` successes in ``n`` trials."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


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


def surface_error(spec, T, fm, n: int = 20000) -> dict:
    """Return |signed distance| (mm) of area-weighted mesh samples to the true surface."""
    import trimesh

    from robot_bridge.objects.geometry import signed_distance

    pts, _ = trimesh.sample.sample_surface(fm.mesh, n, seed=0)
    local = (pts - T[:3, 3]) @ T[:3, :3]
    sd = np.abs(signed_distance(spec, local)[0]) * 1000.0
    rim = local[:, 2] > spec.bounds()[1, 2] - _RIM_BAND
    top = float(np.max(((fm.mesh.vertices - T[:3, 3]) @ T[:3, :3])[:, 2]))
    return {"median_mm": float(np.median(sd)), "p95_mm": float(np.percentile(sd, 95)),
            "rim_median_mm": float(np.median(sd[rim])) if rim.any() else None,
            "rim_p95_mm": float(np.percentile(sd[rim], 95)) if rim.any() else None,
            "top_above_true_mm": 1000.0 * (top - float(spec.bounds()[1, 2]))}


def common_transfer(spec, T, meshes: dict, n: int = 20000) -> dict:
    """Return per mesh the fraction of the true surface it covers (within
    :data:`_COVER` m) and the friction MAE on the part every mesh covers.

    The meshes keep different parts of what Poisson built (a density trim, a
    distance trim), so each one's own MAE also counts how much surface far from
    the stroke it kept; on the common part only the transfer differs.
    """
    import trimesh
    from scipy.spatial import cKDTree

    from robot_bridge.objects.geometry import sample_surface, true_friction

    xyz = sample_surface(spec, n, seed=0, world_from_object=T)[0]
    truth = true_friction(spec, xyz, world_from_object=T)
    near = {}
    for label, fm in meshes.items():
        pts, face = trimesh.sample.sample_surface(fm.mesh, 15 * n, seed=1)
        dist, j = cKDTree(pts).query(xyz, workers=-1)
        near[label] = (dist <= _COVER, fm.face_mu[face[j]])
    common = np.logical_and.reduce([c for c, _ in near.values()])
    return {label: {"coverage": float(c.mean()), "common_fraction": float(common.mean()),
                    "mae_common": float(np.abs(mu[common] - truth[common]).mean())
                    if common.any() else None}
            for label, (c, mu) in near.items()}


def grasp_study(robot, spec, T, fm, summary, seed, hand) -> dict:
    from fgrasp_app.experiment.runner import select_low_side
    from grasp_service.planner import plan

    mus = [m["mu"] for m in summary.get("materials", [])]
    high = float(max(mus)) if mus else float(np.max(spec.mu))
    plans = {}
    for key, mode in (("uniform", f"uniform:{high:.4f}"), ("estimated", "estimated"),
                      ("lcb", "lcb:2")):
        res = plan(fm, friction=mode, n_samples=1000, top_k=200 if key == "uniform" else 5,
                   seed=seed, max_tilt=0.6, hand=hand)
        grasps = list(res.grasps)
        if key == "uniform":
            plans["uniform_low_side"] = select_low_side(spec, T, grasps, 5)
            grasps = grasps[:5]
        plans[key] = grasps
    out = {}
    for mode in MODES:
        stages = []
        for g in plans[mode]:
            robot.reset(seed)
            stages.append(robot.execute(g).stage.value)
        out[mode] = {"success": stages.count("none"), "trials": len(stages), "stages": stages}
    return out


def run_seed(name, stroke, seed, settings, hand, grasps: bool) -> dict:
    """Return one (object, seed) row: both meshes' time, transfer, surface error, grasps."""
    from fgrasp_app.experiment.runner import shifted_stroke
    from fgrasp_core.checks import InputError
    from friction_model.pipeline import estimate_friction
    from meshing.reconstruct import reconstruct_with_report
    from robot_bridge.objects.strokes import hand_placed_stroke, hand_press_direction
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(name, seed=seed) as robot:
        spec, T = robot.spec, robot.object_pose()
        cloud = robot.capture(3)
        try:   # the experimenter's stroke, pressed into the face under it
            start, end = stroke if stroke is not None else shifted_stroke(spec, T, seed)
            trace = robot.explore(start, end,
                                  press_direction=hand_press_direction(spec, start, end, T))
        except InputError:
            start, end, press = hand_placed_stroke(spec, T)
            trace = robot.explore(start, end, press_direction=press)
        try:
            est, summary = estimate_friction(cloud, trace, seed=seed)
        except InputError as exc:
            return {"error": str(exc)}
        entry, meshes = {}, {}
        for label, opts in settings.items():
            t = time.perf_counter()
            try:
                fm, rep = reconstruct_with_report(est, seed=seed, **opts)
            except InputError as exc:      # counted, not hidden
                entry[label] = {"error": str(exc)}
                continue
            meshes[label] = fm
            entry[label] = {"mesh_s": time.perf_counter() - t, "depth": rep.depth,
                            **transfer_accuracy(spec, T, fm),
                            "surface": surface_error(spec, T, fm)}
            if grasps:
                entry[label]["grasps"] = grasp_study(robot, spec, T, fm, summary, seed, hand)
        if len(meshes) == len(settings):
            for label, v in common_transfer(spec, T, meshes).items():
                entry[label].update(v)
    return entry


def aggregate(rows: dict, labels) -> dict:
    agg = {}
    for label in labels:
        ents = [s[label] for r in rows.values() for s in r["seeds"].values()
                if label in s and "mae" in s[label]]
        study = {m: [0, 0] for m in MODES}
        stages: dict[str, int] = {}
        for e in ents:
            for m, v in e.get("grasps", {}).items():
                study[m][0] += v["success"]
                study[m][1] += v["trials"]
                for st in v["stages"]:
                    if st != "none":
                        stages[st] = stages.get(st, 0) + 1
        k = sum(a for a, _ in study.values())
        n = sum(b for _, b in study.values())
        planned = sum(study[m][0] for m in ("uniform", "estimated", "lcb"))
        n_planned = sum(study[m][1] for m in ("uniform", "estimated", "lcb"))
        agg[label] = {
            "runs": len(ents),
            "mesh_errors": sum(1 for r in rows.values() for s in r["seeds"].values()
                               if "error" in s.get(label, {})),
            "transfer_mae_mean": float(np.mean([e["mae"] for e in ents])),
            "within_2sd_mean": float(np.mean([e["within_2sd"] for e in ents])),
            "mae_common_mean": float(np.mean([e["mae_common"] for e in ents
                                              if e.get("mae_common") is not None])),
            "coverage_mean": float(np.mean([e["coverage"] for e in ents if "coverage" in e])),
            "mesh_s_mean": float(np.mean([e["mesh_s"] for e in ents])),
            "mesh_s_median": float(np.median([e["mesh_s"] for e in ents])),
            "faces_median": float(np.median([e["faces"] for e in ents])),
            "surface_p95_mm_median": float(np.median([e["surface"]["p95_mm"] for e in ents])),
            "grasp_study": {m: {"success": a, "trials": b, "wilson95": wilson(a, b)}
                            for m, (a, b) in study.items()},
            "all_modes": {"success": k, "trials": n, "wilson95": wilson(k, n)},
            "planned_modes": {"success": planned, "trials": n_planned,
                              "wilson95": wilson(planned, n_planned)},
            "failure_stages": stages}
    return agg


def _fmt(v: dict) -> str:
    lo, hi = v["wilson95"]
    return f"{v['success']}/{v['trials']} [{lo:.2f}, {hi:.2f}]"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    ap.add_argument("--grasp-seeds", type=int, default=None,
                    help="run the grasp study on seeds 0..N-1 (default: every seed)")
    ap.add_argument("--objects", default=None,
                    help="comma-separated names or object files (default: the library)")
    ap.add_argument("--mesh-objects", action="store_true",
                    help="add bench_trials.py's two mesh objects (duck, mesh mug)")
    ap.add_argument("--hand", choices=("default", "first-release"), default="default",
                    help="the planner's hand model (default: PandaHand())")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    import open3d  # noqa: F401  (imported here so the first screened mesh is not charged)

    from grasp_service.gripper import LEGACY_HAND, PandaHand
    from meshing.reconstruct import LEGACY_OPTIONS
    from robot_bridge.objects.library import list_objects

    hand = LEGACY_HAND if args.hand == "first-release" else PandaHand()
    grasp_seeds = args.seeds if args.grasp_seeds is None else args.grasp_seeds
    settings = {"old": LEGACY_OPTIONS, "new": {}}
    rows: dict = {}
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        objects = [(n, None) for n in (args.objects.split(",") if args.objects
                                       else list_objects())]
        if args.mesh_objects:
            from bench_trials import mesh_objects

            objects += list(mesh_objects(tmp).items())
        for name, stroke in objects:
            label = os.path.splitext(os.path.basename(name))[0]
            rows[label] = {"seeds": {}}
            for seed in range(args.seeds):
                e = run_seed(name, stroke, seed, settings, hand, seed < grasp_seeds)
                rows[label]["seeds"][seed] = e
                msg = e.get("error") or "  ".join(
                    f"{k}: {e[k].get('mesh_s', 0):.2f} s mae {e[k].get('mae', float('nan')):.3f}"
                    + ("  " + " ".join(f"{m}={v['success']}/{v['trials']}"
                                       for m, v in e[k]["grasps"].items())
                       if "grasps" in e[k] else "")
                    for k in settings if k in e)
                print(f"{label} seed {seed}: {msg}", file=sys.stderr, flush=True)
            with open(args.out + ".partial", "w") as fh:          # a crash keeps what ran
                json.dump(rows, fh)
    agg = aggregate(rows, settings)
    load = os.getloadavg()
    cmd = "python benchmarks/bench_meshing_study.py" + "".join(
        f" {flag} {v}" for flag, v in (("--seeds", args.seeds), ("--grasp-seeds",
                                                                  args.grasp_seeds),
                                       ("--objects", args.objects)) if v is not None) + (
        " --mesh-objects" if args.mesh_objects else "") + (
        f" --hand {args.hand}" if args.hand != "default" else "")
    result = {"benchmark": "paper study grasps and friction transfer, old vs new meshing",
              "command": cmd,
              "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "load_average_1_5_15": [round(x, 2) for x in load]},
              "hand": {k: v for k, v in hand.__dict__.items()},
              "objects": list(rows), "seeds": args.seeds, "grasp_seeds": grasp_seeds,
              "aggregate": agg, "rows": rows,
              "seconds": round(time.perf_counter() - t_all, 1)}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=1)
    for name, r in rows.items():
        parts = []
        for label in settings:
            g = {m: [0, 0] for m in MODES}
            for s in r["seeds"].values():
                for m, v in s.get(label, {}).get("grasps", {}).items():
                    g[m][0] += v["success"]
                    g[m][1] += v["trials"]
            parts.append(f"{label} " + " ".join(f"{m[:4]} {a}/{b}" for m, (a, b) in g.items()))
        print(f"{name:22s} " + " | ".join(parts))
    for label, a in agg.items():
        gs = "  ".join(f"{m} {_fmt(v)}" for m, v in a["grasp_study"].items())
        print(f"{label}: {a['runs']} meshes ({a['mesh_errors']} failed), transfer MAE "
              f"{a['transfer_mae_mean']:.4f} (on the surface both cover "
              f"{a['mae_common_mean']:.4f}; covers {a['coverage_mean']:.3f} of the true "
              f"surface), within 2 SD {a['within_2sd_mean']:.3f}, mesh "
              f"{a['mesh_s_mean']:.2f} s mean ({a['mesh_s_median']:.2f} median), faces "
              f"{a['faces_median']:.0f}, surface p95 {a['surface_p95_mm_median']:.2f} mm; "
              f"grasps {gs}; planned modes {_fmt(a['planned_modes'])}; all "
              f"{_fmt(a['all_modes'])}; failures {a['failure_stages']}")
    o, n = agg["old"]["mesh_s_mean"], agg["new"]["mesh_s_mean"]
    print(f"mesh time new/old {n / o:.3f}; load average {load[0]:.1f}")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
