"""Why a material the study calls never touched gets a confident friction SD.

Usage::

    .venv/bin/python benchmarks/diagnose_untouched_sd.py OUT.json RUN_DIR [RUN_DIR ...]

Each ``RUN_DIR`` is the folder of an ``fgrasp experiment generalise`` run on the tuning
seeds (:data:`friction_model.params.TUNING_SEEDS`; any other seed is refused). For
every material of the run's rows that the study counts never touched (no recorded
contact within ``TOUCH_DISTANCE`` of it) while its predicted SD is under three times
the touched materials' median (the row's ``untouched`` ``sd_ratio``), the estimate is
rebuilt from the run's strokes (:func:`benchmarks.diagnose_generalise.estimate_case`)
and for each colour class (:func:`friction_model.color_classes.color_classes`) holding
that material's points the printout gives: the samples the spatial model associates
with it, the true material of their points and of their recorded contacts (-1: no
material within ``TOUCH_DISTANCE``), their median reading, and the estimate over the
material. The row's ``similar_colours`` (the generator's materials of nearly one
colour, which colour cannot tell apart) is given beside it. Ground truth is read for
the diagnosis only.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RATIO = 3.0  # the study's never-touched SD target, times the touched median


def _counts(values: np.ndarray) -> dict:
    u, n = np.unique(values, return_counts=True)
    return {int(a): int(b) for a, b in zip(u, n, strict=True)}


def explain(case: dict, material: int) -> dict:
    """Return the breakdown of ``material`` of ``case`` (a diagnose cache entry)."""
    from benchmarks import diagnose_generalise as dg
    from friction_model.association import associate
    from friction_model.color_classes import color_classes
    from friction_model.haptics import concatenate_traces
    from friction_model.params import ASSOCIATION as A
    from friction_model.params import SPATIAL

    obj, labels, part = case["obj"], case["labels"], case["part"]
    _, ridx = np.unique(labels, return_inverse=True)
    cls = color_classes(obj.rgb, labels)[ridx.ravel()]
    trace = concatenate_traces(case["traces"])
    contact = np.concatenate(case["contact_part"])
    a = associate(trace, obj.xyz, obj.rgb, edge_radius=A.edge_radius,
                  force_ratio=A.force_ratio, max_mu=A.max_mu, point_class=cls,
                  readmit_below=SPATIAL.min_class_samples if A.readmit_starved else 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est, _ = dg.estimate_case(case, len(case["traces"]))
    on = part == material
    classes = []
    for c in np.unique(cls[on]):
        sel = cls[a.point_index] == c
        classes.append({
            "class": int(c), "points_of_material": int((on & (cls == c)).sum()),
            "points": int((cls == c).sum()), "materials_of_points": _counts(part[cls == c]),
            "samples": int(sel.sum()),
            "samples_point_material": _counts(part[a.point_index[sel]]),
            "samples_contact_material": _counts(contact[a.sample_index[sel]]),
            "median_reading": float(np.median(a.mu[sel])) if sel.any() else None})
    return {"material": material, "mu": float(case["mu_true"][material]),
            "est_median": float(np.median(est.mu[on])),
            "sd_median": float(np.median(est.mu_sd[on])), "classes": classes}


def main() -> int:
    from benchmarks import diagnose_generalise as dg
    from friction_model.params import TUNING_SEEDS

    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    out_path, runs = sys.argv[1], sys.argv[2:]
    found = []
    for run in runs:
        with open(Path(run) / "metrics.json") as fh:
            study = json.load(fh)
        study = study.get("generalise", study)
        rows = {r["name"]: r for r in study["rows"] if r.get("ok")}
        bad = [r["seed"] for r in rows.values() if r["seed"] not in TUNING_SEEDS]
        if bad:
            print(f"refused: seeds {bad} are not tuning seeds", file=sys.stderr)
            return 2
        cases = {c["name"]: c for c in dg.load_cases(
            dg.build_cache(run, str(Path(run) / "diagnose-cache")))}
        for name, row in rows.items():
            for u in row["untouched"]:
                if u["sd_ratio"] is not None and u["sd_ratio"] >= RATIO:
                    continue
                item = {"seed": row["seed"], "similar_colours": row["similar_colours"],
                        "sd_ratio": u["sd_ratio"], **explain(cases[name], u["material"])}
                found.append(item)
                print(json.dumps(item), flush=True)
    Path(out_path).write_text(json.dumps({"description": __doc__.split("\n")[0],
                                          "runs": runs, "materials": found}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
