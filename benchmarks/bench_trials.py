"""Benchmark of the rotate-and-hold trial: new settings against the first release's, same grasps.

A fixed set of grasps: on each object, one 3-view capture and one stroke (seed
0), the estimate, the mesh, and the best ``--per-mode`` grasps planned with
``estimated``, ``lcb:2`` and ``uniform:<highest estimated mu>`` friction (34-degree
approach cone, as the paper study plans). Four library objects (built of
primitives) and two mesh objects (pybullet_data's duck and the bundled mug
saved as a mesh, each split into two materials, V-HACD'd once into a cache).
Every grasp runs twice in this process, from a freshly reset world: with
:data:`robot_bridge.sim.execution.LEGACY_TRIAL_PARAMS` (fixed waits, rebuilt
world) and with the default :class:`TrialParams` (settle detection, restored
snapshot, arm links off against the object). Reported: the fraction of grasps
with the same outcome (success or not; and the same failure stage), the wall
and CPU time per trial (reset included; pybullet runs in this process, so the
CPU time is what a trial costs whatever else loads the machine), the physics
steps, and the ratios.

Targets: outcomes >= 95 % the same; a trial at most 1 s on primitive
objects and 2 s on mesh objects. Writes benchmarks/results/trials.json (with
the grasps, so the set can be replayed).

With ``--replay RESULTS.json`` the grasps are not planned: the ``grasp_set`` of an
earlier run's results is executed again, so a change of the planner or the
meshing since does not change the set compared
(``benchmarks/results/trials_set_0743.json`` is the 54-grasp set of the run that
first met the target).

Run:  .venv/bin/python benchmarks/bench_trials.py [--per-mode 3] [--replay RESULTS.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

RESULTS = os.path.join(ROOT, "benchmarks", "results", "trials.json")
PRIMITIVE_OBJECTS = ("yellow_mug", "black_cup", "brush", "cloth_roller")


def mesh_objects(tmp: str) -> dict[str, tuple]:
    """Write the two mesh objects; return ``{path: (stroke start, end)}``."""
    import pybullet_data
    import trimesh

    from fgrasp_core.ply import write_ply
    from meshing.examples import two_material_mug

    out = {}
    duck = trimesh.load(os.path.join(pybullet_data.getDataPath(), "duck.obj"), force="mesh",
                        skip_materials=True, process=False)
    duck.merge_vertices(merge_tex=True, merge_norm=True)
    v, f = np.asarray(duck.vertices), np.asarray(duck.faces)
    mat = (v[f].mean(axis=1)[:, 0] * 0.09 < -0.035).astype(np.int32)
    write_ply({k: v[:, i].astype(np.float32) for i, k in enumerate("xyz")}, faces=f,
              face={"material": mat}, path=os.path.join(tmp, "duck.ply"))
    mats = {"0": {"name": "body", "material": "plastic", "rgb": [0.9, 0.8, 0.1], "mu": 0.3,
                  "mu_source": "benchmark value", "density": 150},
            "1": {"name": "face", "material": "rubber", "rgb": [0.2, 0.3, 0.8], "mu": 0.9,
                  "mu_source": "benchmark value", "density": 150}}
    doc = {"format": "fgrasp-object/1", "name": "duck", "rest": {"xy": [0.5, 0.0],
                                                                   "yaw_deg": 90},
           "mesh": {"file": "duck.ply", "units": "m", "scale": 0.09, "rpy": [np.pi / 2, 0, 0],
                    "material_property": "material"}, "materials": mats}
    path = os.path.join(tmp, "duck.json")
    with open(path, "w") as fh:
        json.dump(doc, fh)
    out[path] = (np.array([0.49, -0.05, 0.131]), np.array([0.49, -0.02, 0.135]))
    mug = two_material_mug()
    m = mug.mesh
    band = (mug.face_mu > 0.5).astype(np.int32)
    write_ply({k: m.vertices[:, i].astype(np.float32) for i, k in enumerate("xyz")},
              faces=m.faces, face={"material": band}, path=os.path.join(tmp, "mug.ply"))
    mats = {"0": {"name": "glaze", "material": "glazed ceramic", "rgb": [0.93, 0.78, 0.15],
                  "mu": 0.1, "mu_source": "benchmark value", "density": 2000},
            "1": {"name": "band", "material": "rubber", "rgb": [0.45, 0.28, 0.15], "mu": 0.9,
                  "mu_source": "benchmark value", "density": 1100}}
    doc = {"format": "fgrasp-object/1", "name": "mesh_mug", "rest": {"xy": [0.5, 0.0]},
           "mesh": {"file": "mug.ply", "units": "m", "material_property": "material"},
           "materials": mats}
    path = os.path.join(tmp, "mesh_mug.json")
    with open(path, "w") as fh:
        json.dump(doc, fh)
    # up the robot-side wall from the band onto the glaze (the band is z 0.04-0.065)
    out[path] = (np.array([0.4665, 0.0, 0.06]), np.array([0.4665, 0.0, 0.095]))
    return out


def grasp_set(name: str, stroke, per_mode: int) -> list:
    """Return the object's fixed grasps (planned once, seed 0)."""
    from friction_model.pipeline import estimate_friction
    from grasp_service.planner import plan
    from meshing import reconstruct
    from robot_bridge.objects.strokes import hand_placed_stroke, hand_press_direction
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(name, seed=0) as robot:
        T = robot.object_pose()
        cloud = robot.capture(3)
        start, end, press = ((*stroke, hand_press_direction(robot.spec, *stroke, T))
                             if stroke is not None else hand_placed_stroke(robot.spec, T))
        trace = robot.explore(start, end, press_direction=press)
    est, summary = estimate_friction(cloud, trace, seed=0)
    fm = reconstruct(est, seed=0)
    high = max(m["mu"] for m in summary["materials"])
    grasps = []
    for mode in ("estimated", "lcb:2", f"uniform:{high:.3f}"):
        grasps += list(plan(fm, friction=mode, top_k=per_mode, seed=0, max_tilt=0.6).grasps)
    return grasps


def run_both(name: str, grasps: list) -> list[dict]:
    from robot_bridge.sim.execution import LEGACY_TRIAL_PARAMS, TrialParams
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    rows = []
    with PybulletBackend(name, seed=0, trial_params=LEGACY_TRIAL_PARAMS) as old, \
            PybulletBackend(name, seed=0, trial_params=TrialParams()) as new:
        for g in grasps:
            row = {}
            for label, robot in (("old", old), ("new", new)):
                t0, c0 = time.perf_counter(), time.process_time()
                robot.reset(0)
                r = robot.execute(g)
                row[label] = {"success": bool(r.success), "stage": r.stage.value,
                              "wall_s": time.perf_counter() - t0,
                              "cpu_s": time.process_time() - c0,
                              "steps": int(robot.panda.steps)}
            rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-mode", type=int, default=3,
                    help="grasps per friction mode and object (default 3: 54 grasps)")
    ap.add_argument("--out", default=RESULTS)
    ap.add_argument("--replay", metavar="RESULTS.json",
                    help="execute the grasp_set of an earlier run instead of planning one")
    args = ap.parse_args(argv)
    from fgrasp_core.checks import InputError
    from grasp_service.grasp import grasps_from_dicts, grasps_to_dicts

    replay = None
    if args.replay:
        with open(args.replay) as fh:
            replay = json.load(fh).get("grasp_set")
        if not replay:
            raise SystemExit(f"{args.replay}: no grasp_set to replay")

    results, all_grasps = {}, {}
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        objects = [(n, None, "primitive") for n in PRIMITIVE_OBJECTS]
        objects += [(p, s, "mesh") for p, s in mesh_objects(tmp).items()]
        for name, stroke, kind in objects:
            label = os.path.splitext(os.path.basename(name))[0]
            print(f"{label}: planning ...", file=sys.stderr)
            try:
                grasps = (grasps_from_dicts(replay.get(label, [])) if replay is not None
                          else grasp_set(name, stroke, args.per_mode))
            except InputError as exc:          # counted, not hidden: no grasps from it
                results[label] = {"kind": kind, "trials": [], "error": str(exc)}
                print(f"{label}: {exc}", file=sys.stderr)
                continue
            print(f"{label}: {len(grasps)} grasps, each with both settings ...", file=sys.stderr)
            rows = run_both(name, grasps)
            results[label] = {"kind": kind, "trials": rows}
            all_grasps[label] = grasps_to_dicts(grasps)
            with open(args.out + ".partial", "w") as fh:      # a crash keeps what ran
                json.dump({"objects": results, "grasp_set": all_grasps}, fh)
    rows = [(o["kind"], r) for o in results.values() for r in o["trials"]]
    same = [r["old"]["success"] == r["new"]["success"] for _, r in rows]
    same_stage = [r["old"]["stage"] == r["new"]["stage"] for _, r in rows]
    summary = {}
    for kind in ("primitive", "mesh"):
        sel = [r for k, r in rows if k == kind]
        if not sel:
            continue
        t_old = np.array([r["old"]["wall_s"] for r in sel])
        t_new = np.array([r["new"]["wall_s"] for r in sel])
        c_old = np.array([r["old"]["cpu_s"] for r in sel])
        c_new = np.array([r["new"]["cpu_s"] for r in sel])
        steps_old = np.array([r["old"]["steps"] for r in sel])
        steps_new = np.array([r["new"]["steps"] for r in sel])
        summary[kind] = {"grasps": len(sel),
                         "old_cpu_s_mean": float(c_old.mean()),
                         "new_cpu_s_mean": float(c_new.mean()),
                         "cpu_new_over_old": float(c_new.mean() / c_old.mean()),
                         "steps_old_mean": float(steps_old.mean()),
                         "steps_new_mean": float(steps_new.mean()),
                         "old_wall_s": {"median": float(np.median(t_old)),
                                        "mean": float(t_old.mean()), "max": float(t_old.max())},
                         "new_wall_s": {"median": float(np.median(t_new)),
                                        "mean": float(t_new.mean()), "max": float(t_new.max())},
                         "new_over_old_mean": float(t_new.mean() / t_old.mean()),
                         "success_old": int(sum(r["old"]["success"] for r in sel)),
                         "success_new": int(sum(r["new"]["success"] for r in sel))}
    agree = float(np.mean(same))
    load = os.getloadavg()
    targets = {"outcomes >= 95 % the same": agree >= 0.95,
               "primitive trial <= 1 s (mean CPU, new)":
                   summary.get("primitive", {}).get("new_cpu_s_mean", 9) <= 1.0,
               "mesh trial <= 2 s (mean CPU, new)":
                   summary.get("mesh", {}).get("new_cpu_s_mean", 9) <= 2.0}
    result = {"benchmark": "rotate-and-hold trial, new vs first-release settings, same grasps",
              "command": "python benchmarks/bench_trials.py"
                         + (f" --replay {args.replay}" if args.replay else ""),
              "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "load_average_1_5_15": [round(x, 2) for x in load],
                          "note": "2 cores shared with other jobs: compare the ratio"},
              "grasps": len(rows), "same_outcome": agree, "same_stage": float(np.mean(same_stage)),
              "by_kind": summary, "targets_met": targets,
              "seconds": round(time.perf_counter() - t_start, 1),
              "objects": results, "grasp_set": all_grasps}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=1)
    if os.path.exists(args.out + ".partial"):
        os.remove(args.out + ".partial")
    print(f"load average {load[0]:.1f} on {os.cpu_count()} cores; {len(rows)} grasps")
    print(f"same outcome {100 * agree:.1f} % ({sum(same)}/{len(same)}), same stage "
          f"{100 * np.mean(same_stage):.1f} %")
    for kind, s in summary.items():
        print(f"{kind:>9}: {s['grasps']} grasps; wall per trial old "
              f"{s['old_wall_s']['mean']:.2f} s "
              f"(median {s['old_wall_s']['median']:.2f}), new {s['new_wall_s']['mean']:.2f} s "
              f"(median {s['new_wall_s']['median']:.2f}, max {s['new_wall_s']['max']:.2f}) -> "
              f"{s['new_over_old_mean']:.2f}x; successes old {s['success_old']}, new "
              f"{s['success_new']}")
        print(f"{'':>11}CPU per trial old {s['old_cpu_s_mean']:.2f} s, new "
              f"{s['new_cpu_s_mean']:.2f} s -> {s['cpu_new_over_old']:.2f}x; physics steps "
              f"{s['steps_old_mean']:.0f} -> {s['steps_new_mean']:.0f}")
    for label, o in results.items():
        d = [i for i, r in enumerate(o["trials"]) if r["old"]["success"] != r["new"]["success"]]
        if d:
            print(f"  differ on {label}: " + ", ".join(
                f"#{i} {o['trials'][i]['old']['stage']}->{o['trials'][i]['new']['stage']}"
                for i in d))
    for k, ok in targets.items():
        print(f"  target {k}: {'met' if ok else 'NOT met'}")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
