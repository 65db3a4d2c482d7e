"""Why the second stroke of the generalisation study misses the material the first left out.

Usage::

    .venv/bin/python benchmarks/diagnose_strokes.py RUNS [RUNS ...] [--json OUT]
        [--candidates N]

Each ``RUNS`` is the folder of an ``fgrasp experiment generalise`` run (its
``objects/`` and ``runs/``: the cloud and strokes of every object). For every
object the first stroke's estimate is rebuilt as the active loop builds it
(:func:`friction_model.estimate_friction`, then
:func:`friction_model.spatial.spatial_update`), the planner is asked again for
the second stroke (:func:`friction_model.stroke_planning.plan_stroke`, the
code of the working tree), and each material the first stroke did not touch
(no contact within ``TOUCH_DISTANCE``) is put in one class:

- ``reached``: the proposal's line covers it (``min_color_length`` of it under
  the finger);
- ``infeasible``: no valid line of ``N`` random candidates on the top, nor on
  any side face the planner may try, nor a short top stroke covers it: the
  robot cannot stroke it within the planner's rules;
- ``scored lower``: valid lines over it exist, but the proposal went elsewhere;
  per face the number of such lines and the best one's score are printed beside
  the face's best score, with the predicted SD of every material.

The proposal is asked for three times: as before (only the first tier of faces
that fits competes with the top, and a region informed becomes as well known as
the explored ones are, ``PlannerParams.informed_sd`` off), with the informed SD
capped at ``informed_sd`` (first tier only), and with both (every tier competes,
``SideStrokeParams.fallback_score_ratio``: the defaults); the summary counts
the left-out materials each reaches.

The truth (which point is which material) is used only here, to classify; the
planner sees what the loop gives it. Use it on the tuning seeds only
(``friction_model.params.TUNING_SEEDS``): nothing is to be chosen by looking at
held-out objects.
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


def first_estimate(cloud, trace, seed: int):
    """Return the active loop's EstimatedCloud after the stroke ``trace``."""
    from friction_model.params import ASSOCIATION
    from friction_model.pipeline import estimate_friction
    from friction_model.spatial import spatial_update

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est, _ = estimate_friction(cloud, trace, seed=seed)
        return spatial_update(est, trace, max_distance=ASSOCIATION.max_distance)


def _faces(est, planner, side):
    """Yield (name, PlannerParams) of every face and length plan_stroke may try."""
    from friction_model.face_strokes import TOP
    from friction_model.stroke_planning import side_face_normals

    yield "top", replace(planner, up=TOP)
    lo, hi = planner.length
    yield "short top", replace(planner, up=TOP, length=(side.short_length, hi))
    yield "shortest top", replace(planner, up=TOP, length=(side.shortest_length, hi),
                                  margin=side.shortest_margin)
    facing = (0.0, -side.side_turn, side.side_turn)
    turns = facing + tuple(side.wide_turns)
    for t, up in zip(turns, side_face_normals(est.cloud.xyz, turns, side), strict=True):
        angle = side.wide_side_angle if abs(t) > side.side_turn else side.side_angle
        box = np.array([[-1e3, -1e3, side.min_side_height], [1e3, 1e3, 1e3]])
        yield f"side {t:+.0f}", replace(planner, up=tuple(up), reach=box,
                                        top_angle=min(planner.top_angle, angle),
                                        margin=max(planner.margin, side.side_margin),
                                        length=(min(lo, side.side_min_length),
                                                max(hi, side.side_min_length)))


def face_lines(est, face, part, n_mat: int, n: int, seed: int, touched_xyz, strokes):
    """Return (score (v,), taught length per material (v, m)) of ``n`` random valid lines
    on ``face``, scored as the planner scores them; None when the face has none."""
    from fgrasp_core.checks import InputError
    from friction_model.face_strokes import _draw
    from friction_model.stroke_gain import (
        edge_within_a_colour,
        line_cover,
        line_scores,
        region_gains,
    )
    from friction_model.stroke_geometry import (
        SAMPLE_STEP,
        covered_points,
        stroke_surface,
        validate_lines,
    )

    try:
        surf = stroke_surface(est, np.asarray(face.up, float), float(face.top_angle), face)
    except InputError:
        return None
    rng = np.random.default_rng(seed)
    lo, hi = face.length
    c, d, L = _draw(surf, rng, n, lo, hi, None, face.axis_spread)
    reach = None if face.reach is None else np.asarray(face.reach, float)
    ok, start, end = validate_lines(surf, c, d, L, face.margin, reach, face)
    v = np.flatnonzero(ok)
    if not len(v):
        return None
    start, end = start[v], end[v]
    gain = region_gains(est, touched_xyz, face)
    cover, taught = line_cover(surf, start, end, face.min_region_points, gain, face)
    score, _ = line_scores(cover, taught, gain, float(face.color_weight))
    if len(strokes) and not edge_within_a_colour(est, gain, face.edge_mu):
        prev = np.asarray(strokes[:, 1] - strokes[:, 0], float)
        prev /= np.linalg.norm(prev, axis=1, keepdims=True)
        dd = end - start
        dd /= np.linalg.norm(dd, axis=1, keepdims=True)
        score = score * (1.0 - face.direction_diversity * np.abs(dd @ prev.T).max(axis=1))
    # length each line runs over each true material (inner part, as line_cover)
    per = np.zeros((len(v), n_mat))
    top_part = part[surf.top]
    for sl, hit, t in covered_points(surf, start, end, face.finger_radius, face.cover_dz):
        lens = np.linalg.norm(end[sl] - start[sl], axis=1)
        for i in range(hit.shape[0]):
            pts = np.flatnonzero(hit[i])
            along = t[i, pts] * lens[i]
            inner = (along >= face.end_trim) & (along <= lens[i] - face.end_trim)
            pm = top_part[pts[inner]]
            bins = np.floor(along[inner] / SAMPLE_STEP).astype(int)
            for m in range(n_mat):
                per[sl.start + i, m] = len(np.unique(bins[pm == m])) * SAMPLE_STEP
    return score, per


def line_materials(est, p, part, n_mat: int, planner) -> np.ndarray:
    """Return (m,) length (m) the proposal ``p`` runs over each true material."""
    from friction_model.stroke_geometry import SAMPLE_STEP

    a, b = np.asarray(p.start), np.asarray(p.end)
    L = float(np.linalg.norm(b - a))
    k = max(int(L / SAMPLE_STEP) + 1, 2)
    pts = a + np.linspace(0, 1, k)[:, None] * (b - a)
    from scipy.spatial import cKDTree

    d, j = cKDTree(est.cloud.xyz).query(pts, distance_upper_bound=planner.finger_radius + 0.003)
    out = np.zeros(n_mat)
    for m in range(n_mat):
        out[m] = np.sum(np.isfinite(d) & (part[np.minimum(j, len(part) - 1)] == m)) \
            * SAMPLE_STEP
    return out


def diagnose_object(runs_dir: str, folder: str, n_candidates: int) -> dict:
    from fgrasp_app.experiment.generalise import MIN_MATERIAL_POINTS, TOUCH_DISTANCE, load_run
    from friction_model.params import PLANNER, SIDE
    from friction_model.stroke_planning import plan_stroke
    from robot_bridge.objects.geometry import part_index
    from robot_bridge.objects.library import load_object

    name = os.path.basename(folder)
    seed = int(name.split("_")[1])
    cloud, T, traces = load_run(folder)
    spec = load_object(os.path.join(runs_dir, "objects", name, name + ".json"))
    mu_true = np.asarray(spec.mu, float)
    n_mat = len(mu_true)
    with open(os.path.join(folder, "run.json")) as fh:
        meta = json.load(fh)
    s0 = meta["strokes"][0]
    est = first_estimate(cloud, traces[0], seed)
    part = part_index(spec, est.cloud.xyz, world_from_object=T, max_distance=0.01)
    c0 = part_index(spec, traces[0].contact_xyz, world_from_object=T,
                    max_distance=TOUCH_DISTANCE)
    touched = np.zeros(n_mat, bool)
    touched[np.unique(c0[c0 >= 0])] = True
    counts = np.bincount(part[part >= 0], minlength=n_mat)
    sd = np.sqrt(est.mu_var)
    row = {"name": name, "seed": seed, "mu": mu_true.tolist(),
           "touched_1": touched.tolist(), "points": counts.tolist(),
           "sd_median": [float(np.median(sd[part == m])) if counts[m] else None
                         for m in range(n_mat)],
           "mu_est_median": [float(np.median(est.mu[part == m])) if counts[m] else None
                             for m in range(n_mat)]}
    if len(traces) > 1:
        c1 = part_index(spec, traces[1].contact_xyz, world_from_object=T,
                        max_distance=TOUCH_DISTANCE)
        row["run_stroke_2_materials"] = sorted({int(x) for x in c1[c1 >= 0]})
    strokes = np.array([[s0["start"], s0["end"]]], float)
    touched_xyz = traces[0].contact_xyz
    missing = [m for m in range(n_mat) if not touched[m] and counts[m] >= MIN_MATERIAL_POINTS]
    first_tier = replace(SIDE, fallback_score_ratio=float("inf"))
    # informed_sd 1e3: a region informed becomes as well known as the explored ones, always
    for key, gain, rule in (("proposal_before", replace(PLANNER, informed_sd=1e3), first_tier),
                            ("proposal_first_tier", PLANNER, first_tier),
                            ("proposal", PLANNER, SIDE)):
        try:
            p = plan_stroke(est, gain, touched_xyz=touched_xyz, strokes=strokes,
                            refused=[], seed=seed + 1, side=rule)
            over = line_materials(est, p, part, n_mat, PLANNER)
            row[key] = {"up": [round(float(x), 3) for x in p.up], "score": p.score,
                        "length": p.length, "over_m": over.round(4).tolist(),
                        "reaches_missing": [m for m in missing
                                            if over[m] >= PLANNER.min_color_length]}
        except Exception as exc:  # noqa: BLE001 - a diagnosis reports every failure
            p, over = None, np.zeros(n_mat)
            row[key] = {"error": str(exc), "reaches_missing": []}
    row["missing"] = missing
    faces = {}
    for fname, face in _faces(est, PLANNER, SIDE):
        r = face_lines(est, face, part, n_mat, n_candidates, seed, touched_xyz, strokes)
        if r is None:
            faces[fname] = None
            continue
        score, per = r
        faces[fname] = {"n_valid": int(len(score)), "best": float(score.max()),
                        "over": {int(m): {"n": int(np.sum(per[:, m] >= PLANNER.min_color_length)),
                                          "best": float(np.max(np.where(
                                              per[:, m] >= PLANNER.min_color_length, score,
                                              -np.inf)))}
                                 for m in missing}}
    row["faces"] = faces
    verdicts = {}
    for m in missing:
        reach = [f for f, v in faces.items() if v and v["over"][m]["n"] > 0]
        verdicts[m] = ("reached" if m in row["proposal"]["reaches_missing"] else
                       "infeasible" if not reach else "scored lower")
    row["verdicts"] = {int(k): v for k, v in verdicts.items()}
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--json")
    ap.add_argument("--candidates", type=int, default=4096)
    args = ap.parse_args()
    rows = []
    for runs_dir in args.runs:
        for folder in sorted(glob.glob(os.path.join(runs_dir, "runs", "gen_*"))):
            if not os.path.exists(os.path.join(folder, "run.json")):
                continue
            r = diagnose_object(runs_dir, folder, args.candidates)
            rows.append(r)
            print(f"{r['name']} mu {np.round(r['mu'], 2).tolist()} touched1 {r['touched_1']} "
                  f"sd {[None if s is None else round(s, 2) for s in r['sd_median']]} "
                  f"run2 {r.get('run_stroke_2_materials')}")
            print(f"   before:          {r['proposal_before']}")
            print(f"   first tier only: {r['proposal_first_tier']}")
            print(f"   every tier:      {r['proposal']}")
            for m, v in r["verdicts"].items():
                where = {f: (x["over"][m]["n"], round(x["over"][m]["best"], 6),
                             round(x["best"], 6))
                         for f, x in r["faces"].items() if x and x["over"][m]["n"]}
                print(f"   m{m}: {v}  {where}")
    tally: dict = {}
    for r in rows:
        for v in r["verdicts"].values():
            tally[v] = tally.get(v, 0) + 1
    summary = {"objects": len(rows), "with_missing": sum(bool(r["missing"]) for r in rows),
               "missing_materials": sum(len(r["missing"]) for r in rows),
               "verdicts (every tier)": tally,
               "missing reached, before (first tier, explored SD)": sum(
                   len(r["proposal_before"]["reaches_missing"]) for r in rows),
               "missing reached, first tier only": sum(
                   len(r["proposal_first_tier"]["reaches_missing"]) for r in rows),
               "missing reached, every tier": sum(
                   len(r["proposal"]["reaches_missing"]) for r in rows),
               "no proposal, before": sum("error" in r["proposal_before"] for r in rows),
               "no proposal, first tier only": sum(
                   "error" in r["proposal_first_tier"] for r in rows),
               "no proposal, every tier": sum("error" in r["proposal"] for r in rows)}
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
