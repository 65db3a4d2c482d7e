"""Pin hold and p_hold: record them for bench_hold's cases, or compare with a record.

A speed change to the hold stage must not change its answers. This records, for
bench_hold's sphere (default density and 2 kg, seeds 0-2), every plan's returned
grasps (rank p_hold, quality and hold; with p_hold's model terms and without)
and, for every valid candidate the planner scored, ``score_contacts`` with the
full p_hold (no contenders), the contenders' ranking, and hold_probability's
proved bracket; ``compare`` reports the largest difference from a record.

Run: .venv/bin/python benchmarks/pin_hold.py record PIN.npz
     .venv/bin/python benchmarks/pin_hold.py compare PIN.npz
"""

from __future__ import annotations

import sys

import numpy as np

import grasp_service.planner as planner_module
from grasp_service.hold import HoldParams, HoldProblem
from grasp_service.hold_probability import hold_probability
from grasp_service.hold_scores import score_contacts
from grasp_service.object_mass import com_offsets
from grasp_service.planner import plan

try:
    from bench_planner import sphere_on_table
except ImportError:  # run from the repository root
    from benchmarks.bench_planner import sphere_on_table

_CALLS: list = []


def _capture(*args, **kw):
    _CALLS.append((args, kw))
    return score_contacts(*args, **kw)


def figures() -> dict[str, np.ndarray]:
    """Return every pinned array by name."""
    planner_module.score_contacts = _capture
    mesh = sphere_on_table()
    out = {}
    # the uniform torsion lever (the patch model off): a record of before the patch model
    # compares equal
    off = {"torsion_model": "uniform"}
    variants = {"model": HoldParams(**off),
                "uniform_com": HoldParams(com_spread=0.0, mu_model_sd=0.0, **off),
                "seed3": HoldParams(seed=3, n_com=5, **off)}
    for mass in (None, 2.0):
        for seed in range(3):
            for vname, hp in variants.items():
                for rank in ("p_hold", "quality", "hold"):
                    _CALLS.clear()
                    r = plan(mesh, friction="estimated", n_samples=1000, top_k=10, seed=seed,
                             rank=rank, object_mass=mass, hold_params=hp)
                    key = f"{mass}/{seed}/{vname}/{rank}"
                    out[key + "/grasps"] = np.array(
                        [[g.quality, g.hold, g.p_hold, *g.contacts.ravel()] for g in r.grasps])
                    if rank != "p_hold":
                        continue
                    args, kw = _CALLS[0]  # every valid candidate
                    points, normals, mu, mean, var, poses, m, params = args
                    full = score_contacts(*args)
                    out[key + "/all_hold"] = full.hold
                    out[key + "/all_p_hold"] = full.p_hold
                    out[key + "/all_stage"] = full.stage
                    ranked = score_contacts(*args, contenders=kw["contenders"])
                    out[key + "/contenders_p_hold"] = ranked.p_hold
                    out[key + "/contenders_full"] = ranked.p_full
                    offs = com_offsets(m, params.com_spread, params.n_com, params.seed)
                    prob = HoldProblem(points, normals, poses, m.com, m.mass, params,
                                       com_offsets=offs)
                    for rounds in (0, 1):
                        p, lo, hi = hold_probability(prob, mean, var, rounds=rounds,
                                                     bounds=True)
                        out[key + f"/bracket{rounds}"] = np.stack([p, lo, hi])
    planner_module.score_contacts = score_contacts
    return out


def main(argv) -> int:
    mode, path = argv
    now = figures()
    if mode == "record":
        np.savez(path, **now)
        print(f"recorded {len(now)} arrays to {path}")
        return 0
    old = dict(np.load(path))
    worst, bad = 0.0, []
    for k in sorted(set(old) | set(now)):
        if k not in old or k not in now or old[k].shape != now[k].shape:
            bad.append(f"{k}: missing or shape {old.get(k, np.zeros(0)).shape} vs "
                       f"{now.get(k, np.zeros(0)).shape}")
            continue
        a, b = old[k].astype(np.float64), now[k].astype(np.float64)
        same_inf = (a == b)
        d = np.where(same_inf, 0.0, np.abs(a - b))
        d = float(d.max()) if d.size else 0.0
        worst = max(worst, d)
        if d > 1e-9:
            bad.append(f"{k}: max difference {d:.3g}")
    print(f"compared {len(old)} arrays; largest difference {worst:.3g}")
    for line in bad:
        print("  DIFFERS", line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
