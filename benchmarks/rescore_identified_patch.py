"""Re-score a grasp study's calibration trials with the patch model identified two ways.

The trial's outcome does not depend on the hold model, and a study's
``runs.jsonl`` keeps each run's re-built mesh (``mesh_ply_b64``), its contacts,
poses and friction, so its calibration grasps can be scored again, exactly, with
another identification of the patch model's finger
(:mod:`grasp_service.contact_patch`):

- ``exact meshes``: gap 0.32 um and flatness limit 5 /m, the gap fitted to the
  generated cylinders' exact meshes alone (the identification before);
- ``re-built meshes``: the defaults, gap and flatness limit fitted together to the
  strips and cylinders as the planner sees them (``finger_check.patch_check``);
- ``uniform lever``: one lever ``r_c`` at every contact.

Everything else is the study's (its finger's ``r_c`` and pad, the material
centre-of-mass hypotheses, the given mass). The study's own p_hold is printed
beside them as a check: the variant with the study's identification reproduces
it. Nothing is chosen here; it reports the library under values chosen on
generated objects::

    .venv/bin/python benchmarks/rescore_identified_patch.py STUDY_DIR [--out JSON]
"""

from __future__ import annotations

import argparse
import base64
import json
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results" / "rescore_identified_patch.json"

#: The identification before (exact meshes of the cylinders alone).
EXACT_GAP, EXACT_FLAT = 3.16e-7, 5.0


def _runs(folder: str):
    from fgrasp_app.experiment.grasp_study import read_journal

    return read_journal(folder)


def rescore(folder: str) -> dict:
    """Return the AUCs (and log loss, Brier) of p_hold and hold under each variant."""
    from fgrasp_app.experiment.grasp_stats import roc_auc
    from grasp_service.hold import HoldParams
    from grasp_service.hold_scores import patch_levers, score_contacts
    from grasp_service.object_mass import estimate_mass
    from meshing.friction_mesh import FrictionMesh

    finger, runs = _runs(folder)
    base = HoldParams(grip_force=20.0, contact_radius=finger["torsion_radius"],
                      patch_radius=finger["patch_radius"], torsion_model="patch")
    variants = {"exact meshes (gap 0.32 um, flat 5 /m)": replace(
                    base, patch_gap=EXACT_GAP, patch_flat_curvature=EXACT_FLAT),
                "re-built meshes (the defaults)": base,
                "uniform lever": replace(base, torsion_model="uniform")}
    cases = []
    for run in runs:
        mesh = FrictionMesh.from_ply(base64.b64decode(run["mesh_ply_b64"]))
        cases.append((mesh, estimate_mass(mesh, object_mass=run["object_mass"]["kg"]),
                      run["calibration"]))
    rows = [r for _, _, rr in cases for r in rr]
    y = np.array([r["success"] for r in rows], dtype=float)
    out = {"study": folder, "trials": len(rows), "held": int(y.sum()),
           "study_p_hold_auc": roc_auc([r["p_hold"] for r in rows], y),
           "study_hold_auc": roc_auc([r["hold"] for r in rows], y), "variants": {}}
    for label, params in variants.items():
        p_all, h_all = [], []
        for mesh, mass, rr in cases:
            pts = np.array([r["contacts"] for r in rr])
            pose = np.array([r["pose"] for r in rr])
            mu, var = np.array([r["mu"] for r in rr]), np.array([r["mu_var"] for r in rr])
            sc = score_contacts(pts, np.array([r["normals"] for r in rr]), mu, mu, var, pose,
                                mass, params, finger=patch_levers(mesh.mesh, pts, pose, params))
            p_all += [float(v) for v in sc.p_hold]
            h_all += [float(v) for v in sc.hold]
        p = np.asarray(p_all)
        q = np.clip(p, 1e-3, 1 - 1e-3)
        out["variants"][label] = {
            "auc_p_hold": roc_auc(p, y), "auc_hold": roc_auc(h_all, y),
            "log_loss": float(-np.mean(y * np.log(q) + (1 - y) * np.log(1 - q))),
            "brier": float(np.mean((p - y) ** 2))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", help="a grasp study's output folder (runs.jsonl)")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    out = rescore(args.study)
    print(f"{out['trials']} calibration trials ({out['held']} held); the study's own: "
          f"p_hold {out['study_p_hold_auc']:.3f}, hold {out['study_hold_auc']:.3f}")
    for label, v in out["variants"].items():
        print(f"  {label:40s} AUC p_hold {v['auc_p_hold']:.3f}  hold {v['auc_hold']:.3f}  "
              f"log loss {v['log_loss']:.3f}  Brier {v['brier']:.3f}")
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
