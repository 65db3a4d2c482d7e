"""Normal estimation and consistent outward orientation for object point clouds.

Two ways to choose each normal's sign:

- ``"view"`` (when the capture knows its cameras): a surface point seen by a
  camera faces it, so each normal is flipped to point towards the camera that
  saw the point (``n . (c - p) > 0``). Purely local, exact for every visible
  point, and cheap: the normals themselves come from a numpy PCA of each
  point's ``k`` nearest neighbours (:func:`pca_normals`), no open3d.
- ``"outward"`` / ``"tangent_plane"`` (no viewpoints): open3d's propagation of
  one sign over a Riemannian graph, then (``"outward"``) one global flip.
"""

from __future__ import annotations

import logging

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_points
from fgrasp_core.tolerances import DIVISION_FLOOR

from .params import MESHING

__all__ = ["estimate_normals", "check_normals", "check_view", "flip_outward", "pca_normals",
           "orient_to_viewpoints", "ORIENT_MODES", "UNIT_TOLERANCE"]

log = logging.getLogger(__name__)

#: Orientation modes of :func:`estimate_normals`: ``"auto"`` is ``"view"`` when
#: the camera that saw each point is known (one viewpoint, or several and a
#: per-point ``view`` index), else ``"outward"``.
ORIENT_MODES = ("auto", "view", "outward", "tangent_plane")
#: Given normals whose length differs from 1 by more than this are refused
#: (float32 storage in PLY keeps lengths within ~1e-7 of 1).
UNIT_TOLERANCE = 1e-3
#: Jitter (fraction of the bounding-box diagonal) applied to a copy of the
#: positions when Qhull refuses exactly co-spherical or co-planar input.
_JITTER = 1e-6


def check_normals(normals, n: int, name: str = "normals") -> np.ndarray:
    """Return ``(n, 3)`` unit normals, renormalised to float64 precision.

    Raises
    ------
    InputError
        When the shape is wrong, an entry is NaN/infinite, or a vector is not
        of unit length (within :data:`UNIT_TOLERANCE`).
    """
    arr = check_array(normals, name, (n, 3))
    length = np.linalg.norm(arr, axis=1)
    bad = np.abs(length - 1.0) > UNIT_TOLERANCE
    if bad.any():
        raise InputError(
            f"{name}: {int(bad.sum())} of {n} vectors are not unit length (lengths "
            f"{length[bad].min():.3g}..{length[bad].max():.3g}); normalise them or drop the "
            f"nx/ny/nz properties so they are estimated", field=name, code="range")
    return arr / length[:, None]


def flip_outward(xyz: np.ndarray, normals: np.ndarray,
                 viewpoints: np.ndarray | None = None) -> np.ndarray:
    """Return ``normals`` or ``-normals``, whichever points out of the object on the whole.

    Parameters
    ----------
    xyz : (n, 3) float
        Positions (metres).
    normals : (n, 3) float
        Unit normals, consistent with each other up to one global sign.
    viewpoints : (m, 3) float, optional
        Camera centres (metres). When given, the sign is chosen so the normals
        face the cameras: each point votes with ``max_j n . (v_j - p) / |v_j - p|``
        for both signs. Otherwise each point votes with ``n . (p - c) / |p - c|``,
        ``c`` the centroid, i.e. "away from the middle".

    Returns
    -------
    (n, 3) float64
    """
    if viewpoints is not None:
        d = viewpoints[None, :, :] - xyz[:, None, :]
        d /= np.maximum(np.linalg.norm(d, axis=2, keepdims=True), DIVISION_FLOOR)
        cos = np.einsum("nj,nmj->nm", normals, d)
        keep = cos.max(axis=1).sum() >= (-cos).max(axis=1).sum()
    else:
        r = xyz - xyz.mean(axis=0)
        r /= np.maximum(np.linalg.norm(r, axis=1, keepdims=True), DIVISION_FLOOR)
        keep = np.einsum("nj,nj->n", normals, r).sum() >= 0.0
    return normals if keep else -normals


def _orient_each(xyz: np.ndarray, normals: np.ndarray,
                 viewpoints: np.ndarray | None) -> np.ndarray:
    """Return normals flipped one by one to face the nearest viewpoint (or away
    from the centroid): the fallback when propagation is impossible."""
    if viewpoints is not None:
        d2 = ((xyz[:, None, :] - viewpoints[None, :, :]) ** 2).sum(axis=2)
        ref = viewpoints[d2.argmin(axis=1)] - xyz
    else:
        ref = xyz - xyz.mean(axis=0)
    sign = np.where(np.einsum("nj,nj->n", normals, ref) < 0.0, -1.0, 1.0)
    return normals * sign[:, None]


def _orient_consistent(o3d, xyz: np.ndarray, normals: np.ndarray, k: int,
                       rng: np.random.Generator) -> np.ndarray | None:
    """Return normals made consistent by open3d's tangent-plane propagation,
    or None when Qhull refuses the input even after a jitter."""
    diag = float(np.linalg.norm(np.ptp(xyz, axis=0)))
    for attempt in range(2):
        pts = xyz if attempt == 0 else xyz + rng.normal(scale=_JITTER * diag, size=xyz.shape)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        pcd.normals = o3d.utility.Vector3dVector(normals)
        try:
            pcd.orient_normals_consistent_tangent_plane(k)
        except RuntimeError as exc:
            # Qhull (used for the propagation graph) rejects exactly co-spherical
            # or co-planar sites; a sub-micron jitter of a copy cures that.
            log.debug("tangent-plane orientation failed (%s); retrying jittered", exc)
            continue
        return np.asarray(pcd.normals, dtype=np.float64)
    log.warning("tangent-plane orientation failed twice; orienting each normal on its own")
    return None



def pca_normals(xyz: np.ndarray, k: int, *, workers: int = -1
                ) -> tuple[np.ndarray, np.ndarray]:
    """Return unit normals (sign arbitrary) by PCA of each point's ``k`` nearest
    neighbours, and each point's distance to its ``k``-th neighbour.

    Parameters
    ----------
    xyz : (n, 3) float
        Positions (metres), n >= 3.
    k : int
        Neighbours per plane fit, the point itself included (3 <= k <= n).
    workers : int
        Threads for the k-d tree query (-1: all cores).

    Returns
    -------
    normals : (n, 3) float64
        Eigenvector of the smallest eigenvalue of each neighbourhood's covariance.
    radius : (n,) float64
        Distance (m) to the ``k``-th nearest neighbour: ``pi radius^2 / k`` is
        the surface area one point stands for.
    """
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(xyz).query(xyz, k=k, workers=workers)
    nb = xyz[idx]                                        # (n, k, 3)
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.matmul(nb.transpose(0, 2, 1), nb)
    _, vec = np.linalg.eigh(cov)                         # ascending eigenvalues
    return np.ascontiguousarray(vec[:, :, 0]), dist[:, -1]


def check_view(view, n: int, m: int) -> np.ndarray | None:
    """Return ``view`` as ``(n,)`` int64 indices into ``m`` viewpoints (None stays None).

    Raises
    ------
    InputError
        Wrong length, non-integer values or indices outside ``[0, m)``.
    """
    if view is None:
        return None
    v = check_array(view, "view", (n,))
    if n and ((v != np.round(v)).any() or v.min() < 0 or v.max() >= m):
        raise InputError(f"view: expected integer indices into the {m} viewpoints, got "
                         f"{v.min():g}..{v.max():g}", field="view", code="range")
    return v.astype(np.int64)


def orient_to_viewpoints(xyz: np.ndarray, normals: np.ndarray, viewpoints: np.ndarray,
                         view: np.ndarray | None = None) -> np.ndarray:
    """Return ``normals`` with each one's sign chosen to face the camera that saw its point.

    Parameters
    ----------
    xyz : (n, 3) float
        Positions (metres).
    normals : (n, 3) float
        Unit normals of any sign.
    viewpoints : (m, 3) float
        Camera centres (metres, same frame).
    view : (n,) int, optional
        Row of ``viewpoints`` that saw each point; may be omitted only for one
        camera. (Which of several cameras saw a point cannot be told from the
        geometry: on a cup, a point of the inside wall faces the camera looking
        in over the rim and turns its back on one at the other side.)

    Returns
    -------
    (n, 3) float64

    Raises
    ------
    InputError
        Several viewpoints and no ``view``.
    """
    if view is None:
        if len(viewpoints) != 1:
            raise InputError(f"view: with {len(viewpoints)} viewpoints each point needs the "
                             f"index of the camera that saw it (the cloud's 'view' property)",
                             field="view", code="missing")
        view = np.zeros(len(xyz), dtype=np.int64)
    ref_cos = np.einsum("nj,nj->n", normals, viewpoints[np.asarray(view)] - xyz)
    return normals * np.where(ref_cos < 0.0, -1.0, 1.0)[:, None]


def estimate_normals(xyz: np.ndarray, *, k: int = MESHING.k_normals_propagate,
                     orient: str = MESHING.orient,
                     viewpoints: np.ndarray | None = None, normals: np.ndarray | None = None,
                     seed: int = 0, view: np.ndarray | None = None) -> np.ndarray:
    """Return unit normals for a point cloud, pointing out of the object.

    Normals come from a PCA plane fit to the ``k`` nearest neighbours. In
    ``"view"`` mode (:func:`pca_normals`, numpy) each is flipped to face the
    camera that saw its point (:func:`orient_to_viewpoints`); otherwise
    (open3d ``estimate_normals``) their signs are made consistent by
    propagation over a Riemannian graph
    (``orient_normals_consistent_tangent_plane(k)``), and in ``"outward"`` mode
    one global flip (:func:`flip_outward`) makes them point away from the object
    (towards ``viewpoints`` when given).

    Parameters
    ----------
    xyz : (n, 3) float
        Positions in metres, n >= 3.
    k : int
        Neighbours for the plane fit and for the orientation graph (>= 3).
    orient : {"auto", "view", "outward", "tangent_plane"}
        ``"auto"`` is ``"view"`` when the camera of each point is known (one
        viewpoint, or ``view``), else ``"outward"``. ``"tangent_plane"`` stops
        after the propagation: neighbours agree but the global sign is
        whatever open3d left.
    viewpoints : (m, 3) float, optional
        Camera centres (metres) the cloud was seen from; ``"view"`` needs them.
    normals : (n, 3) float, optional
        Normals the cloud already has. When given they are validated (finite,
        unit length) and returned unchanged apart from renormalisation.
    seed : int
        Seeds the jitter used when the orientation graph's Delaunay step
        rejects degenerate (co-spherical) input.
    view : (n,) int, optional
        Row of ``viewpoints`` that saw each point (``"view"`` mode).

    Returns
    -------
    (n, 3) float64
        Unit normals.

    Raises
    ------
    InputError
        Bad shapes, NaN, fewer than 3 points, a bad ``k`` or ``orient``,
        ``"view"`` without viewpoints, view indices out of range, or given
        normals that are not unit vectors.
    """
    p = check_points(xyz, "xyz")
    if normals is not None:
        return check_normals(normals, len(p))
    if orient not in ORIENT_MODES:
        raise InputError(f"orient: expected one of {ORIENT_MODES}, got {orient!r}",
                         field="orient", code="format")
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 3:
        raise InputError(f"k: expected an integer >= 3 neighbours, got {k!r}",
                         field="k", code="range")
    if len(p) < 3:
        raise InputError(f"xyz: normals need at least 3 points, got {len(p)}",
                         field="xyz", code="empty")
    vp = None if viewpoints is None else check_points(viewpoints, "viewpoints")
    if orient == "auto":
        orient = "view" if vp is not None and (view is not None or len(vp) == 1) else "outward"
    k = int(min(k, len(p)))
    if orient == "view":
        if vp is None or len(vp) == 0:
            raise InputError("orient 'view': needs the camera viewpoints the cloud was seen "
                             "from (viewpoints=, or --viewpoint X Y Z)", field="viewpoints",
                             code="missing")
        n, _ = pca_normals(p, k)
        return orient_to_viewpoints(p, n, vp, check_view(view, len(p), len(vp)))
    import open3d as o3d  # heavy: loaded only when normals are propagated

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(k))
    n = np.asarray(pcd.normals, dtype=np.float64)
    consistent = _orient_consistent(o3d, p, n, k, np.random.default_rng(seed))
    n = _orient_each(p, n, vp) if consistent is None else consistent
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), DIVISION_FLOOR)
    if orient == "outward":
        n = flip_outward(p, n, vp)
    return n
