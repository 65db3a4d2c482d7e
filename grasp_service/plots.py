"""Pictures of planned grasps on the friction mesh: contacts, fingers and friction cones.

Each panel labels its grasps by rank in a column beside the mesh, with a thin
leader line to each grasp, so labels neither overlap nor leave the picture;
under each panel a table gives every grasp's quality as planned and under the
map's friction. When several panels are drawn (uniform vs estimated), each
grasp is marked with the rank of the same grasp (contacts within 5 mm) in
the first panel, or as new there, so what moved between panels is visible.
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError
from meshing.friction_mesh import FrictionMesh
from meshing.plots import draw_friction_mesh

from .grasp import Grasp
from .params import COMPARE
from .quality import tangent_frames

__all__ = ["draw_grasps", "plot_grasps", "grasp_figure", "label_positions", "grasp_table"]

# Drawn length (m) of a friction-cone edge and of a finger.
_CONE_LENGTH = 0.012
_FINGER_LENGTH = 0.05
_RANK_COLOURS = ["#00b8cc", "#e0009f", "#d4a500", "#4caf00", "#ff7a00", "#7b4fff",
                 "#8c564b", "#17becf"]
#: Label column: vertical extent and smallest spacing, in axes fractions.
_LABEL_RANGE = (0.04, 0.96)
_LABEL_GAP = 0.075


def _colour(rank: int) -> str:
    return _RANK_COLOURS[rank % len(_RANK_COLOURS)]


def _label_anchor(g: Grasp) -> np.ndarray:
    """Return where a grasp's label points (3,): the middle of its closing line, which
    lies within the mesh's bounds (the finger tops may stick out of the axes)."""
    return g.contacts.mean(axis=0)


def draw_grasps(ax, grasps: list[Grasp], *, cone_edges: int = 8, label_ranks: bool = True,
                faded: list[bool] | None = None):
    """Draw each grasp on a 3-D axis: contact points, the closing line, both
    fingers (along -approach from the contacts) and each contact's friction cone.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
    grasps : list of Grasp
        Best first; grasp ``i`` is drawn in rank colour ``i``.
    label_ranks : bool
        Label the ranks in a column at the left of the axes (see
        :func:`label_positions`), each with a leader line to its grasp.
    faded : list of bool, optional
        Grasps to draw thinner and dashed (e.g. those unchanged from another panel).
    """
    faded = faded or [False] * len(grasps)
    for rank, g in enumerate(grasps):
        colour = _colour(rank)
        style = dict(alpha=0.45, ls="--") if faded[rank] else dict(alpha=0.9, ls="-")
        c = g.contacts
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color=colour, lw=1.5, zorder=10, **style)
        ax.scatter(c[:, 0], c[:, 1], c[:, 2], color=colour, s=18, depthshade=False, zorder=11)
        back = -g.pose[:3, 2] * _FINGER_LENGTH
        for p in c:
            ax.plot(*np.stack([p, p + back]).T, color=colour, lw=3, zorder=10, **style)
        t1, t2 = tangent_frames(g.normals)
        ang = 2 * np.pi * np.arange(cone_edges) / cone_edges
        for i in range(2):
            # the cone opens outward from the contact, around the outward normal
            axis = -g.normals[i]
            for a in ang:
                d = axis + g.contact_mu[i] * (np.cos(a) * t1[i] + np.sin(a) * t2[i])
                d = d / np.linalg.norm(d) * _CONE_LENGTH
                ax.plot(*np.stack([c[i], c[i] + d]).T, "-", color=colour, lw=0.6, alpha=0.9)
    if label_ranks and grasps:
        _label_column(ax, grasps)


def label_positions(anchor_y: np.ndarray, *, lo: float = _LABEL_RANGE[0],
                    hi: float = _LABEL_RANGE[1], gap: float = _LABEL_GAP) -> np.ndarray:
    """Return label heights (n,) as near ``anchor_y`` as they can be, each at least
    ``gap`` from the next, all in ``[lo, hi]``, in the order of ``anchor_y``.

    Labels keep the vertical order of the points they name, so leader lines do
    not cross; when ``n`` labels need more than ``hi - lo`` they are spread evenly.

    Parameters
    ----------
    anchor_y : (n,) float
        Heights of the labelled points, in axes fractions.
    """
    y = np.asarray(anchor_y, dtype=np.float64).ravel()
    n = len(y)
    if n == 0:
        return y
    gap = min(gap, (hi - lo) / max(n - 1, 1))
    order = np.argsort(y, kind="stable")
    pos = np.clip(y[order], lo, hi)
    for i in range(1, n):  # push up from the bottom
        pos[i] = max(pos[i], pos[i - 1] + gap)
    pos[-1] = min(pos[-1], hi)
    for i in range(n - 2, -1, -1):  # and back down from the top
        pos[i] = min(pos[i], pos[i + 1] - gap)
    pos = np.clip(pos, lo, hi)
    out = np.empty(n)
    out[order] = pos
    return out


def _label_column(ax, grasps: list[Grasp]) -> None:
    from mpl_toolkits.mplot3d import proj3d

    tops = np.array([_label_anchor(g) for g in grasps])
    x2, y2, _ = proj3d.proj_transform(tops[:, 0], tops[:, 1], tops[:, 2], ax.get_proj())
    frac = ax.transAxes.inverted().transform(ax.transData.transform(np.c_[x2, y2]))
    ys = label_positions(frac[:, 1])
    for rank, (x, y, ty) in enumerate(zip(x2, y2, ys, strict=True)):
        ax.annotate(str(rank + 1), xy=(x, y), xycoords="data", xytext=(-0.02, ty),
                    textcoords="axes fraction", ha="right", va="center", fontsize=8,
                    weight="bold", color=_colour(rank), annotation_clip=False,
                    arrowprops=dict(arrowstyle="-", color=_colour(rank), lw=0.6, alpha=0.8,
                                    shrinkA=1, shrinkB=2))


def _under_map(fmesh: FrictionMesh, grasps: list[Grasp]) -> tuple[np.ndarray, np.ndarray]:
    """Return the map's friction at each grasp's contacts (n, 2) and each grasp's
    Ferrari-Canny quality (n,) under it."""
    from .compare import contact_faces
    from .quality import ferrari_canny_l1

    mus, qs = [], []
    for g in grasps:
        mu = fmesh.face_mu[contact_faces(fmesh, g.contacts)]
        mus.append(mu)
        qs.append(ferrari_canny_l1(g.contacts, g.normals, mu, fmesh.center, fmesh.rho))
    return np.asarray(mus, dtype=np.float64).reshape(-1, 2), np.asarray(qs, dtype=np.float64)


def grasp_table(fmesh: FrictionMesh, panels: dict[str, list[Grasp]], *,
                tol: float = COMPARE.match_tol) -> dict[str, list[dict]]:
    """Return, per panel, one row per grasp: ``rank``, ``quality`` (as planned),
    ``map_quality`` (the same grasp under the map's friction), ``map_mu`` (the
    map's friction at its two contacts), ``same_as`` (rank of the same grasp in
    the first panel, None when it is not there; for the first panel, the rank
    in the second) and ``compared_with`` (that panel's title, or None).
    """
    from .compare import match_grasps

    names = list(panels)

    def contacts(gs):
        return np.array([g.contacts for g in gs]).reshape(-1, 2, 3)

    out: dict[str, list[dict]] = {}
    for j, name in enumerate(names):
        gs = list(panels[name])
        other = names[0] if j > 0 else (names[1] if len(names) > 1 else None)
        same: dict[int, int] = {}
        if other is not None:
            pairs = match_grasps(contacts(gs), contacts(panels[other]), tol)
            same = {int(a): int(b) + 1 for a, b in pairs}
        mu, mq = _under_map(fmesh, gs)
        out[name] = [{"rank": i + 1, "quality": float(g.quality), "map_quality": float(mq[i]),
                      "map_mu": [float(v) for v in mu[i]],
                      "same_as": same.get(i) if other is not None else None,
                      "compared_with": other}
                     for i, g in enumerate(gs)]
    return out


def _table_text(rows: list[dict], compared: bool) -> str:
    """Return the monospace table under a panel (the rank column left blank: it is
    drawn over in each grasp's colour)."""
    other = rows[0]["compared_with"] if rows else None
    head = "rank  quality  under the map  map mu     " + (f"same grasp in {other}" if other
                                                         else "")
    lines = [head]
    for r in rows:
        mu = "/".join(f"{v:.2f}" for v in r["map_mu"])
        where = "" if other is None else (f"#{r['same_as']}" if r["same_as"] is not None
                                          else "new" if compared else "-")
        lines.append(f"{'':>4}  {r['quality']:.4f}   {r['map_quality']:.4f}         "
                     f"{mu:<9}  {where}")
    if not rows:
        lines.append("   no grasp")
    return "\n".join(lines)


def plot_grasps(fmesh: FrictionMesh, panels: dict[str, list[Grasp]], path, **kw) -> dict:
    """Write the PNG of :func:`grasp_figure` to ``path``; return :func:`grasp_table`'s rows."""
    fig, table = grasp_figure(fmesh, panels, **kw)
    try:
        fig.savefig(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write PNG ({exc.strerror})", field="png",
                         code="missing") from None
    return table


def grasp_figure(fmesh: FrictionMesh, panels: dict[str, list[Grasp]], *,
                 values: np.ndarray | None = None, colour_label: str = "friction mu",
                 dpi: int = 110, elev: float = 30.0, azim: float = -60.0):
    """Return ``(figure, rows)``: one panel per entry of ``panels`` (title -> grasps),
    each the mesh coloured by friction (red = high) with those grasps drawn on it
    and a table of their qualities under it; ``rows`` as :func:`grasp_table`.

    With two or more panels, a grasp also in the first panel (contacts within
    ``COMPARE.match_tol``, :mod:`grasp_service.params`) is drawn dashed and faded and its
    row names its rank there; grasps that moved are drawn solid and marked ``new``. The
    title counts them.

    Parameters
    ----------
    fmesh : FrictionMesh
    panels : dict of str -> list of Grasp
        E.g. ``{"uniform:0.5": [...], "estimated": [...]}``, drawn side by side.
    values : (F,) float, optional
        Per-face colouring; ``fmesh.face_mu`` when omitted.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not panels:
        raise InputError("panels: nothing to draw", field="panels", code="empty")
    vals = fmesh.face_mu if values is None else values
    table = grasp_table(fmesh, panels)
    n_rows = max((len(g) for g in panels.values()), default=0)
    table_h = 0.5 + 0.16 * max(n_rows, 1)
    fig = Figure(figsize=(5.6 * len(panels), 4.8 + table_h), dpi=dpi)
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, len(panels), height_ratios=[4.8, table_h], hspace=0.05,
                            left=0.06, right=0.97, top=0.93, bottom=0.02)
    lo, hi = float(np.min(vals)), float(np.max(vals))
    first = next(iter(panels))
    for i, (title, grasps) in enumerate(panels.items()):
        grasps = list(grasps)
        rows = table[title]
        ax = fig.add_subplot(grid[0, i], projection="3d")
        ax.view_init(elev=elev, azim=azim)
        mappable = draw_friction_mesh(ax, fmesh, vals, cmap="coolwarm", vmin=lo, vmax=hi,
                                      alpha=0.55)
        compared = len(panels) > 1 and title != first
        faded = [compared and r["same_as"] is not None for r in rows]
        draw_grasps(ax, grasps, faded=faded)
        best = f", best {grasps[0].quality:.4f}" if grasps else ", no grasp"
        line2 = ""
        if len(panels) > 1:
            kept = sum(r["same_as"] is not None for r in rows)
            line2 = (f"\n{len(grasps) - kept} new, {kept} also in {first} (dashed)" if compared
                     else f"\n{kept} of {len(grasps)} also in {rows[0]['compared_with']}"
                     if rows else "")
        ax.set_title(f"{title} ({len(grasps)} grasps{best}){line2}", fontsize=9)
        fig.colorbar(mappable, ax=ax, shrink=0.6, label=colour_label, pad=0.12)
        tax = fig.add_subplot(grid[1, i])
        tax.axis("off")
        tax.text(0.02, 1.0, _table_text(rows, compared), va="top",
                 ha="left", family="monospace", fontsize=7.5, transform=tax.transAxes)
        for r in rows:  # colour each rank number like its grasp
            tax.text(0.02, 1.0, "\n" * r["rank"] + f"{r['rank']:>4}", va="top", ha="left",
                     family="monospace", fontsize=7.5, weight="bold",
                     color=_colour(r["rank"] - 1), transform=tax.transAxes)
    return fig, table
