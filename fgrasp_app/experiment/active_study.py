"""The evidence for active exploration: active haptic exploration against random
strokes, and explore-to-grasp against one stroke, measured in the pybullet simulator.

For every object and seed: one capture (shared by all methods), then
- ``one_stroke``: the library's stroke across the most materials
  (:func:`robot_bridge.choose_stroke`, placed and pressed by hand from the object
  model, as a person would in the paper) - the one-stroke error floor, a reference,
  not a method;
- ``active``: :func:`robot_bridge.active_exploration.active_estimate`, the first stroke
  planned from the cloud's geometry alone, the whole budget spent;
- ``random``: :func:`robot_bridge.active_exploration.random_strokes_estimate`, same
  budget.
All three use the same estimator (colour GMM/GMR refined by
:func:`friction_model.spatial.spatial_update`); the colour-only one-stroke
figure is kept beside it. Nothing in a method reads ground truth; only
:func:`score` does.

Every method is scored on the same points (all methods estimate on the one capture,
so their clouds are identical; checked): ``error`` is the MAE over all object points
(within 1 cm of the true surface), ``mae_unexplored`` the MAE over the points the
hand-placed stroke left unexplored, ``within_2sd`` over all object points.
Strokes-to-floor is counted per run: the first stroke count whose error is within
``tolerance`` of its own seed's one-stroke floor, ``budget + 1`` when never; a run
that failed or stopped early counts ``budget + 1`` with its reason. Statistics over
runs follow :mod:`fgrasp_app.experiment.study_stats`.

The grasp study (cork trivet, brush, hammer by default): rotate-and-hold
success of the top ``lcb:2`` grasps after explore-to-grasp against those after
one library stroke (the paper's colour-only estimate). Every seed asks for ``top``
trials per method; grasps not planned and runs that failed count as failed trials.

:func:`run_active_study` returns a JSON-ready dict; :func:`write_active_section`
draws its figures for the experiment report; :func:`active_targets` evaluates
the study's targets on it.
"""

from __future__ import annotations

import copy
import os
import time

import numpy as np

from .study_stats import (
    curve_stats,
    finite_stats,
    jsonable,
    run_values,
    strokes_to_floor_runs,
)

__all__ = ["run_active_study", "write_active_section", "active_targets", "score",
           "GRASP_OBJECTS", "SECTION", "METHODS"]

#: Objects where one stroke was not enough (the grasp study's objects).
GRASP_OBJECTS = ("cork_trivet", "brush", "hammer")
#: The report section the figures go under.
SECTION = "Active exploration"
#: The compared stroke methods.
METHODS = ("active", "random")
_COLOURS = {"active": "#2ca02c", "random": "#ff7f0e", "floor": "#555555"}
_KEYS = ("error", "within_2sd", "mae_unexplored")


# ---------------------------------------------------------------------- scoring
def score(spec, T, est, reference_unexplored=None) -> dict:
    """Return the MAE and within-2-SD fraction of ``est`` against the ground truth.

    Parameters
    ----------
    spec : ObjectSpec
        The object (ground-truth friction).
    T : (4, 4) float
        world_from_object pose.
    est : EstimatedCloud
    reference_unexplored : (n,) bool, optional
        The points (of ``est.cloud``) the hand-placed reference stroke left
        unexplored: ``mae_unexplored`` is taken there, the same points for every
        method. Without it, ``est``'s own unexplored points (the reference itself).

    Returns
    -------
    dict
        ``error`` (= ``mae``, all object points), ``mae_unexplored`` (None when no
        such point), ``within_2sd``, ``n_points``.
    """
    from robot_bridge.objects.geometry import true_friction

    truth = true_friction(spec, est.cloud.xyz, world_from_object=T, max_distance=0.01)
    ok = np.isfinite(truth)
    err = np.abs(est.mu - truth)
    un = ok & (~est.explored if reference_unexplored is None
               else np.asarray(reference_unexplored, bool))
    overall = float(err[ok].mean()) if ok.any() else None
    return {"error": overall, "mae": overall,
            "mae_unexplored": float(err[un].mean()) if un.any() else None,
            "within_2sd": float(np.mean(err[ok] <= 2 * est.mu_sd[ok])) if ok.any() else None,
            "n_points": int(ok.sum())}


def _same_points(reference, est) -> None:
    if reference is not None and not np.array_equal(reference.cloud.xyz, est.cloud.xyz):
        raise RuntimeError("the methods' estimates are not on the same points as the "
                           "reference's: the study cannot compare them")


# ---------------------------------------------------------------------- running
def _one_stroke(robot, cloud, spec, T, seed):
    from friction_model import estimate_friction
    from friction_model.spatial import spatial_update
    from robot_bridge.objects.strokes import hand_placed_stroke

    # the hand-placed reference stroke: placed and pressed as a person would, from the model
    start, end, press = hand_placed_stroke(spec, T)
    trace = robot.explore(start, end, press_direction=press)
    est, _ = estimate_friction(cloud, trace, seed=seed)
    return est, spatial_update(est, trace)


def _err(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _run_object(name: str, seeds: int, budget: int, bar,
                references: dict | None = None) -> tuple[str, dict]:
    """Run one object's estimation study; return its key and rows. ``references`` keeps
    each seed's capture and one-stroke estimate by ``(name, seed)`` for the grasp study."""
    from robot_bridge.active_exploration import active_estimate, random_strokes_estimate
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    out: dict = {"seeds": []}
    key = name
    for seed in range(seeds):
        t0 = time.perf_counter()
        row: dict = {"seed": seed}
        bar.stage(f"{name} seed {seed}: capture, one library stroke")
        with PybulletBackend(name, seed=seed) as robot:
            spec, T = robot.spec, robot.object_pose()      # for scoring only
            key = spec.name
            try:
                cloud = robot.capture(3)
            except Exception as exc:  # nothing can run on this seed: every method failed
                row["error"] = _err(exc)
                for method in METHODS:
                    row[method] = {"error": f"no capture: {row['error']}"}
                bar.write(f"  {key} seed {seed}: {row['error']}")
                out["seeds"].append(row)
                bar.advance()
                continue
            refined = ref_un = None
            try:
                plain, refined = _one_stroke(robot, cloud, spec, T, seed)
                if references is not None:
                    references[(name, seed)] = (cloud, plain)
                ref_un = ~refined.explored
                row["one_stroke"] = score(spec, T, refined)
                row["one_stroke_colour_only"] = score(spec, T, plain, ref_un)
            except Exception as exc:  # no floor for this seed: the methods still run
                row["one_stroke"] = None
                row["reference_error"] = _err(exc)
                bar.write(f"  {key} seed {seed}: reference stroke: {_err(exc)}")
            for method, fn in (("active", active_estimate), ("random", random_strokes_estimate)):
                robot.reset(seed)
                kw = {"sd_threshold": None} if method == "active" else {}
                try:
                    res = fn(robot, budget=budget, seed=seed, cloud=cloud,
                             on_stage=bar.callback(f"{key} seed {seed} {method}", budget), **kw)
                    for step in res.steps:
                        _same_points(refined, step.estimated)
                except Exception as exc:  # a failed run is kept, with its reason
                    row[method] = {"error": _err(exc)}
                    continue
                row[method] = {"per_stroke": [score(spec, T, s.estimated, ref_un)
                                              for s in res.steps],
                               "area_weighted_sd": res.area_weighted_sds,
                               "stop_reason": res.stop_reason.value,
                               "failed_strokes": len(res.failed)}
        row["seconds"] = time.perf_counter() - t0
        out["seeds"].append(row)
        bar.advance()
        bar.write(f"  {key} seed {seed}: {row['seconds']:.1f} s")
    return key, out


def _summary(rows, budget: int, tolerance: float) -> dict:
    """Return one object's summary: the floor over seeds, per-stroke statistics of each
    method over its runs, strokes to the floor per run and their statistics."""
    floors = [r["one_stroke"] for r in rows if r.get("one_stroke")]
    colour = [r.get("one_stroke_colour_only") or {} for r in rows if r.get("one_stroke")]
    fe = finite_stats([f["error"] for f in floors])
    s: dict = {"seeds": len(rows), "seeds_with_floor": len(floors),
               "failed_seeds": [{"seed": r["seed"], "reason": r["error"]}
                                for r in rows if "error" in r],
               "reference_failures": [{"seed": r["seed"], "reason": r["reference_error"]}
                                      for r in rows if "reference_error" in r],
               "floor_error": fe["mean"], "floor_error_stats": fe,
               "floor_error_colour_only": finite_stats([c.get("error") for c in colour])["mean"],
               "floor_mae_unexplored": finite_stats([f["mae_unexplored"] for f in floors])["mean"],
               "floor_mae_unexplored_colour_only":
                   finite_stats([c.get("mae_unexplored") for c in colour])["mean"],
               "floor_within_2sd": finite_stats([f["within_2sd"] for f in floors])["mean"]}
    for method in METHODS:
        for key in _KEYS:
            cs = curve_stats(run_values(rows, method, budget, key))
            s[f"{method}_{key}"] = cs["mean"]
            for stat in ("median", "min", "max", "n"):
                s[f"{method}_{key}_{stat}"] = cs[stat]
        runs = strokes_to_floor_runs(rows, method, budget, tolerance)
        st = finite_stats([r["strokes"] for r in runs])
        s[f"{method}_strokes_to_floor_runs"] = runs
        s[f"{method}_strokes_to_floor"] = st["mean"]
        s[f"{method}_strokes_to_floor_median"] = st["median"]
        s[f"{method}_strokes_to_floor_min"] = st["min"]
        s[f"{method}_strokes_to_floor_max"] = st["max"]
        s[f"{method}_runs"] = len(runs)
        s[f"{method}_reached"] = int(sum(r["reached"] for r in runs))
        s[f"{method}_failed"] = [{"seed": r["seed"], "reason": r[method]["error"]}
                                 for r in rows if "error" in (r.get(method) or {})]
    a, r = s["active_strokes_to_floor"], s["random_strokes_to_floor"]
    s["ratio"] = a / r if a is not None and r else None
    return s


def _grasp_study(names, seeds: int, budget: int, bar, top: int = 5,
                 references: dict | None = None) -> dict:
    """Grasps planned from one library stroke and from active exploration, tried in the
    simulator. ``references`` (:func:`_run_object`): captures and one-stroke estimates the
    estimation study made on the same seeded worlds, which give the same ones again."""
    from grasp_service.planner import plan
    from meshing import reconstruct
    from robot_bridge.active_exploration import explore_to_grasp
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    out = {}
    for name in names:
        modes = ("one_stroke", "explore_to_grasp")
        tallies = {m: {"success": 0, "trials": 0, "executed": 0, "not_planned": 0,
                       "failed_runs": []} for m in modes}
        strokes: list = []
        key = name
        for seed in range(seeds):
            label = f"grasps {name} seed {seed}"
            bar.stage(f"{label}: capture, one stroke, mesh and plan")
            with PybulletBackend(name, seed=seed) as robot:
                key = robot.spec.name
                planned: dict = {}
                try:
                    if (name, seed) in (references or {}):
                        cloud, plain = references[(name, seed)]
                    else:
                        cloud = robot.capture(3)
                        plain, _ = _one_stroke(robot, cloud, robot.spec, robot.object_pose(),
                                               seed)
                    planned["one_stroke"] = plan(reconstruct(plain, seed=seed),
                                                 friction="lcb:2", n_samples=1000, top_k=top,
                                                 seed=seed).grasps
                    robot.reset(seed)
                    e2g = explore_to_grasp(robot, budget=budget, top=top, seed=seed,
                                           cloud=cloud,
                                           on_stage=bar.callback(f"{label} explore-to-grasp",
                                                                 budget))
                    planned["explore_to_grasp"] = e2g.grasps
                    strokes.append(len(e2g.steps))
                except Exception as exc:  # counted: every trial of a failed run fails
                    for m in modes:
                        if m not in planned:
                            tallies[m]["failed_runs"].append({"seed": seed, "reason": _err(exc)})
                    strokes.append(None)
                    bar.write(f"  {label}: {_err(exc)}")
                for m in modes:
                    grasps = planned.get(m, ())
                    t = tallies[m]
                    t["trials"] += top
                    t["not_planned"] += top - len(grasps) if m in planned else 0
                    for i, g in enumerate(grasps):
                        bar.stage(f"{label}: {m.replace('_', '-')} trial {i + 1}/{len(grasps)}")
                        t["success"] += int(robot.execute(g).success)
                        t["executed"] += 1
            bar.advance()
            bar.write(f"  {label}: " + ", ".join(
                f"{m.replace('_', '-')} {tallies[m]['success']}/{tallies[m]['trials']}"
                for m in modes) + " so far")
        out[key] = {**tallies, "strokes": strokes}
    return out


def run_active_study(objects, *, seeds: int = 5, budget: int = 4,
                     grasp_objects=GRASP_OBJECTS, tolerance: float = 0.01,
                     progress: bool = True, on_object=None) -> dict:
    """Run the active-exploration study in pybullet; return it JSON-ready.

    Parameters
    ----------
    objects : sequence of str
        Library object names (or object JSON files) of the estimation study;
        may be empty.
    seeds : int
        Seeds 0..seeds-1 per object and method.
    budget : int
        Strokes per active / random run (and explore-to-grasp's budget).
    grasp_objects : sequence of str
        Objects of the grasp study (empty: none).
    tolerance : float
        An error within this of the one-stroke floor counts as reached.
    progress : bool
        Print one line per object seed to stderr, under a progress bar (drawn
        only when stderr is a terminal) naming the object, seed, method, stroke
        and stage in progress.
    on_object : callable, optional
        ``on_object(partial)`` after each object of the estimation study, with the
        result so far (the same keys, ``partial`` True, failed runs counted as in
        the final result), e.g. to write a partial report.

    Returns
    -------
    dict
        ``seeds``, ``budget``, ``tolerance``, ``objects`` (name -> ``seeds``:
        per-seed rows, failed runs with their reason; ``summary``: per-stroke
        statistics over runs, strokes to floor per run and their statistics),
        ``strokes_to_floor`` (over every run of every object), ``cork_trivet``
        (when run), ``grasps`` (when run), ``seconds_total``.
    """
    from fgrasp_core.checks import InputError

    for nm, v, lo, hi in (("seeds", seeds, 1, 20), ("budget", budget, 1, 32)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
            raise InputError(f"{nm} must be an integer in [{lo}, {hi}], got {v!r}", field=nm,
                             code="range")
    from robot_bridge.progress import StageProgress

    t_start = time.perf_counter()
    res: dict = {"backend": "pybullet", "seeds": int(seeds), "budget": int(budget),
                 "tolerance": float(tolerance), "objects": {}}
    n_runs = (len(objects) + len(grasp_objects or ())) * seeds

    def partial() -> None:
        res["seconds_total"] = time.perf_counter() - t_start
        if on_object is not None:   # a snapshot: later objects do not change it
            on_object(copy.deepcopy({**res, "partial": True}))

    with StageProgress(n_runs, "active study", "run", enabled=None if progress else False,
                       lines=progress) as bar:
        # the grasp study's objects start from the capture and library stroke their
        # estimation runs made (same object, same seed): kept, not simulated twice
        references: dict = {}
        kept = set(grasp_objects or ())
        for name in objects:
            # every seed is kept, a failed one with its reason: it counts as a failure
            key, data = _run_object(name, seeds, budget, bar,
                                    references if name in kept else None)
            data["summary"] = _summary(data["seeds"], budget, tolerance)
            res["objects"][key] = data
            _strokes_summary(res)
            partial()
        if grasp_objects:
            res["grasps"] = _grasp_study(list(grasp_objects), seeds, budget, bar,
                                         references=references)
    res["seconds_total"] = time.perf_counter() - t_start
    return res


def _strokes_summary(res: dict) -> None:
    """Pool strokes-to-floor over every run of every object; the cork trivet's figures."""
    sums = [o["summary"] for o in res["objects"].values()]
    runs = {m: [r for s in sums for r in s[f"{m}_strokes_to_floor_runs"]] for m in METHODS}
    stats = {m: finite_stats([r["strokes"] for r in runs[m]]) for m in METHODS}
    a, r = stats["active"]["mean"], stats["random"]["mean"]
    ratio = a / r if a is not None and r else None
    same = len(runs["active"]) == len(runs["random"]) > 0
    res["strokes_to_floor"] = {
        "active_mean": a, "random_mean": r,
        "active_median": stats["active"]["median"], "random_median": stats["random"]["median"],
        "ratio_of_means": ratio,
        "runs": {m: len(runs[m]) for m in METHODS},
        "reached": {m: int(sum(x["reached"] for x in runs[m])) for m in METHODS},
        "failed": {m: int(sum(len(s[f"{m}_failed"]) for s in sums)) for m in METHODS},
        "mean_of_object_ratios": finite_stats([s["ratio"] for s in sums])["mean"],
        "target": 0.5, "met": bool(same and ratio is not None and ratio <= 0.5)}
    if "cork_trivet" in res["objects"]:
        rows = res["objects"]["cork_trivet"]["seeds"]
        budget = res["budget"]
        act = run_values(rows, "active", budget, "mae_unexplored")
        rnd = run_values(rows, "random", budget, "mae_unexplored")
        # per run first: the better of its MAEs after 2 and 3 strokes (missing: failed)
        best = np.full(len(act), np.nan)
        for i, v in enumerate(act[:, 1:3]):
            if np.isfinite(v).any():
                best[i] = float(np.min(v[np.isfinite(v)]))
        best_stats = finite_stats(best)
        one = [(r.get("one_stroke") or {}).get("mae_unexplored") for r in rows]
        one_c = [(r.get("one_stroke_colour_only") or {}).get("mae_unexplored") for r in rows]
        one_c_mean = finite_stats(one_c)["mean"]
        every = bool(len(best) and np.isfinite(best).all())
        ca, cr = curve_stats(act), curve_stats(rnd)
        res["cork_trivet"] = {
            "active_unexplored_mae": ca["mean"], "active_unexplored_mae_min": ca["min"],
            "active_unexplored_mae_max": ca["max"], "active_unexplored_mae_n": ca["n"],
            "random_unexplored_mae": cr["mean"],
            "active_unexplored_mae_per_seed": [jsonable(v) for v in act],
            "best_of_2_3_per_run": jsonable(best),
            "best_of_2_3_active": best_stats["mean"],
            "runs_under_target": int(np.sum(np.nan_to_num(best, nan=np.inf) < 0.05)),
            "one_stroke_unexplored_mae": one,
            "one_stroke_colour_only_unexplored_mae": one_c,
            "target": 0.05,
            "met": bool(every and best_stats["mean"] is not None and best_stats["mean"] < 0.05
                        and one_c_mean is not None and one_c_mean >= 0.05)}


# ---------------------------------------------------------------------- targets
def active_targets(study: dict) -> list[tuple[str, bool, str]]:
    """Return the study's targets on ``study`` as ``(statement, met, measured)``."""
    out = []
    stf = study.get("strokes_to_floor")
    text = ("active strokes reach the one-stroke error floor with at most half the strokes "
            "random strokes need, counted per run over every object and seed")
    if stf:
        n, reached, failed = stf["runs"], stf["reached"], stf["failed"]
        out.append((text, bool(stf["met"]),
                    f"active {_f(stf['active_mean'], 2)}, random {_f(stf['random_mean'], 2)} "
                    f"strokes (ratio {_f(stf['ratio_of_means'], 2)}; medians "
                    f"{_f(stf['active_median'], 1)} / {_f(stf['random_median'], 1)}) over "
                    f"{n['active']} / {n['random']} runs on {len(study['objects'])} object(s); "
                    f"reached within the budget {reached['active']} / {reached['random']}, "
                    f"failed runs {failed['active']} / {failed['random']} (counted as never); "
                    f"tolerance {study.get('tolerance', 0.01):g}, budget {study['budget']} "
                    f"(budget + 1 = never reached)"))
    else:
        out.append((text, False, "not measured (no object in the estimation study)"))
    text = ("cork trivet: two or three active strokes bring the unexplored MAE under 0.05, "
            "where one stroke cannot")
    ct = study.get("cork_trivet")
    if ct:
        one_c = finite_stats(ct["one_stroke_colour_only_unexplored_mae"])["mean"]
        one = finite_stats(ct["one_stroke_unexplored_mae"])["mean"]
        n = len(ct["best_of_2_3_per_run"])
        out.append((text, bool(ct["met"]),
                    f"best of 2-3 active strokes per run, mean {_f(ct['best_of_2_3_active'])} "
                    f"({ct['runs_under_target']} of {n} runs under 0.05); one library stroke "
                    f"{_f(one)} (colour only {_f(one_c)})"))
    else:
        out.append((text, False, "not measured (cork_trivet not in the estimation study)"))
    return out


def _f(v, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


# ---------------------------------------------------------------------- figures
def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _arr(v) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in (v or [])], dtype=float)


def _plot_object(name: str, s: dict, budget: int, path: str) -> None:
    fig = _figure(6.4, 2.7)
    x = np.arange(1, budget + 1)
    for j, (key, ylabel, floor) in enumerate(
            (("error", "MAE, all object points", s.get("floor_error")),
             ("within_2sd", "within 2 SD fraction", s.get("floor_within_2sd")))):
        ax = fig.add_subplot(1, 2, j + 1)
        for method in METHODS:
            mean = _arr(s.get(f"{method}_{key}"))
            if not len(mean) or not np.isfinite(mean).any():
                continue
            n = min(len(mean), budget)
            lo, hi = _arr(s.get(f"{method}_{key}_min")), _arr(s.get(f"{method}_{key}_max"))
            if len(lo) >= n and len(hi) >= n:
                ax.fill_between(x[:n], lo[:n], hi[:n], color=_COLOURS[method], alpha=0.2,
                                lw=0)
            failed = len(s.get(f"{method}_failed", []))
            ax.plot(x[:n], mean[:n], "o-", color=_COLOURS[method], lw=1.5, ms=3,
                    label=f"{method} ({s.get(f'{method}_runs', '?')} runs, {failed} failed)")
        if floor is not None:
            ax.axhline(floor, color=_COLOURS["floor"], ls="--", lw=1, label="one stroke")
        ax.set_xlabel("strokes")
        ax.set_ylabel(ylabel, fontsize=8)
        ax.set_xticks(x)
        if key == "within_2sd":
            ax.set_ylim(0, 1.02)
        else:
            ax.set_ylim(bottom=0)
        ax.tick_params(labelsize=7)
        if j == 0:
            ax.legend(fontsize=6)
    fig.suptitle(name.replace("_", " "), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)


def _plot_strokes_to_floor(study: dict, path: str) -> None:
    """Per object: the mean over runs of strokes to the floor, min-max over runs."""
    names = list(study["objects"])
    budget = study["budget"]
    fig = _figure(max(4.5, 0.45 * len(names) + 2), 3.0)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(names))
    for j, method in enumerate(METHODS):
        sums = [study["objects"][n]["summary"] for n in names]
        v = _arr([s[f"{method}_strokes_to_floor"] for s in sums])
        lo = _arr([s[f"{method}_strokes_to_floor_min"] for s in sums])
        hi = _arr([s[f"{method}_strokes_to_floor_max"] for s in sums])
        xs = x + (j - 0.5) * 0.38
        ax.bar(xs, np.nan_to_num(v), 0.38, color=_COLOURS[method], label=method)
        ax.errorbar(xs, np.nan_to_num(v), yerr=[np.nan_to_num(v - lo), np.nan_to_num(hi - v)],
                    fmt="none", ecolor="k", elinewidth=0.7, capsize=2)
    ax.axhline(budget + 0.5, color="k", ls=":", lw=1)
    ax.set_xticks(x)
    ax.set_xticklabels([n.replace("_", " ") for n in names], rotation=35, ha="right",
                       fontsize=7)
    ax.set_ylabel("strokes to one-stroke floor (per run)", fontsize=8)
    ax.set_ylim(0, budget + 1.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def _plot_grasps(grasps: dict, path: str) -> None:
    names = list(grasps)
    fig = _figure(max(4.0, 1.2 * len(names) + 2), 3.0)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(names))
    for j, (mode, colour) in enumerate((("one_stroke", "#1f77b4"),
                                        ("explore_to_grasp", "#2ca02c"))):
        rates, labels = [], []
        for n in names:
            c = grasps[n].get(mode, {"success": 0, "trials": 0})
            rates.append(c["success"] / c["trials"] if c["trials"] else 0.0)
            labels.append(f"{c['success']}/{c['trials']}")
        xs = x + (j - 0.5) * 0.38
        ax.bar(xs, rates, 0.38, color=colour, label=mode.replace("_", "-"))
        for xi, r, lab in zip(xs, rates, labels, strict=True):
            ax.text(xi, r + 0.02, lab, ha="center", fontsize=7)
    ax.set_xticks(x)
    ax.set_xticklabels([n.replace("_", " ") for n in names], fontsize=8)
    ax.set_ylim(0, 1.15)
    ax.set_ylabel("success rate (rotate-and-hold)", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def write_active_section(study: dict, out_dir) -> list[tuple[str, str]]:
    """Draw the study's figures into ``out_dir``; return ``[(png path, caption)]``.

    One PNG per object (MAE over all object points and within-2-SD fraction against
    the number of strokes, active vs random: mean over runs, min-max band; the
    one-stroke floor dashed), one of strokes-to-floor per object (mean over runs,
    min-max), and one of grasp success, explore-to-grasp vs one stroke (when the
    study has grasps).
    """
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    budget = int(study["budget"])
    seeds = study.get("seeds")
    items: list[tuple[str, str]] = []
    for name, data in study.get("objects", {}).items():
        s = data["summary"]
        png = os.path.join(out_dir, f"active_{name}.png")
        _plot_object(name, s, budget, png)
        ae, re_ = _arr(s.get("active_error")), _arr(s.get("random_error"))
        fails = "; ".join(f"{m} seed {f['seed']} failed: {f['reason']}"
                          for m in METHODS for f in s.get(f"{m}_failed", []))
        items.append((png, (
            f"{name.replace('_', ' ')}: MAE over all object points and within-2-SD fraction "
            f"after 1..{budget} strokes, active vs random straight strokes, mean over runs of "
            f"{seeds} seeds (band: min-max; a run that stopped early or failed has no value "
            f"there); dashed: one library stroke (MAE {_f(s.get('floor_error'))}). After "
            f"{budget} strokes: active {_f(_last(ae))}, random {_f(_last(re_))}; strokes to "
            f"floor per run, mean: active {_f(s['active_strokes_to_floor'], 2)}, random "
            f"{_f(s['random_strokes_to_floor'], 2)}." + (f" {fails}." if fails else ""))))
    if study.get("objects"):
        png = os.path.join(out_dir, "active_strokes_to_floor.png")
        _plot_strokes_to_floor(study, png)
        stf = study.get("strokes_to_floor", {})
        items.append((png, (
            f"Strokes until a run's error is within {study.get('tolerance', 0.01):g} of its "
            f"seed's one-stroke floor, mean over runs per object with min-max (dotted: never "
            f"within the budget of {budget}; failed runs count as never); over every run "
            f"active {_f(stf.get('active_mean'), 2)}, random {_f(stf.get('random_mean'), 2)}, "
            f"ratio {_f(stf.get('ratio_of_means'), 2)}.")))
    grasps = study.get("grasps")
    if grasps:
        png = os.path.join(out_dir, "active_grasp_success.png")
        _plot_grasps(grasps, png)
        desc = "; ".join(
            f"{n.replace('_', ' ')} {g['one_stroke']['success']}/{g['one_stroke']['trials']} vs "
            f"{g['explore_to_grasp']['success']}/{g['explore_to_grasp']['trials']} "
            f"(not planned {g['one_stroke']['not_planned']} / "
            f"{g['explore_to_grasp']['not_planned']}, strokes {g['strokes']})"
            for n, g in grasps.items())
        items.append((png, (
            f"Rotate-and-hold success of the top lcb:2 grasps, one library stroke vs "
            f"explore-to-grasp (budget {budget}), {seeds} seed(s), five trials asked per seed "
            f"(a grasp not planned or a failed run counts as a failed trial): {desc}.")))
    return items


def _last(a: np.ndarray) -> float | None:
    return float(a[-1]) if len(a) and np.isfinite(a[-1]) else None
