"""Is the predicted friction SD honest? Kept generalisation runs re-estimated offline.

Usage::

    .venv/bin/python benchmarks/calibrate_sd.py --tuning RUN [RUN ...]
        --held-out RUN [RUN ...] [--json OUT]

Each ``RUN`` is the folder of an ``fgrasp experiment generalise`` run; its clouds and
strokes are re-estimated as the active loop makes them
(:func:`benchmarks.diagnose_generalise.fit_case`, then
:func:`friction_model.spatial.spatial_update`), cached in ``RUN/diagnose-cache``. No
simulation: the strokes are the run's own.

Two values of :data:`friction_model.params.SPATIAL` are chosen here, on the tuning
runs only (every seed of a ``--tuning`` run must be a tuning seed,
:data:`friction_model.params.TUNING_SEEDS`); the held-out runs are scored with the
values chosen and never looked at when choosing:

1. ``min_class_samples`` (samples a colour class must hold to count as touched),
   over :data:`GRID` at ``reading_error_sd`` 0: the value with the most never-touched
   materials whose median SD is 3x the touched materials' median; ties go to the
   smaller mean of the median and the 90th percentile of the unexplored MAE (to 3
   decimals), then to the larger mean within-2-SD share (to 3 decimals), then to the
   smaller value.
2. ``reading_error_sd`` (the reading's own error, added to each touched region's
   observation noise) at that count: the smallest value of :data:`GRID` whose mean
   within-2-SD share over the tuning objects that ran reaches :data:`TARGET_COVERAGE`
   (a failed object has no estimate to calibrate; the study's own figure, a failure
   counted 0, is printed beside it). The value maximising the mean Gaussian
   log-likelihood of the errors is printed too, for comparison only.

Per object the scores are those of ``fgrasp experiment generalise``
(:func:`fgrasp_app.experiment.generalise.score_run`'s definitions): the unexplored MAE,
the share of object points within 2 SD, and for every material no stroke came within
:data:`fgrasp_app.experiment.generalise.TOUCH_DISTANCE` of (with at least
:data:`~fgrasp_app.experiment.generalise.MIN_MATERIAL_POINTS` points) its median SD over
the touched materials' (and again with a material counted as touched when an
associated sample lies on it, the estimator's own view: ``unsampled``). "before" is
``reading_error_sd`` 0 and ``min_class_samples`` 1 (the estimator before this
calibration); "after" the chosen values.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

GRID = {"min_class_samples": (1, 2, 3, 5, 10),
        "reading_error_sd": (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25)}
#: The within-2-SD share a calibrated Gaussian gives is 0.954; the target is 0.9.
TARGET_COVERAGE = 0.9
BEFORE = {"min_class_samples": 1, "reading_error_sd": 0.0}


def _cases(runs: list[str], *, tuning: bool) -> tuple[list[dict], int]:
    """Return the cached cases of ``runs`` and the number of failed objects."""
    from benchmarks import diagnose_generalise as dg
    from friction_model.params import TUNING_SEEDS

    cases, failed = [], 0
    for run in runs:
        cs = dg.load_cases(dg.build_cache(run, str(Path(run) / "diagnose-cache")))
        bad = [c["seed"] for c in cs if (c["seed"] in TUNING_SEEDS) != tuning]
        if bad:
            kind = "tuning" if tuning else "held-out"
            raise SystemExit(f"{run}: seeds {bad} are not {kind} seeds "
                             f"(friction_model.params.TUNING_SEEDS = {TUNING_SEEDS})")
        metrics = Path(run) / "metrics.json"
        if metrics.exists():
            failed += int(json.loads(metrics.read_text())["generalise"]["summary"]["n_failed"])
        cases += cs
    return cases, failed


def _ratios(p: np.ndarray, sd: np.ndarray, touched: np.ndarray, name: str) -> list[dict]:
    """Return the median SD of each untouched material (enough points) over the touched
    materials' median, for points of true material ``p`` with SD ``sd``."""
    from fgrasp_app.experiment.generalise import MIN_MATERIAL_POINTS

    on_t = touched[p]
    sd_t = float(np.median(sd[on_t])) if on_t.any() else None
    out = []
    for i in np.flatnonzero(~touched):
        sel = p == i
        if sel.sum() >= MIN_MATERIAL_POINTS and sd_t:
            out.append({"name": name, "material": int(i),
                        "ratio": float(np.median(sd[sel]) / sd_t)})
    return out


def _score(case: dict, est, k: int, samples_per_part: np.ndarray) -> dict:
    """Return the generalisation study's scores of one estimate (see the module doc),
    and the never-touched ratios again with "touched" meaning "holds an associated
    sample" (``samples_per_part`` (m,))."""
    from benchmarks.diagnose_generalise import _touched

    part = case["part"]
    on = part >= 0
    p = part[on]
    err = np.abs(est.mu[on] - case["mu_true"][p])
    sd = np.sqrt(est.mu_var[on])
    un = ~est.explored[on]
    ratios = _ratios(p, sd, _touched(case, k), case["name"])
    ratios_sampled = _ratios(p, sd, samples_per_part > 0, case["name"])
    z = err / np.maximum(sd, 1e-6)
    return {"name": case["name"],
            "mae_unexplored": float(err[un].mean() if un.any() else err.mean()),
            "within_2sd": float(np.mean(err <= 2.0 * sd)),
            "within_2sd_touched_regions": float(np.mean(err[~un] <= 2.0 * sd[~un]))
            if (~un).any() else None,
            "log_likelihood": float(np.mean(-0.5 * z ** 2 - np.log(np.maximum(sd, 1e-6))
                                            - 0.5 * np.log(2 * np.pi))),
            "untouched_ratios": ratios, "unsampled_ratios": ratios_sampled}


def _samples_per_part(case: dict, trace) -> np.ndarray:
    """Return (m,) the associated samples (as the estimator associates them) on each
    true material of ``case``."""
    from friction_model.association import associate
    from friction_model.params import ASSOCIATION as A

    obj = case["obj"]
    assoc = associate(trace, obj.xyz, obj.rgb, max_distance=A.max_distance,
                      min_normal_force=A.min_normal_force, edge_radius=A.edge_radius,
                      edge_color_jump=A.edge_color_jump, force_ratio=A.force_ratio,
                      max_mu=A.max_mu)
    part = case["part"][assoc.point_index]
    return np.bincount(part[part >= 0], minlength=len(case["mu_true"]))


def why_untouched(cases: list[dict], min_class_samples: int) -> list[dict]:
    """Return, for every never-touched material of ``cases``, why its SD may not stand
    out: its colour's distance to the nearest touched material's (largest RGB channel
    difference; the generator's similar pairs differ by <= 0.05), the samples the
    estimator associated with it, and the touched materials no sample landed on.

    ``kind``: ``"similar colour"`` (within 0.05 of a touched material: no colour-based
    estimator can tell them apart), ``"sampled"`` (at least ``min_class_samples``
    samples lie on it: the fingertip's ridge felt it, though no recorded contact came
    within the study's 6 mm), ``"touched median unsampled"`` (a material the study
    counts as touched has no sample, so the touched median is itself a prior's SD),
    else ``"distinct colour"`` (its SD is the estimator's to get right).
    """
    from benchmarks.diagnose_generalise import SIMILAR, _touched
    from friction_model.haptics import concatenate_traces

    out = []
    for c in cases:
        k = min(2, len(c["traces"]))
        touched = _touched(c, k)
        if not touched.any() or c["part_rgb"] is None:
            continue
        n_s = _samples_per_part(c, concatenate_traces(c["traces"][:k]))
        rgb = c["part_rgb"]
        for i in np.flatnonzero(~touched):
            dist = min(float(np.abs(rgb[i] - rgb[j]).max()) for j in np.flatnonzero(touched))
            unsampled = [int(j) for j in np.flatnonzero(touched) if n_s[j] == 0]
            kind = ("similar colour" if dist <= SIMILAR + 1e-9 else
                    "sampled" if n_s[i] >= min_class_samples else
                    "touched median unsampled" if unsampled else "distinct colour")
            out.append({"name": c["name"], "material": int(i), "kind": kind,
                        "colour_distance": round(dist, 3), "samples_on_it": int(n_s[i]),
                        "touched_without_samples": unsampled})
    return out


def _summary(scores: list[dict], n_failed: int) -> dict:
    mae = np.array([s["mae_unexplored"] for s in scores])
    ratios = [r["ratio"] for s in scores for r in s["untouched_ratios"]]
    near = [s["within_2sd_touched_regions"] for s in scores
            if s["within_2sd_touched_regions"] is not None]
    return {"n": len(scores), "n_failed": n_failed,
            "median_mae_unexplored": float(np.percentile(mae, 50, method="higher")),
            "p90_mae_unexplored": float(np.percentile(mae, 90, method="higher")),
            "within_2sd_mean": float(np.mean([s["within_2sd"] for s in scores])),
            # as the study states its target: a failed object counts 0
            "within_2sd_mean_failed_0": float(np.sum([s["within_2sd"] for s in scores])
                                              / (len(scores) + n_failed)),
            "within_2sd_touched_regions_mean": float(np.mean(near)) if near else None,
            "log_likelihood_mean": float(np.mean([s["log_likelihood"] for s in scores])),
            "untouched_n": len(ratios),
            "untouched_meeting_3x": int(sum(r >= 3.0 for r in ratios)),
            "untouched_min_ratio": min(ratios) if ratios else None,
            "untouched": [{**r, "ratio": round(r["ratio"], 3)} for s in scores
                          for r in s["untouched_ratios"]],
            # the same with "touched" = "an associated sample lies on it"
            "unsampled_meeting_3x": int(sum(r["ratio"] >= 3.0 for s in scores
                                            for r in s["unsampled_ratios"])),
            "unsampled_n": sum(len(s["unsampled_ratios"]) for s in scores),
            "unsampled": [{**r, "ratio": round(r["ratio"], 3)} for s in scores
                          for r in s["unsampled_ratios"]],
            "objects": [{"name": s["name"], "mae_unexplored": round(s["mae_unexplored"], 4),
                         "within_2sd": round(s["within_2sd"], 4)} for s in scores]}


def evaluate(cases: list[dict], variants: list[dict], n_failed: int = 0) -> list[dict]:
    """Return the :func:`_summary` of every variant (keyword arguments of
    :func:`friction_model.spatial.spatial_update`) over ``cases``; the colour model is
    fitted once per case."""
    from benchmarks.diagnose_generalise import fit_case
    from friction_model.spatial import spatial_update

    scores: list[list[dict]] = [[] for _ in variants]
    for c in cases:
        k = min(2, len(c["traces"]))
        colour, trace = fit_case(c, k)
        n_s = _samples_per_part(c, trace)
        for i, v in enumerate(variants):
            scores[i].append(_score(c, spatial_update(colour, trace, **v), k, n_s))
    return [_summary(s, n_failed) for s in scores]


def _key_count(s: dict, v: dict) -> tuple:
    return (-s["untouched_meeting_3x"],
            round(0.5 * (s["median_mae_unexplored"] + s["p90_mae_unexplored"]), 3),
            -round(s["within_2sd_mean"], 3), v["min_class_samples"])


def choose(tuning: list[dict]) -> tuple[dict, list[dict]]:
    """Return the chosen values and the table of every candidate, on ``tuning`` cases."""
    rows = []
    count_v = [{"min_class_samples": n, "reading_error_sd": 0.0}
               for n in GRID["min_class_samples"]]
    for v, s in zip(count_v, evaluate(tuning, count_v), strict=True):
        rows.append({"values": v, "summary": s, "stage": 1})
    best = min(rows, key=lambda r: _key_count(r["summary"], r["values"]))["values"]
    sd_v = [{"min_class_samples": best["min_class_samples"], "reading_error_sd": e}
            for e in GRID["reading_error_sd"]]
    stage2 = [{"values": v, "summary": s, "stage": 2}
              for v, s in zip(sd_v, evaluate(tuning, sd_v), strict=True)]
    rows += stage2
    reach = [r for r in stage2 if r["summary"]["within_2sd_mean"] >= TARGET_COVERAGE]
    chosen = (reach[0] if reach else max(stage2, key=lambda r: r["summary"]["within_2sd_mean"]))
    mle = max(stage2, key=lambda r: r["summary"]["log_likelihood_mean"])
    return {**chosen["values"], "by": "coverage" if reach else "largest coverage (none "
            f"reached {TARGET_COVERAGE})",
            "mle_reading_error_sd": mle["values"]["reading_error_sd"]}, rows


def _line(name: str, s: dict) -> str:
    return (f"{name:<28} n {s['n']:>2} (+{s['n_failed']} failed) median "
            f"{s['median_mae_unexplored']:.3f} p90 {s['p90_mae_unexplored']:.3f} within 2 SD "
            f"{s['within_2sd_mean']:.3f} "
            f"(failed as 0: {s['within_2sd_mean_failed_0']:.3f}) "
            f"(touched regions {s['within_2sd_touched_regions_mean']:.3f}) loglik "
            f"{s['log_likelihood_mean']:+.3f} | never-touched 3x: {s['untouched_meeting_3x']} "
            f"of {s['untouched_n']}, min {s['untouched_min_ratio']:.2f} (unsampled 3x: "
            f"{s['unsampled_meeting_3x']} of {s['unsampled_n']})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tuning", nargs="+", required=True)
    ap.add_argument("--held-out", nargs="+", required=True)
    ap.add_argument("--json")
    args = ap.parse_args()
    tuning, t_failed = _cases(args.tuning, tuning=True)
    held, h_failed = _cases(args.held_out, tuning=False)
    chosen, rows = choose(tuning)
    for r in rows:
        print(f"stage {r['stage']} {r['values']}: " + _line("", r["summary"]).strip())
    after = {k: chosen[k] for k in BEFORE}
    print(f"chosen on tuning seeds: {chosen}")
    out = {"tuning_runs": args.tuning, "held_out_runs": args.held_out, "grid": GRID,
           "target_coverage": TARGET_COVERAGE, "chosen": chosen, "candidates": rows}
    for label, cs, nf in (("tuning", tuning, t_failed), ("held_out", held, h_failed)):
        before_s, after_s = evaluate(cs, [BEFORE, after], nf)
        print(_line(f"{label} before {BEFORE}", before_s))
        print(_line(f"{label} after {after}", after_s))
        out[label] = {"before": {"values": BEFORE, "summary": before_s},
                      "after": {"values": after, "summary": after_s},
                      "never_touched": why_untouched(cs, after["min_class_samples"])}
        ratio = {(u["name"], u["material"]): (u["ratio"], v["ratio"]) for u, v in
                 zip(before_s["untouched"], after_s["untouched"], strict=True)}
        for w in out[label]["never_touched"]:
            b, a = ratio.get((w["name"], w["material"]), (None, None))
            w["ratio_before"], w["ratio_after"] = b, a
            if b is not None:
                print(f"  {w['name']} m{w['material']}: ratio {b:.2f} -> {a:.2f}  "
                      f"{w['kind']} (colour distance {w['colour_distance']:.3f}, "
                      f"{w['samples_on_it']} samples on it, touched without samples "
                      f"{w['touched_without_samples']})")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
