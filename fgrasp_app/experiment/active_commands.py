"""``fgrasp experiment active``: the active-exploration study (active vs random strokes,
explore-to-grasp vs one stroke) in pybullet, written as a section of the experiment report.

The report (``report.html``, ``metrics.json`` with ``"partial": true``) is rewritten
after each object, so a run that is stopped or still going shows what it has measured.

The ``experiment`` sub-command is one parser (``which`` in ``paper``, ``active``, ...),
defined by :mod:`fgrasp_app.experiment.commands`; :func:`add_arguments` adds this study's
options to it and :func:`run_active` handles ``which == "active"``.
"""

from __future__ import annotations

import json
import os
import sys

from fgrasp_core.errors import InputError

__all__ = ["add_arguments", "run_active", "format_active_summary",
           "format_study_table",
           "QUICK_OBJECTS", "QUICK_GRASP_OBJECTS"]

#: ``--quick`` estimation objects: the cork trivet (the target's object) and the hammer.
QUICK_OBJECTS = ("cork_trivet", "hammer")
#: ``--quick`` grasp-study objects.
QUICK_GRASP_OBJECTS = ("hammer",)
_QUICK_SEEDS, _QUICK_BUDGET = 2, 3


def add_arguments(p) -> None:
    """Add the active study's options to the ``experiment`` parser ``p``."""
    p.add_argument("--seeds", type=int, default=None,
                   help="active and grasps studies: seeds per object and method (default 5; "
                        "--quick 2, grasps --quick 1)")
    p.add_argument("--budget", type=int, default=None,
                   help="active study: strokes per run (default 4; --quick 3)")
    p.add_argument("--grasp-objects", nargs="+", default=None,
                   help="active study: objects of the explore-to-grasp study (default "
                        "cork_trivet brush hammer; --quick hammer)")
    p.add_argument("--tolerance", type=float, default=0.01,
                   help="active study: error within this of the one-stroke floor counts "
                        "as reached")


def _check_objects(names, field: str) -> None:
    from robot_bridge.objects.library import list_objects

    known = set(list_objects())
    for name in names:
        if name not in known and not name.endswith(".json"):
            raise InputError(f"--{field.replace('_', '-')}: unknown object {name!r}; known: "
                             f"{', '.join(sorted(known))}", field=field, code="missing")


def run_active(args) -> int:
    """Handle ``fgrasp experiment active``: run the study, write report.html and
    metrics.json into ``--out`` (a partial one after each object); print a summary
    with the run's duration (or metrics.json with ``--json``)."""
    import warnings

    from fgrasp_core.fileio import check_output_dir, removing_new_dirs
    from robot_bridge.objects.library import list_objects

    from .active_study import (
        GRASP_OBJECTS,
        SECTION,
        active_targets,
        run_active_study,
        write_active_section,
    )
    from .report import write_metrics, write_report

    check_output_dir(args.out, force=bool(getattr(args, "force", False)), option="-o")
    quick = bool(getattr(args, "quick", False))
    seeds = args.seeds if args.seeds is not None else (_QUICK_SEEDS if quick else 5)
    budget = args.budget if args.budget is not None else (_QUICK_BUDGET if quick else 4)
    if not 1 <= seeds <= 20:
        raise InputError(f"--seeds must be in [1, 20], got {seeds}", field="seeds",
                         code="range")
    if not 1 <= budget <= 32:
        raise InputError(f"--budget must be in [1, 32] strokes, got {budget}", field="budget",
                         code="range")
    objects = list(args.objects) if args.objects else \
        list(QUICK_OBJECTS if quick else list_objects())
    _check_objects(objects, "objects")
    if getattr(args, "no_grasps", False):
        grasp_objects: list = []
    elif args.grasp_objects:
        grasp_objects = list(args.grasp_objects)
        _check_objects(grasp_objects, "grasp_objects")
    else:
        grasp_objects = list(QUICK_GRASP_OBJECTS if quick else GRASP_OBJECTS)
    out_dir = args.out
    def report(study: dict) -> dict:
        """Write the report of ``study`` (complete or partial); return its metrics."""
        images = {SECTION: write_active_section(study, out_dir)}
        targets = active_targets(study)
        partial = bool(study.get("partial"))
        metrics = {"description": (
            f"{'PARTIAL (still running or stopped): ' if partial else ''}Active exploration "
            f"in pybullet: active vs random straight strokes on {len(study['objects'])} "
            f"object(s){' so far' if partial else ''}, {seeds} seed(s) each, budget {budget} "
            f"strokes; explore-to-grasp vs one stroke on "
            f"{', '.join(study.get('grasps', {})) or 'no object'}; "
            f"{study['seconds_total']:.0f} s {'so far' if partial else 'in all'}."),
            "partial": partial, "active_study": study,
            "targets": [{"target": t, "met": bool(ok), "measured": m} for t, ok, m in targets],
            "seconds_total": study["seconds_total"]}
        write_metrics(metrics, out_dir)
        metrics["report"] = write_report(out_dir, metrics, images=images, targets=targets,
                                         title="active haptic exploration"
                                         + (" (partial)" if partial else ""))
        return metrics

    with removing_new_dirs(out_dir):  # a run that fails before writing leaves no folder
        try:
            os.makedirs(out_dir, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--out: cannot create directory {out_dir!r}: {exc}",
                             field="out", code="io") from None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            study = run_active_study(objects, seeds=seeds, budget=budget,
                                     grasp_objects=grasp_objects, tolerance=args.tolerance,
                                     progress=sys.stderr.isatty() or not args.json,
                                     on_object=report)
    metrics = report(study)
    if args.json:
        print(json.dumps(metrics))
    else:
        print(format_active_summary(metrics))
    return 0


def format_study_table(study: dict) -> list[str]:
    """Return the lines of the study's table: per object the one-stroke floor (refined
    and colour only), the mean error over runs after each stroke active and random, and
    strokes to the floor per run (mean, and runs that reached it); then the grasp
    study's tallies (failed runs and grasps not planned counted as failed trials)."""
    b = study["budget"]

    def f(v, digits=3):
        return "  -  " if v is None else f"{v:.{digits}f}"

    lines = [f"{'object':<20} {'floor':>6} {'colour':>6} | active MAE after 1..{b} | "
             f"random MAE after 1..{b} | to floor A / R (reached/runs)"]
    for name, o in study["objects"].items():
        s = o["summary"]
        lines.append(f"{name:<20} {f(s['floor_error']):>6} {f(s['floor_error_colour_only']):>6} | "
                     f"{' '.join(f(x) for x in s['active_error'])} | "
                     f"{' '.join(f(x) for x in s['random_error'])} | "
                     f"{f(s['active_strokes_to_floor'], 2)} / {f(s['random_strokes_to_floor'], 2)}"
                     f" ({s['active_reached']}/{s['active_runs']}, "
                     f"{s['random_reached']}/{s['random_runs']})")
        for m in ("active", "random"):
            for fail in s.get(f"{m}_failed", []):
                lines.append(f"  {m} seed {fail['seed']} failed: {fail['reason']}")
    for name, g in study.get("grasps", {}).items():
        a, e = g["one_stroke"], g["explore_to_grasp"]
        lines.append(f"grasps {name}: one stroke {a['success']}/{a['trials']} "
                     f"({a['not_planned']} not planned, {len(a['failed_runs'])} failed runs), "
                     f"explore-to-grasp {e['success']}/{e['trials']} ({e['not_planned']} not "
                     f"planned, {len(e['failed_runs'])} failed runs; strokes {g['strokes']})")
    return lines


def format_active_summary(metrics: dict) -> str:
    """Return the short table printed at the end of ``fgrasp experiment active``."""
    lines = format_study_table(metrics["active_study"])
    for t in metrics.get("targets", []):
        lines.append(f"[{'met' if t['met'] else 'NOT met'}] {t['target']}: {t['measured']}")
    lines.append(f"report: {metrics.get('report')}")
    lines.append(f"took {metrics['seconds_total']:.0f} s")
    return "\n".join(lines)
