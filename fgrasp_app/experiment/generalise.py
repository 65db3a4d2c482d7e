"""``fgrasp experiment generalise``: active exploration and estimation on held-out objects.

For each seed of a range, :func:`robot_bridge.objects.generator.generate_object`
writes a procedural multi-material object nobody tuned anything on; the
simulator captures it, :func:`robot_bridge.active_exploration.active_estimate` explores it
(the first stroke planned from the cloud's geometry, ``budget`` strokes in all,
no threshold) and every estimate is scored against the object's generated truth:

- ``mae_unexplored``: mean absolute friction error on points of regions no
  stroke touched (the MAE over all points when every region was touched);
- ``within_2sd``: share of the object's points whose true friction lies within
  two predicted SDs;
- for a material no stroke touched (the simulator's contacts: no sample at which
  the hand pressed it, :func:`touched_parts`): the median predicted SD on its points
  over the median on the touched materials' points.

A run that fails (the object cannot be generated or loaded, no stroke could be
made, the estimator refused) is a failure in the summary: its MAE counts as
infinite in the median and percentiles and its within-2-SD share as 0; it is
never dropped. The parameters of the estimator and the stroke planner
(:mod:`friction_model.params`) were chosen on the seeds of
:data:`friction_model.params.TUNING_SEEDS`; a run whose seeds overlap them says
its figures are not held out.

Each run keeps the cloud and the strokes' traces (``runs/<name>/``), so the
tuning script (``benchmarks/tune_generalise.py``) can re-estimate them.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np

from fgrasp_core.checks import InputError

__all__ = ["run_generalise", "score_run", "touched_parts", "summarise", "generalise_targets",
           "load_run", "load_pressed_parts",
           "SECTION", "DEFAULT_N", "DEFAULT_BUDGET", "TOUCH_DISTANCE", "MIN_MATERIAL_POINTS",
           "UNTOUCHED_SD_RATIO"]

#: The report section of this study.
SECTION = "Generalisation to generated objects"
DEFAULT_N = 30
DEFAULT_BUDGET = 2
#: A sample within this distance (m) of a material's surface touched it (the
#: scoring's own: ``fgrasp_app.experiment.scoring``).
TOUCH_DISTANCE = 0.006
#: A never-touched material is scored when the cloud holds at least this many of its points.
MIN_MATERIAL_POINTS = 30
#: Target: predicted SD on a never-touched material over that on touched ones.
UNTOUCHED_SD_RATIO = 3.0
_SURFACE = 0.01     # points farther (m) from every part are not object surface


# ---------------------------------------------------------------------- scoring
def touched_parts(spec, T: np.ndarray, trace, pressed=None) -> np.ndarray:
    """Return the (k,) part each sample of ``trace`` touched (-1: none), ground truth.

    ``pressed`` ((k,) int, the simulator's :attr:`~robot_bridge.sim.pybullet_backend.
    PybulletBackend.pressed_parts` of the strokes, concatenated) is the part whose link
    the hand pressed most at each sample, and is taken as it is. Without it (a run kept
    before it was recorded) a sample touched the part within :data:`TOUCH_DISTANCE` of
    its recorded contact point. That point is the fingertip's middle, and a flat pad
    touches a curved or bumpy face where the face stands proudest under it: checked
    against pybullet's contacts on tuning seeds 5, 6, 8, 12 and 18, the distance rule
    missed a material the pad pressed on 3 of them (seed 5: none of 64 samples, the
    point 8 mm off a scanned blob) and credited one it never pressed on one (seed 8: 53
    samples).

    Parameters
    ----------
    spec : ObjectSpec
    T : (4, 4) float
        world_from_object.
    trace : HapticTrace
    pressed : (k,) int, optional
    """
    from robot_bridge.objects.geometry import part_index

    if pressed is not None:
        pressed = np.asarray(pressed)
        if pressed.shape != (len(trace),) or not np.issubdtype(pressed.dtype, np.integer) \
                or (len(pressed) and (pressed.min() < -1 or pressed.max() >= len(spec.parts))):
            raise InputError(f"pressed: expected ({len(trace)},) part indices in [-1, "
                             f"{len(spec.parts)}), got shape {pressed.shape} dtype "
                             f"{pressed.dtype}", field="pressed", code="shape")
        return pressed.astype(np.int64)
    return part_index(spec, trace.contact_xyz, world_from_object=T,
                      max_distance=TOUCH_DISTANCE)


def score_run(spec, T: np.ndarray, est, trace, *, part: np.ndarray | None = None,
              pressed: np.ndarray | None = None) -> dict:
    """Return the scores of one estimate of a generated object.

    Parameters
    ----------
    spec : ObjectSpec
    T : (4, 4) float
        world_from_object at capture.
    est : EstimatedCloud
    trace : HapticTrace
        Every stroke so far.
    part : (n,) int, optional
        The true part of each cloud point (-1 off the object), when already known
        (:func:`robot_bridge.objects.geometry.part_index` with 1 cm); computed otherwise.
    pressed : (k,) int, optional
        The part the hand pressed at each sample of ``trace`` (the simulator's), which
        decides which materials were touched (:func:`touched_parts`).

    Returns
    -------
    dict
        ``mae_unexplored``, ``mae``, ``within_2sd``, ``n_points``, ``materials``
        (per material: ``mu``, ``mu_est`` mean, ``sd_median``, ``n_points``,
        ``touched``), ``sd_touched_median``, ``untouched`` (materials with at
        least :data:`MIN_MATERIAL_POINTS` points that no sample touched
        (:func:`touched_parts`), each with its ``sd_ratio``).
    """
    from robot_bridge.objects.geometry import part_index

    if part is None:
        part = part_index(spec, est.cloud.xyz, world_from_object=T, max_distance=_SURFACE)
    on = part >= 0
    if not on.any():
        raise InputError("no point of the cloud lies on the object", field="cloud",
                         code="empty")
    mu_true = spec.mu[part[on]]
    err = np.abs(est.mu[on] - mu_true)
    sd = est.mu_sd[on]
    un = ~est.explored[on]
    touched_part = touched_parts(spec, T, trace, pressed)
    touched = np.zeros(len(spec.parts), bool)
    touched[np.unique(touched_part[touched_part >= 0])] = True
    p_on = part[on]
    mats = []
    for k, p in enumerate(spec.parts):
        sel = p_on == k
        mats.append({"name": p.name, "mu": float(p.mu), "n_points": int(sel.sum()),
                     "mu_est": float(est.mu[on][sel].mean()) if sel.any() else None,
                     "sd_median": float(np.median(sd[sel])) if sel.any() else None,
                     "touched": bool(touched[k])})
    on_touched = touched[p_on]
    sd_t = float(np.median(sd[on_touched])) if on_touched.any() else None
    untouched = []
    for k, m in enumerate(mats):
        if not m["touched"] and m["n_points"] >= MIN_MATERIAL_POINTS:
            untouched.append({"material": k, "sd_median": m["sd_median"],
                              "sd_ratio": (m["sd_median"] / sd_t if sd_t else None)})
    return {"mae_unexplored": float(err[un].mean()) if un.any() else float(err.mean()),
            "all_explored": bool(not un.any()), "mae": float(err.mean()),
            "within_2sd": float(np.mean(err <= 2.0 * sd)), "n_points": int(on.sum()),
            "materials": mats, "sd_touched_median": sd_t, "untouched": untouched}


# ---------------------------------------------------------------------- running
def _save_run(folder: str, cloud, T: np.ndarray, steps, pressed=None) -> None:
    from fgrasp_core.fileio import atomic_write

    os.makedirs(folder, exist_ok=True)
    cloud.to_ply(os.path.join(folder, "cloud.ply"))
    strokes = []
    for i, s in enumerate(steps):
        name = f"stroke_{i}.json"
        s.trace.to_json(os.path.join(folder, name))
        strokes.append({"start": s.start.tolist(), "end": s.end.tolist(), "trace": name,
                        "up": None if s.proposal is None else s.proposal.up.tolist(),
                        **({} if pressed is None
                           else {"pressed_part": [int(x) for x in pressed[i]]})})
    atomic_write(os.path.join(folder, "run.json"),
                 json.dumps({"world_from_object": T.tolist(), "strokes": strokes}, indent=1))


def load_run(folder: str):
    """Return ``(cloud, world_from_object (4, 4), traces [HapticTrace])`` of a kept run."""
    from friction_model.haptics import read_trace
    from friction_model.pointcloud import PointCloud

    with open(os.path.join(folder, "run.json")) as fh:
        meta = json.load(fh)
    cloud = PointCloud.from_ply(os.path.join(folder, "cloud.ply"))
    traces = [read_trace(os.path.join(folder, s["trace"])) for s in meta["strokes"]]
    return cloud, np.asarray(meta["world_from_object"], float), traces


def load_pressed_parts(folder: str) -> list[np.ndarray] | None:
    """Return the simulator's pressed part of each sample, one (k,) array per stroke of a
    kept run (:attr:`~robot_bridge.sim.pybullet_backend.PybulletBackend.pressed_parts`),
    or None when the run did not record them."""
    with open(os.path.join(folder, "run.json")) as fh:
        strokes = json.load(fh)["strokes"]
    if not strokes or any("pressed_part" not in s for s in strokes):
        return None
    return [np.asarray(s["pressed_part"], np.int64) for s in strokes]


def _run_one(seed: int, out_dir: str, budget: int, options: dict, force: bool) -> dict:
    """Return the row of one generated object (an ``error`` and its ``stage`` on failure)."""
    from robot_bridge.active_exploration import active_estimate
    from robot_bridge.objects.generator import generate_object
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    row: dict = {"seed": int(seed)}
    t0 = time.perf_counter()
    stage = "generate"
    try:
        g = generate_object(seed, os.path.join(out_dir, "objects"), force=force)
        row.update({"name": g.name, "kind": g.kind, "shape": g.shape, "split": g.split,
                    "mu": list(g.mu), "similar_colours": list(g.similar_colours),
                    "n_materials": len(g.mu), "file": os.path.relpath(g.file, out_dir)})
        stage = "load"
        with PybulletBackend(g.file, seed=seed) as robot:
            T = robot.object_pose()
            spec = robot.spec
            stage = "capture"
            cloud = robot.capture(3)
            stage = "explore"
            res = active_estimate(robot, budget=budget, sd_threshold=None, seed=seed,
                                  cloud=cloud, **options)
            # the simulator's record of what the hand pressed, one per stroke made
            pressed = list(robot.pressed_parts)
        stage = "score"
        from friction_model.haptics import concatenate_traces

        if len(pressed) != len(res.steps) or any(
                len(p) != len(s.trace) for p, s in zip(pressed, res.steps, strict=True)):
            raise RuntimeError(f"the simulator recorded {len(pressed)} strokes' pressed "
                               f"parts for {len(res.steps)} strokes made")
        per = []
        for i, s in enumerate(res.steps):
            sc = score_run(spec, T, s.estimated, concatenate_traces(
                [x.trace for x in res.steps[:i + 1]]),
                pressed=np.concatenate(pressed[:i + 1]))
            per.append({"mae_unexplored": sc["mae_unexplored"], "mae": sc["mae"],
                        "within_2sd": sc["within_2sd"], "n_samples": len(s.trace),
                        "start": s.start.tolist(), "end": s.end.tolist(),
                        "side": bool(s.proposal is not None
                                     and abs(float(s.proposal.up[2])) < 0.7)})
        row.update(sc)
        row.update({"ok": True, "strokes": per, "n_strokes": len(res.steps),
                    "stop_reason": res.stop_reason.value,
                    "failed_strokes": [f["error"] for f in res.failed]})
        _save_run(os.path.join(out_dir, "runs", g.name), cloud, T, res.steps, pressed)
    except Exception as exc:  # every failure is a row of the study, never dropped
        row.update({"ok": False, "stage": stage, "error": f"{type(exc).__name__}: {exc}"})
    row["seconds"] = time.perf_counter() - t0
    return row


def run_generalise(out_dir: str, *, n: int = DEFAULT_N, first_seed: int | None = None,
                   budget: int = DEFAULT_BUDGET, estimate_options: dict | None = None,
                   planner=None, spatial: bool | dict = True,
                   force: bool = False, progress: bool | None = None) -> dict:
    """Run the study on the generated objects of seeds ``first_seed .. first_seed + n - 1``.

    Parameters
    ----------
    out_dir : str
        Objects go to ``out_dir/objects``, kept runs to ``out_dir/runs``.
    n : int
        Objects, in [1, 1000].
    first_seed : int, optional
        Default :data:`friction_model.params.HELD_OUT_FIRST_SEED`.
    budget : int
        Strokes per object (active exploration, the whole budget spent).
    estimate_options, planner, spatial
        As :func:`robot_bridge.active_exploration.active_estimate` (the tuning script's
        candidates).
    force : bool
        Overwrite generated files that exist with other content.
    progress : bool, optional
        A progress bar on stderr (default: when stderr is a terminal).

    Returns
    -------
    dict
        ``rows`` (one per object), ``summary`` (:func:`summarise`), ``seeds``,
        ``held_out``, ``budget``, ``seconds_total``.
    """
    from friction_model.params import HELD_OUT_FIRST_SEED, TUNING_SEEDS

    for name, v, lo, hi in (("n", n, 1, 1000), ("budget", budget, 1, 8)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
            raise InputError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}",
                             field=name, code="range")
    first = HELD_OUT_FIRST_SEED if first_seed is None else first_seed
    if isinstance(first, bool) or not isinstance(first, int | np.integer) or first < 0:
        raise InputError(f"seed must be an integer >= 0, got {first!r}", field="seed",
                         code="range")
    seeds = list(range(int(first), int(first) + int(n)))
    overlap = sorted(set(seeds) & set(TUNING_SEEDS))
    options = {"estimate_options": estimate_options, "planner": planner,
               "spatial": spatial}
    t0 = time.perf_counter()
    show = sys.stderr.isatty() if progress is None else bool(progress)
    rows = []
    from tqdm import tqdm

    with tqdm(seeds, desc="generalise", unit="object", disable=not show,
              file=sys.stderr) as bar:
        for seed in bar:
            row = _run_one(seed, out_dir, budget, options, force)
            rows.append(row)
            bar.set_postfix_str(f"{row.get('name', seed)}: " + (
                f"MAE {row['mae_unexplored']:.3f}" if row.get("ok") else "failed"))
    return {"seeds": [seeds[0], seeds[-1] + 1], "held_out": not overlap,
            "tuning_overlap": overlap, "budget": int(budget), "rows": rows,
            "summary": summarise(rows, budget), "seconds_total": time.perf_counter() - t0}


# ---------------------------------------------------------------------- summary
def _mae_after(row: dict, k: int) -> float:
    """Unexplored MAE after ``k`` strokes (the last one when it stopped early; inf failed)."""
    if not row.get("ok"):
        return math.inf
    ps = row["strokes"]
    return float(ps[min(k, len(ps)) - 1]["mae_unexplored"])


def summarise(rows: list, budget: int) -> dict:
    """Return the study's figures over ``rows`` (failures counted, see the module doc)."""
    n = len(rows)
    ok = [r for r in rows if r.get("ok")]
    out: dict = {"n_objects": n, "n_failed": n - len(ok),
                 "failures": [{"seed": r["seed"], "name": r.get("name"), "stage": r["stage"],
                               "error": r["error"]} for r in rows if not r.get("ok")]}
    for k in range(1, budget + 1):
        v = np.array([_mae_after(r, k) for r in rows])
        # inf (a failure) sorts last: percentiles past the successes are inf, honestly
        out[f"mae_unexplored_after_{k}"] = {
            "median": _q(v, 50), "p90": _q(v, 90),
            "mean_ok": float(np.mean(v[np.isfinite(v)])) if np.isfinite(v).any() else None}
    w = np.array([r["within_2sd"] if r.get("ok") else 0.0 for r in rows])
    pts = np.array([r["n_points"] if r.get("ok") else 0 for r in rows], float)
    out["within_2sd_mean"] = float(w.mean()) if n else None
    out["within_2sd_pooled_ok"] = float((w * pts).sum() / pts.sum()) if pts.sum() else None
    ratios = [{"name": r["name"], "material": u["material"], "ratio": u["sd_ratio"]}
              for r in ok for u in r["untouched"]]
    out["untouched"] = {"n_objects": len({x["name"] for x in ratios}),
                        "ratios": ratios,
                        "n_meeting": int(sum(1 for x in ratios if x["ratio"] is not None
                                             and x["ratio"] >= UNTOUCHED_SD_RATIO)),
                        "min_ratio": min((x["ratio"] for x in ratios if x["ratio"] is not None),
                                         default=None)}
    kinds: dict = {}
    for r in rows:
        kinds.setdefault(r.get("kind", "?"), []).append(_mae_after(r, budget))
    out["by_kind"] = {k: {"n": len(v), "median": _q(np.array(v), 50),
                          "n_failed": int(np.sum(~np.isfinite(v)))} for k, v in kinds.items()}
    out["seconds_per_object"] = float(np.mean([r["seconds"] for r in rows])) if n else None
    return out


def _q(v: np.ndarray, q: float) -> float | None:
    """Percentile ``q`` of ``v`` with inf kept (None when it is inf: a failure)."""
    if not len(v):
        return None
    x = float(np.percentile(v, q, method="higher"))
    return x if math.isfinite(x) else None


def generalise_targets(study: dict) -> list[tuple[str, bool, str]]:
    """Return the generalisation targets on ``study`` as ``(statement, met, measured)``."""
    s = study["summary"]
    b = study["budget"]
    m = s[f"mae_unexplored_after_{b}"]
    tag = "" if study["held_out"] else " (NOT held out: the seeds overlap the tuning range)"
    n, nf = s["n_objects"], s["n_failed"]
    ran = f"{n} objects, seeds {study['seeds'][0]}-{study['seeds'][1] - 1}, {nf} failed{tag}"

    def f(v):
        return "inf (failures)" if v is None else f"{v:.3f}"

    out = [(f"median unexplored MAE after {b} active strokes <= 0.05",
            m["median"] is not None and m["median"] <= 0.05, f"{f(m['median'])} on {ran}"),
           (f"90th percentile of the unexplored MAE after {b} strokes <= 0.10",
            m["p90"] is not None and m["p90"] <= 0.10, f"{f(m['p90'])} on {ran}"),
           ("within-2-SD fraction >= 0.9 overall (mean over objects, a failure counts 0)",
            s["within_2sd_mean"] is not None and s["within_2sd_mean"] >= 0.9,
            f"{f(s['within_2sd_mean'])} (pooled over the points of the runs that ran: "
            f"{f(s['within_2sd_pooled_ok'])})")]
    u = s["untouched"]
    text = (f"a never-touched material: its median predicted SD >= {UNTOUCHED_SD_RATIO:g}x the "
            f"touched materials' median")
    if u["ratios"]:
        out.append((text, u["n_meeting"] == len(u["ratios"]),
                    f"{u['n_meeting']} of {len(u['ratios'])} never-touched materials on "
                    f"{u['n_objects']} objects; smallest ratio {f(u['min_ratio'])}"))
    else:
        out.append((text, False, "not measured: every material of every object was touched"))
    return out
