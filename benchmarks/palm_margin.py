"""Choose the planner's palm margin (``PandaHand.palm_margin``) on executed grasps.

A trial fails "the object rests on the table or the hand, not between the fingers"
when the object touches the palm: the grasp was planned on a Poisson mesh of a noisy
cloud, and a palm planned a few mm from its rim lands on the real one. The planner
keeps the surface ``palm_margin`` in front of the palm's face; this script re-checks
executed grasps against the mesh each was planned on, finds the smallest margin of
:data:`GRID` that would have rejected it (``GripperCollisionChecker.palm_too_close``),
and prints, for each margin, what the planner would have kept: trials, successes,
palm-contact failures, the grasps predicted to hold (p_hold >= 0.5) and how many of
them held, and p_hold's AUC over the kept trials. No new trial is run: the outcomes
of the grasps kept are the recorded ones.

**The choice** is made on the tuning folder only: the smallest margin whose kept
grasps predicted to hold succeed within one trial (1 / their count) of the best rate
over the grid (the fewest grasps removed for the same outcome). The other sources are
reported with it: a held-out folder, and a grasp study's calibration trials.

Sources: a ``benchmarks/tune_hold.py collect`` folder (``trials.jsonl`` and
``meshes/``), or a grasp study's ``runs.jsonl`` (each run carries its mesh).

Usage::

    .venv/bin/python benchmarks/palm_margin.py --tune TUNE [--held HELD] [--study RUNS.jsonl]
        [--json OUT.json]
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import sys

import numpy as np
import trimesh

from fgrasp_app.experiment.grasp_stats import roc_auc
from grasp_service.grasp import Grasp
from grasp_service.gripper import GripperCollisionChecker, PandaHand

#: Margins tried (m).
GRID = (0.0, 0.002, 0.004, 0.006, 0.008, 0.010, 0.012, 0.015, 0.020)


def first_rejecting_margin(mesh: trimesh.Trimesh, poses: np.ndarray) -> np.ndarray:
    """Return, per pose (b, 4, 4), the smallest margin of GRID that rejects it (inf: none)."""
    out = np.full(len(poses), np.inf)
    if not len(poses):
        return out
    for margin in sorted((m for m in GRID if m > 0), reverse=True):
        checker = GripperCollisionChecker(mesh.vertices, mesh.faces,
                                          PandaHand(palm_margin=margin))
        out[checker.palm_too_close(poses)] = margin
    return out


def _trial(obj: str, margin: float, t: dict, p_hold) -> dict:
    return {"object": obj, "rejected_from": margin, "success": bool(t["success"]),
            "palm_contact": "rests on the table or the hand" in (t.get("reason") or ""),
            "p_hold": float(p_hold) if p_hold is not None else 0.0}


def load_collect(folder: str) -> list[dict]:
    """Trials of a ``tune_hold.py collect`` folder, with their rejecting margin."""
    rows = []
    with open(f"{folder}/trials.jsonl") as fh:
        for line in fh:
            run = json.loads(line)
            if "trials" not in run:
                continue
            mesh = trimesh.load(f"{folder}/meshes/{run['mesh']}", process=False)
            trials = run["trials"]
            poses = np.array([Grasp.from_dict(t["grasp"]).pose for t in trials]).reshape(-1, 4, 4)
            for t, m in zip(trials, first_rejecting_margin(mesh, poses), strict=True):
                rows.append(_trial(run["object"], float(m), t, t["grasp"].get("p_hold")))
    return rows


def load_study(path: str) -> list[dict]:
    """Calibration trials of a grasp study's ``runs.jsonl``, with their rejecting margin."""
    rows = []
    with open(path) as fh:
        for line in fh:
            rec = json.loads(line)
            doc = rec.get("doc", {})
            if rec.get("kind") != "run" or "mesh_ply_b64" not in doc:
                continue
            mesh = trimesh.load(io.BytesIO(base64.b64decode(doc["mesh_ply_b64"])),
                                file_type="ply", process=False)
            trials = doc["calibration"]
            poses = np.array([t["pose"] for t in trials]).reshape(-1, 4, 4)
            for t, m in zip(trials, first_rejecting_margin(mesh, poses), strict=True):
                rows.append(_trial(doc["object"], float(m), t, t["p_hold"]))
    return rows


def table(rows: list[dict]) -> list[dict]:
    """One line per margin of GRID: what the planner would have kept."""
    first = np.array([r["rejected_from"] for r in rows])
    ok = np.array([r["success"] for r in rows], dtype=bool)
    contact = np.array([r["palm_contact"] for r in rows], dtype=bool)
    p = np.array([r["p_hold"] for r in rows])
    out = []
    for margin in GRID:
        kept = ~(first <= margin + 1e-12)
        predicted = kept & (p >= 0.5)
        out.append({"margin_m": margin, "kept": int(kept.sum()), "held": int(ok[kept].sum()),
                    "palm_contacts_kept": int(contact[kept].sum()),
                    "removed_held": int(ok[~kept].sum()), "removed": int((~kept).sum()),
                    "predicted_to_hold": int(predicted.sum()),
                    "predicted_held": int(ok[predicted].sum()),
                    "predicted_rate": float(ok[predicted].mean()) if predicted.any() else None,
                    "auc_p_hold": roc_auc(p[kept], ok[kept])})
    return out


def choose(lines: list[dict]) -> float:
    """The smallest margin whose predicted-to-hold rate is within one trial of the best."""
    rated = [ln for ln in lines if ln["predicted_rate"] is not None]
    best = max(rated, key=lambda ln: ln["predicted_rate"])
    slack = 1.0 / best["predicted_to_hold"]
    return min(ln["margin_m"] for ln in rated
               if ln["predicted_rate"] >= best["predicted_rate"] - slack)


def _print(name: str, lines: list[dict], chosen: float | None) -> None:
    print(f"{name}: {lines[0]['kept']} executed grasps")
    print("  margin  kept  held  palm-contacts  removed(held)  p_hold>=.5 held   AUC")
    for ln in lines:
        mark = "  <- chosen" if chosen is not None and ln["margin_m"] == chosen else ""
        rate = "   -  " if ln["predicted_rate"] is None else f"{ln['predicted_rate']:.3f}"
        print(f"  {1000 * ln['margin_m']:4.0f} mm {ln['kept']:5d} {ln['held']:5d} "
              f"{ln['palm_contacts_kept']:10d}   {ln['removed']:5d} ({ln['removed_held']:3d})"
              f"   {ln['predicted_held']:3d}/{ln['predicted_to_hold']:3d} {rate}  "
              f"{ln['auc_p_hold']:.3f}{mark}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tune", required=True, help="tune_hold.py collect folder of the "
                    "tuning seeds (the choice is made on it)")
    ap.add_argument("--held", help="collect folder of held-out seeds (reported)")
    ap.add_argument("--study", help="a grasp study's runs.jsonl (reported)")
    ap.add_argument("--json", help="write the tables and the choice here")
    args = ap.parse_args(argv)
    tune = table(load_collect(args.tune))
    chosen = choose(tune)
    doc = {"grid_m": list(GRID), "rule": choose.__doc__, "chosen_m": chosen,
           "default_m": PandaHand().palm_margin, "tuning": tune}
    _print("tuning", tune, chosen)
    if args.held:
        doc["held_out"] = table(load_collect(args.held))
        _print("held out", doc["held_out"], chosen)
    if args.study:
        doc["study"] = table(load_study(args.study))
        _print("grasp study (calibration trials)", doc["study"], chosen)
    print(f"chosen: {1000 * chosen:.0f} mm (the default: {1000 * PandaHand().palm_margin:.0f} mm)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(doc, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
