"""``fgrasp experiment grasps``: the grasp study (hold-margin calibration and the fair
comparison of rankings), written as metrics.json and report.html."""

from __future__ import annotations

import json
import os
import sys

from fgrasp_core.errors import InputError

__all__ = ["add_arguments", "run_grasps", "format_grasp_summary", "write_grasp_report"]

_QUICK_SEEDS, _QUICK_CALIBRATION = 1, 20


def add_arguments(p) -> None:
    """Add the grasp study's options to the ``experiment`` parser ``p``."""
    p.add_argument("--calibration", type=int, default=None,
                   help="grasps study: stratified calibration trials per object and seed "
                        "(default 8; --quick 20)")


def run_grasps(args) -> int:
    """Handle ``fgrasp experiment grasps``: run the study against a local (or ``--remote``)
    service, write ``--out``/metrics.json and report.html, print a summary."""
    import warnings

    from fgrasp_core.fileio import check_output_dir, removing_new_dirs
    from robot_bridge.objects.library import list_objects
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    from .grasp_study import QUICK_OBJECTS, StudyConfig, run_grasp_study

    check_output_dir(args.out, force=bool(getattr(args, "force", False)), option="-o")
    quick = bool(getattr(args, "quick", False))
    seeds = args.seeds if getattr(args, "seeds", None) is not None else \
        (_QUICK_SEEDS if quick else 5)
    calibration = args.calibration if args.calibration is not None else \
        (_QUICK_CALIBRATION if quick else 8)
    if not 1 <= seeds <= 20:
        raise InputError(f"--seeds must be in [1, 20], got {seeds}", field="seeds", code="range")
    if not 0 <= calibration <= 200:
        raise InputError(f"--calibration must be in [0, 200], got {calibration}",
                         field="calibration", code="range")
    objects = list(args.objects) if args.objects else \
        list(QUICK_OBJECTS if quick else list_objects())
    known = set(list_objects())
    for name in objects:
        if name not in known and not name.endswith(".json"):
            raise InputError(f"--objects: unknown object {name!r}; known: "
                             f"{', '.join(sorted(known))}", field="objects", code="missing")
    config = StudyConfig(seeds=seeds, n_candidates=args.candidates, top=args.top,
                         calibration=calibration)

    def backend(name, seed):
        return PybulletBackend(name, seed=seed)

    from .commands import study_service

    ctx = study_service(args)
    with removing_new_dirs(args.out):  # a run that fails before writing leaves no folder
        try:
            os.makedirs(args.out, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--out: cannot create directory {args.out!r}: {exc}",
                             field="out", code="io") from None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with ctx as client:
                metrics = run_grasp_study(client, backend, objects, config,
                                          progress=sys.stderr.isatty() or not args.json,
                                          finger_mus=(0.3,) if quick else (0.3, 0.6),
                                          finger_patch=not quick,
                                          journal=os.path.join(args.out, "runs.jsonl"))
    metrics["report"] = write_grasp_report(metrics, args.out, quick=quick, objects=objects)
    if args.json:
        print(json.dumps(metrics))
    else:
        print(format_grasp_summary(metrics))
    return 0


def write_grasp_report(metrics: dict, out_dir: str, *, quick: bool, objects) -> str:
    """Write the figures, ``metrics.json`` and ``report.html`` of a study; return the
    report's path (``metrics`` gains ``targets`` and ``description``)."""
    from .grasp_figures import plot_ranking_success, plot_reliability, plot_roc
    from .grasp_study import SANITY, study_targets
    from .report import write_metrics, write_report

    cfg = metrics["config"]
    labels = [*metrics["success"]]
    metrics["description"] = (
        f"Grasps that hold, in pybullet: {len(objects)} object(s) x {cfg['seeds']} seed(s); "
        f"per run "
        f"{cfg['calibration']} grasps sampled over the whole Ferrari-Canny range of the "
        f"'estimated' plan (calibration) and the top {cfg['top']} of each ranking "
        f"({', '.join(lab for lab in labels if lab != SANITY)}; '{SANITY}' is the paper's "
        f"ground-truth low-side pick, a sanity check built to fail). Masses: the objects' "
        f"(weighed); centre of mass: the mesh's. The hold model's finger "
        f"(torsion radius {cfg['torsion_radius']}, pad half-size {cfg['patch_radius']} m, "
        f"torsion levers {cfg.get('torsion_model') or 'uniform'}) was "
        f"identified on generated objects first; p_hold_soft is the default soft point "
        f"finger. {metrics['trials']} calibration trials, "
        f"{metrics['trials_all']} distinct trials in all, {len(metrics['failed_runs'])} "
        f"failed run(s); {metrics['seconds_total']:.0f} s.")
    targets = study_targets(metrics, quick=quick)
    metrics["targets"] = [{"target": t, "met": bool(ok), "measured": m} for t, ok, m in targets]
    write_metrics(metrics, out_dir)  # first: a figure that fails must not lose the study
    images = {"Calibration": [], "Comparison": []}
    if metrics["calibration_trials"]:
        png = os.path.join(out_dir, "reliability.png")
        plot_reliability(metrics["reliability"], png)
        images["Calibration"].append((png, "Observed success against predicted p_hold "
                                           "(bins of 0.2, Wilson 95 % intervals)"))
        png = os.path.join(out_dir, "roc.png")
        plot_roc(metrics["calibration_trials"], png)
        images["Calibration"].append((png, "ROC of p_hold, hold and Ferrari-Canny quality"))
    png = os.path.join(out_dir, "ranking_success.png")
    plot_ranking_success(metrics["per_object"], labels, png)
    images["Comparison"].append((png, f"Success of each ranking's top {cfg['top']} per object "
                                      f"(all seeds); {SANITY}: sanity check"))
    write_metrics(metrics, out_dir)
    return write_report(out_dir, metrics, images=images, targets=targets,
                        title="grasps that hold", tables=_tables(metrics, labels))


def _cell(c: dict) -> str:
    if not c["trials"]:
        return "-"
    lo, hi = c["ci95"]
    return f"{c['success']}/{c['trials']} [{lo:.2f}, {hi:.2f}]"


def _tables(metrics: dict, labels: list[str]) -> dict:
    auc, reach, hand = metrics["auc"], metrics["auc_reachable"], metrics["auc_in_hand"]
    names = {"p_hold": "p_hold (identified finger)",
             "p_hold_ranking": "p_hold, ties broken by hold (the p_hold ranking's order)",
             "hold": "hold (identified finger)",
             "p_hold_soft": "p_hold (soft point finger, r_c 5 mm)",
             "hold_soft": "hold (soft point finger)", "ferrari_canny": "Ferrari-Canny L1"}
    tables = {"AUC over the calibration trials": (
        ["score", "AUC, all trials", "unreachable left out",
         "only trials that closed on the object", "trials (held / dropped)"],
        [[names[k], auc.get(k), reach.get(k), hand.get(k),
          f"{auc['n_success']} / {auc['n_fail']}"] for k in names if k in auc])}
    rows = [[name, o["runs"], o["runs_without_grasp"], o["mass_kg"],
             _cell(o["calibration"]), o["auc"]["p_hold"], o["auc"]["ferrari_canny"]]
            + [_cell(o["success"][lab]) for lab in labels]
            for name, o in metrics["per_object"].items()]
    rows.append(["all", "", "", "", "", auc["p_hold"], auc["ferrari_canny"]]
                + [_cell(metrics["success"][lab]) for lab in labels])
    tables["Success per object and ranking (k/n, Wilson 95 %)"] = (
        ["object", "runs", "runs without grasp", "mass (kg)", "calibration",
         "AUC p_hold", "AUC F-C"] + labels, rows)
    tables["Reliability of p_hold"] = (
        ["p_hold bin", "trials", "mean predicted", "observed", "95 % interval"],
        [[f"[{b['lo']:.1f}, {b['hi']:.1f}]", b["n"], b["mean_predicted"], b["observed"],
          f"[{b['ci95'][0]:.2f}, {b['ci95'][1]:.2f}]"] for b in metrics["reliability"]])
    fc = metrics.get("finger_check")
    if fc:
        rows = [[f"torsion bar, mu {e['mu']:g}: offset of the weight from the grasp (m)",
                 e["critical_offset_sim_m"], e["critical_offset_model_m"],
                 e.get("fitted_torsion_radius_m")] for e in fc["torsion"]]
        t = fc["tilt"]
        rows.append([f"tub pinched at its wall, mu {t['mu']:g}: mass (kg)",
                     t["critical_mass_sim_kg"], t["critical_mass_model_kg"],
                     t["fitted_patch_radius_m"]])
        tables["The simulator's finger against the hold model (generated objects)"] = (
            ["check", "critical value, trial", "critical value, soft point finger",
             "fitted finger parameter (m)"], rows)
        if fc.get("patch"):
            pc = fc["patch"]
            tables["Torsion where the pad does not lie flat (generated objects, offset in m)"] = (
                ["shape", "critical offset, trial", "uniform lever", "patch model",
                 "levers (m)"],
                [[f"cylinder, radius {c['radius_m']:g} m" if c["family"] == "cylinder" else
                  f"bar, pad over a {c['strip_height_m']:g} m strip of its face",
                  c["critical_offset_sim_m"], c["critical_offset_uniform_m"],
                  c["critical_offset_patch_m"], ", ".join(f"{v:.4f}" for v in c["levers_m"])]
                 for c in pc["cases"]])
    if metrics["failed_runs"]:
        tables["Runs that failed"] = (["object", "seed", "error", "message"],
                                      [[f["object"], f["seed"], f["error"], f["message"]]
                                       for f in metrics["failed_runs"]])
    return tables


def format_grasp_summary(metrics: dict) -> str:
    """Return the table printed at the end of ``fgrasp experiment grasps``."""
    labels = [*metrics["success"]]
    auc = metrics["auc"]

    def f(v):
        return "  -  " if v is None else f"{v:.3f}"

    lines = [f"AUC over {metrics['trials']} calibration trials: p_hold {f(auc['p_hold'])}, "
             f"hold {f(auc['hold'])}, Ferrari-Canny {f(auc['ferrari_canny'])}; p_hold ties "
             f"broken by hold {f(auc.get('p_hold_ranking'))}, trials with p_hold 0 or 1: "
             f"{f(auc.get('p_hold_decided'))}",
             f"{'object':<20} " + " ".join(f"{lab:>14}" for lab in labels)]
    for name, o in metrics["per_object"].items():
        lines.append(f"{name:<20} " + " ".join(
            f"{o['success'][lab]['success']:>7}/{o['success'][lab]['trials']:<6}"
            for lab in labels))
    lines.append(f"{'all':<20} " + " ".join(
        f"{metrics['success'][lab]['success']:>7}/{metrics['success'][lab]['trials']:<6}"
        for lab in labels))
    for t in metrics.get("targets", []):
        lines.append(f"[{'met' if t['met'] else 'NOT met'}] {t['target']}: {t['measured']}")
    lines.append(f"report: {metrics.get('report')}")
    return "\n".join(lines)
