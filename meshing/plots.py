"""Pictures of friction meshes: faces coloured by friction (matplotlib, headless Agg)."""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError

from .friction_mesh import FrictionMesh
from .transfer import nearest_transfer

__all__ = ["draw_friction_mesh", "plot_friction_mesh", "drawable_faces"]

#: Light direction for the simple Lambert shading that makes the shape legible.
_LIGHT = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


def drawable_faces(fmesh: FrictionMesh, values: np.ndarray, max_faces: int = 20000
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(triangles (G, 3, 3), face_normals (G, 3), values (G,))`` to draw.

    Meshes with more than ``max_faces`` faces are decimated (open3d quadric
    decimation) and each kept face takes the value of the original face whose
    centroid is nearest, so the picture stays fast without holes.
    """
    m = fmesh.mesh
    if len(m.faces) <= max_faces:
        return m.triangles, m.face_normals, values
    import open3d as o3d  # heavy: only for big meshes
    import trimesh

    om = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m.vertices),
                                   o3d.utility.Vector3iVector(m.faces))
    small = om.simplify_quadric_decimation(int(max_faces))
    sm = trimesh.Trimesh(np.asarray(small.vertices), np.asarray(small.triangles), process=False)
    sm.update_faces(sm.area_faces > 0)
    vals = nearest_transfer(sm.triangles_center, m.triangles_center, values)
    return sm.triangles, sm.face_normals, vals


def draw_friction_mesh(ax, fmesh: FrictionMesh, values: np.ndarray | None = None, *,
                       cmap: str = "viridis", vmin: float | None = None,
                       vmax: float | None = None, max_faces: int = 20000, alpha: float = 1.0):
    """Add the mesh to a 3-D matplotlib axis, faces coloured by ``values``; return a
    ``ScalarMappable`` with the colour scale (give it to ``fig.colorbar``).

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
    fmesh : FrictionMesh
    values : (F,) float, optional
        Per-face values to colour by; ``fmesh.face_mu`` when omitted.
    vmin, vmax : float, optional
        Colour scale limits (default: the range of ``values``).
    max_faces : int
        Larger meshes are decimated for drawing (see :func:`drawable_faces`).
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    vals = fmesh.face_mu if values is None else np.asarray(values, dtype=np.float64)
    if vals.shape != (fmesh.n_faces,):
        raise InputError(f"values: expected ({fmesh.n_faces},) per-face values, got "
                         f"{vals.shape}", field="values", code="shape")
    tris, normals, vals = drawable_faces(fmesh, vals, max_faces)
    lo = float(vals.min()) if vmin is None else vmin
    hi = float(vals.max()) if vmax is None else vmax
    if hi - lo < 1e-6 * max(abs(hi), 1.0):
        # One value everywhere: centre it in a readable range instead of a
        # colour bar labelled in units of 1e-10.
        lo, hi = max(lo - 0.1, 0.0), hi + 0.1
    norm = Normalize(lo, hi)
    rgba = colormaps[cmap](norm(vals))
    shade = 0.55 + 0.45 * np.abs(normals @ _LIGHT)
    rgba[:, :3] *= shade[:, None]
    # Edges in the face colour hide the anti-aliasing seams between faces.
    coll = Poly3DCollection(tris, facecolors=rgba, edgecolors=rgba, linewidths=0.3,
                            alpha=alpha)
    ax.add_collection3d(coll)
    lo_b, hi_b = fmesh.mesh.bounds
    ax.set_xlim(lo_b[0], hi_b[0])
    ax.set_ylim(lo_b[1], hi_b[1])
    ax.set_zlim(lo_b[2], hi_b[2])
    ax.set_box_aspect(np.maximum(hi_b - lo_b, 1e-6))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    mappable = ScalarMappable(norm=norm, cmap=cmap)
    mappable.set_array(vals)
    return mappable


def plot_friction_mesh(fmesh: FrictionMesh, path, *, title: str | None = None,
                       show_std: bool = True, max_faces: int = 20000, dpi: int = 110,
                       elev: float = 25.0, azim: float = -60.0) -> None:
    """Write a PNG of the mesh coloured by face ``mu`` (and, beside it, by the
    standard deviation ``sqrt(mu_var)`` when ``show_std``).

    Uses the Agg canvas directly, so it works without a display and leaves
    pyplot's global state alone.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = [("friction mu", fmesh.face_mu, "viridis")]
    if show_std:
        panels.append(("std of mu", np.sqrt(fmesh.face_mu_var), "magma"))
    fig = Figure(figsize=(5.2 * len(panels), 4.6), dpi=dpi)
    FigureCanvasAgg(fig)
    for i, (label, vals, cmap) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        ax.view_init(elev=elev, azim=azim)
        mappable = draw_friction_mesh(ax, fmesh, vals, cmap=cmap, max_faces=max_faces)
        fig.colorbar(mappable, ax=ax, shrink=0.7, label=label)
        ax.set_title(label)
    if title:
        fig.suptitle(title)
    try:
        fig.savefig(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write PNG ({exc.strerror})", field="png",
                         code="missing") from None
