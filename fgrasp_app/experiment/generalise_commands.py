"""``fgrasp experiment generalise -o DIR [--n 30] [--seed S] [--budget 2]``: the held-out
study of :mod:`fgrasp_app.experiment.generalise`, written as metrics.json and a report.

The ``experiment`` parser is shared (``which`` in paper, active, generalise);
:func:`add_arguments` adds this study's options to it.
"""

from __future__ import annotations

import json
import os
import warnings

from fgrasp_core.errors import InputError

__all__ = ["add_arguments", "run_generalise_command", "format_generalise_summary"]


def add_arguments(p) -> None:
    """Add the generalisation study's options to the ``experiment`` parser ``p``."""
    p.add_argument("--n", type=int, default=None,
                   help="generalise: generated objects (default 30); with --force, also "
                        "overwrite generated object files that differ")


def run_generalise_command(args) -> int:
    """Handle ``fgrasp experiment generalise``: run, write report.html and metrics.json."""
    from .generalise import DEFAULT_BUDGET, DEFAULT_N, SECTION, generalise_targets, run_generalise
    from .generalise_figures import write_generalise_section
    from .report import write_metrics, write_report

    n = DEFAULT_N if args.n is None else args.n
    budget = DEFAULT_BUDGET if getattr(args, "budget", None) is None else args.budget
    if not 1 <= n <= 1000:
        raise InputError(f"--n must be in [1, 1000] objects, got {n}", field="n", code="range")
    if not 1 <= budget <= 8:
        raise InputError(f"--budget must be in [1, 8] strokes, got {budget}", field="budget",
                         code="range")
    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}", field="seed", code="range")
    from fgrasp_core.fileio import check_output_dir, removing_new_dirs

    force = bool(getattr(args, "force", False))
    check_output_dir(args.out, force=force, option="-o")
    with removing_new_dirs(args.out):
        try:
            os.makedirs(args.out, exist_ok=True)
        except OSError as exc:
            raise InputError(f"-o: cannot create directory {args.out!r}: {exc}", field="out",
                             code="io") from None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            study = run_generalise(args.out, n=n, first_seed=args.seed, budget=budget,
                                   force=force)
    targets = generalise_targets(study)
    images = {SECTION: write_generalise_section(study, args.out)}
    s = study["summary"]
    metrics = {
        "description": (
            f"Generalisation: {n} generated objects (seeds {study['seeds'][0]}-"
            f"{study['seeds'][1] - 1}, {'held out' if study['held_out'] else 'NOT held out'}"
            f"), active exploration with {budget} strokes each in pybullet, scored against "
            f"the generated truth; {s['n_failed']} failed; {study['seconds_total']:.0f} s."),
        "generalise": study,
        "targets": [{"target": t, "met": bool(ok), "measured": m} for t, ok, m in targets]}
    write_metrics(metrics, args.out)
    metrics["report"] = write_report(args.out, metrics, images=images, targets=targets,
                                     tables={SECTION: _table(study)},
                                     title="generalisation to held-out generated objects")
    if args.json:
        print(json.dumps(metrics))
    else:
        print(format_generalise_summary(metrics))
    return 0


def _table(study: dict) -> tuple[list[str], list[list]]:
    b = study["budget"]
    rows = []
    for r in study["rows"]:
        if r.get("ok"):
            ps = r["strokes"]
            und = ", ".join(f"{u['sd_ratio']:.1f}" for u in r["untouched"]
                            if u["sd_ratio"] is not None)
            rows.append([r["name"], f"{r['kind']}: {r['shape']}",
                         " / ".join(f"{m:.2f}" for m in r["mu"]),
                         " / ".join(f"{p['mae_unexplored']:.3f}" for p in ps),
                         r["within_2sd"], und or None,
                         " ".join("side" if p["side"] else "top" for p in ps),
                         len(r["failed_strokes"]), r["seconds"]])
        else:
            rows.append([r.get("name", str(r["seed"])),
                         f"{r.get('kind', '?')}: {r.get('shape', '?')}",
                         " / ".join(f"{m:.2f}" for m in r.get("mu", [])),
                         f"FAILED at {r['stage']}", None, None, r["error"][:160], None,
                         r["seconds"]])
    return (["object", "shape", "true mu", f"unexplored MAE after 1..{b}", "within 2 SD",
             "SD ratio never-touched", "strokes", "refused", "seconds"], rows)


def format_generalise_summary(metrics: dict) -> str:
    """Return the short table printed at the end of ``fgrasp experiment generalise``."""
    study = metrics["generalise"]
    headers, rows = _table(study)
    lines = [f"{'object':<10} {'MAE 1..' + str(study['budget']):>16} {'in 2SD':>6}  shape"]
    for r in rows:
        w = "-" if r[4] is None else f"{r[4]:.2f}"
        lines.append(f"{r[0]:<10} {r[3]:>16} {w:>6}  {r[1]}")
    for t in metrics.get("targets", []):
        lines.append(f"[{'met' if t['met'] else 'NOT met'}] {t['target']}: {t['measured']}")
    lines.append(f"report: {metrics.get('report')}")
    return "\n".join(lines)
