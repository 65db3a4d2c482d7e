"""Benchmark of the stroke planner and the active loop's refits.

A plan draws ~1000 candidate lines per face and tries several faces
(:func:`friction_model.stroke_planning.plan_stroke`); on a small face most candidates run
off it. What is measured against a baseline run here in the same process, with the
planner's answer identical, bit for bit:

- ``validate_lines`` tests each line's two extended ends for a face point first and
  samples only the lines both of whose ends have one; the baseline samples every line
  whole (the same code, ``_sampled_lines`` on all lines);
- the line cover's distance of every face point from every line
  (``stroke_geometry._distance_and_place``) is one (c, p) array per coordinate updated in
  place; the baseline forms the (c, p, 2) differences and takes ``einsum`` and ``norm``
  (:func:`einsum_distance_and_place`);
- :func:`friction_model.uncertainty.point_areas` (once per face tried), whose voxels are
  one int64 key each, against a unique over the voxel rows;
- in the active loop, each stroke's samples are located on the cloud once
  (:func:`friction_model.contact.locate_contacts` keeps them), not at every refit and
  again in the spatial update; the baseline locates every sample every time.

The plans and the loop's baseline has all three old parts.

Scenes: the three-material box (a 10 x 6 cm flat top, 10k points) and the cup with no flat
top (side faces, 20k points), both from the tests' synthetic scenes, before any stroke; a
three-stroke active loop on the box behind the tests' fake robot (after the first stroke
the side faces and short strokes compete with the top); and three active strokes on the
cork trivet in pybullet (the simulated arm and wrist sensor, whose strokes carry what the
contact locator needs).

Run: ``.venv/bin/python benchmarks/bench_stroke_planner.py [--runs N] [--out PATH]``.
Prints the figures and writes them as JSON (default
``benchmarks/results/stroke_planner.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from contextlib import contextmanager

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))  # the repository root: its tests' scenes

import friction_model.contact as contact  # noqa: E402
import friction_model.face_strokes as face_strokes  # noqa: E402
from friction_model import stroke_geometry  # noqa: E402
from friction_model.stroke_planning import plan_stroke  # noqa: E402
from friction_model.uncertainty import point_areas, prior_cloud  # noqa: E402
from tests.friction_model.friction_scenes import (  # noqa: E402
    cup_estimate,
    three_material_scene,
)

RESULTS = os.path.join(HERE, "results", "stroke_planner.json")


def sample_every_line(surf, centre, direction, length, margin, reach,
                      params=stroke_geometry.PLANNER):
    """The baseline: every candidate sampled whole, none tested at its ends first."""
    return stroke_geometry._sampled_lines(surf, centre, direction, length, margin, reach,
                                          params,
                                          stroke_geometry.sample_fractions(length, margin))


def einsum_distance_and_place(points, a, b):
    """The baseline's distance and place of points (p, d) from segments a -> b ((c, d)
    each): the (c, p, d) differences, ``einsum`` and ``norm``."""
    ab = b - a
    L2 = np.maximum(np.einsum("cd,cd->c", ab, ab), 1e-18)
    ap = points[None, :, :] - a[:, None, :]
    t = np.clip(np.einsum("cpd,cd->cp", ap, ab) / L2[:, None], 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[:, None, :], axis=2), t


@contextmanager
def baseline():
    """Run the planner and the loop as the baseline: every line sampled whole, the
    distances by ``einsum``, every sample located at every refit."""
    kept = (face_strokes.validate_lines, stroke_geometry._distance_and_place,
            contact._cloud_store)
    face_strokes.validate_lines = sample_every_line
    stroke_geometry._distance_and_place = einsum_distance_and_place
    contact._cloud_store = lambda *args: {}
    try:
        yield
    finally:
        (face_strokes.validate_lines, stroke_geometry._distance_and_place,
         contact._cloud_store) = kept


def compare_loops(run, n_strokes: int = 3) -> dict:
    """Time the active loop ``run()`` (returning an ActiveResult) as the baseline and as it
    is; the row of figures, with whether both made ``n_strokes`` identical strokes (ends
    and readings, bit for bit)."""
    def strokes():
        t = time.perf_counter()
        r = run()
        return time.perf_counter() - t, [(s.start, s.end, s.trace.f_tangential)
                                         for s in r.steps]

    with baseline():
        base_s, base = strokes()
    new_s, new = strokes()
    same = len(base) == len(new) == n_strokes and all(
        all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
        for a, b in zip(base, new, strict=True))
    return {"seconds": round(new_s, 3), "baseline_seconds": round(base_s, 3),
            "speedup": round(base_s / new_s, 2), "identical_strokes": same}


def timed_plans(estimated, runs: int) -> tuple[float, list]:
    """Return (median seconds, proposals) of ``runs`` plans, seeds 0 .. runs - 1."""
    seconds, proposals = [], []
    for seed in range(runs):
        t = time.perf_counter()
        proposals.append(plan_stroke(estimated, seed=seed))
        seconds.append(time.perf_counter() - t)
    return statistics.median(seconds), proposals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    scene, _, _ = three_material_scene()
    scenes = {"three-material box (flat top)": prior_cloud(scene.cloud, seed=0),
              "cup (side faces)": cup_estimate()}
    out = {"runs": args.runs, "machine": platform.processor() or platform.machine(),
           "scenes": {}}
    for name, est in scenes.items():
        plan_stroke(est, seed=99)                          # warm-up: imports, trees
        with baseline():
            base_s, base_p = timed_plans(est, args.runs)
        new_s, new_p = timed_plans(est, args.runs)
        same = all(np.array_equal(a.start, b.start) and np.array_equal(a.end, b.end)
                   and a.score == b.score for a, b in zip(base_p, new_p, strict=True))
        row = {"plan_s": round(new_s, 3), "baseline_plan_s": round(base_s, 3),
               "speedup": round(base_s / new_s, 2), "identical_proposals": same}
        out["scenes"][name] = row
        print(f"{name:>32}: plan {new_s:.2f} s, baseline {base_s:.2f} s "
              f"({base_s / new_s:.2f}x), proposals identical: {same}")
        if not same:
            print("  the proposals differ: the changes changed the planner's answer")
            return 1
    # the area each point stands for (region_gains, once per face tried), against the
    # voxels told apart by a unique over rows
    xyz = cup_estimate().cloud.xyz

    def rows_unique(points, voxel=0.005):
        keys = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
        _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        return voxel ** 2 / counts[inv.ravel()]

    def best_of(fn, k=7):
        times = []
        for _ in range(k):
            t = time.perf_counter()
            value = fn(xyz)
            times.append(time.perf_counter() - t)
        return min(times), value

    # the line cover's distances: 64 lines over the cup's 20k points
    rng = np.random.default_rng(0)
    xy = xyz[:, :2]
    a = xy[rng.integers(len(xy), size=64)]
    b = a + rng.normal(0.0, 0.02, (64, 2))
    base_s, base_d = best_of(lambda _: einsum_distance_and_place(xy, a, b))
    new_s, new_d = best_of(lambda _: stroke_geometry._distance_and_place(xy, a, b))
    same = all(np.array_equal(u, v) for u, v in zip(base_d, new_d, strict=True))
    out["distance_64_lines_20k"] = {"seconds": round(new_s, 5),
                                    "baseline_seconds": round(base_s, 5),
                                    "speedup": round(base_s / new_s, 1), "identical": same}
    print(f"{'distances, 64 lines x 20k points':>32}: {new_s * 1e3:.1f} ms, einsum "
          f"{base_s * 1e3:.1f} ms ({base_s / new_s:.1f}x), identical: {same}")
    if not same:
        return 1

    base_s, base_a = best_of(rows_unique)
    new_s, new_a = best_of(point_areas)
    same = bool(np.array_equal(base_a, new_a))
    out["point_areas_20k"] = {"seconds": round(new_s, 5), "baseline_seconds": round(base_s, 5),
                              "speedup": round(base_s / new_s, 1), "identical": same}
    print(f"{'point_areas, 20k points':>32}: {new_s * 1e3:.1f} ms, unique over rows "
          f"{base_s * 1e3:.1f} ms ({base_s / new_s:.1f}x), identical: {same}")
    if not same:
        return 1

    # a whole loop: three strokes on the box, each planned over every face that competes
    from robot_bridge.active_exploration import active_estimate
    from robot_bridge.sim.pybullet_backend import PybulletBackend
    from tests.robot_bridge.test_active import FakeBackend

    scene, _, label_fn = three_material_scene()

    def fake_loop():
        return active_estimate(FakeBackend(scene, label_fn), budget=3, sd_threshold=None,
                               seed=0)

    # the same in pybullet: three strokes on the cork trivet, with the contact locator
    def pybullet_loop():
        with PybulletBackend("cork_trivet", seed=0) as robot:
            return active_estimate(robot, budget=3, sd_threshold=None, seed=0)

    for key, label, run in (("active_loop_3_strokes", "active loop, 3 strokes (fake robot)",
                             fake_loop),
                            ("pybullet_cork_trivet_3_strokes",
                             "cork trivet, 3 strokes (pybullet)", pybullet_loop)):
        row = compare_loops(run)
        out[key] = row
        print(f"{label:>32}: {row['seconds']:.2f} s, baseline {row['baseline_seconds']:.2f} s "
              f"({row['speedup']:.2f}x), strokes identical: {row['identical_strokes']}")
        if not row["identical_strokes"]:
            return 1
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
