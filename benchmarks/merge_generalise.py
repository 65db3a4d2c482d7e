"""Join the metrics of ``fgrasp experiment generalise`` runs over adjacent seed ranges.

Usage::

    .venv/bin/python benchmarks/merge_generalise.py OUT.json RUN_DIR [RUN_DIR ...]
        [--before RESULTS.json]

Each ``RUN_DIR`` holds the ``metrics.json`` of one run (a shard of the seeds, run side by
side on a loaded machine); their rows are joined in seed order and the study's
figures recomputed over all of them (:func:`fgrasp_app.experiment.generalise.summarise`,
every failure counted). With ``--before`` (an earlier study's results JSON), the same
figures of that study's rows of the same seeds are printed beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _study(path: str) -> dict:
    with open(path) as fh:
        d = json.load(fh)
    return d.get("generalise", d)


def sampled(rows: list[dict]) -> dict:
    """Return how many objects had every material touched by a stroke (failed runs count
    as not), and how many materials no stroke touched on the runs that ran."""
    ok = [r for r in rows if r.get("ok")]
    return {"objects_every_material_sampled": sum(all(m["touched"] for m in r["materials"])
                                                  for r in ok),
            "never_touched_materials": sum(not m["touched"] for r in ok
                                           for m in r["materials"]),
            "n_objects": len(rows)}


def figures(summary: dict, budget: int, rows: list[dict] | None = None) -> dict:
    """Return the figures the generalisation targets name, from a :func:`summarise` result
    (and, given the ``rows``, :func:`sampled`'s)."""
    m = summary[f"mae_unexplored_after_{budget}"]
    u = summary["untouched"]
    return {"median_mae_unexplored": m["median"], "p90_mae_unexplored": m["p90"],
            "within_2sd_mean": summary["within_2sd_mean"],
            "within_2sd_pooled_ok": summary["within_2sd_pooled_ok"],
            "n_failed": summary["n_failed"],
            "untouched_meeting_3x": f"{u['n_meeting']} of {len(u['ratios'])}",
            "untouched_min_ratio": u["min_ratio"],
            **({} if rows is None else sampled(rows))}


def main() -> int:
    from fgrasp_app.experiment.generalise import summarise

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out")
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--before")
    args = ap.parse_args()
    studies = [_study(os.path.join(r, "metrics.json")) for r in args.runs]
    budget = studies[0]["budget"]
    if any(s["budget"] != budget for s in studies):
        raise SystemExit("the runs differ in --budget")
    rows = sorted((r for s in studies for r in s["rows"]), key=lambda r: r["seed"])
    seeds = [r["seed"] for r in rows]
    if len(set(seeds)) != len(seeds):
        raise SystemExit("the runs overlap in seeds")
    out = {"runs": args.runs, "seeds": [seeds[0], seeds[-1] + 1], "budget": budget,
           "held_out": all(s["held_out"] for s in studies), "rows": rows,
           "summary": summarise(rows, budget),
           "seconds_total": sum(s["seconds_total"] for s in studies)}
    out["figures"] = figures(out["summary"], budget, rows)
    if args.before:
        b = _study(args.before)
        brows = [r for r in b["rows"] if r["seed"] in set(seeds)]
        if len(brows) == len(rows):
            out["before"] = {"file": args.before,
                             "figures": figures(summarise(brows, budget), budget, brows)}
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({"seeds": out["seeds"], "figures": out["figures"],
                      "before": out.get("before")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
