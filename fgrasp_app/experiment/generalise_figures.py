"""Figures of the generalisation study: per-object error, coverage, never-touched SD, and a
gallery of the objects' clouds coloured by the error with the strokes drawn."""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["write_generalise_section"]

_KIND_COLOURS = {"primitive": "#1f77b4", "union": "#ff7f0e", "boolean": "#2ca02c",
                 "bent_cylinder": "#d62728", "tapered_cylinder": "#9467bd", "scan": "#8c564b"}


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _bars(study: dict, path: str) -> None:
    rows = study["rows"]
    b = study["budget"]
    fig = _figure(max(6.0, 0.28 * len(rows) + 2), 5.0)
    ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    x = np.arange(len(rows))
    top = 0.4
    for i, r in enumerate(rows):
        c = _KIND_COLOURS.get(r.get("kind"), "#777777")
        if r.get("ok"):
            v = [p["mae_unexplored"] for p in r["strokes"]]
            ax1.bar(i, min(v[-1], top), 0.7, color=c)
            ax1.plot([i - 0.35, i + 0.35], [min(v[0], top)] * 2, color="k", lw=0.8)
            ax2.bar(i, r["within_2sd"], 0.7, color=c)
        else:
            ax1.bar(i, top, 0.7, color="none", edgecolor="#c62828", hatch="xx")
            ax2.bar(i, 0.0, 0.7)
            ax2.text(i, 0.02, "fail", rotation=90, fontsize=6, color="#c62828", ha="center")
    for y, ls in ((0.05, "--"), (0.10, ":")):
        ax1.axhline(y, color="k", ls=ls, lw=0.8)
    ax2.axhline(0.9, color="k", ls="--", lw=0.8)
    ax1.set_ylim(0, top)
    ax1.set_ylabel(f"unexplored MAE\n(bar: {b} strokes, tick: 1)", fontsize=7)
    ax2.set_ylim(0, 1.02)
    ax2.set_ylabel("within 2 SD", fontsize=7)
    for ax in (ax1, ax2):
        ax.set_xticks(x)
        ax.set_xticklabels([str(r["seed"]) for r in rows], rotation=90, fontsize=6)
        ax.tick_params(labelsize=6)
    handles = [ax1.bar(0, 0, color=c, label=k.replace("_", " "))
               for k, c in _KIND_COLOURS.items()]
    ax1.legend(handles=handles, fontsize=6, ncol=3)
    fig.tight_layout()
    fig.savefig(path)


def _ratios(study: dict, path: str) -> bool:
    ratios = study["summary"]["untouched"]["ratios"]
    if not ratios:
        return False
    fig = _figure(max(4.0, 0.35 * len(ratios) + 2), 2.8)
    ax = fig.add_subplot(1, 1, 1)
    v = [np.nan if r["ratio"] is None else r["ratio"] for r in ratios]
    ax.bar(np.arange(len(v)), v, 0.6, color="#2ca02c")
    ax.axhline(3.0, color="k", ls="--", lw=0.8)
    ax.set_xticks(np.arange(len(v)))
    ax.set_xticklabels([f"{r['name'][4:]}:{r['material']}" for r in ratios], rotation=60,
                       fontsize=6)
    ax.set_ylabel("SD never-touched / touched", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    return True


def _gallery(study: dict, out_dir: str, path: str) -> None:
    from .generalise import load_run

    rows = [r for r in study["rows"] if r.get("ok")]
    if not rows:
        return
    cols = 6
    nrow = math.ceil(len(rows) / cols)
    fig = _figure(2.1 * cols, 2.2 * nrow)
    drawn = 0
    for i, r in enumerate(rows):
        ax = fig.add_subplot(nrow, cols, i + 1)
        try:
            cloud, T, _ = load_run(os.path.join(out_dir, "runs", r["name"]))
        except Exception:  # a run whose files were removed: its panel stays empty
            ax.axis("off")
            continue
        # the object's points: above the table, near where it stands (a picture only: the
        # scores use the truth)
        near = np.linalg.norm(cloud.xyz[:, :2] - T[:2, 3], axis=1) < 0.15
        on = near & (cloud.xyz[:, 2] > 0.003)
        xyz = cloud.xyz[on]
        # an oblique view from the robot's side: across (y), and up tilted towards the robot
        u, v = xyz[:, 1], xyz[:, 2] - 0.4 * (xyz[:, 0] - T[0, 3])
        ax.scatter(u, v, s=0.3, c=cloud.rgb[on], rasterized=True)
        for p in r["strokes"]:
            s, e = np.array(p["start"]), np.array(p["end"])
            ax.plot([s[1], e[1]], [s[2] - 0.4 * (s[0] - T[0, 3]), e[2] - 0.4 * (e[0] - T[0, 3])],
                    color="k", lw=1.5)
            ax.plot([e[1]], [e[2] - 0.4 * (e[0] - T[0, 3])], "k>", ms=3)
        drawn += 1
        ax.set_aspect("equal")
        ax.set_title(f"{r['seed']} {r['kind'][:9]}: MAE {r['mae_unexplored']:.2f}, "
                     f"2SD {r['within_2sd']:.2f}", fontsize=6)
        ax.axis("off")
    if drawn:
        fig.tight_layout()
        fig.savefig(path)


def write_generalise_section(study: dict, out_dir) -> list[tuple[str, str]]:
    """Draw the study's figures into ``out_dir``; return ``[(png path, caption)]``."""
    out_dir = os.fspath(out_dir)
    b = study["budget"]
    s = study["summary"]
    m = s[f"mae_unexplored_after_{b}"]

    def f(v):
        return "inf" if v is None else f"{v:.3f}"

    items = []
    png = os.path.join(out_dir, "generalise_objects.png")
    _bars(study, png)
    items.append((png, (
        f"Per generated object (seed on the axis, colour: shape family): unexplored MAE after "
        f"{b} active strokes (bar; tick: after 1), dashed 0.05 and dotted 0.10; below, the "
        f"share of points within 2 predicted SD (dashed 0.9). Hatched: a failed run "
        f"({s['n_failed']} of {s['n_objects']}). Median {f(m['median'])}, 90th percentile "
        f"{f(m['p90'])}.")))
    png = os.path.join(out_dir, "generalise_untouched.png")
    if _ratios(study, png):
        u = s["untouched"]
        items.append((png, (
            f"Materials no stroke touched: their median predicted SD over the touched "
            f"materials' (dashed: 3x); {u['n_meeting']} of {len(u['ratios'])} reach it.")))
    png = os.path.join(out_dir, "generalise_gallery.png")
    if os.path.exists(png):
        os.remove(png)     # a stale gallery of another run must not be reported
    _gallery(study, out_dir, png)
    if os.path.exists(png):
        items.append((png, (
            "The captured clouds (true colours) seen from the robot's side, tilted, with the "
            "strokes run (black, arrow at the end); title: unexplored MAE and within-2-SD "
            "share after the last stroke.")))
    return items
