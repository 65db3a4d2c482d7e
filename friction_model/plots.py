"""Pictures of an estimate (paper, figs. 4 and 5), drawn headless with matplotlib Agg.

* :func:`plot_friction_maps`: the friction map (red = high friction) and the
  uncertainty map (green = high uncertainty) side by side, seen from the side
  the stroke was made on (:func:`stroke_view`), with the stroke drawn on top.
* :func:`plot_friction_density`: the density of the estimated friction over the
  regions, explored and unexplored apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgrasp_core.tolerances import NO_DIRECTION

from .estimated_cloud import EstimatedCloud
from .haptics import HapticTrace

__all__ = ["plot_friction_maps", "plot_friction_density", "save_pngs", "stroke_view", "MapView"]


def _figure(ncols: int, width: float, height: float):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    return fig, fig.subplots(1, ncols, squeeze=False)[0]


@dataclass(frozen=True)
class MapView:
    """The direction a friction map is seen from, chosen from the stroke.

    Attributes
    ----------
    name : str
        ``"top"`` (looking down -z) or ``"side"`` (looking horizontally at the
        stroked face).
    axes : (2, 3) float
        World directions of the picture's horizontal and vertical axes.
    towards_viewer : (3,) float
        Unit vector from the object towards the viewer; points farther along
        it hide those behind.
    origin : (3,) float
        World point drawn at picture coordinates (0, 0) of a side view (the
        stroke's middle); zero for the top view, which keeps world x and y.
    labels : tuple of str
        Axis labels.
    """

    name: str
    axes: np.ndarray
    towards_viewer: np.ndarray
    origin: np.ndarray
    labels: tuple[str, str]

    def project(self, xyz: np.ndarray) -> np.ndarray:
        """Return picture coordinates (n, 2) of points (n, 3), metres."""
        return (np.asarray(xyz, float).reshape(-1, 3) - self.origin) @ self.axes.T

    def depth(self, xyz: np.ndarray) -> np.ndarray:
        """Return (n,) distances towards the viewer (larger is nearer)."""
        return np.asarray(xyz, float).reshape(-1, 3) @ self.towards_viewer


_TOP = MapView("top", np.eye(3)[:2], np.array([0.0, 0.0, 1.0]), np.zeros(3),
               ("x (m)", "y (m)"))
#: A stroked patch whose normal is within this angle (deg) of vertical is seen from above.
_TOP_ANGLE = 45.0
#: Cloud points within this distance (m) of the stroke give the stroked face's normal.
_PATCH_RADIUS = 0.008


def stroke_view(xyz: np.ndarray, stroke_xyz: np.ndarray | None) -> MapView:
    """Return the view that shows the stroked surface of a cloud.

    The normal of the stroked face is the least-spread direction of the cloud
    points within 8 mm of the stroke's contacts. A face looking up (within
    45 degrees of +z) is seen from above with world x, y; any other face (the
    side of a mug, a vertical stroke) from the side, looking at it along its
    horizontal normal, with z up, so a stroke down a wall shows at its length
    and bands stacked on the wall show one above the other.

    Parameters
    ----------
    xyz : (n, 3) float
        The object's points, metres.
    stroke_xyz : (k, 3) float or None
        The stroke's contact points; None (or fewer than two) gives the top view.
    """
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    if stroke_xyz is None or len(stroke_xyz) < 2 or len(xyz) < 3:
        return _TOP
    from scipy.spatial import cKDTree

    stroke = np.asarray(stroke_xyz, float).reshape(-1, 3)
    near = cKDTree(stroke).query(xyz, distance_upper_bound=_PATCH_RADIUS)[0] <= _PATCH_RADIUS
    if near.sum() < 3:
        return _TOP
    patch = xyz[near] - xyz[near].mean(axis=0)
    normal = np.linalg.eigh(patch.T @ patch)[1][:, 0]
    direction = stroke[-1] - stroke[0]
    vertical_stroke = abs(direction[2]) > 0.5 * np.linalg.norm(direction)
    if abs(normal[2]) >= np.cos(np.radians(_TOP_ANGLE)) and not vertical_stroke:
        return _TOP
    out = np.array([normal[0], normal[1], 0.0])
    if np.linalg.norm(out) < NO_DIRECTION:  # a vertical stroke on a face seen as level: along x
        out = np.array([1.0, 0.0, 0.0])
    out /= np.linalg.norm(out)
    middle = stroke.mean(axis=0)
    if out @ (middle - xyz.mean(axis=0)) < 0:  # from the object's inside to its outside
        out = -out
    across = np.cross([0.0, 0.0, 1.0], out)
    return MapView("side", np.stack([across, [0.0, 0.0, 1.0]]), out,
                   np.array([middle[0], middle[1], 0.0]),
                   ("across the stroked face (m)", "z (m)"))


def _outline_regions(ax, uv: np.ndarray, region: np.ndarray, mask: np.ndarray) -> None:
    """Draw the convex outline (in the picture) of each region that has points in ``mask``."""
    from scipy.spatial import ConvexHull, QhullError

    first = True
    for r in np.unique(region[mask]):
        pts = uv[mask & (region == r)]
        if len(pts) < 3:
            continue
        try:
            hull = ConvexHull(pts)
        except QhullError:  # all points on a line
            continue
        ring = pts[np.r_[hull.vertices, hull.vertices[:1]]]
        ax.plot(ring[:, 0], ring[:, 1], "-", color="black", lw=0.6, alpha=0.7, zorder=3,
                label="explored regions (outlined)" if first else None)
        first = False


def _light_free(name: str):
    """Return matplotlib colormap ``name`` without its near-white low end, so the
    lowest values stay visible on the white page."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    return ListedColormap(colormaps[name](np.linspace(0.18, 1.0, 256)), name=f"{name}_vis")


def _sd_limits(sd: np.ndarray) -> tuple[float, float]:
    """Return the colour range of the SD map: the 1st to 99th percentile of the data, so a
    map whose SD lies between 0.03 and 0.06 uses the whole colour scale."""
    lo, hi = (np.percentile(sd, [1.0, 99.0]) if len(sd) else (0.0, 1.0))
    if hi - lo < 1e-4:
        lo, hi = max(lo - 0.005, 0.0), hi + 0.005
    return float(lo), float(hi)


def plot_friction_maps(estimated: EstimatedCloud, trace: HapticTrace | None = None,
                       path=None, *, title: str | None = None, view: MapView | None = None):
    """Return (and save to ``path`` when given) the friction and uncertainty maps.

    Both maps show the object from the side the stroke was made on
    (:func:`stroke_view`): from above for a stroke on a top face, from the
    side for one down a wall, nearer points drawn over farther ones. The
    friction scale runs from 0; the uncertainty scale spans the data (1st to
    99th percentile) and the regions the stroke touched are outlined, with
    the median SD of explored and unexplored points in the title.

    Parameters
    ----------
    estimated : EstimatedCloud
    trace : HapticTrace or None
        Drawn as a path over both maps.
    path : str or None
        PNG file to write.
    title : str or None
    view : MapView, optional
        Overrides the view chosen from the stroke.

    Returns
    -------
    matplotlib.figure.Figure
    """
    xyz = estimated.cloud.xyz
    stroke = None if trace is None or not len(trace) else trace.contact_xyz
    view = view or stroke_view(xyz, stroke)
    uv = view.project(xyz)
    order = np.argsort(view.depth(xyz), kind="stable")  # nearest drawn last
    extent = np.ptp(uv, axis=0) if len(uv) else np.ones(2)
    aspect = float(extent[1] / max(extent[0], 1e-9))
    fig, (ax_mu, ax_sd) = _figure(2, 10.0, float(np.clip(3.6 * aspect + 1.8, 3.0, 6.0)))
    span = float(extent.max())
    size = float(np.clip(30000.0 / max(len(xyz), 1), 1.0, 10.0))
    sd = estimated.mu_sd
    sd_lo, sd_hi = _sd_limits(sd)
    layers = [(ax_mu, estimated.mu, _light_free("Reds"), "friction coefficient mu",
               (0.0, max(float(estimated.mu.max(initial=0.0)), 1e-6))),
              (ax_sd, sd, _light_free("Greens"), "predicted standard deviation of mu",
               (sd_lo, sd_hi))]
    for ax, value, cmap, label, (lo, hi) in layers:
        sc = ax.scatter(uv[order, 0], uv[order, 1], c=value[order], cmap=cmap, s=size,
                        vmin=lo, vmax=hi, linewidths=0)
        extend = "neither" if ax is ax_mu else (
            "both" if value.min(initial=lo) < lo and value.max(initial=hi) > hi else
            "min" if value.min(initial=lo) < lo else "max" if value.max(initial=hi) > hi
            else "neither")
        cax = ax.inset_axes([1.03, 0.0, 0.035, 1.0])  # exactly as tall as the map
        fig.colorbar(sc, cax=cax, label=label, extend=extend)
        if ax is ax_sd and estimated.explored.any():
            _outline_regions(ax, uv, estimated.region, estimated.explored)
        if stroke is not None:
            s_uv = view.project(stroke)
            ax.plot(s_uv[:, 0], s_uv[:, 1], color="tab:blue", lw=2.0, label="stroke",
                    zorder=4)
            ax.plot(*s_uv[0], "o", color="tab:blue", ms=5, zorder=4)
        ax.set_aspect("equal")
        ax.set_xlabel(view.labels[0])
        ax.set_ylabel(view.labels[1])
        ax.margins(0.02 * span)
    handles = dict(zip(*reversed(ax_sd.get_legend_handles_labels()), strict=True))
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=2,
                   fontsize=8, frameon=False)
    seen = "from above" if view.name == "top" else "from the stroked side"
    ax_mu.set_title(f"estimated friction (red = high)\nseen {seen}", fontsize=9)
    ex = estimated.explored
    med = [f"{np.median(sd[m]):.3f}" if m.any() else "-" for m in (ex, ~ex)]
    ax_sd.set_title(f"uncertainty (green = high)\nmedian SD: explored {med[0]}, "
                    f"unexplored {med[1]}", fontsize=9)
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
