"""Benchmark of the friction estimation pipeline (filter -> supervoxels -> fit -> predict).

Targets: on a scene of about 10k object points with a 400-sample
stroke, within 2x of the authors' C++/PCL 0.044 s; on a 100k-point cloud with a
500-sample trace, at most 1 s wall. Baselines computed in this process: GMR
with a per-point Python loop (same maths, not vectorised) and the authors'
within-only variance (no between-component term), whose missing variance is
reported too.

Run: ``.venv/bin/python benchmarks/bench_friction_model.py [--runs N] [--out PATH]``.
Prints the figures and writes them as JSON (default
``benchmarks/results/friction_model.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))  # the repository root: its tests' scenes

from friction_model import (  # noqa: E402
    FrictionEstimator,
    estimate_friction,
    filter_cloud,
    supervoxels,
)
from friction_model.association import associate  # noqa: E402
from tests.friction_model.friction_scenes import (  # noqa: E402
    bands,
    box_scene,
    cork_trivet_scene,
    stroke,
)

AUTHORS_S = 0.044  # the authors' C++/PCL pipeline on ~10k object points, 400 samples
TARGET_10K_S = 2 * AUTHORS_S
TARGET_100K_S = 1.0


def scene(n_object: int, n_table: int, n_far: int, k: int, seed: int = 0):
    """Three-material box on the table, stroke over two of the materials."""
    label_fn = bands([-0.03, 0.04])
    sc = box_scene(label_fn, [[0.8, 0.15, 0.1], [0.1, 0.2, 0.8], [0.15, 0.75, 0.2]],
                   [0.3, 0.8, 0.5], n_object=n_object, n_table=n_table, n_far=n_far,
                   seed=seed)
    return sc, stroke(sc, -0.09, 0.03, k=k, label_fn=label_fn, seed=seed + 1)


def staged(cloud, trace, n_materials=None):
    """Return per-stage wall times (s) of one pipeline run, and its process CPU time."""
    c0 = time.process_time()
    t0 = time.perf_counter()
    obj = cloud.select(filter_cloud(cloud).index)
    t1 = time.perf_counter()
    sv = supervoxels(obj.xyz, obj.rgb)
    t2 = time.perf_counter()
    est = FrictionEstimator(n_materials, random_state=0).fit(obj, sv.labels, trace)
    t3 = time.perf_counter()
    est.predict_distribution(obj)
    t4 = time.perf_counter()
    return {"filter": t1 - t0, "supervoxels": t2 - t1, "fit": t3 - t2, "predict": t4 - t3,
            "total": t4 - t0, "cpu": time.process_time() - c0}


def median_stages(runs):
    return {k: float(np.median([r[k] for r in runs])) for k in runs[0]}


def best_total(runs):
    """Fastest run (s): the least disturbed by other work on a shared machine."""
    return float(min(r["total"] for r in runs))


def gmr_loop(rgb, weights, means, covs):
    """Baseline: the same GMR mean and full variance, one point at a time."""
    c_n = len(weights)
    mean, var = np.empty(len(rgb)), np.empty(len(rgb))
    inv = [np.linalg.inv(covs[c, :3, :3]) for c in range(c_n)]
    det = [np.linalg.det(covs[c, :3, :3]) for c in range(c_n)]
    for i in range(len(rgb)):
        h, m, s = np.empty(c_n), np.empty(c_n), np.empty(c_n)
        for c in range(c_n):
            d = rgb[i] - means[c, :3]
            h[c] = weights[c] * np.exp(-0.5 * d @ inv[c] @ d) / np.sqrt(
                (2 * np.pi) ** 3 * det[c])
            m[c] = means[c, 3] + covs[c, 3, :3] @ inv[c] @ d
            s[c] = covs[c, 3, 3] - covs[c, 3, :3] @ inv[c] @ covs[c, :3, 3]
        h /= max(h.sum(), 1e-300)
        mean[i] = h @ m
        var[i] = h @ (s + m**2) - mean[i] ** 2
    return mean, var


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=11, help="runs per measurement (median)")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "friction_model.json"))
    args = ap.parse_args(argv)

    # ---- 10k object points, 400 samples
    sc10, tr10 = scene(11300, 6000, 500, 400)  # ~10k points left after filtering
    staged(sc10.cloud, tr10)  # warm-up: imports, caches
    bic_runs = [staged(sc10.cloud, tr10) for _ in range(args.runs)]
    fixed_runs = [staged(sc10.cloud, tr10, n_materials=2) for _ in range(args.runs)]
    s_bic, s_fixed = median_stages(bic_runs), median_stages(fixed_runs)
    n_obj = len(filter_cloud(sc10.cloud).index)

    # ---- 100k-point cloud, 500 samples
    sc100, tr100 = scene(85000, 16000, 2000, 500)
    staged(sc100.cloud, tr100)
    big_runs = [staged(sc100.cloud, tr100) for _ in range(max(3, args.runs // 2))]
    s_big = median_stages(big_runs)

    # ---- baselines on the 10k scene: GMR loop and within-only variance
    obj = sc10.cloud.select(filter_cloud(sc10.cloud).index)
    sv = supervoxels(obj.xyz, obj.rgb)
    est = FrictionEstimator(random_state=0).fit(obj, sv.labels, tr10)
    reps = 5
    t = time.perf_counter()
    for _ in range(reps):
        full = est.predict_distribution(obj)
    t_vec = (time.perf_counter() - t) / reps
    t = time.perf_counter()
    for _ in range(reps):
        within = est.predict_distribution(obj, between=False)
    t_within = (time.perf_counter() - t) / reps
    sub = obj.rgb[:2000]
    t = time.perf_counter()
    loop_mean, loop_var = gmr_loop(sub, est.weights_, est.means_, est.covariances_)
    t_loop = (time.perf_counter() - t) * len(obj) / len(sub)
    np.testing.assert_allclose(loop_mean, full.mean[:2000], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(loop_var, full.var[:2000], rtol=1e-6, atol=1e-12)
    # how much variance the within-only formula misses, and where
    touched = np.zeros(len(obj), bool)
    touched[associate(tr10, obj.xyz).point_index] = True
    mu_true = sc10.mu_true[filter_cloud(sc10.cloud).index]
    err = np.abs(full.mean - mu_true)
    cover_full = float((err <= 2 * np.sqrt(full.var)).mean())
    cover_within = float((err <= 2 * np.sqrt(within.var)).mean())
    missing = 1.0 - within.var / np.maximum(full.var, 1e-300)

    # one colour, two frictions (cork trivet): only the between term sees it
    sc_c, tr_c, _ = cork_trivet_scene()
    obj_c = sc_c.cloud.select(filter_cloud(sc_c.cloud).index)
    est_c = FrictionEstimator(random_state=0).fit(obj_c, supervoxels(obj_c.xyz, obj_c.rgb),
                                                  tr_c)
    err_c = np.abs(est_c.predict(obj_c) - sc_c.mu_true[filter_cloud(sc_c.cloud).index])
    cork_full = float((err_c <= 2 * np.sqrt(est_c.predict_var(obj_c))).mean())
    cork_within = float((err_c <= 2 * np.sqrt(
        est_c.predict_distribution(obj_c, between=False).var)).mean())

    _, summary = estimate_friction(sc10.cloud, tr10)
    res = {
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "cpus": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
                    "note": "2 shared cores; other work running"},
        "runs": args.runs,
        "scene_10k": {"n_cloud": len(sc10.cloud), "n_object_points": n_obj,
                      "n_samples": len(tr10), "stages_bic_s": s_bic,
                      "stages_fixed_n2_s": s_fixed, "authors_s": AUTHORS_S,
                      "target_s": TARGET_10K_S,
                      "ratio_to_authors_bic": s_bic["total"] / AUTHORS_S,
                      "ratio_to_authors_fixed": s_fixed["total"] / AUTHORS_S,
                      "best_total_bic_s": best_total(bic_runs),
                      "best_total_fixed_s": best_total(fixed_runs),
                      "n_materials_bic": summary["n_materials"]},
        "scene_100k": {"n_cloud": len(sc100.cloud), "n_samples": len(tr100),
                       "stages_bic_s": s_big, "target_s": TARGET_100K_S,
                       "best_total_s": best_total(big_runs),
                       "ratio_to_target": s_big["total"] / TARGET_100K_S},
        "gmr_baselines_10k": {"n_points": len(obj), "vectorised_full_s": t_vec,
                              "vectorised_within_only_s": t_within,
                              "per_point_loop_full_s_extrapolated": t_loop,
                              "speedup_vs_loop": t_loop / t_vec,
                              "coverage_2sd_full": cover_full,
                              "coverage_2sd_within_only": cover_within,
                              "within_only_missing_var_fraction_max": float(missing.max()),
                              "within_only_missing_var_fraction_median": float(
                                  np.median(missing)),
                              "cork_trivet_coverage_2sd_full": cork_full,
                              "cork_trivet_coverage_2sd_within_only": cork_within},
    }
    print(f"10k scene: {n_obj} object points of {len(sc10.cloud)}, {len(tr10)} samples, "
          f"median of {args.runs}")
    for name, st, runs in (("BIC (n chosen)", s_bic, bic_runs),
                           ("n_materials=2", s_fixed, fixed_runs)):
        print(f"  {name:15s} total {st['total'] * 1e3:7.1f} ms  (filter {st['filter'] * 1e3:.1f}, "
              f"supervoxels {st['supervoxels'] * 1e3:.1f}, fit {st['fit'] * 1e3:.1f}, "
              f"predict {st['predict'] * 1e3:.1f})  ratio to authors' 0.044 s: "
              f"{st['total'] / AUTHORS_S:.2f}  (target <= 2); fastest run "
              f"{best_total(runs) * 1e3:.1f} ms = {best_total(runs) / AUTHORS_S:.2f}x; "
              f"CPU {st['cpu'] * 1e3:.1f} ms")
    print(f"100k cloud, {len(tr100)} samples: total {s_big['total'] * 1e3:.0f} ms "
          f"(filter {s_big['filter'] * 1e3:.0f}, supervoxels {s_big['supervoxels'] * 1e3:.0f}, "
          f"fit {s_big['fit'] * 1e3:.0f}, predict {s_big['predict'] * 1e3:.0f}); "
          f"ratio to 1 s target: {s_big['total']:.2f}; fastest run "
          f"{best_total(big_runs) * 1e3:.0f} ms; CPU {s_big['cpu'] * 1e3:.0f} ms")
    print(f"(load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    g = res["gmr_baselines_10k"]
    print(f"GMR on {len(obj)} points: vectorised {t_vec * 1e3:.2f} ms, within-only "
          f"{t_within * 1e3:.2f} ms, per-point loop {t_loop * 1e3:.0f} ms "
          f"(speed-up {g['speedup_vs_loop']:.0f}x)")
    print(f"  2-SD coverage of the truth: full variance {cover_full:.3f}, authors' "
          f"within-only {cover_within:.3f}; within-only misses up to "
          f"{g['within_only_missing_var_fraction_max']:.0%} of the variance")
    print(f"  cork trivet (one colour, two frictions) 2-SD coverage: full {cork_full:.3f}, "
          f"within-only {cork_within:.3f}")
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=2)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
