"""Do a first stroke's readings go wrong on the surface, or at a material boundary?

Usage::

    PYTHONPATH=<tree> nice -n 10 .venv/bin/python benchmarks/diagnose_first_readings.py \\
        WORK SEED [SEED ...]

Re-runs the first stroke of each seed as ``benchmarks/count_first_strokes.py`` does
(the capture kept under ``WORK`` by that script, the code on ``PYTHONPATH``; the
simulator is deterministic, so the same stroke and readings come back) and prints,
per material the stroke touched: its friction, the samples whose nearest part it
is (within 6 mm) and their median ``f_t / f_n``, then the *interior* samples (the
same part 8 mm ahead, behind and to either side of the contact: the pad's half
width and the association's edge radius) and theirs. The truth is used only here,
to classify; use it on seeds that are not held out.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

#: m from the contact within which every side must be the same part for an interior sample.
INTERIOR = 0.008


def main(argv=None) -> int:
    import count_first_strokes as count

    from robot_bridge.active_exploration import active_estimate
    from robot_bridge.objects.geometry import part_index
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    args = sys.argv[1:] if argv is None else argv
    if len(args) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    warnings.simplefilter("ignore")
    logging.disable(logging.WARNING)
    out = {}
    for seed in (int(x) for x in args[1:]):
        g, cloud, T = count._capture(seed, args[0])
        with PybulletBackend(g.file, seed=seed) as robot:
            spec = robot.spec
            res = active_estimate(robot, budget=1, sd_threshold=None, seed=seed, cloud=cloud)
        s = res.steps[0]
        tr = s.trace
        press = tr.press[0]
        d = (s.end - s.start) - ((s.end - s.start) @ press) * press
        d /= np.linalg.norm(d)
        across = np.cross(press, d)
        part = part_index(spec, tr.contact_xyz, world_from_object=T, max_distance=count.TOUCH)
        inner = np.ones(len(tr), bool)
        for off in (d, -d, across, -across):
            inner &= part_index(spec, tr.contact_xyz + INTERIOR * off,
                                world_from_object=T) == part
        mu = tr.f_tangential / np.maximum(tr.f_normal, 1e-9)
        rows = []
        for k in np.unique(part[part >= 0]):
            a = part == k
            b = a & inner
            rows.append({"mu": float(spec.mu[k]), "n_samples": int(a.sum()),
                         "reading_median": round(float(np.median(mu[a])), 4),
                         "n_interior": int(b.sum()),
                         "interior_median": round(float(np.median(mu[b])), 4) if b.any()
                         else None})
        out[seed] = rows
        print(seed, json.dumps(rows), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
