"""Samples of a starved colour class given back from across a supervoxel edge.

A stroke that runs along a material edge, or over a band narrower than the
association's edge radius, leaves every sample of one colour within that radius
of the edge, and :func:`friction_model.association.associate` sets them all aside.
Its re-admission gives a starved colour class back only the samples on points of
its own regions; but where the supervoxels straddle the edge, the points a narrow
band's samples land on belong to a region of the neighbouring colour, and the
class stays as if never touched although its friction was measured.

:func:`rehome_starved` gives such a class the set-aside samples whose point has
the class's own colour (its chromaticity: a side face in shade is darker), moved to
the nearest point of one of the class's regions, when they are enough
(``min_samples``) and their median reading is unlike every touched class's (by more
than ``distinct_mu``): a sample near an edge that reads like the material across it
may have been pressed there (the pad lags the recorded contact), one that reads like
no touched material was not.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fgrasp_core.checks import InputError

from .association import Association, SetAside
from .color_classes import chromaticity

__all__ = ["rehome_starved"]


def rehome_starved(xyz: np.ndarray, rgb: np.ndarray, assoc: Association,
                   point_class: np.ndarray, *, min_samples: int, distinct_mu: float,
                   chroma_tolerance: float, max_shift: float) -> Association:
    """Return ``assoc`` with the re-homed samples of its starved colour classes appended.

    Parameters
    ----------
    xyz : (n, 3) float
        Cloud points (m).
    rgb : (n, 3) float
        Their colours in [0, 1].
    assoc : Association
        The samples kept by the edge tests (and re-admitted, if asked), with those they
        set aside (:attr:`~friction_model.association.Association.set_aside`).
    point_class : (n,) int
        Colour class of every point (:func:`friction_model.color_classes.color_classes`
        of its region).
    min_samples : int
        >= 1: a class keeping fewer samples is starved, and a starved class gets its
        candidates back only when they are at least this many.
    distinct_mu : float
        >= 0: the candidates' median reading must differ by more than this from the
        median kept reading of every class that kept ``min_samples``.
    chroma_tolerance : float
        Chromaticity distance (:func:`friction_model.color_classes.chromaticity`, which
        shading leaves as it is): a candidate's point lies within it of the class's
        median, and nearer it than its own region's class's median.
    max_shift : float
        m: a candidate moves to the nearest point of the class's regions within this
        distance, or is left out.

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
    aside = assoc.set_aside
    if len(assoc) == 0 or len(xyz) == 0 or aside is None or not len(aside):
        return assoc
    k = int(point_class.max()) + 1
    kept_class = point_class[assoc.point_index]
    kept = np.bincount(kept_class, minlength=k)
    starved = np.flatnonzero(kept < min_samples)
    touched = np.flatnonzero(kept >= min_samples)
    if not len(starved) or not len(touched):
        return assoc
    point, mu = aside.point_index, aside.mu
    chroma = chromaticity(rgb)
    own = np.stack([np.median(chroma[point_class == c], axis=0) for c in range(k)])
    colour = chroma[point]
    to_own_region = np.linalg.norm(colour - own[point_class[point]], axis=1)
    touched_mu = np.array([np.median(assoc.mu[kept_class == c]) for c in touched])
    moved, new_point = [], []
    # each sample goes to the starved class nearest its point's colour at most
    nearest_starved = starved[np.argmin(np.linalg.norm(
        colour[:, None, :] - own[starved][None, :, :], axis=2), axis=1)]
    for c in starved:
        d = np.linalg.norm(colour - own[c], axis=1)
        cand = (nearest_starved == c) & (d <= chroma_tolerance) & (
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
        moved.append(np.flatnonzero(cand)[near])
        new_point.append(of_c[nearest[near]])
    if not moved:
        return assoc
    a, p = np.concatenate(moved), np.concatenate(new_point).astype(np.int64)
    left = np.ones(len(aside), bool)
    left[a] = False
    back = np.zeros(len(assoc), bool) if assoc.readmitted is None else assoc.readmitted
    return replace(
        assoc, point_index=np.r_[assoc.point_index, p],
        sample_index=np.r_[assoc.sample_index, aside.sample_index[a]],
        mu=np.r_[assoc.mu, mu[a]],
        distance=np.r_[assoc.distance, np.linalg.norm(aside.contact_xyz[a] - xyz[p], axis=1)],
        dropped_edge=assoc.dropped_edge - len(a),
        readmitted=np.r_[back, np.ones(len(a), bool)],
        set_aside=SetAside(point_index=aside.point_index[left],
                           sample_index=aside.sample_index[left], mu=mu[left],
                           contact_xyz=aside.contact_xyz[left]))
