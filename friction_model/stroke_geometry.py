"""Where a straight stroke can run on a captured cloud: faces, line tests, coverage.

A face is the set of points whose normal is within an angle of a direction
``up`` (:func:`top_surface`); :func:`stroke_surface` keeps its outermost layer
seen along ``up`` in a frame whose third axis is ``up``, ready for batched
tests of candidate lines: :func:`validate_lines` says which lines a finger can
follow (supported along their length, smooth in height, inside a reach box),
:func:`covered_points` which face points each line touches. Everything works
on batches of lines (``(c, ...)`` arrays), in metres, in the robot base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from fgrasp_core.tolerances import COMPARISON_SLACK, DIVISION_FLOOR, NO_DIRECTION

from .estimated_cloud import EstimatedCloud
from .params import PLANNER, PlannerParams
from .pointcloud import PointCloud

__all__ = ["SAMPLE_STEP", "StrokeSurface", "unit_vector", "estimate_normals", "top_surface",
           "stroke_surface", "sample_fractions", "validate_lines", "bridge_gaps",
           "masked_slope", "masked_mean",
           "segment_distance", "covered_points", "n_covered", "surface_tilt"]

#: Spacing (m) of the samples along a line (support test, coverage along a stroke).
SAMPLE_STEP = 0.0025
_CHUNK = 64             # lines per distance matrix in covered_points


def unit_vector(v, name: str) -> np.ndarray:
    """Return the (3,) unit vector along ``v``.

    Raises
    ------
    InputError
        ``v`` is not 3 finite numbers, or is the zero vector.
    """
    u = check_vector(v, name, 3)
    norm = float(np.linalg.norm(u))
    if norm < NO_DIRECTION:
        raise InputError(f"{name}: must be a non-zero vector, got {u.tolist()}",
                         field=name, code="range")
    return u / norm


def estimate_normals(xyz: np.ndarray, *, k: int = PLANNER.normal_k) -> np.ndarray:
    """Return (n, 3) unit normals by PCA over each point's ``k`` nearest neighbours.

    Each normal points away from the cloud's centroid (outward on a convex-ish
    object; so the inside bottom of a cup faces down, not up).
    """
    from scipy.spatial import cKDTree

    xyz = np.asarray(xyz, dtype=np.float64)
    n = len(xyz)
    if n < 3:
        return np.tile([0.0, 0.0, 1.0], (n, 1))
    k = min(int(k), n)
    _, idx = cKDTree(xyz).query(xyz, k=k)
    nb = xyz[idx]                                           # (n, k, 3)
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)                 # (n, 3, 3)
    _, vec = np.linalg.eigh(cov)
    normal = vec[:, :, 0]                                   # smallest eigenvalue
    out = np.einsum("ij,ij->i", normal, xyz - xyz.mean(axis=0))
    return normal * np.where(out < 0, -1.0, 1.0)[:, None]


def top_surface(cloud: PointCloud, *, up=(0.0, 0.0, 1.0), top_angle: float = PLANNER.top_angle,
                fitted_normals: np.ndarray | None = None) -> np.ndarray:
    """Return the (n,) bool mask of points whose normal is within ``top_angle`` deg of ``up``.

    Uses the cloud's normals when it has them (either sign: a captured cloud's
    normals may face the camera), else the outward :func:`estimate_normals`
    (so ``up`` may also be a horizontal direction: the face looking that way), or
    ``fitted_normals`` (n, 3) when given: those already fitted, so that testing
    several faces fits them once.
    """
    up = unit_vector(up, "up")
    cos = math.cos(math.radians(top_angle))
    if cloud.normals is not None:
        return np.abs(cloud.normals @ up) >= cos
    normals = estimate_normals(cloud.xyz) if fitted_normals is None else fitted_normals
    return normals @ up >= cos


@dataclass(frozen=True, eq=False)
class StrokeSurface:
    """The face of a cloud looking along ``up``, ready for candidate-line tests.

    Attributes
    ----------
    top : (t,) int
        Indices of the face's points into the cloud.
    xy : (t, 2) float64
        Their coordinates in the plane normal to ``up`` (m).
    h : (t,) float64
        Their height along ``up`` (m).
    tree : scipy.spatial.cKDTree
        Over ``xy``.
    frame : (3, 3) float64
        Rows ``e1, e2, up``: base-frame coordinates -> ``(x, y, h)`` by ``p @ frame.T``.
    support : float
        A line sample needs a face point this close in ``xy`` (m).
    """

    top: np.ndarray
    xy: np.ndarray
    h: np.ndarray
    tree: object
    frame: np.ndarray
    support: float


def stroke_surface(estimated: EstimatedCloud, up: np.ndarray, top_angle: float,
                   params: PlannerParams = PLANNER, fitted_normals: np.ndarray | None = None
                   ) -> StrokeSurface:
    """Return the face of ``estimated`` looking along the unit ``up`` (outermost layer).

    Uses ``params.layer_cell``, ``layer_depth`` and ``support_radius``;
    ``fitted_normals`` as :func:`top_surface`.

    Raises
    ------
    InputError
        Fewer than three points have a normal within ``top_angle`` deg of ``up``.
    """
    from scipy.spatial import cKDTree

    mask = top_surface(estimated.cloud, up=up, top_angle=top_angle,
                       fitted_normals=fitted_normals)
    top = np.flatnonzero(mask)
    if len(top) < 3:
        raise InputError(f"estimated: the cloud has no top surface ({len(top)} points with a "
                         f"normal within {top_angle:g} deg of up {up.round(3).tolist()})",
                         field="estimated", code="empty")
    ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(up, ref)
    e1 /= np.linalg.norm(e1)
    frame = np.stack([e1, np.cross(up, e1), up])
    local = estimated.cloud.xyz[top] @ frame.T
    # keep the outermost layer seen along up: an inner wall behind a thin outer one
    # (a cup) faces the same way but is out of the finger's reach
    cell = np.floor(local[:, :2] / params.layer_cell).astype(np.int64)
    _, inv = np.unique(cell, axis=0, return_inverse=True)
    inv = inv.ravel()
    hmax = np.full(inv.max() + 1, -np.inf)
    np.maximum.at(hmax, inv, local[:, 2])
    outer = local[:, 2] >= hmax[inv] - params.layer_depth
    top, local = top[outer], local[outer]
    tree = cKDTree(local[:, :2])
    # a face seen at a grazing angle is sampled sparsely: the support radius grows
    # with the spacing of its points
    spacing = float(np.median(tree.query(local[:, :2], k=2)[0][:, 1]))
    return StrokeSurface(top=top, xy=local[:, :2], h=local[:, 2], tree=tree, frame=frame,
                         support=max(params.support_radius, 2.0 * spacing))


def validate_lines(surf: StrokeSurface, centre: np.ndarray, direction: np.ndarray,
                   length: np.ndarray, margin: float, reach: np.ndarray | None,
                   params: PlannerParams = PLANNER
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (valid (n,) bool, start (n, 3), end (n, 3)) of candidate lines.

    Lines are given in the face's plane: ``centre`` (n, 2) and unit ``direction``
    (n, 2) in ``surf.xy`` coordinates, ``length`` (n,) in m. A line is valid when
    every sample along it, extended by ``margin`` at both ends, has a face point
    within the support radius (but for gaps of up to ``params.max_gap``, see
    :func:`bridge_gaps`), its height profile is smooth (``params.max_jump``,
    ``max_range``, ``max_turn``) and both ends lie in ``reach`` ((2, 3) box or None).
    The ends are base-frame points at the mean height of the samples nearest them (at
    height 0 for a line whose extended ends have no face point near them: invalid).
    """
    n = len(centre)
    s = sample_fractions(length, margin)
    # the gaps bridged lie inside a line (bridge_gaps): one whose first or last sample has
    # no face point within the support radius is invalid, so only the others are sampled
    # whole (most random candidates run off a small face)
    span = length + 2 * margin
    ends = centre[:, None, :] + (span[:, None] * s[[0, -1]])[..., None] * direction[:, None, :]
    d_end, _ = surf.tree.query(ends.reshape(-1, 2), k=1, distance_upper_bound=surf.support)
    live = np.isfinite(d_end).reshape(n, 2).all(axis=1)
    half = (length / 2)[:, None]
    ok = np.zeros(n, bool)
    start = np.column_stack([centre - half * direction, np.zeros(n)]) @ surf.frame
    end = np.column_stack([centre + half * direction, np.zeros(n)]) @ surf.frame
    if live.any():
        ok[live], start[live], end[live] = _sampled_lines(
            surf, centre[live], direction[live], length[live], margin, reach, params, s)
    return ok, start, end


def sample_fractions(length: np.ndarray, margin: float) -> np.ndarray:
    """Return the (m,) places, as fractions in [-0.5, 0.5] of each line's length extended
    by ``margin`` (m) at both ends, where :func:`validate_lines` samples lines of
    ``length`` (n,): every :data:`SAMPLE_STEP` along the longest."""
    m = int(math.ceil((length.max() + 2 * margin) / SAMPLE_STEP)) + 1
    return np.linspace(-0.5, 0.5, m)


def _sampled_lines(surf: StrokeSurface, centre: np.ndarray, direction: np.ndarray,
                   length: np.ndarray, margin: float, reach: np.ndarray | None,
                   params: PlannerParams, s: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`validate_lines` on lines sampled at the fractions ``s`` (m,) of their
    extended length."""
    n, m = len(centre), len(s)
    ext = (length + 2 * margin)[:, None] * s[None, :]        # (n, m) signed distance from centre
    pts = centre[:, None, :] + ext[..., None] * direction[:, None, :]
    # the surface height under a sample: mean of its nearest top points (depth noise
    # of a millimetre or two would otherwise look like steps)
    d, j = surf.tree.query(pts.reshape(-1, 2), k=params.height_k,
                           distance_upper_bound=surf.support)
    found = np.isfinite(d)
    hk = np.where(found, surf.h[np.minimum(j, len(surf.h) - 1)], 0.0)
    cnt = found.sum(axis=1)
    supported = (cnt > 0).reshape(n, m)
    h = np.where(supported, (hk.sum(axis=1) / np.maximum(cnt, 1)).reshape(n, m), np.nan)
    inner = np.abs(ext) <= (length / 2)[:, None] + COMPARISON_SLACK
    ok, h = bridge_gaps(supported, h, params.max_gap)
    with np.errstate(invalid="ignore"):
        jump = np.nanmax(np.abs(np.diff(np.where(ok[:, None], h, 0.0), axis=1)), axis=1)
        hi_ = np.nanmax(np.where(inner, h, -np.inf), axis=1)
        lo_ = np.nanmin(np.where(inner, h, np.inf), axis=1)
    ok &= (jump <= params.max_jump) & (hi_ - lo_ <= params.max_range)
    # the face must not turn along the line: the slope of the height profile at its start
    # and at its end differ by at most max_turn (on a curved object a chord whose height
    # range passes can still span a 40-degree arc, and the robot refuses to press it)
    half_len = (length / 2)[:, None]
    w = np.minimum(params.turn_window, length / 3)[:, None]
    a0 = masked_slope(ext, h, inner & (ext <= -half_len + w))
    a1 = masked_slope(ext, h, inner & (ext >= half_len - w))
    turn = np.abs(np.arctan(a1) - np.arctan(a0))
    ok &= ~(turn > math.radians(params.max_turn))
    # ends: the mean height of the samples nearest each end of the stroke itself
    half = (length / 2)[:, None]
    end_zone = np.abs(np.abs(ext) - half) <= 2 * SAMPLE_STEP
    h0 = masked_mean(h, end_zone & (ext < 0) & supported)
    h1 = masked_mean(h, end_zone & (ext > 0) & supported)
    ok &= np.isfinite(h0) & np.isfinite(h1)
    a = centre - half * direction
    b = centre + half * direction
    start = np.column_stack([a, np.nan_to_num(h0)]) @ surf.frame
    end = np.column_stack([b, np.nan_to_num(h1)]) @ surf.frame
    if reach is not None:
        for p in (start, end):
            ok &= np.all((p >= reach[0]) & (p <= reach[1]), axis=1)
    return ok, start, end


def surface_tilt(xyz: np.ndarray, tree, points: np.ndarray, up: np.ndarray, radius: float,
                 k: int = 32, min_points: int = 6) -> np.ndarray:
    """Return the (n,) angles (deg) between the unit ``up`` (3,) and the plane fitted to the
    cloud points ``xyz`` (c, 3) within ``radius`` (m) of each of ``points`` (n, 3).

    ``tree`` is a ``scipy.spatial.cKDTree`` over ``xyz``; at most the ``k`` nearest
    points are fitted (least squares, the plane through their mean). What the
    camera saw, never the object model: a stroke pressed along ``-up`` whose end
    lies where the cloud turns away more than the finger follows is refused by the
    robot, so the planner tests it first. NaN where fewer than ``min_points`` points
    lie within ``radius``.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(points)
    if n == 0:
        return np.zeros(0)
    k = int(min(k, len(xyz)))
    d, j = tree.query(points, k=k, distance_upper_bound=radius)
    d, j = np.asarray(d).reshape(n, k), np.asarray(j).reshape(n, k)
    found = np.isfinite(d)
    cnt = found.sum(axis=1)
    nb = np.where(found[..., None], xyz[np.minimum(j, len(xyz) - 1)], 0.0)   # (n, k, 3)
    mean = nb.sum(axis=1) / np.maximum(cnt, 1)[:, None]
    q = np.where(found[..., None], nb - mean[:, None, :], 0.0)
    cov = np.einsum("nki,nkj->nij", q, q)
    _, vec = np.linalg.eigh(cov)
    cos = np.abs(vec[:, :, 0] @ np.asarray(up, dtype=np.float64))
    tilt = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    return np.where(cnt >= min_points, tilt, np.nan)


def bridge_gaps(supported: np.ndarray, h: np.ndarray, max_gap: float = PLANNER.max_gap
                ) -> tuple[np.ndarray, np.ndarray]:
    """Return (ok (n,), h (n, m) with gaps filled) for line samples ``supported`` (n, m).

    A line stays valid across a stretch of up to ``max_gap`` (m) with no face
    point (a thin blade lies inside the table filter's distance, a shiny
    face returns no depth) when both its ends are supported; the height
    there is interpolated linearly, so the step and range tests still apply.
    """
    n, m = supported.shape
    j = np.broadcast_to(np.arange(m), (n, m))
    last = np.maximum.accumulate(np.where(supported, j, -1), axis=1)
    nxt = np.minimum.accumulate(np.where(supported, j, m)[:, ::-1], axis=1)[:, ::-1]
    inside = (last >= 0) & (nxt < m)
    gap = np.where(supported, 0, nxt - last - 1)
    ok = (supported | inside).all(axis=1) & ((gap * SAMPLE_STEP).max(axis=1) <= max_gap)
    lo, hi = np.clip(last, 0, m - 1), np.clip(nxt, 0, m - 1)
    h_lo = np.take_along_axis(h, lo, axis=1)
    h_hi = np.take_along_axis(h, hi, axis=1)
    frac = (j - last) / np.maximum(nxt - last, 1)
    filled = np.where(supported, h, np.where(inside, h_lo + frac * (h_hi - h_lo), np.nan))
    return ok, filled


def masked_slope(x: np.ndarray, y: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Return the (n,) least-squares slopes dy/dx of the rows of ``x``, ``y`` (n, m) over
    ``mask`` (0 where undefined)."""
    m = mask & np.isfinite(y)
    cnt = np.maximum(m.sum(axis=1), 1)
    xm = np.where(m, x, 0.0).sum(axis=1) / cnt
    ym = np.where(m, np.nan_to_num(y), 0.0).sum(axis=1) / cnt
    dx = np.where(m, x - xm[:, None], 0.0)
    dy = np.where(m, np.nan_to_num(y) - ym[:, None], 0.0)
    var = (dx * dx).sum(axis=1)
    return np.where(var > DIVISION_FLOOR, (dx * dy).sum(axis=1) / np.maximum(var, DIVISION_FLOOR),
                    0.0)


def masked_mean(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Return the (n,) row means of ``x`` (n, m) over ``mask`` (NaN for an empty row)."""
    cnt = mask.sum(axis=1)
    total = np.where(mask, np.nan_to_num(x), 0.0).sum(axis=1)
    return np.where(cnt > 0, total / np.maximum(cnt, 1), np.nan)


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return (c, p) distances from points (p, d) to segments a -> b ((c, d) each)."""
    return _distance_and_place(points, a, b)[0]


def _distance_and_place(points: np.ndarray, a: np.ndarray, b: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Return (distance (c, p), place (c, p) in [0, 1]) of points (p, d) from segments
    a -> b ((c, d) each): the place is the fraction of the segment's length at the
    point's foot on it.

    One (c, p) array per coordinate, updated in place: the same sums in the same order
    as a (c, p, d) difference with ``einsum`` and ``norm``, a tenth of the time."""
    ab = b - a
    L2 = np.maximum(np.einsum("cd,cd->c", ab, ab), 1e-18)
    ap = [points[None, :, j] - a[:, j, None] for j in range(points.shape[1])]   # (c, p) each
    t = ap[0] * ab[:, 0, None]
    for j in range(1, len(ap)):
        t += ap[j] * ab[:, j, None]
    t /= L2[:, None]
    np.clip(t, 0.0, 1.0, out=t)
    d2 = np.zeros_like(t)
    for j, apj in enumerate(ap):
        apj -= t * ab[:, j, None]
        apj *= apj
        d2 += apj
    return np.sqrt(d2, out=d2), t


def covered_points(surf: StrokeSurface, start: np.ndarray, end: np.ndarray,
                   finger_radius: float, cover_dz: float = PLANNER.cover_dz):
    """Yield (chunk slice, (c, t) bool, (c, t) float) over chunks of the lines
    ``start`` -> ``end`` ((n, 3) each): the face points within ``finger_radius``
    (m, across the line) and ``cover_dz`` (m, in height) of each line, and where
    along it (fraction of its length) each point lies."""
    local_s = start @ surf.frame.T
    local_e = end @ surf.frame.T
    for c0 in range(0, len(start), _CHUNK):
        sl = slice(c0, c0 + _CHUNK)
        a, b = local_s[sl], local_e[sl]
        d, t = _distance_and_place(surf.xy, a[:, :2], b[:, :2])
        h_line = a[:, None, 2] + t * (b[:, None, 2] - a[:, None, 2])
        yield sl, (d <= finger_radius) & (np.abs(surf.h[None] - h_line) <= cover_dz), t


def n_covered(surf: StrokeSurface, start: np.ndarray, end: np.ndarray, finger_radius: float,
              cover_dz: float = PLANNER.cover_dz) -> int:
    """Return how many face points the one line ``start`` -> ``end`` ((3,) each) covers."""
    for _, hit, _ in covered_points(surf, start[None], end[None], finger_radius, cover_dz):
        return int(hit.sum())
    return 0
