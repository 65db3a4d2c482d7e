"""Samples of a starved colour class given back from across a supervoxel edge.

A stroke that runs along a material edge, or over a band narrower than the
association's edge radius, leaves every sample of one colour within that radius
of the edge, and :func:`friction_model.association.associate` sets them all aside.
Its re-admission gives a starved colour class back only the samples on points of
its own regions; but where the supervoxels straddle the edge, the points a narrow
band's samples land on belong to a region of the neighbouring colour, and the
class stays as if never touched although its friction was measured.

:func:`rehome_starved` gives such a class the set-aside samples whose point has
the class's own colour, moved to the nearest point of one of the class's regions,
when they are enough (``min_samples``) and their median reading is unlike every
touched class's (by more than ``distinct_mu``): a sample near an edge that reads
like the material across it may have been pressed there (the pad lags the
recorded contact), one that reads like no touched material was not.
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError

from .association import Association, associate
from .haptics import HapticTrace

__all__ = ["rehome_starved"]


def rehome_starved(trace: HapticTrace, xyz: np.ndarray, rgb: np.ndarray, assoc: Association,
                   point_class: np.ndarray, *, min_samples: int, distinct_mu: float,
                   color_jump: float, max_shift: float, **association) -> Association:
    """Return ``assoc`` with the re-homed samples of its starved colour classes appended.

    Parameters
    ----------
    trace : HapticTrace
        The strokes ``assoc`` was made from.
    xyz : (n, 3) float
        Cloud points (m).
    rgb : (n, 3) float
        Their colours in [0, 1].
    assoc : Association
        The samples kept by the edge tests (and re-admitted, if asked).
    point_class : (n,) int
        Colour class of every point (:func:`friction_model.color_classes.color_classes`
        of its region).
    min_samples : int
        >= 1: a class keeping fewer samples is starved, and a starved class gets its
        candidates back only when they are at least this many.
    distinct_mu : float
        >= 0: the candidates' median reading must differ by more than this from the
        median kept reading of every class that kept ``min_samples``.
    color_jump : float
        RGB distance: a candidate's point lies within it of the class's median colour,
        and nearer it than the colour of its own region's class.
    max_shift : float
        m: a candidate moves to the nearest point of the class's regions within this
        distance, or is left out.
    **association
        Keyword arguments of :func:`friction_model.association.associate` that
        ``assoc`` was made with (``max_distance``, ``min_normal_force``,
        ``force_ratio``, ``max_mu``); the edge radius is not one (all samples are
        associated again without it).

    Returns
    -------
    Association
        ``assoc`` itself when no class gets samples back; else a new one whose appended
        samples are marked in :attr:`~friction_model.association.Association.readmitted`.
    """
    from scipy.spatial import cKDTree

    point_class = np.asarray(point_class)
    if point_class.shape != (len(xyz),):
        raise InputError(f"point_class must be ({len(xyz)},), one class per cloud point, got "
                         f"shape {point_class.shape}", field="point_class", code="shape")
    if len(assoc) == 0 or len(xyz) == 0:
        return assoc
    k = int(point_class.max()) + 1
    kept_class = point_class[assoc.point_index]
    kept = np.bincount(kept_class, minlength=k)
    starved = np.flatnonzero(kept < min_samples)
    touched = np.flatnonzero(kept >= min_samples)
    if not len(starved) or not len(touched):
        return assoc
    everything = associate(trace, xyz, rgb, edge_radius=0.0, **association)
    aside = ~np.isin(everything.sample_index, assoc.sample_index)
    if not aside.any():
        return assoc
    point = everything.point_index[aside]
    mu = everything.mu[aside]
    sample = everything.sample_index[aside]
    own = np.stack([np.median(rgb[point_class == c], axis=0) for c in range(k)])
    colour = rgb[point]
    to_own_region = np.linalg.norm(colour - own[point_class[point]], axis=1)
    touched_mu = np.array([np.median(assoc.mu[kept_class == c]) for c in touched])
    new_point, new_sample, new_mu = [], [], []
    # each sample goes to the starved class nearest its point's colour at most
    nearest_starved = starved[np.argmin(np.linalg.norm(
        colour[:, None, :] - own[starved][None, :, :], axis=2), axis=1)]
    for c in starved:
        d = np.linalg.norm(colour - own[c], axis=1)
        cand = (nearest_starved == c) & (d <= color_jump) & (
            (point_class[point] == c) | (d < to_own_region))
        if cand.sum() < min_samples:
            continue
        if np.min(np.abs(np.median(mu[cand]) - touched_mu)) <= distinct_mu:
            continue  # reads like a touched material: it may have been pressed there
        of_c = np.flatnonzero(point_class == c)
        dist, nearest = cKDTree(xyz[of_c]).query(xyz[point[cand]],
                                                 distance_upper_bound=max_shift)
        near = np.isfinite(dist)
        if near.sum() < min_samples:
            continue
        new_point.append(of_c[nearest[near]])
        new_sample.append(sample[cand][near])
        new_mu.append(mu[cand][near])
    if not new_point:
        return assoc
    p, s, m = (np.concatenate(x) for x in (new_point, new_sample, new_mu))
    back = np.zeros(len(assoc), bool) if assoc.readmitted is None else assoc.readmitted
    return Association(
        point_index=np.r_[assoc.point_index, p].astype(np.int64),
        sample_index=np.r_[assoc.sample_index, s].astype(np.int64),
        mu=np.r_[assoc.mu, m], distance=np.r_[assoc.distance, np.linalg.norm(
            trace.contact_xyz[s] - xyz[p], axis=1)],
        n_samples=assoc.n_samples, dropped_low_force=assoc.dropped_low_force,
        dropped_far=assoc.dropped_far, dropped_edge=assoc.dropped_edge - len(p),
        dropped_transient=assoc.dropped_transient,
        dropped_implausible=assoc.dropped_implausible, n_resplit=assoc.n_resplit,
        readmitted=np.r_[back, np.ones(len(p), bool)])
