"""Pictures of planned grasps on the friction mesh: contacts, fingers and friction cones."""

from __future__ import annotations

import numpy as np

from friction_model.checks import InputError
from meshing.friction_mesh import FrictionMesh
from meshing.plots import draw_friction_mesh

from .grasp import Grasp
from .quality import tangent_frames

__all__ = ["draw_grasps", "plot_grasps"]

# Drawn length (m) of a friction-cone edge and of a finger.
_CONE_LENGTH = 0.012
_FINGER_LENGTH = 0.05
_RANK_COLOURS = ["#00e5ff", "#ff00c8", "#ffe600", "#7cff00", "#ff7a00"]


def draw_grasps(ax, grasps: list[Grasp], *, cone_edges: int = 8, label_ranks: bool = True):
    """Draw each grasp on a 3-D axis: contact points, the closing line, both
    fingers (along -approach from the contacts) and each contact's friction cone."""
    for rank, g in enumerate(grasps):
        colour = _RANK_COLOURS[rank % len(_RANK_COLOURS)]
        c = g.contacts
        ax.plot(c[:, 0], c[:, 1], c[:, 2], "-", color=colour, lw=1.5, zorder=10)
        ax.scatter(c[:, 0], c[:, 1], c[:, 2], color=colour, s=18, depthshade=False, zorder=11)
        back = -g.pose[:3, 2] * _FINGER_LENGTH
        for p in c:
            ax.plot(*np.stack([p, p + back]).T, "-", color=colour, lw=3, alpha=0.8, zorder=10)
        t1, t2 = tangent_frames(g.normals)
        ang = 2 * np.pi * np.arange(cone_edges) / cone_edges
        for i in range(2):
            # the cone opens outward from the contact, around the outward normal
            axis = -g.normals[i]
            for a in ang:
                d = axis + g.contact_mu[i] * (np.cos(a) * t1[i] + np.sin(a) * t2[i])
                d = d / np.linalg.norm(d) * _CONE_LENGTH
                ax.plot(*np.stack([c[i], c[i] + d]).T, "-", color=colour, lw=0.6, alpha=0.9)
        if label_ranks:
            top = c.mean(axis=0) + back * 1.05
            ax.text(*top, str(rank + 1), color=colour, fontsize=8, weight="bold")


def plot_grasps(fmesh: FrictionMesh, panels: dict[str, list[Grasp]], path, *,
                values: np.ndarray | None = None, colour_label: str = "friction mu",
                dpi: int = 110, elev: float = 30.0, azim: float = -60.0) -> None:
    """Write a PNG: one panel per entry of ``panels`` (title -> grasps), each the
    mesh coloured by friction (red = high) with those grasps drawn on it.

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
    fig = Figure(figsize=(5.4 * len(panels), 4.8), dpi=dpi)
    FigureCanvasAgg(fig)
    lo, hi = float(np.min(vals)), float(np.max(vals))
    for i, (title, grasps) in enumerate(panels.items()):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        ax.view_init(elev=elev, azim=azim)
        mappable = draw_friction_mesh(ax, fmesh, vals, cmap="coolwarm", vmin=lo, vmax=hi,
                                      alpha=0.55)
        draw_grasps(ax, list(grasps))
        best = f", best {grasps[0].quality:.4f}" if grasps else ", no grasp"
        ax.set_title(f"{title} ({len(grasps)} grasps{best})", fontsize=9)
        fig.colorbar(mappable, ax=ax, shrink=0.6, label=colour_label)
    fig.tight_layout()
    try:
        fig.savefig(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write PNG ({exc.strerror})", field="png",
                         code="missing") from None
