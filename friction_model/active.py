"""Active haptic exploration: where to stroke next, and the bookkeeping of many strokes.

:func:`propose_stroke` looks at an :class:`EstimatedCloud` and proposes the next
straight stroke on the object's top surface (points whose normal is within
``top_angle`` of ``up``) that most reduces the expected uncertainty: a stroke
through a region informs the whole region (the estimator marks every point of
a touched supervoxel explored), so a candidate line scores the area-weighted
predicted variance of the regions it crosses that no stroke has touched yet,
plus that of every region of the colour classes it runs over far enough to
teach them (:mod:`friction_model.color_classes`: the colour model spreads one
touch of a colour over all of it). While no stroke has found an edge within
one colour, lines parallel to earlier strokes score less. Every candidate is
scored at once (one distance matrix per chunk of candidates), then two rounds
of local search vary the best; the choice is deterministic for a seed.

:func:`random_stroke` draws a straight stroke on the same surface at random
(the baseline), :func:`concatenate_traces` joins strokes into one trace so the
model is refitted with all of them, :func:`area_weighted_sd` is the stopping
statistic, and :func:`prior_cloud` is the estimate before any stroke (every
point equally unknown) from which a first stroke can be planned.

Area weighting: the cloud's density varies with distance and view, so each
point stands for the surface of the voxel it occupies (``voxel_size`` a side,
area ``voxel_size**2`` shared equally among the points in that voxel); an
area-weighted mean is the mean over occupied voxels of the within-voxel mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_points, check_positive, check_vector

from .color_classes import DEFAULT_CHROMA_TOLERANCE, color_classes
from .estimated_cloud import EstimatedCloud
from .haptics import HapticTrace
from .params import PLANNER, SUPERVOXELS
from .pointcloud import PointCloud

__all__ = ["StrokeProposal", "propose_stroke", "random_stroke", "concatenate_traces",
           "area_weighted_sd", "point_areas", "top_surface", "estimate_normals",
           "prior_cloud", "DEFAULT_VOXEL_SIZE", "DEFAULT_STROKE_LENGTH"]

#: Edge (m) of the voxel whose area a point stands for (the supervoxels' voxel).
DEFAULT_VOXEL_SIZE = PLANNER.voxel_size
#: Bounds (m) of a proposed stroke's length (the library strokes are up to 15 cm).
DEFAULT_STROKE_LENGTH = PLANNER.length
_NORMAL_K = PLANNER.normal_k
_SAMPLE_STEP = 0.0025   # spacing (m) of the support test along a candidate line
_SUPPORT_RADIUS = PLANNER.support_radius
_LAYER_CELL = PLANNER.layer_cell
_LAYER_DEPTH = PLANNER.layer_depth
_AXIS_SPREAD = PLANNER.axis_spread
_HEIGHT_K = PLANNER.height_k
_MAX_JUMP = PLANNER.max_jump
_MAX_RANGE = PLANNER.max_range
_MAX_TURN = PLANNER.max_turn
_TURN_WINDOW = PLANNER.turn_window
_MAX_GAP = PLANNER.max_gap
_COVER_DZ = PLANNER.cover_dz
_RANDOM_BATCH = 128     # random-stroke draws tested at once
_NEAR_BEST = PLANNER.near_best
_CHUNK = 64             # candidates scored per distance matrix
_REFINE_ROUNDS = 2      # rounds of local search around the best candidates
_REFINE_TOP = 32        # best candidates varied per round
_REFINE_VARIANTS = 8    # variants of each
_FULL_COLOR_LENGTH = PLANNER.full_color_length
_EDGE_MU = PLANNER.edge_mu
_END_TRIM = PLANNER.end_trim
_MIN_COLOR_LENGTH = PLANNER.min_color_length
# (the values and their reasons: friction_model.params.PLANNER)


@dataclass(frozen=True, eq=False)
class StrokeProposal:
    """A straight stroke to run next, and why.

    Attributes
    ----------
    start, end : (3,) float64
        End points on the top surface, robot base frame, m.
    score : float
        Area-weighted predicted variance the stroke is expected to remove
        (m^2 x mu^2, times the focus weights when a focus was given).
    expected_sd_reduction : float
        Expected drop of :func:`area_weighted_sd` if every region the stroke
        crosses became as well known as the explored ones are now.
    n_points_covered : int
        Cloud points within ``finger_radius`` of the line.
    regions : tuple of int
        Regions the stroke crosses (at least ``min_region_points`` covered).
    new_regions : tuple of int
        Of those, the ones no previous stroke touched.
    length : float
        m.
    focus_distance : float
        Smallest distance (m) from the line to a focus point (NaN without focus).
    n_candidates : int
        Candidate lines tried (drawn, then varied around the best).
    n_valid : int
        Candidates lying on the top surface, inside ``reach``.
    seed : int
    up : (3,) float64
        Unit normal of the face the stroke runs on (the finger presses along ``-up``).
    """

    start: np.ndarray
    end: np.ndarray
    score: float
    expected_sd_reduction: float
    n_points_covered: int
    regions: tuple
    new_regions: tuple
    length: float
    focus_distance: float
    n_candidates: int
    n_valid: int
    seed: int
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def to_dict(self) -> dict:
        """Return the JSON-ready form (NaN becomes None)."""
        fd = self.focus_distance
        return {"start": [float(x) for x in self.start], "end": [float(x) for x in self.end],
                "score": float(self.score),
                "expected_sd_reduction": float(self.expected_sd_reduction),
                "n_points_covered": int(self.n_points_covered),
                "regions": [int(r) for r in self.regions],
                "new_regions": [int(r) for r in self.new_regions],
                "length": float(self.length),
                "focus_distance": None if not math.isfinite(fd) else float(fd),
                "n_candidates": int(self.n_candidates), "n_valid": int(self.n_valid),
                "seed": int(self.seed), "up": [float(x) for x in self.up]}


# ---------------------------------------------------------------------- geometry
def estimate_normals(xyz: np.ndarray, *, k: int = _NORMAL_K) -> np.ndarray:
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


def top_surface(cloud: PointCloud, *, up=(0.0, 0.0, 1.0), top_angle: float = 30.0
                ) -> np.ndarray:
    """Return the (n,) bool mask of points whose normal is within ``top_angle`` deg of ``up``.

    Uses the cloud's normals when it has them (either sign: a captured cloud's
    normals may face the camera), else the outward :func:`estimate_normals`
    (so ``up`` may also be a horizontal direction: the face looking that way).
    """
    up = _unit(up, "up")
    cos = math.cos(math.radians(top_angle))
    if cloud.normals is not None:
        return np.abs(cloud.normals @ up) >= cos
    return estimate_normals(cloud.xyz) @ up >= cos


def point_areas(xyz: np.ndarray, voxel_size: float = DEFAULT_VOXEL_SIZE) -> np.ndarray:
    """Return (n,) the surface area (m^2) each point stands for.

    Each occupied voxel of edge ``voxel_size`` stands for ``voxel_size**2`` of
    surface, shared equally among its points.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    if len(xyz) == 0:
        return np.zeros(0)
    keys = np.floor((xyz - xyz.min(axis=0)) / voxel_size).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    return voxel_size ** 2 / counts[inv.ravel()]


def area_weighted_sd(estimated: EstimatedCloud, *, voxel_size: float = DEFAULT_VOXEL_SIZE
                     ) -> float:
    """Return the mean predicted SD of friction, weighted by the area each point stands for.

    ``sum(a_i sd_i) / sum(a_i)`` with ``a_i`` from :func:`point_areas`: the mean
    over occupied ``voxel_size`` voxels of the mean SD of their points, so a
    densely seen face does not outweigh a sparsely seen one of the same size.

    Raises
    ------
    InputError
        An empty cloud or a non-positive ``voxel_size``.
    """
    check_positive(voxel_size, "voxel_size")
    if len(estimated) == 0:
        raise InputError("estimated: has no points", field="estimated", code="empty")
    a = point_areas(estimated.cloud.xyz, voxel_size)
    return float(np.sum(a * estimated.mu_sd) / np.sum(a))


def prior_cloud(cloud: PointCloud, *, mu_var: float = 1.0, seed: int = 0,
                voxel_resolution: float = SUPERVOXELS.voxel_resolution,
                seed_resolution: float = SUPERVOXELS.seed_resolution,
                **filter_kwargs) -> EstimatedCloud:
    """Return the object points before any stroke: regions, every point equally unknown.

    Filters ``cloud`` as :func:`friction_model.estimate_friction` does
    (``filter_kwargs`` go to :func:`friction_model.filtering.filter_cloud`),
    cuts it into supervoxels and sets ``mu = 0``, ``mu_var`` everywhere, nothing
    explored, so :func:`propose_stroke` can plan a first stroke from geometry.
    """
    from .filtering import filter_cloud
    from .supervoxels import supervoxels

    check_positive(mu_var, "mu_var")
    filt = filter_cloud(cloud, seed=seed, **filter_kwargs)
    obj = cloud.select(filt.index)
    sv = supervoxels(obj.xyz, obj.rgb, obj.normals, voxel_resolution=voxel_resolution,
                     seed_resolution=seed_resolution)
    n = len(obj)
    return EstimatedCloud(obj, np.zeros(n), np.full(n, float(mu_var)), sv.labels,
                          np.zeros(n, bool))


def concatenate_traces(traces) -> HapticTrace:
    """Return one trace holding every sample of ``traces``, in order, times increasing.

    Each trace's times are shifted to start one sample interval (its median
    spacing, 0.01 s for a single sample) after the previous trace's last time.

    Raises
    ------
    InputError
        No trace, or an element that is not a HapticTrace.
    """
    if isinstance(traces, HapticTrace):
        return traces
    traces = list(traces)
    if not traces:
        raise InputError("traces: need at least one stroke", field="traces", code="empty")
    for i, tr in enumerate(traces):
        if not isinstance(tr, HapticTrace):
            raise InputError(f"traces[{i}]: expected a HapticTrace, got {type(tr).__name__}",
                             field="traces", code="format")
    ts, end = [], -math.inf
    for tr in traces:
        if len(tr) == 0:
            ts.append(tr.t)
            continue
        dt = float(np.median(np.diff(tr.t))) if len(tr) > 1 else 0.01
        dt = dt if dt > 0 else 0.01
        shift = 0.0 if not math.isfinite(end) else end + dt - float(tr.t[0])
        t = tr.t + shift
        ts.append(t)
        end = float(t[-1])
    return HapticTrace(np.concatenate([tr.contact_xyz for tr in traces]),
                       np.concatenate([tr.f_tangential for tr in traces]),
                       np.concatenate([tr.f_normal for tr in traces]), np.concatenate(ts))


# ---------------------------------------------------------------------- checks
def _unit(v, name: str) -> np.ndarray:
    u = check_vector(v, name, 3)
    norm = float(np.linalg.norm(u))
    if norm < 1e-9:
        raise InputError(f"{name}: must be a non-zero vector, got {u.tolist()}",
                         field=name, code="range")
    return u / norm


def _check_length(length) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in length)
    except (TypeError, ValueError):
        raise InputError(f"length: expected (min, max) in m, got {length!r}", field="length",
                         code="format") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.01 <= lo <= hi <= 0.3):
        raise InputError(f"length: need 0.01 <= min <= max <= 0.3 m, got ({lo}, {hi})",
                         field="length", code="range")
    return lo, hi


def _check_reach(reach) -> np.ndarray | None:
    if reach is None:
        return None
    box = check_array(reach, "reach", (2, 3))
    if np.any(box[0] > box[1]):
        raise InputError(f"reach: expected [[xmin, ymin, zmin], [xmax, ymax, zmax]] with "
                         f"min <= max, got {box.tolist()}", field="reach", code="range")
    return box


def _check_count(value, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= value <= hi:
        raise InputError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}",
                         field=name, code="range")
    return int(value)


# ---------------------------------------------------------------------- candidates
@dataclass(frozen=True, eq=False)
class _Surface:
    """The top surface of a cloud, ready for candidate tests."""

    top: np.ndarray       # (t,) indices of top points into the cloud
    xy: np.ndarray        # (t, 2) their coordinates in the plane normal to up
    h: np.ndarray         # (t,) their height along up
    tree: object          # cKDTree over xy
    frame: np.ndarray     # (3, 3) rows: e1, e2, up
    support: float        # a line sample needs a surface point this close (m)


def _surface(estimated: EstimatedCloud, up: np.ndarray, top_angle: float) -> _Surface:
    from scipy.spatial import cKDTree

    mask = top_surface(estimated.cloud, up=up, top_angle=top_angle)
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
    cell = np.floor(local[:, :2] / _LAYER_CELL).astype(np.int64)
    _, inv = np.unique(cell, axis=0, return_inverse=True)
    inv = inv.ravel()
    hmax = np.full(inv.max() + 1, -np.inf)
    np.maximum.at(hmax, inv, local[:, 2])
    outer = local[:, 2] >= hmax[inv] - _LAYER_DEPTH
    top, local = top[outer], local[outer]
    tree = cKDTree(local[:, :2])
    # a face seen at a grazing angle is sampled sparsely: the support radius grows
    # with the spacing of its points
    spacing = float(np.median(tree.query(local[:, :2], k=2)[0][:, 1]))
    return _Surface(top=top, xy=local[:, :2], h=local[:, 2], tree=tree, frame=frame,
                    support=max(_SUPPORT_RADIUS, 2.0 * spacing))


def _draw(surf: _Surface, rng: np.random.Generator, n: int, lo: float, hi: float,
          weight: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Return candidate centres (n, 2) and unit directions (n, 2) and lengths, in surface xy."""
    if weight is not None and weight.sum() > 0:
        # half the centres where the weight is, half uniform over the surface
        m = n // 2
        p = weight / weight.sum()
        c = np.concatenate([rng.choice(len(surf.xy), m, p=p),
                            rng.choice(len(surf.xy), n - m)])
    else:
        c = rng.choice(len(surf.xy), n)
    # half the directions along the surface's long axis (a handle, a blade, the
    # strip of a cup's side that faces the finger), half uniform
    cov = np.cov(surf.xy.T)
    _, v = np.linalg.eigh(cov)
    axis = math.atan2(v[1, 1], v[0, 1])
    phi = rng.uniform(0.0, math.pi, n)
    half = n // 2
    phi[:half] = axis + rng.normal(0.0, math.radians(_AXIS_SPREAD), half)
    length = rng.uniform(lo, hi, n)
    return surf.xy[c], np.column_stack([np.cos(phi), np.sin(phi)]), length


def _validate(surf: _Surface, centre, direction, length, margin: float, reach, frame
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (valid (n,), start (n, 3), end (n, 3)) of candidate lines.

    A line is valid when every sample along it, extended by ``margin`` at both
    ends, has a top point within the support radius (but for gaps of up to
    :data:`_MAX_GAP`, see :func:`_bridge_gaps`), its height profile is smooth
    (steps and range a finger follows) and both ends lie in ``reach``.
    """
    n = len(centre)
    m = int(math.ceil((length.max() + 2 * margin) / _SAMPLE_STEP)) + 1
    s = np.linspace(-0.5, 0.5, m)                            # fraction of the extended length
    ext = (length + 2 * margin)[:, None] * s[None, :]        # (n, m) signed distance from centre
    pts = centre[:, None, :] + ext[..., None] * direction[:, None, :]
    # the surface height under a sample: mean of its nearest top points (depth noise
    # of a millimetre or two would otherwise look like steps)
    d, j = surf.tree.query(pts.reshape(-1, 2), k=_HEIGHT_K, distance_upper_bound=surf.support)
    found = np.isfinite(d)
    hk = np.where(found, surf.h[np.minimum(j, len(surf.h) - 1)], 0.0)
    cnt = found.sum(axis=1)
    supported = (cnt > 0).reshape(n, m)
    h = np.where(supported, (hk.sum(axis=1) / np.maximum(cnt, 1)).reshape(n, m), np.nan)
    inner = np.abs(ext) <= (length / 2)[:, None] + 1e-12
    ok, h = _bridge_gaps(supported, h)
    with np.errstate(invalid="ignore"):
        jump = np.nanmax(np.abs(np.diff(np.where(ok[:, None], h, 0.0), axis=1)), axis=1)
        hi_ = np.nanmax(np.where(inner, h, -np.inf), axis=1)
        lo_ = np.nanmin(np.where(inner, h, np.inf), axis=1)
    ok &= (jump <= _MAX_JUMP) & (hi_ - lo_ <= _MAX_RANGE)
    # the face must not turn along the line: the slope of the height profile at its start
    # and at its end differ by at most _MAX_TURN (on a curved object a chord whose height
    # range passes can still span a 40-degree arc, and the robot refuses to press it)
    half_len = (length / 2)[:, None]
    w = np.minimum(_TURN_WINDOW, length / 3)[:, None]
    a0 = _masked_slope(ext, h, inner & (ext <= -half_len + w))
    a1 = _masked_slope(ext, h, inner & (ext >= half_len - w))
    turn = np.abs(np.arctan(a1) - np.arctan(a0))
    ok &= ~(turn > math.radians(_MAX_TURN))
    # ends: the mean height of the samples nearest each end of the stroke itself
    half = (length / 2)[:, None]
    end_zone = np.abs(np.abs(ext) - half) <= 2 * _SAMPLE_STEP
    h0 = _masked_mean(h, end_zone & (ext < 0) & supported)
    h1 = _masked_mean(h, end_zone & (ext > 0) & supported)
    ok &= np.isfinite(h0) & np.isfinite(h1)
    a = centre - half * direction
    b = centre + half * direction
    start = np.column_stack([a, np.nan_to_num(h0)]) @ frame
    end = np.column_stack([b, np.nan_to_num(h1)]) @ frame
    if reach is not None:
        for p in (start, end):
            ok &= np.all((p >= reach[0]) & (p <= reach[1]), axis=1)
    return ok, start, end


def _bridge_gaps(supported: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (ok (n,), h (n, m) with gaps filled) for line samples ``supported`` (n, m).

    A line stays valid across a stretch of up to :data:`_MAX_GAP` with no top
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
    ok = (supported | inside).all(axis=1) & ((gap * _SAMPLE_STEP).max(axis=1) <= _MAX_GAP)
    lo, hi = np.clip(last, 0, m - 1), np.clip(nxt, 0, m - 1)
    h_lo = np.take_along_axis(h, lo, axis=1)
    h_hi = np.take_along_axis(h, hi, axis=1)
    frac = (j - last) / np.maximum(nxt - last, 1)
    filled = np.where(supported, h, np.where(inside, h_lo + frac * (h_hi - h_lo), np.nan))
    return ok, filled


def _masked_slope(x: np.ndarray, y: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Return the least-squares slope dy/dx of each row over ``mask`` (0 when undefined)."""
    m = mask & np.isfinite(y)
    cnt = np.maximum(m.sum(axis=1), 1)
    xm = np.where(m, x, 0.0).sum(axis=1) / cnt
    ym = np.where(m, np.nan_to_num(y), 0.0).sum(axis=1) / cnt
    dx = np.where(m, x - xm[:, None], 0.0)
    dy = np.where(m, np.nan_to_num(y) - ym[:, None], 0.0)
    var = (dx * dx).sum(axis=1)
    return np.where(var > 1e-12, (dx * dy).sum(axis=1) / np.maximum(var, 1e-12), 0.0)


def _masked_mean(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Return the row means of ``x`` over ``mask`` (NaN for an empty row)."""
    cnt = mask.sum(axis=1)
    total = np.where(mask, np.nan_to_num(x), 0.0).sum(axis=1)
    return np.where(cnt > 0, total / np.maximum(cnt, 1), np.nan)


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return (c, p) distances from points (p, d) to segments a -> b ((c, d) each)."""
    ab = b - a
    L2 = np.maximum(np.einsum("cd,cd->c", ab, ab), 1e-18)
    ap = points[None, :, :] - a[:, None, :]                  # (c, p, d)
    t = np.clip(np.einsum("cpd,cd->cp", ap, ab) / L2[:, None], 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[:, None, :], axis=2)


@dataclass(frozen=True, eq=False)
class _Gain:
    """What each region would give if a stroke informed it."""

    region_index: np.ndarray   # (n,) dense region index of each point
    var_gain: np.ndarray       # (r,) area-weighted variance removed (with focus weights)
    sd_gain: np.ndarray        # (r,) area-weighted SD removed / total area
    new: np.ndarray            # (r,) bool: not touched yet
    labels: np.ndarray         # (r,) region labels
    color_id: np.ndarray       # (r,) colour class of each region (color_classes)


def _gains(estimated: EstimatedCloud, touched_xyz, finger_radius, revisit_weight, voxel_size,
           focus_xyz, focus_weight, focus_radius,
           color_tolerance=DEFAULT_CHROMA_TOLERANCE) -> _Gain:
    from scipy.spatial import cKDTree

    xyz = estimated.cloud.xyz
    labels, ridx = np.unique(estimated.region, return_inverse=True)
    ridx = ridx.ravel()
    r = len(labels)
    touched = np.bincount(ridx, estimated.explored.astype(float), r) > 0
    if touched_xyz is not None and len(touched_xyz):
        near = cKDTree(touched_xyz).query(xyz, distance_upper_bound=finger_radius + 0.002)[0]
        touched |= np.bincount(ridx, np.isfinite(near).astype(float), r) > 0
    var = estimated.mu_var
    # a region a stroke informs becomes as well known as the explored ones are now
    known = float(np.median(var[estimated.explored])) if estimated.explored.any() else 0.0
    a = point_areas(xyz, voxel_size)
    w = np.ones(len(xyz))
    if focus_xyz is not None and len(focus_xyz):
        d = cKDTree(focus_xyz).query(xyz)[0]
        w = 1.0 + focus_weight * np.exp(-0.5 * (d / focus_radius) ** 2)
    dvar = a * w * np.maximum(var - known, 0.0)
    dsd = a * np.maximum(np.sqrt(var) - math.sqrt(known), 0.0)
    factor = np.where(touched, revisit_weight, 1.0)
    color_id = color_classes(estimated.cloud.rgb, estimated.region,
                             chroma_tolerance=color_tolerance)
    return _Gain(region_index=ridx, var_gain=np.bincount(ridx, dvar, r) * factor,
                 sd_gain=np.bincount(ridx, dsd, r) * factor / a.sum(), new=~touched,
                 labels=labels, color_id=color_id)


def _scores(cover: np.ndarray, taught: np.ndarray, gain: _Gain, color_weight: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Return (score (c,), expected SD reduction (c,)) of lines crossing ``cover`` (c, r)
    and teaching the shares ``taught`` (c, k) of the colour classes.

    ``(1 - w)`` times the gain of the regions crossed plus ``w`` times the gain of
    the regions of each colour class times the share the line teaches of it
    (touching a colour informs all surface of that colour in the colour model).
    """
    c = cover.astype(float)
    score, sd = c @ gain.var_gain, c @ gain.sd_gain
    if color_weight > 0:
        k = taught.shape[1]
        class_var = np.bincount(gain.color_id, gain.var_gain, k)
        class_sd = np.bincount(gain.color_id, gain.sd_gain, k)
        score = (1 - color_weight) * score + color_weight * (taught @ class_var)
        sd = (1 - color_weight) * sd + color_weight * (taught @ class_sd)
    return score, sd


def propose_stroke(estimated: EstimatedCloud, *, touched_xyz=None, length=DEFAULT_STROKE_LENGTH,
                   n_candidates: int = 1024, seed: int = 0, up=(0.0, 0.0, 1.0), reach=None,
                   finger_radius: float = PLANNER.finger_radius,
                   margin: float = PLANNER.margin,
                   top_angle: float = PLANNER.top_angle, min_region_points: int = 3,
                   revisit_weight: float = 0.0, voxel_size: float = DEFAULT_VOXEL_SIZE,
                   focus_xyz=None, focus_weight: float = 4.0, focus_radius: float = 0.03,
                   color_weight: float = PLANNER.color_weight,
                   color_tolerance: float = DEFAULT_CHROMA_TOLERANCE, strokes=None,
                   direction_diversity: float = PLANNER.direction_diversity, avoid_xyz=None,
                   avoid_radius: float = PLANNER.avoid_radius) -> StrokeProposal:
    """Return the straight top-surface stroke that most reduces the expected uncertainty.

    Parameters
    ----------
    estimated : EstimatedCloud
        Object points with ``mu_var``, ``region`` and ``explored`` (base frame, m);
        e.g. ``EstimatedCloud.from_ply(...)`` of ``fgrasp estimate``'s output.
    touched_xyz : (k, 3) float, optional
        Contact points of previous strokes; their regions count as known
        (beside the ``explored`` mask).
    length : (2,) float
        Bounds of the stroke length, m (within [0.01, 0.3]).
    n_candidates : int
        Candidate lines drawn (centres on the top surface, half of them where
        the expected gain is; half the directions along the surface's long
        axis; random lengths). Two rounds of local search then vary the 32
        best eight ways each (moved along themselves, turned, lengthened).
    seed : int
        Seed of the candidates; same inputs and seed give the same stroke.
    up : (3,) float
        The world's up direction.
    reach : (2, 3) float, optional
        ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` (m): both ends must lie in
        this box (and so the whole line). None: anywhere.
    finger_radius : float
        Points within this distance (m, across the line) are touched.
    margin : float
        The line, extended this far (m) at both ends, must stay on the top surface.
    top_angle : float
        Degrees between a point's normal and ``up`` for it to count as top surface.
    min_region_points : int
        A region counts as crossed when at least this many of its points are covered.
    revisit_weight : float
        Weight in [0, 1] of a region already touched (0: touching it again gains nothing).
    voxel_size : float
        See :func:`point_areas`.
    focus_xyz : (f, 3) float, optional
        Points where the uncertainty matters most (e.g. planned grasp contacts):
        the variance of points near them is weighted by
        ``1 + focus_weight * exp(-d^2 / (2 focus_radius^2))``, and when any
        valid line passes within ``focus_radius`` of a focus point only such
        lines are kept.
    focus_weight, focus_radius : float
        >= 0 and m > 0.
    color_weight : float
        In [0, 1]: the share of the score given to colour coverage. The score
        is ``(1 - color_weight)`` times the gain of the regions the line
        crosses plus ``color_weight`` times the gain of the regions of each
        colour class (:func:`friction_model.color_classes.color_classes`)
        times the share of it the line teaches: the length it runs over the
        class in its inner part (3 mm in from each end) over 4 cm, at most 1,
        and 0 below 8 mm (the colour model spreads what one touch of a colour
        teaches over all surface of that colour, so a first stroke planned
        from geometry alone runs over the most colours; a shorter stretch
        yields no sample the association keeps).
    color_tolerance : float
        Chromaticity difference within which regions link into one colour
        class, > 0 (shading, which changes brightness, does not split a class).
    strokes : (k, 2, 3) float, optional
        Start and end (m) of the strokes so far.
    direction_diversity : float
        In [0, 1]. While no stroke has found two frictions within one colour
        class (the explored regions of every class agree within 0.1), a
        line's score is multiplied by ``1 - direction_diversity * |cos a|``,
        ``a`` its smallest angle to a previous stroke: two materials of one
        colour differ only in where their edge runs, and a stroke parallel to
        an earlier one cannot cross an edge parallel to that one either. Once
        such an edge is found, strokes parallel to the one that crossed it
        trace it, and the factor is off.
    avoid_xyz : (a, 3) float, optional
        End points of strokes the robot refused (out of reach, the arm would
        touch the table): no line may start or end within ``avoid_radius``
        (m, > 0) of one.

    Returns
    -------
    StrokeProposal
        The valid line of highest score; among lines within 5 % (of the
        spread of the candidates' scores) of the best, the one crossing fewest
        already-touched regions, then the longest.

    Raises
    ------
    InputError
        Bad parameters, a cloud without top surface, or no valid line (the
        top surface is smaller than ``length[0]`` plus margins, or out of ``reach``).
    """
    ctx = _prepare(estimated, length=length, n_candidates=n_candidates, up=up, reach=reach,
                   finger_radius=finger_radius, margin=margin, top_angle=top_angle,
                   min_region_points=min_region_points, voxel_size=voxel_size)
    if not 0.0 <= float(revisit_weight) <= 1.0:
        raise InputError(f"revisit_weight must be in [0, 1], got {revisit_weight!r}",
                         field="revisit_weight", code="range")
    if not 0.0 <= float(color_weight) <= 1.0:
        raise InputError(f"color_weight must be in [0, 1], got {color_weight!r}",
                         field="color_weight", code="range")
    check_positive(color_tolerance, "color_tolerance")
    if touched_xyz is not None:
        touched_xyz = check_points(touched_xyz, "touched_xyz", allow_empty=True)
    if not 0.0 <= float(direction_diversity) <= 1.0:
        raise InputError(f"direction_diversity must be in [0, 1], got {direction_diversity!r}",
                         field="direction_diversity", code="range")
    previous = _check_strokes(strokes)
    if avoid_xyz is not None:
        avoid_xyz = check_points(avoid_xyz, "avoid_xyz", allow_empty=True)
    check_positive(avoid_radius, "avoid_radius")
    if focus_xyz is not None:
        focus_xyz = check_points(focus_xyz, "focus_xyz", allow_empty=True)
        if not (math.isfinite(float(focus_weight)) and focus_weight >= 0):
            raise InputError(f"focus_weight must be a finite number >= 0, got {focus_weight!r}",
                             field="focus_weight", code="range")
        check_positive(focus_radius, "focus_radius")
    surf, lo, hi, reach_box = ctx
    gain = _gains(estimated, touched_xyz, finger_radius, float(revisit_weight), voxel_size,
                  focus_xyz, float(focus_weight), float(focus_radius), float(color_tolerance))
    point_gain = gain.var_gain[gain.region_index[surf.top]]
    rng = np.random.default_rng(seed)
    diversity = float(direction_diversity) if (
        len(previous) and not _edge_within_a_colour(estimated, gain)) else 0.0

    def evaluate(lines):
        centre, direction, lens = lines
        ok, start, end = _validate(surf, centre, direction, lens, margin, reach_box,
                                   surf.frame)
        if avoid_xyz is not None and len(avoid_xyz):
            for p in (start, end):
                d = np.linalg.norm(p[:, None, :] - avoid_xyz[None, :, :], axis=2)
                ok &= d.min(axis=1) > avoid_radius
        valid = np.flatnonzero(ok)
        focus_d = np.full(len(valid), np.nan)
        if len(valid) and focus_xyz is not None and len(focus_xyz):
            focus_d = _segment_distance(focus_xyz, start[valid], end[valid]).min(axis=1)
        cover, taught = _cover(estimated, surf, start[valid], end[valid], finger_radius,
                               min_region_points, gain)
        score, sd_red = _scores(cover, taught, gain, float(color_weight))
        if diversity > 0 and len(valid):
            d = end[valid] - start[valid]
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            score = score * (1.0 - diversity * np.abs(d @ previous.T).max(axis=1))
        return ok, start, end, valid, focus_d, cover, score, sd_red

    def eligible(focus_d):
        # near a focus point when any line is, else every valid line
        near = focus_d <= focus_radius
        return near if near.any() else np.ones(len(focus_d), bool)

    lines = _draw(surf, rng, n_candidates, lo, hi, point_gain)
    pool = list(evaluate(lines))
    if len(pool[3]) == 0:
        raise _no_line(lo, margin, reach_box)
    for _ in range(_REFINE_ROUNDS):
        # the best lines, shifted along themselves, lengthened and turned a little: a
        # line across three materials of a hammer fits in a window a few mm wide;
        # only the variants are scored, then joined to the pool
        valid, focus_d, score = pool[3], pool[4], pool[6]
        keep = np.flatnonzero(eligible(focus_d))
        top = valid[keep[np.argsort(-score[keep], kind="stable")[:_REFINE_TOP]]]
        new = _variants(lines, top, rng, lo, hi)
        more = evaluate(new)
        offset = len(lines[0])
        lines = tuple(np.concatenate([a, b]) for a, b in zip(lines, new, strict=True))
        pool = [np.concatenate([a, b + offset if k == 3 else b])
                for k, (a, b) in enumerate(zip(pool, more, strict=True))]
    ok, start, end, valid, focus_d, cover, score, sd_red = pool
    keep = eligible(focus_d)
    valid, focus_d, cover, score, sd_red = (x[keep] for x in (valid, focus_d, cover, score,
                                                              sd_red))
    lens = lines[2]
    # among the lines near the best score, the one re-touching least of what is
    # known, then the longer, then the first drawn
    overlap = cover.astype(float) @ (~gain.new).astype(float)
    # (5 % of the spread between the worst and the best line: a gain every line
    # shares, such as one colour covering the whole object, does not widen it)
    near_best = score >= score.max() - _NEAR_BEST * (score.max() - score.min())
    best = int(np.lexsort((-lens[valid], overlap, ~near_best))[0])
    i = valid[best]
    crossed = np.flatnonzero(cover[best])
    n_cov = _n_covered(estimated, surf, start[i], end[i], finger_radius)
    return StrokeProposal(start=start[i], end=end[i], score=float(score[best]),
                          expected_sd_reduction=float(sd_red[best]), n_points_covered=n_cov,
                          regions=tuple(int(x) for x in gain.labels[crossed]),
                          new_regions=tuple(int(x) for x in gain.labels[crossed[
                              gain.new[crossed]]]),
                          length=float(lens[i]), focus_distance=float(focus_d[best]),
                          n_candidates=len(lens), n_valid=int(ok.sum()), seed=int(seed),
                          up=surf.frame[2].copy())


def _check_strokes(strokes) -> np.ndarray:
    """Return the (k, 3) unit directions of previous strokes (k, 2, 3); (0, 3) for None."""
    if strokes is None:
        return np.zeros((0, 3))
    try:
        arr = np.asarray(strokes, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("strokes: expected (k, 2, 3) start and end points in m",
                         field="strokes", code="format") from None
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 3 or arr.shape[1:] != (2, 3):
        raise InputError(f"strokes: expected shape (k, 2, 3) (start, end per stroke), got "
                         f"{arr.shape}", field="strokes", code="shape")
    if not np.isfinite(arr).all():
        raise InputError("strokes: contains NaN or infinity", field="strokes", code="range")
    d = arr[:, 1] - arr[:, 0]
    n = np.linalg.norm(d, axis=1)
    if np.any(n < 1e-6):
        raise InputError("strokes: a stroke starts where it ends", field="strokes",
                         code="range")
    return d / n[:, None]


def _edge_within_a_colour(estimated: EstimatedCloud, gain: _Gain) -> bool:
    """Return True when the explored regions of some colour class differ in friction
    by more than :data:`_EDGE_MU` (region means)."""
    r = len(gain.labels)
    ex = np.bincount(gain.region_index, estimated.explored.astype(float), r) > 0
    if ex.sum() < 2:
        return False
    cnt = np.bincount(gain.region_index, minlength=r)
    mu = np.bincount(gain.region_index, estimated.mu, r) / np.maximum(cnt, 1)
    cls = gain.color_id[ex]
    k = int(cls.max()) + 1
    hi = np.full(k, -np.inf)
    lo = np.full(k, np.inf)
    np.maximum.at(hi, cls, mu[ex])
    np.minimum.at(lo, cls, mu[ex])
    return bool(np.any(hi - lo > _EDGE_MU))


def _variants(lines, top: np.ndarray, rng: np.random.Generator, lo: float, hi: float):
    """Return (centre, direction, length) of :data:`_REFINE_VARIANTS` variants of each
    line ``top`` indexes: moved along itself by up to 2 cm, turned by 1.5 deg (SD),
    half of them at the longest length."""
    centre, direction, lens = (x[top] for x in lines)
    v = _REFINE_VARIANTS
    n = len(top) * v
    c = np.repeat(centre, v, axis=0)
    d = np.repeat(direction, v, axis=0)
    L = np.repeat(lens, v)
    shift = rng.uniform(-0.02, 0.02, n)
    c = c + shift[:, None] * d
    turn = rng.normal(0.0, math.radians(1.5), n)
    cos, sin = np.cos(turn), np.sin(turn)
    d = np.column_stack([cos * d[:, 0] - sin * d[:, 1], sin * d[:, 0] + cos * d[:, 1]])
    L = np.where(np.arange(n) % 2 == 0, hi, np.clip(L + rng.uniform(-0.01, 0.02, n), lo, hi))
    return c, d, L


def random_stroke(estimated: EstimatedCloud, *, length=DEFAULT_STROKE_LENGTH, seed: int = 0,
                  up=(0.0, 0.0, 1.0), reach=None, finger_radius: float = 0.005,
                  margin: float = 0.008, top_angle: float = 30.0, max_tries: int = 4096,
                  voxel_size: float = DEFAULT_VOXEL_SIZE) -> StrokeProposal:
    """Return a random straight stroke on the top surface (the baseline of the active planner).

    Centre uniform over the top-surface points, direction uniform, length
    uniform in ``length``; the first of up to ``max_tries`` draws that lies on
    the surface (the tests of :func:`propose_stroke`) is returned, scored as
    :func:`propose_stroke` would score it with ``color_weight=0`` (no previous
    strokes considered).
    Draws are tested in batches of 128, so ``n_candidates`` of the result
    counts the draws made and ``n_valid`` the valid ones in the last batch.

    Raises
    ------
    InputError
        As :func:`propose_stroke`.
    """
    max_tries = _check_count(max_tries, "max_tries", 1, 1_000_000)
    surf, lo, hi, reach_box = _prepare(estimated, length=length, n_candidates=max_tries, up=up,
                                       reach=reach, finger_radius=finger_radius, margin=margin,
                                       top_angle=top_angle, min_region_points=1,
                                       voxel_size=voxel_size)
    rng = np.random.default_rng(seed)
    tried, n_ok = 0, 0
    while tried < max_tries:
        # batches of draws, so a roomy surface costs one small batch
        m = min(_RANDOM_BATCH, max_tries - tried)
        centre, direction, lens = _draw(surf, rng, m, lo, hi, None)
        ok, start, end = _validate(surf, centre, direction, lens, margin, reach_box,
                                   surf.frame)
        tried += m
        if ok.any():
            n_ok = int(ok.sum())
            break
    else:
        raise _no_line(lo, margin, reach_box)
    i = int(np.flatnonzero(ok)[0])
    gain = _gains(estimated, None, finger_radius, 0.0, voxel_size, None, 0.0, 1.0)
    cover = _cover(estimated, surf, start[i:i + 1], end[i:i + 1], finger_radius, 3, gain)[0][0]
    crossed = np.flatnonzero(cover)
    return StrokeProposal(start=start[i], end=end[i], score=float(cover @ gain.var_gain),
                          expected_sd_reduction=float(cover @ gain.sd_gain),
                          n_points_covered=_n_covered(estimated, surf, start[i], end[i],
                                                      finger_radius),
                          regions=tuple(int(x) for x in gain.labels[crossed]),
                          new_regions=tuple(int(x) for x in gain.labels[crossed[
                              gain.new[crossed]]]),
                          length=float(lens[i]), focus_distance=float("nan"),
                          n_candidates=tried, n_valid=n_ok, seed=int(seed),
                          up=surf.frame[2].copy())


def _prepare(estimated, *, length, n_candidates, up, reach, finger_radius, margin, top_angle,
             min_region_points, voxel_size):
    if not isinstance(estimated, EstimatedCloud):
        raise InputError(f"estimated: expected an EstimatedCloud, got "
                         f"{type(estimated).__name__}", field="estimated", code="format")
    if len(estimated) == 0:
        raise InputError("estimated: has no points", field="estimated", code="empty")
    lo, hi = _check_length(length)
    _check_count(n_candidates, "n_candidates", 1, 1_000_000)
    _check_count(min_region_points, "min_region_points", 1, 1_000_000)
    check_positive(finger_radius, "finger_radius")
    check_positive(voxel_size, "voxel_size")
    if not (math.isfinite(float(margin)) and margin >= 0):
        raise InputError(f"margin must be a finite number >= 0 m, got {margin!r}",
                         field="margin", code="range")
    if not 0.0 < float(top_angle) < 90.0:
        raise InputError(f"top_angle must be in (0, 90) degrees, got {top_angle!r}",
                         field="top_angle", code="range")
    up = _unit(up, "up")
    reach_box = _check_reach(reach)
    return _surface(estimated, up, float(top_angle)), lo, hi, reach_box


def _no_line(lo: float, margin: float, reach) -> InputError:
    where = "" if reach is None else f" inside reach {np.round(reach, 3).tolist()}"
    return InputError(f"no straight stroke of {lo:g} m (plus {margin:g} m margins) fits on the "
                      f"object's top surface{where}; shorten length or widen reach",
                      field="length", code="range")


def _covered(estimated, surf: _Surface, start, end, finger_radius):
    """Yield (chunk slice, (c, t) bool, (c, t) float): the top points within reach of
    each line, and where along it (fraction of its length) each point lies."""
    local_s = start @ surf.frame.T
    local_e = end @ surf.frame.T
    for c0 in range(0, len(start), _CHUNK):
        sl = slice(c0, c0 + _CHUNK)
        a, b = local_s[sl], local_e[sl]
        d = _segment_distance(surf.xy, a[:, :2], b[:, :2])
        ab = b[:, :2] - a[:, :2]
        t = np.clip(np.einsum("cpd,cd->cp", surf.xy[None] - a[:, None, :2], ab)
                    / np.maximum(np.einsum("cd,cd->c", ab, ab), 1e-18)[:, None], 0.0, 1.0)
        h_line = a[:, None, 2] + t * (b[:, None, 2] - a[:, None, 2])
        yield sl, (d <= finger_radius) & (np.abs(surf.h[None] - h_line) <= _COVER_DZ), t


def _cover(estimated, surf, start, end, finger_radius, min_region_points, gain: _Gain,
           min_color_length: float = _MIN_COLOR_LENGTH) -> tuple[np.ndarray, np.ndarray]:
    """Return (regions (c, r) bool, colours (c, k) float in [0, 1]) of each line.

    A region is crossed when at least ``min_region_points`` of its points are
    covered. A colour class is taught by the share ``min(1, l /
    _FULL_COLOR_LENGTH)`` where ``l`` is how far (m) the line runs over it in
    its inner part (:data:`_END_TRIM` in from each end), and not at all when
    ``l < min_color_length``: the samples of a shorter stretch fall within the
    association's edge radius of a colour edge or in the stroke's start and
    stop, and are dropped; a longer one samples more of the colour's shades.
    """
    r = len(gain.labels)
    k = int(gain.color_id.max()) + 1
    lengths = np.linalg.norm(end - start, axis=1)
    n_bins = int(math.ceil(float(lengths.max(initial=0.0)) / _SAMPLE_STEP)) + 1
    out = np.zeros((len(start), r), bool)
    taught = np.zeros((len(start), k))
    top_region = gain.region_index[surf.top]
    top_class = gain.color_id[top_region]
    for sl, hit, t in _covered(estimated, surf, start, end, finger_radius):
        m = hit.shape[0]
        ci, pi = np.nonzero(hit)
        counts = np.bincount(ci * r + top_region[pi], minlength=m * r)
        out[sl] = counts.reshape(m, r) >= min_region_points
        # length along each line over each class: occupied bins of _SAMPLE_STEP
        L = lengths[sl][ci]
        along = t[ci, pi] * L
        inner = (along >= _END_TRIM) & (along <= L - _END_TRIM)
        key = (ci[inner] * k + top_class[pi[inner]]) * n_bins \
            + np.floor(along[inner] / _SAMPLE_STEP).astype(np.int64)
        per = (np.bincount(np.unique(key) // n_bins, minlength=m * k) * _SAMPLE_STEP
               ).reshape(m, k)
        taught[sl] = np.where(per >= min_color_length - 1e-9,
                              np.minimum(per / _FULL_COLOR_LENGTH, 1.0), 0.0)
    return out, taught


def _n_covered(estimated, surf, start, end, finger_radius) -> int:
    for _, hit, _ in _covered(estimated, surf, start[None], end[None], finger_radius):
        return int(hit.sum())
    return 0
