"""Re-score a grasp study's calibration trials with the patch torsion model (same trials).

The trial's outcome does not depend on the hold model, so a study's calibration
grasps can be scored again with another model. A study written before the rows
carried their contacts (``runs.jsonl`` rows with only ``position`` and
``approach``) is re-perceived: for each run, the same seed's capture, stroke,
estimate and mesh (deterministic in pybullet), the same ``estimated`` plan, and
each recorded grasp found again among its candidates by its pose (position and
approach within 0.1 mm / 1e-4). Each matched grasp is scored with the uniform
lever (the study's model; its ``hold`` is checked against the recorded one) and
with the patch model, on the re-built mesh; the AUCs of p_hold, hold and
Ferrari-Canny over the matched trials are printed, before and after::

    nice -n 10 .venv/bin/python benchmarks/rescore_patch.py /tmp/gfull_i18b \
        [--objects cloth_roller toy_blocks] [--out rescore.json] [--cache DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
import warnings
from dataclasses import replace

import numpy as np


def _runs(folder: str, objects):
    finger, runs = None, []
    for line in open(f"{folder}/runs.jsonl"):
        doc = json.loads(line)
        if doc["kind"] == "finger_check":
            finger = doc["doc"]["fitted_finger"]
        elif doc["kind"] == "run" and doc["doc"]["calibration"] and \
                (not objects or doc["doc"]["object"] in objects):
            runs.append(doc["doc"])
    return finger, runs


def _match(rows, grasps):
    """Return for each row the index of the grasp with its position and approach, or -1."""
    pos = np.array([g.pose[:3, 3] for g in grasps])
    app = np.array([g.pose[:3, 2] for g in grasps])
    out = []
    for r in rows:
        if not len(grasps):
            out.append(-1)
            continue
        err = np.linalg.norm(pos - r["position"], axis=1) + np.linalg.norm(app - r["approach"],
                                                                            axis=1) * 1e-3
        i = int(np.argmin(err))
        out.append(i if err[i] < 1e-4 else -1)
    return out


def _perceived(run, finger, config, client, cache):
    """Return the run's re-built mesh (PLY bytes) and its ``estimated`` plan's grasps (JSON
    forms), from ``cache`` (a folder) when it holds them, else perceived and planned now."""
    import os

    from fgrasp_app.experiment.grasp_study import _POOL, _perceive
    from robot_bridge.objects.library import load_object
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    name, seed = run["object"], run["seed"]
    stem = os.path.join(cache, f"{name}_{seed}") if cache else None
    if stem and os.path.exists(stem + ".json"):
        with open(stem + ".ply", "rb") as f, open(stem + ".json") as g:
            return f.read(), json.load(g)
    spec = load_object(name)
    with PybulletBackend(name, seed=seed) as robot:
        _, mesh_ply, _ = _perceive(robot, spec, client(), seed, config)
    doc = client().plan(mesh_ply, friction="estimated", top_k=_POOL,
                        n_samples=config.n_candidates, seed=seed, max_tilt=config.max_tilt,
                        object_mass=spec.mass, grip_force=config.grasp_force,
                        torsion_radius=finger["torsion_radius"],
                        patch_radius=finger["patch_radius"])
    if stem:
        os.makedirs(cache, exist_ok=True)
        with open(stem + ".ply", "wb") as f, open(stem + ".json", "w") as g:
            f.write(mesh_ply)
            json.dump(doc, g)
    return mesh_ply, doc


def rescore(folder: str, objects=(), progress: bool = True, cache: str | None = None) -> dict:
    from fgrasp_app.experiment.commands import local_service
    from fgrasp_app.experiment.grasp_stats import roc_auc
    from fgrasp_app.experiment.grasp_study import StudyConfig
    from grasp_service.grasp import grasps_from_dicts
    from grasp_service.hold import HoldParams
    from grasp_service.hold_scores import score_grasps
    from meshing.friction_mesh import FrictionMesh
    from robot_bridge.objects.library import load_object

    finger, runs = _runs(folder, set(objects))
    config = StudyConfig()
    uniform = HoldParams(grip_force=config.grasp_force, contact_radius=finger["torsion_radius"],
                         patch_radius=finger["patch_radius"], torsion_model="uniform")
    patch = replace(uniform, torsion_model="patch")
    # the planner's default finger (the soft point finger, r_c 5 mm, no pad), both models
    soft = HoldParams(grip_force=config.grasp_force, torsion_model="uniform")
    models = {"uniform": uniform, "patch": patch, "soft_uniform": soft,
              "soft_patch": replace(soft, torsion_model="patch")}
    rows = []
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        service = []

        def client():
            if not service:  # started only when a run is not in the cache
                service.append(stack.enter_context(local_service(workers=1)))
            return service[0]

        for run in runs:
            name, seed = run["object"], run["seed"]
            spec = load_object(name)
            mesh_ply, doc = _perceived(run, finger, config, client, cache)
            pool = grasps_from_dicts(doc)
            idx = _match(run["calibration"], pool)
            mesh = FrictionMesh.from_ply(mesh_ply)
            found = [i for i in idx if i >= 0]
            scored = {}
            if found:
                for label, params in models.items():
                    gs, _ = score_grasps(mesh, [pool[i] for i in found], object_mass=spec.mass,
                                         params=params)
                    scored[label] = dict(zip(found, gs, strict=True))
            for r, i in zip(run["calibration"], idx, strict=True):
                row = {"object": name, "seed": seed, "success": r["success"],
                       "quality": r["quality"], "hold": r["hold"], "p_hold": r["p_hold"],
                       "matched": i >= 0}
                if i >= 0:
                    for label in models:
                        row[f"hold_{label}"] = scored[label][i].hold
                        row[f"p_hold_{label}"] = scored[label][i].p_hold
                rows.append(row)
            if progress:
                print(f"{name} seed {seed}: {len(found)}/{len(idx)} matched "
                      f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    m = [r for r in rows if r["matched"]]
    y = [r["success"] for r in m]
    out = {"trials": len(rows), "matched": len(m),
           "hold_reproduced_max_rel_error": float(max(
               (abs(r["hold_uniform"] - r["hold"]) / max(abs(r["hold"]), 1e-9) for r in m),
               default=0.0)),
           "auc_recorded": {"p_hold": roc_auc([r["p_hold"] for r in m], y),
                            "hold": roc_auc([r["hold"] for r in m], y),
                            "ferrari_canny": roc_auc([r["quality"] for r in m], y)},
           "auc_uniform": {"p_hold": roc_auc([r["p_hold_uniform"] for r in m], y),
                           "hold": roc_auc([r["hold_uniform"] for r in m], y)},
           **{f"auc_{label}": {"p_hold": roc_auc([r[f"p_hold_{label}"] for r in m], y),
                               "hold": roc_auc([r[f"hold_{label}"] for r in m], y)}
              for label in models if label != "uniform"},
           "per_object": {}, "seconds": time.perf_counter() - t0}
    for name in sorted({r["object"] for r in m}):
        mm = [r for r in m if r["object"] == name]
        yy = [r["success"] for r in mm]
        out["per_object"][name] = {
            "trials": len(mm), "success": int(sum(yy)),
            "predicted_uniform": int(sum(r["hold_uniform"] >= 1 for r in mm)),
            "predicted_patch": int(sum(r["hold_patch"] >= 1 for r in mm)),
            "wrong_uniform": int(sum((r["hold_uniform"] >= 1) != r["success"] for r in mm)),
            "wrong_patch": int(sum((r["hold_patch"] >= 1) != r["success"] for r in mm)),
            "auc_p_hold_uniform": roc_auc([r["p_hold_uniform"] for r in mm], yy),
            "auc_p_hold_patch": roc_auc([r["p_hold_patch"] for r in mm], yy)}
    out["rows"] = rows
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--objects", nargs="*", default=())
    ap.add_argument("--out")
    ap.add_argument("--cache", help="folder for the re-built meshes and plans (reused when "
                                    "there: a second model is scored without perceiving)")
    args = ap.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = rescore(args.folder, args.objects, cache=args.cache)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
