"""Where the unexplored error of the generalisation study comes from, re-scored offline.

Usage::

    .venv/bin/python benchmarks/diagnose_generalise.py RUNS [--cache DIR] [--strokes K]
        [--variant NAME] [--json OUT]

``RUNS`` is the folder of an ``fgrasp experiment generalise`` run (its ``objects/``
and ``runs/``: the cloud and strokes of every object). The first call filters
each cloud, cuts it into supervoxels and computes the true part of every point
(the slow part, ~2-5 s an object) and keeps them in ``--cache`` (default
``RUNS/diagnose-cache``); later calls re-estimate from the cache in about a
second an object, so an estimator change is scored on the same strokes without
the simulator. Use it on the tuning seeds only (``friction_model.params.
TUNING_SEEDS``): nothing is to be chosen by looking at held-out objects.

Per object and material it prints whether a stroke touched the material, its
unexplored MAE and within-2-SD share, and splits the error into

- ``reading``: the median stroke reading on the material minus its true mu (the
  error the strokes themselves carry; touched materials only);
- ``mean``: the estimate minus the median reading (association, GMR, spatial
  spread; touched materials), or minus the truth (untouched materials);
- in the summary, ``error_share_touched_split``: the touched materials' share of the
  unexplored error split into what their readings explain (a point's error up to
  ``|reading - mu|``) and the rest (association, colour model, spatial spread);
  and ``error_share_touched_unexplained``: the part of that share on touched materials
  the estimate treats as never touched (an unexplained colour's SD: their samples were
  set aside at a colour edge or located on another material);

and the two oracles of :func:`oracle_mae`: every point given its own material's
median reading (an untouched material the prior median 0.65 of the generator's
uniform 0.1-1.2), i.e. the best any estimator could do with these strokes and a
perfect segmentation.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import pickle
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: Median of the generator's friction prior (uniform 0.1-1.2): the best constant
#: guess (in absolute error) for a material nothing was learned about.
PRIOR_MEDIAN = 0.65
#: Per-channel RGB difference of the generator's similar-colour pairs.
SIMILAR = 0.05
#: A touched material whose median predicted SD is at least this share of
#: ``SPATIAL.unexplained_sd`` is one the estimate treats as never touched (the floor
#: sets an unexplained colour's SD to at least that value).
UNEXPLAINED_SHARE_OF_FLOOR = 0.9


def build_cache(runs_dir: str, cache_dir: str) -> list[str]:
    """Write one pickle per kept run of ``runs_dir`` into ``cache_dir``; return the paths."""
    from fgrasp_app.experiment.generalise import load_pressed_parts, load_run, touched_parts
    from friction_model.filtering import filter_cloud
    from friction_model.supervoxels import supervoxels
    from robot_bridge.objects.geometry import part_index
    from robot_bridge.objects.library import load_object

    os.makedirs(cache_dir, exist_ok=True)
    out = []
    for folder in sorted(glob.glob(os.path.join(runs_dir, "runs", "gen_*"))):
        name = os.path.basename(folder)
        if not os.path.exists(os.path.join(folder, "run.json")):
            continue  # a run still being written
        path = os.path.join(cache_dir, name + ".pkl")
        out.append(path)
        if os.path.exists(path):
            continue
        seed = int(name.split("_")[1])
        cloud, T, traces = load_run(folder)
        spec = load_object(os.path.join(runs_dir, "objects", name, name + ".json"))
        filt = filter_cloud(cloud, seed=seed)
        obj = cloud.select(filt.index)
        sv = supervoxels(obj.xyz, obj.rgb, obj.normals)  # the defaults, as estimate_friction
        part = part_index(spec, obj.xyz, world_from_object=T, max_distance=0.01)
        pressed = load_pressed_parts(folder) or [None] * len(traces)
        # the study's touched rule: the simulator's pressed parts where the run kept them
        contact = [touched_parts(spec, T, t, p) for t, p in zip(traces, pressed, strict=True)]
        rgb = np.array([p.rgb for p in spec.parts], float) if hasattr(spec.parts[0], "rgb") \
            else None
        case = {"name": name, "seed": seed, "T": T, "obj": obj, "labels": sv.labels,
                "traces": traces, "part": part, "contact_part": contact,
                "mu_true": np.asarray(spec.mu, float), "part_rgb": rgb,
                "spec_file": os.path.join(runs_dir, "objects", name, name + ".json")}
        with open(path, "wb") as fh:
            pickle.dump(case, fh)
    return out


def load_cases(paths) -> list[dict]:
    cases = []
    for p in paths:
        with open(p, "rb") as fh:
            cases.append(pickle.load(fh))
    return cases


def fit_case(case: dict, k: int, **estimator):
    """Return (the colour model's EstimatedCloud, the trace) of ``case`` from its first
    ``k`` strokes; ``estimator`` holds keyword arguments of :class:`FrictionEstimator`."""
    from friction_model.estimated_cloud import EstimatedCloud
    from friction_model.estimator import FrictionEstimator
    from friction_model.haptics import concatenate_traces

    trace = concatenate_traces(case["traces"][:k])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = FrictionEstimator(random_state=case["seed"], **estimator).fit(
            case["obj"], case["labels"], trace)
    dist = est.predict_distribution(case["obj"])
    return EstimatedCloud(case["obj"], dist.mean, dist.var, case["labels"], est.explored_), trace


def estimate_case(case: dict, k: int, *, estimator: dict | None = None, **spatial_kw):
    """Return (EstimatedCloud, trace) of ``case`` from its first ``k`` strokes, as the
    active loop makes it (the colour mixture, then the spatial refinement);
    ``estimator`` holds keyword arguments of :class:`FrictionEstimator` (e.g. a
    ``regularization``), ``spatial_kw`` those of :func:`spatial_update`."""
    from friction_model.spatial import spatial_update

    est, trace = fit_case(case, k, **(estimator or {}))
    return spatial_update(est, trace, **spatial_kw), trace


def _touched(case: dict, k: int) -> np.ndarray:
    n = len(case["mu_true"])
    t = np.zeros(n, bool)
    for cp in case["contact_part"][:k]:
        t[np.unique(cp[cp >= 0])] = True
    return t


def _readings(case: dict, k: int) -> dict:
    """Return {material: median stroke reading} of the touched materials, the force split
    as the association splits it (about the finger's motion with
    ``ASSOCIATION.split_on_motion``, else the split the trace carries)."""
    from friction_model.haptics import friction_samples, split_on_motion
    from friction_model.params import ASSOCIATION

    mus, parts = [], []
    for t, cp in zip(case["traces"][:k], case["contact_part"][:k], strict=True):
        if ASSOCIATION.split_on_motion:
            t = split_on_motion(t, window=ASSOCIATION.motion_window)
        mu, keep = friction_samples(t)
        mus.append(mu[keep])
        parts.append(cp[keep])
    mu, part = np.concatenate(mus), np.concatenate(parts)
    return {int(p): float(np.median(mu[part == p])) for p in np.unique(part[part >= 0])}


def similar_to_touched(case: dict, touched: np.ndarray) -> np.ndarray:
    """(m,) True for an untouched material whose colour is within SIMILAR of a touched one."""
    rgb = case["part_rgb"]
    out = np.zeros(len(touched), bool)
    if rgb is None:
        return out
    for i in np.flatnonzero(~touched):
        out[i] = any(np.abs(rgb[i] - rgb[j]).max() <= SIMILAR + 1e-9
                     for j in np.flatnonzero(touched))
    return out


def oracle_mae(case: dict, k: int, est) -> dict:
    """Return the unexplored MAE of two oracles on ``case``'s points.

    ``segmentation``: each point gets its true material's median stroke reading, an
    untouched material :data:`PRIOR_MEDIAN`; ``readings``: as that but an untouched
    material its true mu (the error left is the strokes' own).
    """
    part = case["part"]
    on = part >= 0
    read = _readings(case, k)
    mu_true = case["mu_true"]
    seg = np.array([read.get(i, PRIOR_MEDIAN) for i in range(len(mu_true))])
    rd = np.array([read.get(i, mu_true[i]) for i in range(len(mu_true))])
    un = ~est.explored[on]
    sel = un if un.any() else np.ones(on.sum(), bool)
    p = part[on][sel]
    return {"segmentation": float(np.abs(seg[p] - mu_true[p]).mean()),
            "readings": float(np.abs(rd[p] - mu_true[p]).mean())}


def diagnose(case: dict, k: int, est) -> dict:
    """Return the per-material breakdown of ``case``'s estimate after ``k`` strokes."""
    from friction_model.params import SPATIAL

    part = case["part"]
    on = part >= 0
    mu_true = case["mu_true"]
    p = part[on]
    mu, sd = est.mu[on], np.sqrt(est.mu_var[on])
    un = ~est.explored[on]
    err = np.abs(mu - mu_true[p])
    touched = _touched(case, k)
    similar = similar_to_touched(case, touched)
    read = _readings(case, k)
    mats = []
    for i in range(len(mu_true)):
        sel = p == i
        if not sel.any():
            continue
        su = sel & un
        kind = "touched" if touched[i] else ("similar" if similar[i] else "untouched")
        # a touched material's unexplored error: the part its own reading explains (at most
        # |reading - mu| a point) and the rest (association, colour model, spatial spread)
        r_err = abs(read[i] - float(mu_true[i])) if (touched[i] and i in read) else None
        from_reading = float(np.minimum(err[su], r_err).mean()) if (r_err is not None
                                                                    and su.any()) else None
        sd_median = float(np.median(sd[sel]))
        mats.append({
            "material": i, "kind": kind, "mu": float(mu_true[i]),
            # pressed, but the estimate gives it an unexplained colour's SD: its samples
            # were set aside or located on another material
            "unexplained": bool(touched[i] and sd_median >= UNEXPLAINED_SHARE_OF_FLOOR
                                * SPATIAL.unexplained_sd),
            "share_unexplored": float(su.sum() / max(un.sum(), 1)),
            "mae_unexplored": float(err[su].mean()) if su.any() else None,
            "within_2sd": float(np.mean(err[sel] <= 2 * sd[sel])),
            "sd_median": sd_median,
            "est_median": float(np.median(mu[sel])),
            "reading": read.get(i),
            "reading_error": None if i not in read else read[i] - float(mu_true[i]),
            "mae_unexplored_from_reading": from_reading})
    sel = un if un.any() else np.ones(len(un), bool)
    return {"name": case["name"], "mae_unexplored": float(err[sel].mean()),
            "within_2sd": float(np.mean(err <= 2 * sd)), "n_points": int(on.sum()),
            "materials": mats, "oracle": oracle_mae(case, k, est)}


def summary(rows: list[dict]) -> dict:
    mae = np.array([r["mae_unexplored"] for r in rows])
    w = np.array([r["within_2sd"] for r in rows])
    n = np.array([r["n_points"] for r in rows], float)
    t_sd = [m["sd_median"] for r in rows for m in r["materials"] if m["kind"] == "touched"]
    out = {"n": len(rows), "median": float(np.percentile(mae, 50, method="higher")),
           "p90": float(np.percentile(mae, 90, method="higher")),
           "within_2sd_mean": float(w.mean()), "within_2sd_pooled": float((w * n).sum() / n.sum()),
           "oracle_segmentation_median": float(np.percentile(
               [r["oracle"]["segmentation"] for r in rows], 50, method="higher")),
           "oracle_readings_median": float(np.percentile(
               [r["oracle"]["readings"] for r in rows], 50, method="higher")),
           "touched_sd_median": float(np.median(t_sd)) if t_sd else None}
    # error contribution (share of the sum of unexplored MAE) by kind of material
    contrib: dict = {}
    for r in rows:
        for m in r["materials"]:
            if m["mae_unexplored"] is not None:
                contrib[m["kind"]] = contrib.get(m["kind"], 0.0) + \
                    m["mae_unexplored"] * m["share_unexplored"]
    total = sum(contrib.values()) or 1.0
    out["error_share_by_kind"] = {k: v / total for k, v in contrib.items()}
    # the touched materials' share split: what their readings explain, and the rest
    reading = sum(m["mae_unexplored_from_reading"] * m["share_unexplored"] for r in rows
                  for m in r["materials"] if m["mae_unexplored_from_reading"] is not None)
    touched = contrib.get("touched", 0.0)
    out["error_share_touched_split"] = {"reading": reading / total,
                                        "association_and_spread": (touched - reading) / total}
    # of the touched materials' share, the part on those the estimate calls unexplained
    unexplained = sum(m["mae_unexplored"] * m["share_unexplored"] for r in rows
                      for m in r["materials"] if m["unexplained"]
                      and m["mae_unexplored"] is not None)
    out["error_share_touched_unexplained"] = unexplained / total
    out["n_touched_unexplained"] = sum(m["unexplained"] for r in rows for m in r["materials"])
    out["n_materials_by_kind"] = {k: sum(m["kind"] == k for r in rows for m in r["materials"])
                                  for k in ("touched", "similar", "untouched")}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs")
    ap.add_argument("--cache")
    ap.add_argument("--strokes", type=int, default=2)
    ap.add_argument("--json")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    cache = args.cache or os.path.join(args.runs, "diagnose-cache")
    cases = load_cases(build_cache(args.runs, cache))
    rows = []
    for c in cases:
        k = min(args.strokes, len(c["traces"]))
        est, _ = estimate_case(c, k)
        rows.append(diagnose(c, k, est))
    if not args.quiet:
        for r in rows:
            print(f"{r['name']} MAE {r['mae_unexplored']:.3f} in2SD {r['within_2sd']:.2f} "
                  f"oracle seg {r['oracle']['segmentation']:.3f} "
                  f"read {r['oracle']['readings']:.3f}")
            for m in r["materials"]:
                re = "" if m["reading_error"] is None else f"{m['reading_error']:+.3f}"
                mae = "  -  " if m["mae_unexplored"] is None else f"{m['mae_unexplored']:.3f}"
                print(f"   m{m['material']} {m['kind']:<9} mu {m['mu']:.2f} est "
                      f"{m['est_median']:.2f} sd {m['sd_median']:.2f} read-err {re:>6} "
                      f"unexpl {m['share_unexplored']:.2f} mae {mae} in2SD "
                      f"{m['within_2sd']:.2f}")
    s = summary(rows)
    print(json.dumps(s, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": s, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
