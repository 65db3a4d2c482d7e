"""Benchmark of meshing.reconstruct: time per stage on ~20k and ~100k point clouds, and
nearest transfer by k-d tree against a brute-force (chunked distance matrix) baseline.

Each cloud is meshed twice: with the first release's settings (open3d screened
Poisson at the given depth, no decimation) and with the defaults (FFT Poisson on a
grid sized to the object and the finger pad, decimated); ``new_over_old`` is the
ratio of their totals.

Run:  .venv/bin/python benchmarks/bench_meshing.py [--quick]
Writes benchmarks/results/meshing.json.

The clouds are what a camera sees of a box standing on a table (five faces,
no bottom), 0.2 mm noise, top half mu = 1.0, bottom half mu = 0.2.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from friction_model.pointcloud import PointCloud  # noqa: E402
from meshing import reconstruct_with_report  # noqa: E402
from meshing.transfer import nearest_transfer  # noqa: E402

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "meshing.json")


def box_on_table_cloud(n: int, seed: int = 0, size=(0.08, 0.06, 0.12)) -> PointCloud:
    """Return ``n`` points on the five visible faces of a box standing on z = 0."""
    rng = np.random.default_rng(seed)
    a = np.asarray(size, float)
    faces = [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1)]
    areas = np.array([np.prod(np.delete(a, ax)) for ax, _ in faces])
    parts = []
    for (ax, s), k in zip(faces, rng.multinomial(n, areas / areas.sum()), strict=True):
        p = rng.uniform(-0.5, 0.5, (k, 3)) * a
        p[:, ax] = s * a[ax] / 2
        parts.append(p)
    xyz = np.vstack(parts) + [0.0, 0.0, a[2] / 2]
    top = xyz[:, 2] > a[2] / 2
    xyz = xyz + rng.normal(scale=2e-4, size=xyz.shape)
    return PointCloud(xyz, np.full((n, 3), 0.5),
                      extra={"mu": np.where(top, 1.0, 0.2), "mu_var": np.where(top, 0.01, 0.04)})


def brute_force_transfer(query: np.ndarray, xyz: np.ndarray, values: np.ndarray,
                         chunk: int = 2048) -> np.ndarray:
    """Return values of the nearest point by a full distance matrix, ``chunk`` queries at a time."""
    p2 = (xyz ** 2).sum(axis=1)
    out = np.empty(len(query), dtype=np.int64)
    for i in range(0, len(query), chunk):
        q = query[i:i + chunk]
        d2 = (q ** 2).sum(axis=1)[:, None] - 2.0 * (q @ xyz.T) + p2[None, :]
        out[i:i + chunk] = d2.argmin(axis=1)
    return values[out]


def _best_of(fn, repeat: int) -> tuple[float, object]:
    best, result = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def bench_cloud(n: int, depth: int, baseline_faces: int) -> dict:
    cloud = box_on_table_cloud(n)
    t0 = time.perf_counter()
    new, new_report = reconstruct_with_report(cloud)
    new_total = time.perf_counter() - t0
    t0 = time.perf_counter()
    fmesh, report = reconstruct_with_report(cloud, method="screened", depth=depth,
                                            max_faces=None)
    total = time.perf_counter() - t0
    centroids = fmesh.mesh.triangles_center
    values = np.column_stack([cloud.extra["mu"], cloud.extra["mu_var"]])
    sub = centroids[np.random.default_rng(1).choice(len(centroids),
                                                   min(baseline_faces, len(centroids)),
                                                   replace=False)]
    t_kd, kd = _best_of(lambda: nearest_transfer(sub, cloud.xyz, values), 3)
    t_bf, bf = _best_of(lambda: brute_force_transfer(sub, cloud.xyz, values), 1)
    agree = float(np.mean((kd == bf).all(axis=1)))
    t_kd_all, _ = _best_of(lambda: nearest_transfer(centroids, cloud.xyz, values), 3)
    stages = {k: round(v, 4) for k, v in report.timing.items()}
    return {
        "points": n, "depth": depth,
        "faces_poisson": report.n_faces_poisson, "faces": fmesh.n_faces,
        "vertices": len(fmesh.mesh.vertices), "watertight": bool(fmesh.mesh.is_watertight),
        "stage_s": {"normals": stages["normals"], "poisson": stages["poisson"],
                    "trim": round(stages["trim"] + stages["crop"] + stages["clean"], 4),
                    "transfer": stages["transfer"]},
        "stage_detail_s": stages,
        "total_s": round(total, 3),
        "new_defaults": {"total_s": round(new_total, 3), "faces": new.n_faces,
                         "depth": new_report.depth, "method": new_report.method,
                         "stage_s": {k: round(v, 4) for k, v in new_report.timing.items()}},
        "new_over_old": round(new_total / total, 3),
        "transfer_baseline": {
            "faces_compared": len(sub),
            "kdtree_s": round(t_kd, 5),
            "brute_force_s": round(t_bf, 5),
            "speedup_kdtree_vs_brute": round(t_bf / t_kd, 1),
            "same_values_fraction": agree,
            "kdtree_all_faces_s": round(t_kd_all, 5),
            "brute_force_all_faces_s_extrapolated": round(t_bf * len(centroids) / len(sub), 3),
        },
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small clouds (smoke run)")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    import open3d as o3d
    import scipy

    sizes = [(3000, 6), (10000, 7)] if args.quick else [(20000, 8), (100000, 8)]
    runs = []
    for n, depth in sizes:
        print(f"cloud of {n} points, depth {depth} ...", file=sys.stderr)
        r = bench_cloud(n, depth, baseline_faces=20000)
        runs.append(r)
        s, b = r["stage_s"], r["transfer_baseline"]
        print(f"{n:>7} points -> {r['faces']:>7} faces (Poisson {r['faces_poisson']}), "
              f"total {r['total_s']:.2f} s; defaults: {r['new_defaults']['faces']} faces "
              f"(grid, depth {r['new_defaults']['depth']}) in {r['new_defaults']['total_s']:.2f} s "
              f"= {r['new_over_old']:.3f}x")
        print("         stages (s): " + "  ".join(f"{k} {v:.3f}" for k, v in s.items()))
        print(f"         transfer on {b['faces_compared']} faces: k-d tree {b['kdtree_s']*1e3:.1f} "
              f"ms, brute force {b['brute_force_s']*1e3:.1f} ms -> {b['speedup_kdtree_vs_brute']}x "
              f"(same values: {b['same_values_fraction']:.4f}); all {r['faces']} faces: "
              f"k-d tree {b['kdtree_all_faces_s']*1e3:.1f} ms vs brute ~"
              f"{b['brute_force_all_faces_s_extrapolated']:.1f} s (extrapolated)")
    result = {
        "benchmark": "meshing.reconstruct stages and nearest transfer",
        "command": "python benchmarks/bench_meshing.py" + (" --quick" if args.quick else ""),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__, "scipy": scipy.__version__,
                    "open3d": o3d.__version__,
                    "note": "2 cores shared with other jobs: timings are pessimistic"},
        "runs": runs,
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=2)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
