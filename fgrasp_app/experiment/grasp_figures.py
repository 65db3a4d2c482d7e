"""Figures of the grasp study: reliability of p_hold, ROC curves, success per object and ranking."""

from __future__ import annotations

import numpy as np

from .figures import new_figure
from .grasp_stats import roc_curve

__all__ = ["plot_reliability", "plot_roc", "plot_ranking_success"]

_COLOURS = ("#8c8c8c", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#d62728", "#17becf",
            "#bcbd22")


def plot_reliability(bins: list[dict], path) -> None:
    """Write the reliability diagram: observed success rate (Wilson 95 % bars) against the
    mean predicted p_hold of each bin, with the bins' counts."""
    fig = new_figure(4.4, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0, 1], [0, 1], color="#999999", ls=":", lw=1, label="perfectly calibrated")
    for b in bins:
        if not b["n"]:
            continue
        x, y = b["mean_predicted"], b["observed"]
        lo, hi = b["ci95"]
        ax.errorbar([x], [y], yerr=[[max(0.0, y - lo)], [max(0.0, hi - y)]], fmt="o",
                    color="#1f77b4", capsize=3)
        ax.annotate(f"n={b['n']}", (x, y), textcoords="offset points", xytext=(6, -10),
                    fontsize=7)
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlabel("predicted p_hold (bin mean)")
    ax.set_ylabel("observed rotate-and-hold success")
    ax.set_title("reliability of p_hold", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)


def plot_roc(rows: list[dict], path) -> None:
    """Write the ROC curves of hold, p_hold and Ferrari-Canny quality against the trials."""
    fig = new_figure(4.4, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    y = [r["success"] for r in rows]
    for key, colour in (("p_hold", "#1f77b4"), ("hold", "#2ca02c"), ("quality", "#8c8c8c")):
        fpr, tpr = roc_curve([r[key] for r in rows], y)
        ax.plot(fpr, tpr, color=colour, lw=1.5,
                label="Ferrari-Canny" if key == "quality" else key)
    ax.plot([0, 1], [0, 1], color="#bbbbbb", ls=":", lw=1)
    ax.set_xlabel("false-positive rate")
    ax.set_ylabel("true-positive rate")
    ax.set_title(f"ROC over {len(rows)} calibration trials", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)


def plot_ranking_success(per_object: dict, labels: list[str], path) -> None:
    """Write grouped bars: success rate of each ranking's top five, per object."""
    names = [n for n, o in per_object.items()
             if any(o["success"][lab]["trials"] for lab in labels)]
    fig = new_figure(max(5.0, 1.3 * len(names) + 2.5), 3.4)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / max(1, len(labels))
    x = np.arange(len(names))
    for j, lab in enumerate(labels):
        rates = [per_object[n]["success"][lab]["rate"] or 0.0 for n in names]
        ax.bar(x + (j - (len(labels) - 1) / 2) * width, rates, width, label=lab,
               color=_COLOURS[j % len(_COLOURS)])
    ax.set_xticks(x)
    ax.set_xticklabels([n.replace("_", " ") for n in names], rotation=20, fontsize=8)
    ax.set_ylim(0, 1.3)
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1.0])
    ax.set_ylabel("rotate-and-hold success")
    ax.legend(fontsize=7, ncol=len(labels), loc="upper center")
    fig.tight_layout()
    fig.savefig(path)
