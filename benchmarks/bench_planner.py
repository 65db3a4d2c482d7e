"""Benchmark the planner on a 20k-face mesh and the batched Ferrari-Canny metric.

Targets: sample, collision-check and score 1000 candidates in at most
1 s wall; batched Ferrari-Canny at most 1 ms per grasp and at least 100x
faster than one QP per hull facet (Dex-Net's method), run here on the same grasps.

Run: .venv/bin/python benchmarks/bench_planner.py
"""

from __future__ import annotations

import json
import os
import statistics
import time

import numpy as np
import trimesh

from grasp_service.gripper import PandaHand
from grasp_service.planner import plan
from grasp_service.quality import ferrari_canny_l1_batch, ferrari_canny_l1_reference
from meshing.friction_mesh import FrictionMesh

RESULTS = os.path.join(os.path.dirname(__file__), "results", "planner.json")


def sphere_on_table() -> FrictionMesh:
    """A 20480-face sphere of radius 3 cm resting on z = 0, rubber on one side."""
    m = trimesh.creation.icosphere(subdivisions=5, radius=0.03)
    m.apply_translation([0, 0, 0.03])
    rubber = m.triangles_center[:, 0] > 0
    mu = np.where(rubber, 1.0, 0.3)
    return FrictionMesh(m, mu, np.full(len(mu), 0.003))


def main() -> dict:
    mesh = sphere_on_table()
    plan(mesh, n_samples=50, seed=99)  # warm-up: BVH, embree scene, thread pool
    totals, stages = [], []
    for seed in range(5):
        r = plan(mesh, friction="estimated", n_samples=1000, top_k=10, seed=seed)
        totals.append(r.timing["total"])
        stages.append(r.timing)
    plan_s = statistics.median(totals)
    stage_median = {k: statistics.median(s[k] for s in stages) for k in stages[0]}
    # the same plans building the ray-casting scene and collision tree each time (no cache)
    uncached = [plan(FrictionMesh.from_ply(mesh.to_ply()), friction="estimated",
                     n_samples=1000, top_k=10, seed=seed, cache=None).timing
                for seed in range(5)]
    uncached_s = statistics.median(t["total"] for t in uncached)
    setup_uncached_s = statistics.median(t["setup"] for t in uncached)

    # the same plans without the palm's margin (its slab query per collision-free pose)
    no_margin = [plan(mesh, friction="estimated", n_samples=1000, top_k=10, seed=seed,
                      hand=PandaHand(palm_margin=0.0)).timing for seed in range(5)]
    no_margin_s = statistics.median(t["total"] for t in no_margin)
    no_margin_collision_s = statistics.median(t["collision"] for t in no_margin)

    # The metric on the same contacts: all valid candidates of one plan.
    r = plan(mesh, friction="estimated", n_samples=1000, top_k=1000, seed=0)
    P = np.stack([g.contacts for g in r.grasps])
    N = np.stack([g.normals for g in r.grasps])
    M = np.stack([g.contact_mu for g in r.grasps])
    t = time.perf_counter()
    q_fast = ferrari_canny_l1_batch(P, N, M, mesh.center, mesh.rho)
    fc_ms = (time.perf_counter() - t) / len(P) * 1e3
    n_ref = min(10, len(P))
    t = time.perf_counter()
    q_ref = [ferrari_canny_l1_reference(P[i], N[i], M[i], mesh.center, mesh.rho)
             for i in range(n_ref)]
    ref_ms = (time.perf_counter() - t) / n_ref * 1e3
    agree = float(np.max(np.abs(q_fast[:n_ref] - np.asarray(q_ref))))

    figures = {
        "mesh_faces": int(mesh.n_faces),
        "plan_1000_candidates_s": round(plan_s, 4),
        "plan_target_s": 1.0,
        "plan_over_target": round(plan_s / 1.0, 3),
        "plan_stages_s": {k: round(v, 4) for k, v in stage_median.items()},
        "plan_uncached_s": round(uncached_s, 4),
        "setup_uncached_s": round(setup_uncached_s, 4),
        "cached_over_uncached": round(plan_s / uncached_s, 3),
        "plan_without_palm_margin_s": round(no_margin_s, 4),
        "collision_stage_without_palm_margin_s": round(no_margin_collision_s, 4),
        "with_over_without_palm_margin": round(plan_s / no_margin_s, 3),
        "grasps_scored": int(len(P)),
        "ferrari_canny_ms_per_grasp": round(fc_ms, 4),
        "ferrari_canny_target_ms": 1.0,
        "qp_per_facet_baseline_ms_per_grasp": round(ref_ms, 2),
        "speedup_over_qp_baseline": round(ref_ms / fc_ms, 1),
        "max_abs_difference_vs_baseline": agree,
    }
    for k, v in figures.items():
        print(f"{k:>38}: {v}")
    os.makedirs(os.path.dirname(RESULTS), exist_ok=True)
    with open(RESULTS, "w") as fh:
        json.dump(figures, fh, indent=1)
    return figures


if __name__ == "__main__":
    main()
