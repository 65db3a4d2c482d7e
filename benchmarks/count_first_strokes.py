"""How many generated objects get no first stroke, and are the first strokes' readings right.

Usage::

    nice -n 10 .venv/bin/python benchmarks/count_first_strokes.py --first 2000 --n 100 \\
        --work /tmp/count --json OUT [--label NAME]

For every seed of the range the object is generated
(:func:`robot_bridge.objects.generator.generate_object`), captured once in the
simulator (the cloud is kept under ``--work`` so that a run of another version of
the code strokes the same capture) and explored with one stroke
(:func:`robot_bridge.active_exploration.active_estimate`, budget 1: the planned
first stroke and up to ``SideStrokeParams.retries`` others after a refusal). The
planner's feasibility is not decided before execution (the robot refuses a stroke
its posture or the surface under its ends forbids, and a stroke whose finger caught
on a step keeps no sample), so the strokes are run, not only planned.

Per object: whether a stroke ran, the error when none did, the strokes refused
before it, its face (top or side), its samples, and the readings against the
generated truth (used only here, to score): per material the stroke touched
(samples whose nearest part it is, within 6 mm), the median press-split reading
``f_t / f_n`` of its samples and its relative error; a stroke's readings are
*plausible* when every material with at least ``MIN_SAMPLES`` samples reads within
``PLAUSIBLE`` (relative) of its friction.

Runs the code on ``PYTHONPATH`` (it does not put its own folder first), so the
version before a change can be counted from an exported tree
(``git archive BASE | tar -x -C DIR``; ``PYTHONPATH=DIR``). Use it on seeds that
are neither held out (>= ``friction_model.params.HELD_OUT_FIRST_SEED``) nor, for a
count, the tuning seeds the planner's constants were chosen on.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
import warnings

import numpy as np

#: Relative error of a material's median reading within which a stroke's readings count
#: as plausible (the press split on a curved face reads a few tenths of tan(tilt) off).
PLAUSIBLE = 0.2
#: Samples a material needs for its readings to be judged.
MIN_SAMPLES = 5
TOUCH = 0.006   # m: a sample within this of a part touched it (the study's scoring)
#: Seeds from HELD_OUT_FIRST_SEED on that the held-out runs draw from, refused here.
HELD_OUT_SPAN = 1000


def _capture(seed: int, work: str):
    """Return (generated object, cloud, world_from_object) of ``seed``, captured once."""
    from friction_model.pointcloud import PointCloud
    from robot_bridge.objects.generator import generate_object
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    g = generate_object(seed, os.path.join(work, "objects"))
    folder = os.path.join(work, "captures", str(seed))
    ply = os.path.join(folder, "cloud.ply")
    if os.path.exists(ply):
        with open(os.path.join(folder, "pose.json")) as fh:
            return g, PointCloud.from_ply(ply), np.asarray(json.load(fh), float)
    with PybulletBackend(g.file, seed=seed) as robot:
        T = robot.object_pose()
        cloud = robot.capture(3)
    os.makedirs(folder, exist_ok=True)
    cloud.to_ply(ply)
    with open(os.path.join(folder, "pose.json"), "w") as fh:
        json.dump(T.tolist(), fh)
    return g, cloud, T


def _readings(spec, T, trace) -> dict:
    """Return the stroke's readings per touched material against the truth."""
    from robot_bridge.objects.geometry import part_index

    part = part_index(spec, trace.contact_xyz, world_from_object=T, max_distance=TOUCH)
    mu = trace.f_tangential / np.maximum(trace.f_normal, 1e-9)
    out = []
    for k in np.unique(part[part >= 0]):
        sel = part == k
        med = float(np.median(mu[sel]))
        true = float(spec.mu[k])
        out.append({"material": int(k), "mu": true, "n_samples": int(sel.sum()),
                    "reading_median": round(med, 4),
                    "relative_error": round((med - true) / true, 4)})
    judged = [m for m in out if m["n_samples"] >= MIN_SAMPLES]
    return {"materials": out, "judged": bool(judged),
            "plausible": bool(judged) and all(abs(m["relative_error"]) <= PLAUSIBLE
                                              for m in judged)}


def count_one(seed: int, work: str) -> dict:
    """Return the row of one object (``ok`` False with the ``error`` when no stroke ran)."""
    from robot_bridge.active_exploration import active_estimate
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    row: dict = {"seed": int(seed)}
    t0 = time.perf_counter()
    try:
        g, cloud, T = _capture(seed, work)
        row.update({"name": g.name, "kind": g.kind, "shape": g.shape,
                    "height": round(float(cloud.xyz[:, 2].max()), 4)})
        with PybulletBackend(g.file, seed=seed) as robot:
            spec = robot.spec
            res = active_estimate(robot, budget=1, sd_threshold=None, seed=seed, cloud=cloud)
        s = res.steps[0]
        up = None if s.proposal is None else s.proposal.up
        row.update({"ok": True, "refused": [f["error"] for f in res.failed],
                    "face": "top" if up is None or abs(float(up[2])) >= 0.7 else "side",
                    "start": np.round(s.start, 4).tolist(), "end": np.round(s.end, 4).tolist(),
                    "n_samples": len(s.trace), **_readings(spec, T, s.trace)})
    except Exception as exc:  # every failure is a row, never dropped
        row.update({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
    row["seconds"] = round(time.perf_counter() - t0, 2)
    return row


def summarise(rows: list) -> dict:
    """Return the counts of ``rows``."""
    ran = [r for r in rows if r.get("ok")]
    judged = [r for r in ran if r["judged"]]
    errs = [abs(m["relative_error"]) for r in judged for m in r["materials"]
            if m["n_samples"] >= MIN_SAMPLES]
    return {"n_objects": len(rows), "no_first_stroke": len(rows) - len(ran),
            "no_first_stroke_seeds": [r["seed"] for r in rows if not r.get("ok")],
            "side_first_strokes": sum(r["face"] == "side" for r in ran),
            "refused_before_first": sum(len(r["refused"]) for r in ran),
            "judged": len(judged), "plausible": sum(r["plausible"] for r in judged),
            "implausible_seeds": [r["seed"] for r in judged if not r["plausible"]],
            "reading_relative_error_median": float(np.median(errs)) if errs else None,
            "reading_relative_error_p90": float(np.percentile(errs, 90)) if errs else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--first", type=int, required=True, help="first seed")
    ap.add_argument("--n", type=int, required=True, help="objects")
    ap.add_argument("--work", required=True, help="folder of the objects and captures")
    ap.add_argument("--json", help="write the rows and summary here")
    ap.add_argument("--label", default="", help="name of the code version counted")
    a = ap.parse_args(argv)
    from friction_model.params import HELD_OUT_FIRST_SEED

    held = range(HELD_OUT_FIRST_SEED, HELD_OUT_FIRST_SEED + HELD_OUT_SPAN)
    if a.first < held.stop and a.first + a.n > held.start:
        print(f"count_first_strokes: seeds [{a.first}, {a.first + a.n}) overlap the held-out "
              f"seeds [{held.start}, {held.stop}); choose another range", file=sys.stderr)
        return 2
    warnings.simplefilter("ignore")
    logging.disable(logging.WARNING)
    from tqdm import tqdm

    rows = []
    t0 = time.perf_counter()
    for seed in tqdm(range(a.first, a.first + a.n), desc="first strokes", unit="object",
                     disable=not sys.stderr.isatty()):
        rows.append(count_one(seed, a.work))
    out = {"label": a.label, "seeds": [a.first, a.first + a.n],
           "code": os.environ.get("PYTHONPATH", ""), "plausible_within": PLAUSIBLE,
           "min_samples": MIN_SAMPLES, "summary": summarise(rows),
           "seconds_total": round(time.perf_counter() - t0, 1), "rows": rows}
    print(json.dumps(out["summary"], indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
