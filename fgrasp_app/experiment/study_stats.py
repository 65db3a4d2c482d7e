"""Statistics of the studies: per run first, then over runs; every failure counted.

Rules every study follows:
- a run that failed (an exception, or no stroke could be run) is kept, with its
  reason, and counts as a failure in every mean and rate it belongs to (in
  strokes-to-floor it never reaches the floor: ``budget + 1``);
- a value a run does not have (it stopped early, or failed) stays missing (NaN
  inside, ``None`` in JSON): nothing is carried forward or filled in;
- per-run figures (strokes to the floor, best error of a stroke range) are taken on
  each run before anything is averaged; curves are per-stroke statistics over the
  runs that have a value there, with that count beside them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["finite_stats", "curve_stats", "run_values", "strokes_to", "strokes_to_floor_runs",
           "jsonable", "NEVER_REASON"]

#: Reason recorded for a run that ran but never came within the tolerance.
NEVER_REASON = "not within the tolerance in the budget"


def jsonable(a) -> list:
    """Return ``a`` as a list of floats with NaN / inf as None."""
    return [None if x is None or not np.isfinite(x) else float(x)
            for x in np.asarray(a, dtype=float).reshape(-1)]


def finite_stats(values) -> dict:
    """Return ``{"mean", "median", "min", "max", "sd", "n"}`` over the finite values
    (statistics None when there are none; ``sd`` None below two values)."""
    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"mean": None, "median": None, "min": None, "max": None, "sd": None, "n": 0}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "min": float(v.min()),
            "max": float(v.max()), "sd": float(v.std(ddof=1)) if len(v) > 1 else None,
            "n": int(len(v))}


def curve_stats(matrix: np.ndarray) -> dict:
    """Return per-column ``mean``, ``median``, ``min``, ``max`` (lists, None where no run
    has a value) and ``n`` (runs with a value) of a ``(runs, strokes)`` matrix."""
    m = np.asarray(matrix, dtype=float)
    m = m[None] if m.ndim == 1 else m
    cols = [finite_stats(m[:, j]) for j in range(m.shape[1])]
    return {k: [c[k] for c in cols] for k in ("mean", "median", "min", "max", "n")}


def run_values(rows, method: str, budget: int, key: str) -> np.ndarray:
    """Return the ``(len(rows), budget)`` values of ``key`` after 1..budget strokes, one
    row per run of ``method``: NaN after a run stopped early and for a failed run."""
    out = np.full((len(rows), budget), np.nan)
    for i, r in enumerate(rows):
        for j, p in enumerate((r.get(method) or {}).get("per_stroke") or []):
            if j < budget and p.get(key) is not None:
                out[i, j] = p[key]
    return out


def strokes_to(values, target: float) -> tuple[int, bool]:
    """Return the first stroke count whose value is ``<= target`` and False, or
    ``(len(values) + 1, True)`` when none is (censored; NaN never reaches)."""
    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    with np.errstate(invalid="ignore"):
        hit = np.flatnonzero(v <= target)
    return (int(hit[0]) + 1, False) if len(hit) else (len(v) + 1, True)


def strokes_to_floor_runs(rows, method: str, budget: int, tolerance: float,
                          key: str = "error") -> list[dict]:
    """Return, per run of ``method``, strokes until its error is within ``tolerance`` of
    its own seed's one-stroke floor: ``{"seed", "strokes", "reached", "reason"}``.

    A run that failed or stopped before reaching the floor counts ``budget + 1`` with
    the reason (its error, its stop reason, or :data:`NEVER_REASON`). A failed run
    counts so even on a seed without a floor (the capture or the reference stroke
    failed); a run that ran on such a seed is skipped: there is nothing to reach.
    """
    out = []
    for r in rows:
        floor = (r.get("one_stroke") or {}).get(key)
        run = r.get(method) or {}
        if floor is None:
            if "error" in run:
                out.append({"seed": r.get("seed"), "strokes": budget + 1, "reached": False,
                            "reason": run["error"]})
            continue
        per = run.get("per_stroke") or []
        n, censored = strokes_to([p.get(key) for p in per][:budget], floor + tolerance)
        reason = ""
        if censored:
            n = budget + 1
            reason = (run["error"] if "error" in run else
                      f"stopped after {len(per)} stroke(s): {run.get('stop_reason')}"
                      if len(per) < budget else NEVER_REASON)
        out.append({"seed": r.get("seed"), "strokes": int(n), "reached": not censored,
                    "reason": reason})
    return out
