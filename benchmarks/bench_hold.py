"""Benchmark the hold margin and p_hold inside a plan: what they add to 1000 candidates.

Target: hold and p_hold for 1000 candidates add at most 0.3 s to a plan on
2 cores. Measured on bench_planner's 20k-face sphere (rubber on one side, mu 0.3 on
the other, variance 0.003), in one process:

- the baseline: ``plan(..., score_hold=False)`` (sampling, FCL, Ferrari-Canny);
- ``rank="p_hold"``: hold and p_hold for every valid candidate (the costly ranking);
- ``rank="quality"``: hold and p_hold for the returned ten only;

each at the default density (hold far above 1: p_hold is decided by two LPs) and
with a 2 kg mass (hold near 1 on the low-friction side: many grasps need probes);
1000 samples leave about 200 valid candidates, so the p_hold ranking is also
timed with 5000 samples (about 1000 valid candidates, every one scored). The
target is judged on the hold stage's own clock (``timing["hold"]``): the rest of
the plan is the same code with or without it. ``hold_stage_cpu_s`` is the CPU
time of the planner's hold stage (``score_contacts`` and, with the patch model,
``pad_model``; single-threaded): on a
loaded machine the wall clocks grow with the load, the CPU time much less.
The figures are medians of 5 seeds; the ratio is to the baseline in the same
process, so a loaded machine still gives an honest ratio: each case's baseline plan
(``plan_without_s``) runs just before it, seed by seed, so the two see the same load
(``plan_without_hold_s`` is the first baseline alone). The p_hold cases are
also run with p_hold's centre-of-mass spread and friction model error off
(``.../uniform_com``, the p_hold of before those terms), in the same process:
``cost_of_model_terms`` is the ratio of the hold stage with them to without.
``.../materials``: the sphere with its two materials labelled (``face_material``),
so p_hold draws the centre of mass (and, at the default density, the mass) from
the parts' densities (:mod:`grasp_service.material_com`); ``cost_of_materials``
is its hold stage over the generic spread's, and ``mass_estimate_s`` the mass
estimate with and without the parts (it runs once a plan, outside the hold stage).
``cost_of_model_terms`` is the ratio of the hold stage with them to without; and
with each torsion model explicitly (``.../patch``: every scored contact's lever from
its pad's patch on the mesh, 81 rays a contact; ``.../uniform_lever``: one lever):
``cost_of_patch_model`` is the ratio of the two hold stages.
``target_met`` judges the worst hold stage by its wall clock, ``target_met_cpu`` by its
CPU time (every case, both torsion models): on a loaded machine the wall clock also counts
the time other processes ran, so ``load_average_1min`` is recorded with them.
``first_p_hold_plan_hold_stage_s`` is the hold stage of the process's first plan
ranked by p_hold (the warm-up): it also loads the compiled loops of
:mod:`grasp_service.hold_kernels` (~0.4 s; a plan ranked by quality never does).

Run: .venv/bin/python benchmarks/bench_hold.py
"""

from __future__ import annotations

import itertools
import json
import os
import statistics
import time

import numpy as np

import grasp_service.planner as planner_module
from grasp_service.hold import HoldParams
from grasp_service.object_mass import estimate_mass
from grasp_service.planner import plan
from meshing.friction_mesh import FrictionMesh

try:
    from bench_planner import sphere_on_table
except ImportError:  # run from the repository root
    from benchmarks.bench_planner import sphere_on_table

RESULTS = os.path.join(os.path.dirname(__file__), "results", "hold.json")
SEEDS = range(5)
# Samples that leave about 1000 valid candidates on the sphere.
BIG_SAMPLES = 5000


_HOLD_CPU = [0.0]


def _timed_score_contacts(*args, **kw):
    """The planner's hold stage (score_contacts), its thread CPU time added to _HOLD_CPU."""
    c0 = time.thread_time()
    try:
        return _score_contacts(*args, **kw)
    finally:
        _HOLD_CPU[0] += time.thread_time() - c0


_score_contacts = planner_module.score_contacts
planner_module.score_contacts = _timed_score_contacts


def _timed_pad_model(*args, **kw):
    """The planner's patch model (the pads' rays: levers and friction), CPU time to
    _HOLD_CPU too."""
    c0 = time.thread_time()
    try:
        return _pad_model(*args, **kw)
    finally:
        _HOLD_CPU[0] += time.thread_time() - c0


_pad_model = planner_module.pad_model
planner_module.pad_model = _timed_pad_model


def _median_plan(mesh, n_samples=1000, paired=False, **kw) -> tuple:
    """Median plan wall time, hold-stage wall time, valid candidates and hold-stage CPU;
    with ``paired``, also the median of a plan without the hold stage run just before each
    (the same seed and samples), so both see the same load."""
    totals, holds, valid, cpu, base = [], [], [], [], []
    for seed in SEEDS:
        if paired:
            base.append(plan(mesh, friction="estimated", n_samples=n_samples, top_k=10,
                             seed=seed, score_hold=False).timing["total"])
        _HOLD_CPU[0] = 0.0
        r = plan(mesh, friction="estimated", n_samples=n_samples, top_k=10, seed=seed, **kw)
        cpu.append(_HOLD_CPU[0])
        totals.append(r.timing["total"])
        holds.append(r.timing.get("hold", 0.0))
        valid.append(r.n_valid)
    out = (statistics.median(totals), statistics.median(holds), int(statistics.median(valid)),
           statistics.median(cpu))
    return out + ((statistics.median(base),) if paired else ())


def _case(measured, base: float) -> dict:
    """Return a case's figures from :func:`_median_plan`'s ``measured`` (paired: its own
    baseline) or else the plan without the hold stage ``base`` (s)."""
    total, hold, _, cpu, *paired = measured
    base = paired[0] if paired else base
    return {"plan_s": round(total, 4), "hold_stage_s": round(hold, 4),
            "plan_without_s": round(base, 4),
            "added_s": round(total - base, 4), "ratio_to_plan_without": round(total / base, 3),
            "hold_stage_cpu_s": round(cpu, 4)}


def main() -> dict:
    load_start = round(os.getloadavg()[0], 2)
    mesh = sphere_on_table()
    # warm-up: BVH, embree, pools, HiGHS, and the compiled hold loops (numba's import and
    # their load from the on-disk cache, or their compilation on a machine's first run)
    first = plan(mesh, n_samples=1000, seed=99, rank="p_hold")
    base, _, n_valid, _ = _median_plan(mesh, score_hold=False)
    figures = {"mesh_faces": int(mesh.n_faces), "valid_candidates": n_valid,
               "plan_without_hold_s": round(base, 4), "target_added_s": 0.3,
               "first_p_hold_plan_hold_stage_s": round(first.timing["hold"], 4), "cases": {}}
    hp = HoldParams()
    figures["p_hold_model"] = {"com_spread": hp.com_spread, "mu_model_sd": hp.mu_model_sd,
                               "n_com": hp.n_com, "density_range": list(hp.density_range)}
    uniform_com = HoldParams(com_spread=0.0, mu_model_sd=0.0)
    # the torsion models: each contact's lever from its pad's patch on the mesh, or one lever
    models = {"/patch": HoldParams(torsion_model="patch"),
              "/uniform_lever": HoldParams(torsion_model="uniform")}
    for label, mass in (("default_density", None), ("mass_2kg", 2.0)):
        for rank, extra, tag in (("p_hold", {}, ""), ("quality", {}, ""),
                                 ("p_hold", {"hold_params": uniform_com}, "/uniform_com"),
                                 *(("p_hold", {"hold_params": hp}, t) for t, hp in models.items())):
            figures["cases"][f"{label}/rank_{rank}{tag}"] = _case(
                _median_plan(mesh, rank=rank, object_mass=mass, paired=True, **extra), base)
        c = figures["cases"]
        figures[f"cost_of_model_terms/{label}"] = round(
            c[f"{label}/rank_p_hold"]["hold_stage_s"]
            / max(c[f"{label}/rank_p_hold/uniform_com"]["hold_stage_s"], 1e-9), 2)
        figures[f"cost_of_patch_model/{label}"] = round(
            c[f"{label}/rank_p_hold/patch"]["hold_stage_s"]
            / max(c[f"{label}/rank_p_hold/uniform_lever"]["hold_stage_s"], 1e-9), 2)
    # the same sphere with its two materials labelled (rubber side 1, the rest 0): p_hold's
    # centre of mass (and, at the default density, mass) drawn from the parts' densities
    # (grasp_service.material_com), against the generic spread above
    labelled = FrictionMesh(mesh.mesh, mesh.face_mu, mesh.face_mu_var,
                            (mesh.face_mu > 0.5).astype(np.int32))
    for label, mass in (("default_density", None), ("mass_2kg", 2.0)):
        figures["cases"][f"{label}/rank_p_hold/materials"] = _case(
            _median_plan(labelled, rank="p_hold", object_mass=mass, paired=True), base)
        c = figures["cases"]
        figures[f"cost_of_materials/{label}"] = round(
            c[f"{label}/rank_p_hold/materials"]["hold_stage_s"]
            / max(c[f"{label}/rank_p_hold"]["hold_stage_s"], 1e-9), 2)
    t0 = time.perf_counter()
    for _ in range(5):
        estimate_mass(labelled, object_mass=0.1)
    t1 = time.perf_counter()
    for _ in range(5):
        estimate_mass(mesh, object_mass=0.1)
    t2 = time.perf_counter()
    figures["mass_estimate_s"] = {"materials": round((t1 - t0) / 5, 4),
                                  "no_labels": round((t2 - t1) / 5, 4)}
    # 1000 samples leave ~200 valid candidates; also score ~1000 valid ones (p_hold ranking)
    base_big, _, n_big, _ = _median_plan(mesh, n_samples=BIG_SAMPLES, score_hold=False)
    figures["plan_without_hold_big_s"] = round(base_big, 4)
    figures["valid_candidates_big"] = n_big
    for (label, mass), (tag, extra) in itertools.product(
            (("default_density", None), ("mass_2kg", 2.0)),
            (("", {}), *((t, {"hold_params": hp}) for t, hp in models.items()))):
        figures["cases"][f"{label}/rank_p_hold/{n_big}_valid{tag}"] = _case(
            _median_plan(mesh, n_samples=BIG_SAMPLES, rank="p_hold", object_mass=mass,
                         paired=True, **extra), base_big)
    # the hold stage's own clock is the added work (the rest of the plan is the same code);
    # the difference of two plan totals is also shown, but on a loaded machine it is noise
    # the default model's cases (the patch and uniform-lever cases are one of them, again)
    mine = {k: c for k, c in figures["cases"].items()
            if not k.endswith(("uniform_com", "/patch", "/uniform_lever"))}
    patch = {k: c for k, c in figures["cases"].items() if k.endswith("/patch")}
    figures["worst_hold_stage_patch_s"] = max(c["hold_stage_s"] for c in patch.values())
    figures["target_met_patch_1000_samples"] = bool(max(
        c["hold_stage_s"] for k, c in patch.items() if "_valid" not in k) <= 0.3)
    worst = max(c["hold_stage_s"] for c in mine.values())
    figures["worst_hold_stage_s"] = worst
    figures["worst_added_s"] = max(c["added_s"] for c in mine.values())
    figures["worst_hold_stage_cpu_s"] = max(c["hold_stage_cpu_s"] for c in mine.values())
    figures["target_met"] = bool(worst <= 0.3)
    # the same judged on the hold stage's CPU time (single-threaded: its thread's clock):
    # on a loaded machine the wall clock above counts the time other processes ran, the
    # CPU time does not; the 1000-valid cases of both torsion models included
    figures["worst_hold_stage_cpu_patch_s"] = max(c["hold_stage_cpu_s"] for c in patch.values())
    figures["target_met_cpu"] = bool(max(figures["worst_hold_stage_cpu_s"],
                                         figures["worst_hold_stage_cpu_patch_s"]) <= 0.3)
    # "1000 candidates" is the plan's 1000 samples (the study's n_candidates); the
    # 5000-sample case scores about 1000 valid ones
    figures["target_met_1000_samples"] = bool(max(
        c["hold_stage_s"] for k, c in mine.items() if "_valid" not in k) <= 0.3)
    figures["load_average_1min_at_start"] = load_start
    figures["load_average_1min"] = round(os.getloadavg()[0], 2)
    for k, v in figures.items():
        if k != "cases":
            print(f"{k:>28}: {v}")
    for k, c in figures["cases"].items():
        print(f"{k:>28}: plan {c['plan_s']:.3f} s (hold stage {c['hold_stage_s']:.3f} s), "
              f"+{c['added_s']:.3f} s, {c['ratio_to_plan_without']:.2f}x the plan without; "
              f"hold stage CPU {c['hold_stage_cpu_s']:.3f} s")
    os.makedirs(os.path.dirname(RESULTS), exist_ok=True)
    with open(RESULTS, "w") as fh:
        json.dump(figures, fh, indent=1)
    return figures


if __name__ == "__main__":
    main()
