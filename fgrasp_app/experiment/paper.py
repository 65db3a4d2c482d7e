"""The paper's experiments on the object library: estimation table, repeatability,
grasp case study, and the report.

``run_paper(...)`` drives every object through :func:`runner.run_object`
against a grasp service, writes the PNGs, ``metrics.json`` and
``report.html`` into the output directory, and returns the metrics.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import replace

import numpy as np

from fgrasp_core.checks import InputError
from grasp_service.schema import ServiceError
from robot_bridge.objects.library import list_objects

from .figures import plot_repeatability, plot_success_rates
from .report import write_metrics, write_report
from .runner import ObjectRun, RunConfig, run_object

__all__ = ["run_paper", "QUICK_OBJECTS", "CASE_STUDY_OBJECTS", "evaluate_targets"]

#: The two objects of the paper's grasping case study.
CASE_STUDY_OBJECTS = ("black_cup", "yellow_mug")
#: ``--quick`` runs these.
QUICK_OBJECTS = CASE_STUDY_OBJECTS
#: Objects whose materials share one colour: vision cannot separate them, so the
#: paper expects (and the targets ask for) a high predicted variance there, not a low error.
SAME_COLOUR_OBJECTS = ("cork_trivet",)


def _progress(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="run", file=sys.stderr,
                disable=not sys.stderr.isatty())


def _object_metrics(run: ObjectRun, seconds: float) -> dict:
    m = run.score.to_dict()
    m["seconds"] = round(seconds, 3)
    m["stage_seconds"] = {k: round(v, 3) for k, v in run.stage_seconds.items()}
    m["materials_estimated"] = [{"mu": mat.get("mu"), "sd": mat.get("sd")}
                                for mat in run.summary.get("materials", [])]
    m["true_parts"] = [{"name": p.name, "material": p.material, "mu": p.mu}
                       for p in run.spec.parts]
    return m


#: Keys of an object's row when its run failed: every score missing (None).
_SCORE_KEYS = ("mae_explored", "mae_unexplored", "within_2sd", "sd_touched", "sd_untouched",
               "sd_untouched_over_touched", "materials_true", "materials_found",
               "materials_touched", "all_materials_touched", "n_points")


def _failed_metrics(failure: dict, seconds: float) -> dict:
    """Return the row of an object whose first run failed: scores missing, the reason."""
    return {**{k: None for k in _SCORE_KEYS}, "per_material": [], "failed": True,
            "error": f"{failure['error']}: {failure['message']}", "seed": failure["seed"],
            "seconds": round(seconds, 3), "stage_seconds": {}, "materials_estimated": [],
            "true_parts": []}


def _repeatability(runs: list[ObjectRun | None], seeds: list[int],
                   failures: list[dict]) -> dict:
    """Per material, the estimate of every run (None where the run failed or found no
    point of it), and their mean and SD over the runs that have one."""
    ok = [r for r in runs if r is not None]
    per_material = []
    truth = sorted({float(v) for v in ok[0].spec.mu}) if ok else []
    for value in truth:
        ests = [None if r is None else next(
            (pm["mu_est"] for pm in r.score.per_material if abs(pm["mu_true"] - value) < 1e-9
             and pm["mu_est"] is not None and np.isfinite(pm["mu_est"])), None) for r in runs]
        have = [e for e in ests if e is not None]
        per_material.append({"mu_true": value,
                             "mean": float(np.mean(have)) if have else None,
                             "sd": float(np.std(have)) if len(have) > 1 else None,
                             "n": len(have), "estimates": ests})
    return {"runs": len(runs), "runs_ok": len(ok), "seeds": seeds, "failed": failures,
            "per_material": per_material}


def evaluate_targets(metrics: dict, *, quick: bool) -> list[tuple[str, bool, str]]:
    """Return the experiment's targets as ``(statement, met, measured)``."""
    objs = metrics["objects"]
    out = []
    failed = sorted(n for n, m in objs.items() if m.get("failed"))
    note = (f"; {len(failed)} object(s) failed, counted as failures: {', '.join(failed)}"
            if failed else "")
    touched = {n: m for n, m in objs.items() if n not in SAME_COLOUR_OBJECTS
               and (m.get("failed") or m["all_materials_touched"])}
    # a missing unexplored MAE (a failed run, no unexplored point) fails the target
    over = {n: m["mae_unexplored"] for n, m in touched.items()
            if m["mae_unexplored"] is None or m["mae_unexplored"] > 0.05}
    values = [m["mae_unexplored"] for m in touched.values() if m["mae_unexplored"] is not None]
    out.append(("unexplored-surface MAE <= 0.05 on every object whose materials the stroke "
                "touched (same-colour objects are judged by their variance, below)",
                not over, f"worst {_f(max(values, default=None))} over {len(touched)} objects"
                + (f"; over or missing: {', '.join(f'{n} {_f(v)}' for n, v in over.items())}"
                   if over else "")))
    others = [m["sd_touched"] for n, m in objs.items()
              if n not in SAME_COLOUR_OBJECTS and m["sd_touched"] is not None]
    for name in SAME_COLOUR_OBJECTS:
        if name in objs:
            sd = objs[name]["sd_touched"]
            ref = float(np.median(others)) if others else None
            out.append((f"{name} (one colour, two frictions) flagged by a high predicted SD "
                        f"(>= 3x the median of the other objects)",
                        sd is not None and ref is not None and sd >= 3 * ref,
                        f"SD {_f(sd)} vs median {_f(ref)}; its MAE "
                        f"{_f(objs[name]['mae_unexplored'])}"))
    scored = [m for m in objs.values() if m["n_points"] and m["within_2sd"] is not None]
    pts = np.array([m["n_points"] for m in scored], dtype=float)
    w2 = np.array([m["within_2sd"] for m in scored], dtype=float)
    overall = float((pts * w2).sum() / pts.sum()) if pts.sum() else None
    metrics["within_2sd_overall"] = overall
    out.append(("within-two-SD fraction >= 0.9 overall",
                overall is not None and overall >= 0.9 and not failed, f"{_f(overall)}{note}"))
    ratios = [m["sd_untouched_over_touched"] for m in objs.values()
              if m["sd_untouched_over_touched"] is not None]
    out.append(("materials the stroke never touched are flagged by a higher predicted SD",
                bool(ratios) and float(np.median(ratios)) > 1.0 and not failed,
                f"median SD untouched / touched {_f(np.median(ratios) if ratios else None, 2)} "
                f"over {len(ratios)} objects{note}"))
    for name in CASE_STUDY_OBJECTS:
        if name not in objs:
            continue
        study = metrics.get("grasp_study", {}).get(name)
        none = {"success": 0, "trials": 0, "requested": 0}
        est = (study or {}).get("estimated", none)
        low = (study or {}).get("uniform_low_side", none)
        why = "" if study else " (no grasp study: the run failed)"
        out.append((f"{name}: estimated-friction top five succeed >= 4 of 5",
                    est["trials"] >= 5 and est["success"] >= 4,
                    f"{est['success']}/{est['trials']}{why}"))
        out.append((f"{name}: uniform low-friction-side five succeed <= 1 of 5",
                    low["trials"] >= 5 and low["success"] <= 1,
                    f"{low['success']}/{low['trials']}{why}"))
    limit = 180 if quick else 1200
    out.append((f"{'--quick' if quick else 'full run'} within {limit // 60} minutes",
                metrics["seconds_total"] <= limit, f"{metrics['seconds_total']:.0f} s"))
    return out


def run_paper(client, backend_factory, out_dir: str, *, objects=None, seed: int = 0,
              runs: int = 5, quick: bool = False, grasp_objects=None,
              config: RunConfig | None = None) -> dict:
    """Run the experiments and write the report; return the metrics.

    Parameters
    ----------
    client : GraspClient
    backend_factory : callable
        ``backend_factory(name, seed) -> RobotBackend``.
    out_dir : str
        Created when missing; existing report files in it are replaced.
    objects : sequence of str, optional
        Default: every library object (``--quick``: the case-study pair).
    seed : int
        Run ``i`` of an object uses ``seed + i``.
    runs : int
        Repetitions per object for repeatability (the first also does grasps).
    grasp_objects : sequence of str, optional
        Objects that get the grasp case study (default: all that run).
    """
    t_all = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    names = list(objects) if objects else list(QUICK_OBJECTS if quick else list_objects())
    grasp_set = set(names if grasp_objects is None else grasp_objects)
    base = config or RunConfig()
    metrics: dict = {"description": "", "objects": {}, "repeatability": {},
                     "grasp_study": {}, "failures": {}, "uniform_mu": {}}
    images: dict[str, list] = {"Friction and uncertainty maps (figure 4 style)": [],
                               "Repeatability (figure 5 style)": [],
                               "Grasps, uniform vs estimated (figure 6 style)": [],
                               "Grasp success": []}
    bar = _progress(len(names) * runs, "experiment")
    for name in names:
        t_obj = time.perf_counter()
        done: list[ObjectRun | None] = []
        failures: list[dict] = []
        for i in range(runs):
            cfg = replace(base, seed=seed + i, grasps=(i == 0 and name in grasp_set))
            label = f"{name} seed {cfg.seed}"
            try:
                done.append(run_object(name, client, backend_factory, cfg,
                                       on_stage=lambda st, label=label: bar.set_postfix_str(
                                           f"{label}: {st}", refresh=True)))
            except (InputError, ServiceError, RuntimeError) as exc:
                # One object that cannot be run (a stroke that missed, a busy
                # service) is reported and counted, not allowed to end the experiment.
                failures.append({"seed": seed + i, "error": type(exc).__name__,
                                 "message": str(exc)})
                done.append(None)
                bar.write(f"{name} (seed {seed + i}): {type(exc).__name__}: {exc}",
                          file=sys.stderr)
            bar.update(1)
        if failures:
            metrics.setdefault("errors", {})[name] = failures
        ok = [r for r in done if r is not None]
        key = ok[0].name if ok else name
        # the object's row is its first run's, whatever the others did: a failed first
        # run is a failed row (scores missing), never replaced by a later seed's
        first = done[0]
        seconds = time.perf_counter() - t_obj
        metrics["objects"][key] = (_object_metrics(first, seconds) if first is not None
                                   else _failed_metrics(failures[0], seconds))
        metrics["repeatability"][key] = _repeatability(done, [seed + i for i in range(runs)],
                                                       failures)
        if ok:
            _write_object_figures(ok[0], ok, out_dir, images)
        if first is not None and first.plans:
            metrics["grasp_study"][key] = first.study()
            metrics["failures"][key] = first.failures()
            metrics["uniform_mu"][key] = first.uniform_mu
            metrics.setdefault("plans", {})[key] = first.plan_summaries
        bar.write(_row(first) if first is not None else f"{key}: first run failed: "
                  f"{failures[0]['error']}: {failures[0]['message']}", file=sys.stderr)
    bar.close()
    if metrics["grasp_study"]:
        png = os.path.join(out_dir, "grasp_success.png")
        plot_success_rates(metrics["grasp_study"], png)
        images["Grasp success"].append((png, "Rotate-and-hold success per mode"))
    metrics["mesh_options"] = dict(base.mesh_options)
    metrics["seconds_total"] = round(time.perf_counter() - t_all, 2)
    metrics["description"] = (
        f"{len(names)} objects, {runs} run(s) each from seed {seed}; "
        f"grasp study on {', '.join(sorted(grasp_set & set(metrics['grasp_study'])))} "
        f"({base.n_candidates} candidates per mode, top {base.top} executed, meshes "
        f"{_meshing(base.mesh_options)}); "
        f"{metrics['seconds_total']:.0f} s in all.")
    targets = evaluate_targets(metrics, quick=quick)
    metrics["targets"] = [{"target": t, "met": bool(ok), "measured": m}
                          for t, ok, m in targets]
    write_metrics(metrics, out_dir)
    metrics["report"] = write_report(out_dir, metrics, images=images, targets=targets)
    return metrics


def _f(v, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _meshing(options: dict) -> str:
    """Return how the grasp study's meshes were made, for the report's description."""
    if not options:
        return "by the fast defaults"
    return "with " + ", ".join(f"{k}={v}" for k, v in sorted(options.items()))


def _row(run: ObjectRun) -> str:
    s = run.score
    study = " ".join(f"{k}={v['success']}/{v['trials']}" for k, v in run.study().items())
    mae_u = "-" if not np.isfinite(s.mae_unexplored) else f"{s.mae_unexplored:.3f}"
    return (f"{run.name}: materials {s.materials_true}/{s.materials_found}, "
            f"MAE unexplored {mae_u}, within 2 SD {s.within_2sd:.2f}  {study}")


def _write_object_figures(first: ObjectRun, runs: list[ObjectRun], out_dir: str,
                          images: dict) -> None:
    from friction_model.plots import plot_friction_maps

    png = os.path.join(out_dir, f"{first.name}_maps.png")
    plot_friction_maps(first.estimated, first.trace, png, title=first.spec.title)
    images["Friction and uncertainty maps (figure 4 style)"].append(
        (png, f"{first.spec.title}: friction (red = high) and uncertainty (green = high), "
              f"stroke on top"))
    png = os.path.join(out_dir, f"{first.name}_density.png")
    plot_repeatability([r.estimated.region_summary().mu for r in runs], first.spec.mu, png,
                       title=f"{first.spec.title}: {len(runs)} runs")
    images["Repeatability (figure 5 style)"].append(
        (png, f"{first.spec.title}: regions per estimated friction, one curve per run; "
              f"dotted: true values"))
    if first.mesh is not None and first.plans:
        from grasp_service.plots import plot_grasps

        png = os.path.join(out_dir, f"{first.name}_grasps.png")
        uniform = ("uniform: no guess" if first.uniform_mu is None
                   else f"uniform:{first.uniform_mu:.2f}")
        panels = {uniform: first.plans.get("uniform", []),
                  "estimated": first.plans.get("estimated", [])}
        plot_grasps(first.mesh, panels, png)
        images["Grasps, uniform vs estimated (figure 6 style)"].append(
            (png, f"{first.spec.title}: top grasps with friction cones, uniform vs estimated"))
