"""Figures of the experiment report: repeatability densities and grasp success rates."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_repeatability", "plot_success_rates", "MODE_ORDER"]

#: Grasp-study modes in the order they are shown.
MODE_ORDER = ("uniform", "uniform_low_side", "estimated", "lcb")
_MODE_COLOURS = {"uniform": "#8c8c8c", "uniform_low_side": "#d62728", "estimated": "#1f77b4",
                 "lcb": "#2ca02c"}


def new_figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_repeatability(region_mu_per_run: list[np.ndarray], true_mu: np.ndarray, path, *,
                       title: str = "") -> None:
    """Write the paper's fig. 5: regions per estimated friction value, one curve per run.

    Parameters
    ----------
    region_mu_per_run : list of (r_i,) float
        Mean estimated friction of each region, one array per run.
    true_mu : (p,) float
        True friction of the object's parts (drawn as vertical lines).
    """
    fig = new_figure(4.6, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    hi = max([1.2] + [float(np.max(r)) * 1.1 for r in region_mu_per_run if len(r)])
    grid = np.linspace(0.0, hi, 300)
    bw = 0.02
    for i, r in enumerate(region_mu_per_run):
        if not len(r):
            continue
        # Gaussian kernel density scaled to a count of regions per unit friction.
        dens = np.exp(-0.5 * ((grid[:, None] - r[None, :]) / bw) ** 2).sum(axis=1)
        dens /= bw * np.sqrt(2 * np.pi)
        ax.plot(grid, dens, lw=1.2, label=f"run {i + 1}")
    for v in np.unique(true_mu):
        ax.axvline(v, color="k", ls=":", lw=1)
    ax.set_xlabel("estimated friction coefficient")
    ax.set_ylabel("regions per unit mu")
    ax.set_title(title or "repeatability", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def plot_success_rates(study: dict, path) -> None:
    """Write a bar chart of grasp success per object and mode.

    Parameters
    ----------
    study : dict
        ``{object: {mode: {"success": k, "trials": n, "requested": r}}}``; the rate is
        over the trials asked for (``requested``, else ``trials``): a grasp the planner
        did not give counts as a failure.
    """
    names = list(study)
    fig = new_figure(max(4.5, 1.2 * len(names) + 2), 3.2)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / len(MODE_ORDER)
    x = np.arange(len(names))
    for j, mode in enumerate(MODE_ORDER):
        rates = []
        for n in names:
            cell = study[n].get(mode)
            asked = max(cell.get("requested", 0), cell["trials"]) if cell else 0
            rates.append(cell["success"] / asked if asked else 0.0)
        ax.bar(x + (j - (len(MODE_ORDER) - 1) / 2) * width, rates, width,
               label=mode, color=_MODE_COLOURS[mode])
    ax.set_xticks(x)
    ax.set_xticklabels([n.replace("_", " ") for n in names], rotation=20, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (rotate-and-hold)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
