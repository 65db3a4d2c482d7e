"""Pictures of an estimate (paper, figs. 4 and 5), drawn headless with matplotlib Agg.

* :func:`plot_friction_maps`: the friction map (red = high friction) and the
  uncertainty map (green = high uncertainty) side by side, seen from above,
  with the stroke drawn on top.
* :func:`plot_friction_density`: the density of the estimated friction over the
  regions, explored and unexplored apart.
"""

from __future__ import annotations

import numpy as np

from .estimated_cloud import EstimatedCloud
from .haptics import HapticTrace

__all__ = ["plot_friction_maps", "plot_friction_density", "save_pngs"]


def _figure(ncols: int, width: float, height: float):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    return fig, fig.subplots(1, ncols, squeeze=False)[0]


def plot_friction_maps(estimated: EstimatedCloud, trace: HapticTrace | None = None,
                       path=None, *, title: str | None = None):
    """Return (and save to ``path`` when given) the friction and uncertainty maps.

    Parameters
    ----------
    estimated : EstimatedCloud
    trace : HapticTrace or None
        Drawn as a path over both maps.
    path : str or None
        PNG file to write.
    title : str or None

    Returns
    -------
    matplotlib.figure.Figure
    """
    xyz = estimated.cloud.xyz
    order = np.argsort(xyz[:, 2], kind="stable")  # top surface drawn last, as seen from above
    fig, (ax_mu, ax_sd) = _figure(2, 10.0, 4.4)
    span = np.ptp(xyz[:, :2], axis=0).max() if len(xyz) else 1.0
    size = float(np.clip(15000.0 / max(len(xyz), 1), 0.5, 8.0))
    layers = [(ax_mu, estimated.mu, "Reds", "friction coefficient mu"),
              (ax_sd, estimated.mu_sd, "Greens", "predicted standard deviation of mu")]
    for ax, value, cmap, label in layers:
        sc = ax.scatter(xyz[order, 0], xyz[order, 1], c=value[order], cmap=cmap, s=size,
                        vmin=0.0, vmax=max(float(value.max()), 1e-6), linewidths=0)
        fig.colorbar(sc, ax=ax, label=label, shrink=0.85)
        if trace is not None and len(trace):
            ax.plot(trace.contact_xyz[:, 0], trace.contact_xyz[:, 1], color="tab:blue",
                    lw=2.0, label="stroke")
            ax.plot(*trace.contact_xyz[0, :2], "o", color="tab:blue", ms=5)
            ax.legend(loc="upper right", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.margins(0.02 * span)
    ax_mu.set_title("estimated friction (red = high)")
    ax_sd.set_title("uncertainty (green = high)")
    if title:
        fig.suptitle(title)
    if path is not None:
        fig.savefig(path)
    return fig


def plot_friction_density(estimated: EstimatedCloud, path=None, *, title: str | None = None,
                          bandwidth: float = 0.02):
    """Return (and save to ``path``) the density of estimated friction over regions.

    Each region contributes its mean friction, weighted by its number of
    points, as a Gaussian kernel of ``bandwidth`` (friction units); explored
    and unexplored regions are drawn as separate curves.
    """
    summ = estimated.region_summary()
    fig, (ax,) = _figure(1, 6.0, 3.6)
    lo = max(0.0, float(summ.mu.min()) - 5 * bandwidth)
    hi = float(summ.mu.max()) + 5 * bandwidth
    grid = np.linspace(lo, hi, 500)
    for mask, label, colour in [(summ.explored, "explored regions", "tab:red"),
                                (~summ.explored, "unexplored regions", "tab:green")]:
        if not mask.any():
            continue
        mu, w = summ.mu[mask], summ.n_points[mask].astype(float)
        kern = np.exp(-0.5 * ((grid[:, None] - mu[None, :]) / bandwidth) ** 2)
        dens = kern @ (w / w.sum()) / (bandwidth * np.sqrt(2.0 * np.pi))
        ax.plot(grid, dens, color=colour, label=f"{label} ({mask.sum()})")
        ax.plot(mu, np.zeros_like(mu), "|", color=colour, ms=12)
    ax.set_xlabel("estimated friction coefficient mu")
    ax.set_ylabel("density over regions (point-weighted)")
    ax.legend(fontsize=8)
    ax.set_title(title or "estimated friction over regions")
    if path is not None:
        fig.savefig(path)
    return fig


def save_pngs(estimated: EstimatedCloud, trace: HapticTrace | None, prefix: str) -> list[str]:
    """Write ``PREFIX_maps.png`` and ``PREFIX_density.png``; return their paths."""
    maps, density = f"{prefix}_maps.png", f"{prefix}_density.png"
    plot_friction_maps(estimated, trace, maps)
    plot_friction_density(estimated, density)
    return [maps, density]
