"""What a stroke would teach: the expected uncertainty removed by each candidate line.

A stroke through a region informs the whole region (the estimator marks every
point of a touched supervoxel explored), so :func:`region_gains` gives each
region the area-weighted predicted variance it would lose, and
:func:`line_scores` sums it over the regions a line crosses (:func:`line_cover`)
plus that of every region of the colour classes it runs over far enough to
teach them (:mod:`friction_model.color_classes`: the colour model spreads one
touch of a colour over all of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .association import near_colour_edge
from .color_classes import color_classes
from .estimated_cloud import EstimatedCloud
from .params import ASSOCIATION, PLANNER, PlannerParams
from .stroke_geometry import SAMPLE_STEP, StrokeSurface, covered_points
from .uncertainty import point_areas

__all__ = ["RegionGain", "region_gains", "line_cover", "line_scores", "edge_within_a_colour"]


@dataclass(frozen=True, eq=False)
class RegionGain:
    """What each region would give if a stroke informed it.

    Attributes
    ----------
    region_index : (n,) int
        Dense region index of each point.
    var_gain : (r,) float64
        Area-weighted variance removed (m^2 x mu^2, with the focus weights).
    sd_gain : (r,) float64
        Area-weighted SD removed, over the total area.
    new : (r,) bool
        Not touched yet.
    labels : (r,) int
        Region labels.
    color_id : (r,) int
        Colour class of each region (:func:`friction_model.color_classes.color_classes`).
    near_edge : (n,) bool or None
        Points within the association's edge radius of a colour edge
        (``ASSOCIATION.edge_radius``, as :func:`friction_model.association.associate`
        sets samples there aside); None when ``credit_kept_samples`` is off.
    class_var_gain : (r,) float64 or None
        The variance each region gives through its colour class (``var_gain`` without
        the revisit weight, with ``teach_brushed``); None: ``var_gain``.
    class_sd_gain : (r,) float64 or None
        ``sd_gain`` likewise.
    """

    region_index: np.ndarray
    var_gain: np.ndarray
    sd_gain: np.ndarray
    new: np.ndarray
    labels: np.ndarray
    color_id: np.ndarray
    near_edge: np.ndarray | None = None
    class_var_gain: np.ndarray | None = None
    class_sd_gain: np.ndarray | None = None


def region_gains(estimated: EstimatedCloud, touched_xyz, params: PlannerParams = PLANNER,
                 focus_xyz=None) -> RegionGain:
    """Return the gain of informing each region of ``estimated``.

    A region counts as touched when a point of it is explored, or lies within
    ``params.finger_radius`` + 2 mm of ``touched_xyz`` (k, 3); a touched region
    gives ``params.revisit_weight`` times its gain when a line crosses it, and (with
    ``params.teach_brushed``) all of it through its colour class when a line teaches
    that colour elsewhere. Informed, a region becomes as
    well known as the explored ones are now (their median variance), or as
    ``params.informed_sd`` when they are known worse. Near
    ``focus_xyz`` (f, 3) the variance is weighted by ``1 + focus_weight *
    exp(-d^2 / (2 focus_radius^2))``.
    """
    from scipy.spatial import cKDTree

    xyz = estimated.cloud.xyz
    labels, ridx = np.unique(estimated.region, return_inverse=True)
    ridx = ridx.ravel()
    r = len(labels)
    touched = np.bincount(ridx, estimated.explored.astype(float), r) > 0
    if touched_xyz is not None and len(touched_xyz):
        near = cKDTree(touched_xyz).query(xyz, distance_upper_bound=params.finger_radius
                                          + 0.002)[0]
        touched |= np.bincount(ridx, np.isfinite(near).astype(float), r) > 0
    var = estimated.mu_var
    # a region a stroke informs becomes as well known as the explored ones are now, or as
    # a stroke that kept its samples makes it when they are known worse (a stroke of a
    # few samples leaves them as unknown as the rest, and no region would gain)
    known = float(np.median(var[estimated.explored])) if estimated.explored.any() else 0.0
    known = min(known, float(params.informed_sd) ** 2)
    a = point_areas(xyz, params.voxel_size)
    w = np.ones(len(xyz))
    if focus_xyz is not None and len(focus_xyz):
        d = cKDTree(focus_xyz).query(xyz)[0]
        w = 1.0 + float(params.focus_weight) * np.exp(
            -0.5 * (d / float(params.focus_radius)) ** 2)
    dvar = a * w * np.maximum(var - known, 0.0)
    dsd = a * np.maximum(np.sqrt(var) - math.sqrt(known), 0.0)
    factor = np.where(touched, float(params.revisit_weight), 1.0)
    color_id = color_classes(estimated.cloud.rgb, estimated.region,
                             chroma_tolerance=float(params.color_tolerance))
    near_edge = None
    if params.credit_kept_samples and ASSOCIATION.edge_radius > 0:
        near_edge = np.zeros(len(xyz), bool)
        if len(xyz) > 1:
            near_edge = near_colour_edge(cKDTree(xyz), xyz, estimated.cloud.rgb,
                                          np.arange(len(xyz)), ASSOCIATION.edge_radius,
                                          ASSOCIATION.edge_color_jump)
    var_gain = np.bincount(ridx, dvar, r)
    sd_gain = np.bincount(ridx, dsd, r) / a.sum()
    brushed = bool(params.teach_brushed)
    return RegionGain(region_index=ridx, var_gain=var_gain * factor, sd_gain=sd_gain * factor,
                      new=~touched, labels=labels, color_id=color_id, near_edge=near_edge,
                      class_var_gain=var_gain if brushed else None,
                      class_sd_gain=sd_gain if brushed else None)


def line_cover(surf: StrokeSurface, start: np.ndarray, end: np.ndarray, min_region_points: int,
               gain: RegionGain, params: PlannerParams = PLANNER
               ) -> tuple[np.ndarray, np.ndarray]:
    """Return (regions (c, r) bool, colours (c, k) float in [0, 1]) of the lines
    ``start`` -> ``end`` ((c, 3) each).

    A region is crossed when at least ``min_region_points`` of its points are
    covered (:func:`friction_model.stroke_geometry.covered_points`). A colour
    class is taught by the share ``min(1, l / params.full_color_length)`` where
    ``l`` is how far (m) the line runs over it in its inner part
    (``params.end_trim`` in from each end), and not at all when ``l <
    params.min_color_length``: the samples of a shorter stretch fall within the
    association's edge radius of a colour edge or in the stroke's start and
    stop, and are dropped; a longer one samples more of the colour's shades.

    With ``params.credit_kept_samples`` (and ``gain.near_edge``) ``l`` counts only
    the stretches (``SAMPLE_STEP`` bins) whose covered points within
    ``params.kept_sample_radius`` of the line (where a sample's point lies) are all
    of that class and none within the association's edge radius of a colour edge:
    the stretches whose samples the association keeps. A line running along the
    edge between two colours then teaches neither, as the association sets aside
    every sample it takes.
    """
    r = len(gain.labels)
    k = int(gain.color_id.max()) + 1
    lengths = np.linalg.norm(end - start, axis=1)
    n_bins = int(math.ceil(float(lengths.max(initial=0.0)) / SAMPLE_STEP)) + 1
    out = np.zeros((len(start), r), bool)
    taught = np.zeros((len(start), k))
    top_region = gain.region_index[surf.top]
    top_class = gain.color_id[top_region]
    kept_only = bool(params.credit_kept_samples) and gain.near_edge is not None
    top_edge = gain.near_edge[surf.top] if kept_only else None
    trim = params.end_trim
    for sl, hit, t in covered_points(surf, start, end, params.finger_radius, params.cover_dz):
        m = hit.shape[0]
        ci, pi = np.nonzero(hit)
        counts = np.bincount(ci * r + top_region[pi], minlength=m * r)
        out[sl] = counts.reshape(m, r) >= min_region_points
        # length along each line over each class: occupied bins of SAMPLE_STEP
        L = lengths[sl][ci]
        along = t[ci, pi] * L
        inner = (along >= trim) & (along <= L - trim)
        ci, pi, along = ci[inner], pi[inner], along[inner]
        bins = np.floor(along / SAMPLE_STEP).astype(np.int64)
        if kept_only and len(ci):
            ci, pi, bins = _keepable(ci, pi, bins, t, surf, start[sl], end[sl], top_class,
                                     top_edge, k, n_bins, float(params.kept_sample_radius))
        key = (ci * k + top_class[pi]) * n_bins + bins
        per = (np.bincount(np.unique(key) // n_bins, minlength=m * k) * SAMPLE_STEP
               ).reshape(m, k)
        taught[sl] = np.where(per >= params.min_color_length - 1e-9,
                              np.minimum(per / params.full_color_length, 1.0), 0.0)
    return out, taught


def _keepable(ci, pi, bins, t, surf, start, end, top_class, top_edge, k, n_bins, radius):
    """Return the (line, covered point, bin) triples ``ci, pi, bins`` ((j,) each) of the
    bins whose samples the association would keep: the covered points within ``radius``
    (m) of the line, where a sample's point lies, are all of one colour class and none
    is near a colour edge (``top_edge`` (t,) bool)."""
    a = (start @ surf.frame.T)[:, :2]
    b = (end @ surf.frame.T)[:, :2]
    foot = a[ci] + t[ci, pi][:, None] * (b[ci] - a[ci])
    centre = np.linalg.norm(surf.xy[pi] - foot, axis=1) <= radius
    ci, pi, bins = ci[centre], pi[centre], bins[centre]
    ucell, inv = np.unique(ci * n_bins + bins, return_inverse=True)
    nc = len(ucell)
    lo = np.full(nc, k)
    hi = np.full(nc, -1)
    np.minimum.at(lo, inv, top_class[pi])
    np.maximum.at(hi, inv, top_class[pi])
    good = ((lo == hi) & ~(np.bincount(inv, top_edge[pi].astype(float), nc) > 0))[inv]
    return ci[good], pi[good], bins[good]


def line_scores(cover: np.ndarray, taught: np.ndarray, gain: RegionGain, color_weight: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Return (score (c,), expected SD reduction (c,)) of lines crossing ``cover`` (c, r)
    and teaching the shares ``taught`` (c, k) of the colour classes.

    ``(1 - w)`` times the gain of the regions crossed plus ``w`` times the gain of
    the regions of each colour class times the share the line teaches of it
    (touching a colour informs all surface of that colour in the colour model,
    touched regions too: ``gain.class_var_gain`` when given).
    """
    c = cover.astype(float)
    score, sd = c @ gain.var_gain, c @ gain.sd_gain
    if color_weight > 0:
        k = taught.shape[1]
        by_class_var = gain.var_gain if gain.class_var_gain is None else gain.class_var_gain
        by_class_sd = gain.sd_gain if gain.class_sd_gain is None else gain.class_sd_gain
        class_var = np.bincount(gain.color_id, by_class_var, k)
        class_sd = np.bincount(gain.color_id, by_class_sd, k)
        score = (1 - color_weight) * score + color_weight * (taught @ class_var)
        sd = (1 - color_weight) * sd + color_weight * (taught @ class_sd)
    return score, sd


def edge_within_a_colour(estimated: EstimatedCloud, gain: RegionGain,
                         edge_mu: float = PLANNER.edge_mu) -> bool:
    """Return True when the explored regions of some colour class differ in friction
    by more than ``edge_mu`` (region means)."""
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
    return bool(np.any(hi - lo > edge_mu))
