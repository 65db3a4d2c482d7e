"""Where the samples of a material a stroke ran over went, when its colour class ends
with fewer than ``SPATIAL.min_class_samples`` of them.

Usage::

    .venv/bin/python benchmarks/diagnose_class_samples.py RUNS [RUNS ...] [--json OUT]

Each ``RUNS`` is the folder of an ``fgrasp experiment generalise`` run on the
tuning seeds (``friction_model.params.TUNING_SEEDS``; any other seed is refused).
For every object the final estimate is rebuilt as the active loop builds it
(:func:`friction_model.estimate_friction` on every stroke, then
:func:`friction_model.spatial.spatial_update`). For each stroke the planner's own
accounting is redone (:func:`friction_model.stroke_gain.line_cover` on the
stroke's face): how far (m) the planned line runs over each colour class in its
inner part (``planned_m``), and how far over the stretches whose samples the
association keeps (``planned_keepable_m``,
``PlannerParams.credit_kept_samples``). For each colour class the strokes ran
over that ends with fewer than ``min_class_samples`` associated samples
("starved"), every sample of the trace recorded over that class (the nearest
cloud point of its recorded contact) is put in the first stage of
:func:`friction_model.association.associate` that drops it:

- ``low force``: ``|f_n|`` below ``min_normal_force`` (contact lost);
- ``transient``: outside the stroke's steady force band (``force_ratio``): the
  start, the stop, a step;
- ``implausible``: above ``max_mu``;
- ``far``: no point within ``max_distance``;
- ``edge radius``: a colour edge within ``edge_radius`` of its point;
- ``footprint``: the fingertip's possibly-touching stretch covers two colours;
- ``other class``: kept, but associated with a point of another colour class
  (located elsewhere by the contact fit);
- ``kept``: kept on this class.

The study's touched rule (a contact within ``TOUCH_DISTANCE`` of the material,
ground truth) is given beside each starved class's main material, with how many
recorded contacts lie within ``TOUCH_DISTANCE`` and within ``ON_SURFACE`` of it,
for the diagnosis only.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: m: a recorded contact this close to a material's surface is on it (the contact's
#: penetration and the mesh's facets), for the diagnosis only.
ON_SURFACE = 0.002
FATES = ("low force", "transient", "implausible", "far", "edge radius", "footprint",
         "other class", "kept")


def sample_fates(trace, xyz, rgb, cls_of_point) -> tuple[np.ndarray, np.ndarray]:
    """Return (fate index into FATES (k,), associated class or -1 (k,)) of each sample,
    by the stages and parameters of :func:`friction_model.association.associate` as
    :func:`friction_model.spatial.spatial_update` calls it."""
    from scipy.spatial import cKDTree

    from friction_model.association import near_colour_edge
    from friction_model.contact import can_locate, locate_contacts
    from friction_model.haptics import friction_samples
    from friction_model.params import ASSOCIATION as A

    k = len(trace)
    fate = np.full(k, -1)
    tree = cKDTree(xyz)
    mixed = np.zeros(k, bool)
    if A.locate_contacts and can_locate(trace):
        fit = locate_contacts(trace, xyz, rgb=rgb if A.footprint_edges else None,
                              color_jump=A.edge_color_jump, tree=tree)
        trace = fit.trace
        if A.footprint_edges:
            mixed = np.asarray(fit.mixed, bool)
    mu, keep = friction_samples(trace, min_normal_force=A.min_normal_force)
    fate[~keep] = 0
    idx = np.flatnonzero(keep)
    fn = np.abs(trace.f_normal[idx])
    if len(idx) and A.force_ratio is not None and A.force_ratio > 1:
        ref = np.median(fn)
        steady = (fn >= ref / A.force_ratio) & (fn <= ref * A.force_ratio)
        fate[idx[~steady]] = 1
        idx, mu = idx[steady], mu[steady]
    if A.max_mu is not None:
        sane = mu <= A.max_mu
        fate[idx[~sane]] = 2
        idx = idx[sane]
    cls = np.full(k, -1)
    if not len(idx):
        return fate, cls
    dist, nearest = tree.query(trace.contact_xyz[idx], k=1)
    near = dist <= A.max_distance
    fate[idx[~near]] = 3
    idx, point = idx[near], nearest[near]
    edge = near_colour_edge(tree, xyz, rgb, point, A.edge_radius, A.edge_color_jump)
    fate[idx[edge]] = 4
    foot = ~edge & mixed[idx]
    fate[idx[foot]] = 5
    ok = ~edge & ~foot
    if not ok.any() or (edge | foot).all():    # associate keeps all when all are edge ones
        ok = np.ones(len(idx), bool)
    cls[idx[ok]] = cls_of_point[point[ok]]
    fate[idx[ok]] = 7
    return fate, cls


def planned_lengths(est, start, end, up, gain, credit_kept: bool) -> np.ndarray:
    """Return (k,) length (m) the line ``start`` -> ``end`` runs over each colour class
    in its inner part, by :func:`friction_model.stroke_gain.line_cover` (with
    ``credit_kept``: only over the stretches whose samples the association keeps,
    ``PlannerParams.credit_kept_samples``)."""
    from fgrasp_core.checks import InputError
    from friction_model.params import PLANNER, SIDE
    from friction_model.stroke_gain import line_cover
    from friction_model.stroke_geometry import stroke_surface

    up = np.asarray(up, float)
    top = abs(up[2]) > 0.9
    angle = PLANNER.top_angle if top else SIDE.wide_side_angle
    # full_color_length huge, min_color_length 0: the share is the length itself
    face = replace(PLANNER, up=tuple(up), top_angle=angle, full_color_length=1e3,
                   min_color_length=0.0, credit_kept_samples=credit_kept)
    try:
        surf = stroke_surface(est, up, angle, face)
    except InputError:
        return np.zeros(int(gain.color_id.max()) + 1)
    _, taught = line_cover(surf, np.asarray([start]), np.asarray([end]),
                           face.min_region_points, gain, face)
    return taught[0] * 1e3


def diagnose_object(runs_dir: str, folder: str) -> dict:
    from scipy.spatial import cKDTree

    from fgrasp_app.experiment.generalise import TOUCH_DISTANCE, load_run
    from friction_model.haptics import concatenate_traces
    from friction_model.params import ASSOCIATION, PLANNER, SPATIAL, TUNING_SEEDS
    from friction_model.pipeline import estimate_friction
    from friction_model.spatial import spatial_update
    from friction_model.stroke_gain import region_gains
    from robot_bridge.objects.geometry import part_index
    from robot_bridge.objects.library import load_object

    name = os.path.basename(folder)
    seed = int(name.split("_")[1])
    if seed not in TUNING_SEEDS:
        raise SystemExit(f"{name}: seed {seed} is not a tuning seed (TUNING_SEEDS "
                         f"{TUNING_SEEDS.start}-{TUNING_SEEDS.stop - 1})")
    cloud, T, traces = load_run(folder)
    with open(os.path.join(folder, "run.json")) as fh:
        meta = json.load(fh)
    spec = load_object(os.path.join(runs_dir, "objects", name, name + ".json"))
    n_mat = len(spec.parts)
    trace_all = concatenate_traces(traces)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est, _ = estimate_friction(cloud, trace_all, seed=seed)
        est = spatial_update(est, trace_all, max_distance=ASSOCIATION.max_distance)
    # with the kept-stretch test's edge points, for planned_keepable_m
    gain = region_gains(est, None, replace(PLANNER, credit_kept_samples=True))
    cls_pt = gain.color_id[gain.region_index]
    n_cls = int(cls_pt.max()) + 1
    part = part_index(spec, est.cloud.xyz, world_from_object=T, max_distance=0.01)
    sd = np.sqrt(est.mu_var)
    # the fates over every stroke at once, as spatial_update associates them (the steady
    # force band is the median of all strokes' samples)
    fate_all, acls_all = sample_fates(trace_all, est.cloud.xyz, est.cloud.rgb, cls_pt)
    kept_per_class = np.bincount(acls_all[acls_all >= 0], minlength=n_cls)
    first = np.cumsum([0] + [len(tr) for tr in traces])
    tree = cKDTree(est.cloud.xyz)
    per_stroke = []
    for i, (s, tr) in enumerate(zip(meta["strokes"], traces, strict=True)):
        up = s["up"] if s["up"] is not None else (0.0, 0.0, 1.0)
        lengths = planned_lengths(est, s["start"], s["end"], up, gain, False)
        kept_lengths = planned_lengths(est, s["start"], s["end"], up, gain, True)
        fate, acls = fate_all[first[i]:first[i + 1]], acls_all[first[i]:first[i + 1]]
        raw_cls = cls_pt[tree.query(tr.contact_xyz)[1]]
        touched = part_index(spec, tr.contact_xyz, world_from_object=T,
                             max_distance=TOUCH_DISTANCE)
        on_part = part_index(spec, tr.contact_xyz, world_from_object=T,
                             max_distance=ON_SURFACE)
        per_stroke.append({"lengths": lengths, "kept_lengths": kept_lengths, "fate": fate,
                           "acls": acls,
                           "raw_cls": raw_cls, "touched_part": touched, "on_part": on_part,
                           "side": abs(float(np.asarray(up)[2])) <= 0.9,
                           "length": float(np.linalg.norm(np.subtract(s["end"], s["start"])))})
    study_touched = np.zeros(n_mat, bool)
    for p in per_stroke:
        t = p["touched_part"]
        study_touched[np.unique(t[t >= 0])] = True
    rows = []
    for c in range(n_cls):
        planned = [float(p["lengths"][c]) for p in per_stroke]
        planned_kept = [float(p["kept_lengths"][c]) for p in per_stroke]
        on = cls_pt == c
        mats = np.bincount(part[on & (part >= 0)], minlength=n_mat)
        if max(planned) <= 0 and not any(study_touched[m] and mats[m] for m in range(n_mat)):
            continue
        tally = {f: 0 for f in FATES}
        for p in per_stroke:
            over = p["raw_cls"] == c
            for i in np.flatnonzero(over):
                f = p["fate"][i]
                if f == 7 and p["acls"][i] != c:
                    f = 6
                tally[FATES[f]] += 1
        kept = int(kept_per_class[c])
        main_mat = int(np.argmax(mats)) if mats.sum() else -1
        rows.append({
            "class": c, "n_points": int(on.sum()), "planned_m": [round(x, 4) for x in planned],
            "planned_max_m": round(max(planned), 4),
            "planned_keepable_m": [round(x, 4) for x in planned_kept], "kept": kept,
            "starved": kept < SPATIAL.min_class_samples,
            "fates_of_samples_recorded_over_it": tally,
            "materials": {int(m): int(mats[m]) for m in range(n_mat) if mats[m]},
            "main_material": main_mat,
            "main_touched_by_study": bool(main_mat >= 0 and study_touched[main_mat]),
            # recorded contacts within the study's touch distance of the main material,
            # and within ON_SURFACE of it (on it, not beside it)
            "contacts_near_main": int(sum(np.sum(p["touched_part"] == main_mat)
                                          for p in per_stroke)) if main_mat >= 0 else 0,
            "contacts_on_main": int(sum(np.sum(p["on_part"] == main_mat)
                                        for p in per_stroke)) if main_mat >= 0 else 0,
            "mu_true": float(spec.parts[main_mat].mu) if main_mat >= 0 else None,
            "mu_est_median": float(np.median(est.mu[on])),
            "sd_median": float(np.median(sd[on]))})
    return {"name": name, "seed": seed,
            "strokes": [{"side": p["side"], "length": round(p["length"], 4),
                         "n_samples": int(len(p["fate"]))} for p in per_stroke],
            "classes": rows}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--json")
    args = ap.parse_args()
    from friction_model.params import PLANNER, SPATIAL

    objects = []
    for runs_dir in args.runs:
        for folder in sorted(glob.glob(os.path.join(runs_dir, "runs", "gen_*"))):
            if not os.path.exists(os.path.join(folder, "run.json")):
                continue
            r = diagnose_object(runs_dir, folder)
            objects.append(r)
            for c in r["classes"]:
                if not c["starved"] or (c["planned_max_m"] <= 0
                                        and not c["main_touched_by_study"]):
                    continue
                f = {k: v for k, v in c["fates_of_samples_recorded_over_it"].items() if v}
                print(f"{r['name']} class {c['class']} ({c['n_points']} pts, mat "
                      f"{c['main_material']} mu {c['mu_true']}, study-touched "
                      f"{c['main_touched_by_study']}, contacts within 6 / 2 mm "
                      f"{c['contacts_near_main']} / {c['contacts_on_main']}): planned "
                      f"{c['planned_m']} m "
                      f"(keepable {c['planned_keepable_m']}), kept "
                      f"{c['kept']}, sd {c['sd_median']:.2f}, est {c['mu_est_median']:.2f}; "
                      f"{f}")
    starved = [c for r in objects for c in r["classes"] if c["starved"]]
    crossed = [c for c in starved if c["planned_max_m"] >= PLANNER.min_color_length]
    study = [c for c in starved if c["main_touched_by_study"]]
    total: dict = {f: 0 for f in FATES}
    for c in crossed:
        for k, v in c["fates_of_samples_recorded_over_it"].items():
            total[k] += v
    summary = {"objects": len(objects), "min_class_samples": SPATIAL.min_class_samples,
               "classes_crossed_by_plan": sum(c["planned_max_m"] >= PLANNER.min_color_length
                                              for r in objects for c in r["classes"]),
               "starved_crossed_by_plan": len(crossed),
               "starved_study_touched": len(study),
               "starved_crossed_planned_m": sorted(c["planned_max_m"] for c in crossed),
               "fates_over_starved_crossed": total}
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "objects": objects},
                                              indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
