"""Statistics of the grasp study: Wilson intervals, ROC AUC, reliability bins, stratified picks."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wilson", "roc_auc", "roc_curve", "reliability_bins", "stratified_sample",
           "success_cell"]

_Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = _Z95) -> list[float]:
    """Return the Wilson score interval ``[lo, hi]`` of ``k`` successes in ``n`` trials
    (``[0, 1]`` when ``n == 0``)."""
    if n <= 0:
        return [0.0, 1.0]
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return [max(0.0, mid - half), min(1.0, mid + half)]


def success_cell(outcomes) -> dict:
    """Return ``{"success", "trials", "rate", "ci95"}`` of a sequence of booleans."""
    outcomes = [bool(o) for o in outcomes]
    k, n = sum(outcomes), len(outcomes)
    return {"success": k, "trials": n, "rate": (k / n) if n else None, "ci95": wilson(k, n)}


def roc_auc(scores, labels) -> float | None:
    """Return the area under the ROC curve of ``scores`` against boolean ``labels``
    (Mann-Whitney, ties counted half); None when one class is empty."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels, dtype=bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    from scipy.stats import rankdata

    r = rankdata(s)
    return float((r[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def roc_curve(scores, labels) -> tuple[np.ndarray, np.ndarray]:
    """Return false- and true-positive rates ``(fpr, tpr)`` over every threshold."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels, dtype=bool)
    order = np.argsort(-s, kind="stable")
    s, y = s[order], y[order]
    last = np.r_[np.flatnonzero(np.diff(s)), len(s) - 1] if len(s) else np.zeros(0, int)
    tp = np.cumsum(y)[last]
    fp = np.cumsum(~y)[last]
    tpr = np.r_[0.0, tp / max(1, y.sum())]
    fpr = np.r_[0.0, fp / max(1, (~y).sum())]
    return fpr, tpr


def reliability_bins(predicted, outcomes, edges=(0.0, 0.2, 0.4, 0.6, 0.8, 1.0)) -> list[dict]:
    """Return per bin of predicted probability: its range, count, mean prediction, observed
    success rate and Wilson interval (the last bin includes 1)."""
    p = np.asarray(predicted, dtype=np.float64)
    y = np.asarray(outcomes, dtype=bool)
    out = []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        sel = (p >= lo) & ((p <= hi) if i == len(edges) - 2 else (p < hi))
        n, k = int(sel.sum()), int(y[sel].sum())
        out.append({"lo": lo, "hi": hi, "n": n,
                    "mean_predicted": float(p[sel].mean()) if n else None,
                    "observed": k / n if n else None, "ci95": wilson(k, n)})
    return out


def stratified_sample(values, n: int, strata: int, rng: np.random.Generator) -> np.ndarray:
    """Return indices of about ``n`` items spread over the range of ``values``.

    The items are cut into ``strata`` equal-count bins by value; each bin gives
    ``n / strata`` items drawn at random (the remainder to random bins; a bin
    with fewer items gives them all). Sorted.
    """
    v = np.asarray(values, dtype=np.float64)
    if n >= len(v):
        return np.arange(len(v))
    order = np.argsort(v, kind="stable")
    bins = np.array_split(order, min(strata, len(v)))
    per = np.full(len(bins), n // len(bins))
    per[rng.choice(len(bins), n - per.sum(), replace=False)] += 1
    picked, spare = [], []
    for b, k in zip(bins, per, strict=True):
        take = rng.permutation(b)
        picked.extend(take[:k])
        spare.extend(take[k:])
    short = n - len(picked)
    if short > 0:
        picked.extend(rng.permutation(np.asarray(spare, dtype=np.int64))[:short])
    return np.sort(np.asarray(picked, dtype=np.int64))
