"""Choose the estimator's uncertainty parameters on the generated objects of the tuning range.

Usage::

    .venv/bin/python benchmarks/tune_generalise.py [--runs DIR] [--list]

1. The study of ``fgrasp experiment generalise`` is run on the tuning seeds
   (:data:`friction_model.params.TUNING_SEEDS`, objects 0-29) with the parameters
   in force, keeping each run's cloud and strokes in ``DIR/runs`` (an existing
   ``DIR`` with kept runs is reused: ``--runs``).
2. Every kept run is re-estimated from its cloud and traces for each candidate of a
   grid: the background component's friction SD (``GMMRegularization.
   background_mu_sd``, one mixture fit per value) times the spatial model's
   residual SD, length scale and sample noise (``friction_model.params.SPATIAL``,
   refitted on the same mixture). The strokes are those the run made with the
   parameters in force (the second stroke was planned from the first estimate,
   so a candidate's own second stroke could differ); the held-out study then
   runs each stroke afresh.
3. A failed run (no stroke could be made) counts as a failure for every
   candidate (MAE infinite, within-2-SD 0), as in the study.
4. The chosen candidate: among those whose mean within-2-SD share reaches 0.9,
   the one with the smallest mean of the median and the 90th percentile of the
   unexplored MAE; when none reaches 0.9, the one with the largest share; ties
   (to 3 decimals) go to the candidate with more never-touched materials whose
   SD is 3x the touched materials', then to the smaller mean of the median and
   the 90th percentile of the unexplored MAE.

``--estimator RUNS`` tunes the estimator's round-two constants instead, on the
kept runs of ``fgrasp experiment generalise -o RUNS --n 30 --seed 0`` (refused
unless every seed of RUNS is a tuning seed), re-estimated offline from the cache
of ``benchmarks/diagnose_generalise.py`` (no simulator): stage 1 the mixture's
material count cap and slope ridge (``GMMRegularization.min_samples_per_material``,
``slope_ridge``), stage 2 at stage 1's choice the colour classes' chromaticity
tolerance (``COLOUR.chroma_tolerance``, with ``mixed_chroma_sd`` at half of it),
the prior weight of unexplained colours, the residual SD and the unexplained SD
(``SPATIAL``). Same objective as above; failed runs of RUNS count as failures.
Writes ``benchmarks/results/tune_estimator.json``.

Prints the table and writes ``benchmarks/results/tune_generalise.json`` (the seeds,
the grid, every candidate's figures, the choice). The chosen values are then
written into ``friction_model/params.py`` / ``friction_model/gmm.py`` by hand,
each field marked ``chosen="tuned"``; the held-out seeds are never used here.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

GRID = {"background_mu_sd": (0.25, 0.35, 0.45),
        "residual_sd": (0.1, 0.15, 0.2),
        "length_scale": (0.04, 0.08),
        "noise_sd": (0.05, 0.1),
        "unexplained_sd": (0.0, 0.3, 0.45, 0.6)}


def _summary(scores: list) -> dict:
    mae = np.array([s["mae_unexplored"] if s else np.inf for s in scores])
    w = np.array([s["within_2sd"] if s else 0.0 for s in scores])
    ratios = [u["sd_ratio"] for s in scores if s for u in s["untouched"]
              if u["sd_ratio"] is not None]
    med = float(np.percentile(mae, 50, method="higher"))
    p90 = float(np.percentile(mae, 90, method="higher"))
    return {"median": med if np.isfinite(med) else None,
            "p90": p90 if np.isfinite(p90) else None,
            "median_ok": float(np.median(mae[np.isfinite(mae)])) if np.isfinite(mae).any()
            else None, "within_2sd_mean": float(w.mean()),
            "untouched_ratio_min": min(ratios) if ratios else None,
            "untouched_n": len(ratios),
            "untouched_n_meeting": int(sum(r >= 3.0 for r in ratios))}


def _objective(s: dict) -> tuple:
    # finite stand-ins for the ordering: a failure-dominated percentile is worst; ties
    # (to 3 decimals) go to more never-touched materials with 3x the touched SD
    med = s["median"] if s["median"] is not None else 9.0
    p90 = s["p90"] if s["p90"] is not None else 9.0
    meets = s["within_2sd_mean"] >= 0.9
    main = round(0.5 * (med + p90), 3) if meets else -round(s["within_2sd_mean"], 3)
    return (0 if meets else 1, main, -s["untouched_n_meeting"], round(0.5 * (med + p90), 3))


ESTIMATOR_STAGE1 = {"min_samples_per_material": (10, 5, 3), "slope_ridge": (2e-4, 1e-2)}
ESTIMATOR_STAGE2 = {"chroma_tolerance": (0.03, 0.02, 0.01, 0.007),
                    "unexplained_prior_weight": (0.0, 0.5, 1.0),
                    "residual_sd": (0.1, 0.15, 0.2),
                    "unexplained_sd": (0.45, 0.6)}


def _estimator_cases(runs_dir: str):
    """Return (cases, specs, n_failed) of a generalise run on the tuning seeds."""
    from diagnose_generalise import build_cache, load_cases

    from friction_model import params
    from robot_bridge.objects.library import load_object

    metrics = json.loads((Path(runs_dir) / "metrics.json").read_text())
    rows = metrics["generalise"]["rows"]
    outside = sorted({r["seed"] for r in rows} - set(params.TUNING_SEEDS))
    if outside:
        raise SystemExit(f"--estimator: {runs_dir} holds seeds outside the tuning range "
                         f"{params.TUNING_SEEDS.start}-{params.TUNING_SEEDS.stop - 1}: "
                         f"{outside[:5]}; tune on tuning seeds only")
    cases = load_cases(build_cache(runs_dir, os.path.join(runs_dir, "diagnose-cache")))
    specs = [load_object(c["spec_file"]) for c in cases]
    return cases, specs, sum(not r.get("ok") for r in rows)


def _score_estimator(cases, specs, n_failed, fits, colour, spatial_kw) -> dict:
    """Summary (:func:`_summary`) of the spatial refinement of ``fits`` with the given
    colour-class and spatial parameters; ``n_failed`` runs count as failures."""
    import friction_model.color_classes as cc
    from fgrasp_app.experiment.generalise import score_run
    from friction_model.spatial import spatial_update

    saved = (cc.color_classes.__kwdefaults__["chroma_tolerance"], cc._MIXED_CHROMA_SD)
    cc.color_classes.__kwdefaults__["chroma_tolerance"] = colour
    cc._MIXED_CHROMA_SD = colour / 2
    try:
        scores = [None] * n_failed
        for c, spec, (est, trace) in zip(cases, specs, fits, strict=True):
            ref = spatial_update(est, trace, **spatial_kw)
            scores.append(score_run(spec, c["T"], ref, trace, part=c["part"]))
    finally:
        cc.color_classes.__kwdefaults__["chroma_tolerance"], cc._MIXED_CHROMA_SD = saved
    return _summary(scores)


def tune_estimator(runs_dir: str, out: str) -> int:
    """The ``--estimator`` mode (module docstring); returns the exit status."""
    import warnings

    from diagnose_generalise import fit_case

    from friction_model import params
    from friction_model.gmm import DEFAULT_REGULARIZATION

    cases, specs, n_failed = _estimator_cases(runs_dir)
    in_force = {"min_samples_per_material": DEFAULT_REGULARIZATION.min_samples_per_material,
                "slope_ridge": DEFAULT_REGULARIZATION.slope_ridge,
                "chroma_tolerance": params.COLOUR.chroma_tolerance,
                "unexplained_prior_weight": params.SPATIAL.unexplained_prior_weight,
                "residual_sd": params.SPATIAL.residual_sd,
                "unexplained_sd": params.SPATIAL.unexplained_sd}
    t0 = time.perf_counter()

    def fits_for(p):
        reg = replace(DEFAULT_REGULARIZATION, **{k: p[k] for k in ESTIMATOR_STAGE1})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [fit_case(c, len(c["traces"]), regularization=reg) for c in cases]

    def evaluate(p, fits):
        kw = {k: p[k] for k in ("unexplained_prior_weight", "residual_sd", "unexplained_sd")}
        return {"params": dict(p), **_score_estimator(cases, specs, n_failed, fits,
                                                      p["chroma_tolerance"], kw)}

    results = []
    for vals in itertools.product(*ESTIMATOR_STAGE1.values()):
        p = {**in_force, **dict(zip(ESTIMATOR_STAGE1, vals, strict=True))}
        results.append({"stage": 1, **evaluate(p, fits_for(p))})
        print(_row(results[-1]), file=sys.stderr, flush=True)
    best1 = min(results, key=_objective)["params"]
    fits = fits_for(best1)
    for vals in itertools.product(*ESTIMATOR_STAGE2.values()):
        p = {**best1, **dict(zip(ESTIMATOR_STAGE2, vals, strict=True))}
        results.append({"stage": 2, **evaluate(p, fits)})
    best = min(results, key=_objective)
    base = next((c for c in results if c["params"] == in_force), None)
    for c in sorted(results, key=_objective)[:25]:
        print(_row(c) + (" <- chosen" if c is best else (" <- in force" if c is base else "")))
    doc = {"tuning_seeds": [params.TUNING_SEEDS.start, params.TUNING_SEEDS.stop],
           "runs": runs_dir, "n_objects": len(cases) + n_failed, "n_failed_runs": n_failed,
           "stage1": ESTIMATOR_STAGE1, "stage2": ESTIMATOR_STAGE2, "in_force": in_force,
           "in_force_figures": base, "chosen": best, "candidates": results,
           "seconds": time.perf_counter() - t0,
           "note": "re-estimation (offline, from the cache) of the strokes the tuning-seed "
                   "study made; held-out seeds are never used here"}
    Path(out).write_text(json.dumps(doc, indent=1))
    print(f"chosen: {best['params']} -> {out}")
    return 0


def _row(c: dict) -> str:
    p = c["params"]

    def f(v):
        return "  inf" if v is None else f"{v:.3f}"

    return (f"msp {p['min_samples_per_material']:>2} ridge {p['slope_ridge']:<6g} chroma "
            f"{p['chroma_tolerance']:<5g} prior_w {p['unexplained_prior_weight']:<3g} res "
            f"{p['residual_sd']:<4g} unexp {p['unexplained_sd']:<4g} | median {f(c['median'])} "
            f"p90 {f(c['p90'])} in2SD {c['within_2sd_mean']:.3f} untouched>=3x "
            f"{c['untouched_n_meeting']}/{c['untouched_n']}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default=str(ROOT / "benchmarks" / "results" / "tune-runs"),
                    help="folder of the tuning-range study (reused when it holds runs)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                         "tune_generalise.json"))
    ap.add_argument("--rescore", metavar="JSON",
                    help="choose again from the candidates of an earlier output (no runs)")
    ap.add_argument("--vary", action="append", choices=sorted(GRID), metavar="NAME",
                    help="vary only this parameter (repeatable; the others stay at the "
                         "values in force); default: the whole grid")
    ap.add_argument("--estimator", metavar="RUNS",
                    help="tune the estimator's round-two constants on the kept runs of a "
                         "tuning-seed study in RUNS, offline (see the module docstring)")
    ap.add_argument("--list", action="store_true",
                    help="print every parameter (estimator, stroke planner, mesher, grasp "
                         "planner) with its reason")
    args = ap.parse_args()

    from friction_model import params

    if args.list:
        from fgrasp_core.params import describe_groups
        from grasp_service.params import all_groups

        for row in describe_groups(all_groups()):
            print(f"{row['group']:<22} {row['name']:<26} {row['value']!s:<14} "
                  f"[{row['chosen']}] {row['why']}")
        return 0
    if args.estimator:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        out = args.out if args.out != ap.get_default("out") else str(
            ROOT / "benchmarks" / "results" / "tune_estimator.json")
        return tune_estimator(args.estimator, out)
    if args.rescore:
        saved = json.loads(Path(args.rescore).read_text())
        saved["chosen"] = min(saved["candidates"], key=_objective)
        Path(args.out).write_text(json.dumps(saved, indent=1))
        print(f"chosen: {saved['chosen']['params']} -> {args.out}")
        return 0
    import warnings

    from fgrasp_app.experiment.generalise import load_run, run_generalise, score_run
    from friction_model.gmm import DEFAULT_REGULARIZATION
    from friction_model.haptics import concatenate_traces
    from friction_model.pipeline import estimate_friction
    from friction_model.spatial import DEFAULT_UNEXPLAINED_SD, spatial_update
    from robot_bridge.objects.library import load_object

    current = {"background_mu_sd": DEFAULT_REGULARIZATION.background_mu_sd,
               "residual_sd": params.SPATIAL.residual_sd,
               "length_scale": params.SPATIAL.length_scale,
               "noise_sd": params.SPATIAL.noise_sd,
               "unexplained_sd": DEFAULT_UNEXPLAINED_SD}
    grid = {k: (v if not args.vary or k in args.vary else (current[k],))
            for k, v in GRID.items()}
    seeds = list(params.TUNING_SEEDS)
    t0 = time.perf_counter()
    rows_path = Path(args.runs) / "tuning_rows.json"
    if rows_path.exists():
        rows = json.loads(rows_path.read_text())
        print(f"reusing the study in {args.runs} ({len(rows)} objects)", file=sys.stderr)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            study = run_generalise(args.runs, n=len(seeds), first_seed=seeds[0])
        rows = study["rows"]
        rows_path.write_text(json.dumps(rows))
    t_study = time.perf_counter() - t0
    runs = []
    for r in rows:
        if not r.get("ok"):
            runs.append(None)
            continue
        cloud, T, traces = load_run(os.path.join(args.runs, "runs", r["name"]))
        spec = load_object(os.path.join(args.runs, r["file"]))
        runs.append((spec, T, cloud, concatenate_traces(traces), r["seed"]))
    from robot_bridge.objects.geometry import part_index

    # the truth of every point of the object (the filtered cloud is the same for every
    # candidate: filtering does not depend on the grid)
    truth: dict = {}
    names = list(grid)
    results = []
    t1 = time.perf_counter()
    for bg in grid["background_mu_sd"]:
        reg = replace(DEFAULT_REGULARIZATION, background_mu_sd=bg)
        base = []
        for run in runs:
            if run is None:
                base.append(None)
                continue
            spec, T, cloud, trace, seed = run
            try:
                est, _ = estimate_friction(cloud, trace, seed=seed, regularization=reg)
            except Exception:  # the estimator refused: a failure for this candidate
                est = None
            base.append(est)
        for rs, ls, ns, us in itertools.product(grid["residual_sd"], grid["length_scale"],
                                                grid["noise_sd"], grid["unexplained_sd"]):
            scores = []
            for run, est in zip(runs, base, strict=True):
                if run is None or est is None:
                    scores.append(None)
                    continue
                spec, T, cloud, trace, seed = run
                ref = spatial_update(est, trace, residual_sd=rs, length_scale=ls,
                                     noise_sd=ns, unexplained_sd=us)
                key = (seed, len(ref.cloud))
                if key not in truth:
                    truth[key] = part_index(spec, ref.cloud.xyz, world_from_object=T,
                                            max_distance=0.01)
                scores.append(score_run(spec, T, ref, trace, part=truth[key]))
            cand = dict(zip(names, (bg, rs, ls, ns, us), strict=True))
            results.append({"params": cand, **_summary(scores)})
    t_grid = time.perf_counter() - t1
    best = min(results, key=lambda c: _objective(c))
    base_row = next((c for c in results if c["params"] == current), None)

    def f(v):
        return "  inf" if v is None else f"{v:.3f}"

    print(f"{'bg sd':>6} {'res sd':>6} {'len':>5} {'noise':>5} {'unexp':>5} | {'median':>6} "
          f"{'p90':>6} "
          f"{'med ok':>6} {'in2SD':>6} {'untouched >=3x':>14}")
    for c in sorted(results, key=_objective):
        p = c["params"]
        mark = " <- chosen" if c is best else (" <- in force" if c is base_row else "")
        print(f"{p['background_mu_sd']:6.2f} {p['residual_sd']:6.2f} {p['length_scale']:5.2f} "
              f"{p['noise_sd']:5.2f} {p['unexplained_sd']:5.2f} | {f(c['median'])} "
              f"{f(c['p90'])} {f(c['median_ok'])} "
              f"{c['within_2sd_mean']:6.3f} {c['untouched_n_meeting']:>6}/{c['untouched_n']:<6}"
              f"{mark}")
    out = {"tuning_seeds": [seeds[0], seeds[-1] + 1], "n_objects": len(rows),
           "n_failed_runs": sum(r is None for r in runs), "grid": grid,
           "in_force": current, "in_force_figures": base_row, "chosen": best,
           "candidates": results, "seconds": {"study": t_study, "grid": t_grid},
           "note": ("re-estimation of the strokes the study made with the parameters in "
                    "force; held-out seeds start at "
                    f"{params.HELD_OUT_FIRST_SEED} and are never used here")}
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"chosen: {best['params']} -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
