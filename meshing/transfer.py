"""Nearest transfer of per-point values (friction, variance) onto mesh faces."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fgrasp_core.checks import InputError, check_array, check_points

__all__ = ["nearest_transfer", "nearest_index"]


def nearest_index(query: np.ndarray, xyz: np.ndarray, *, workers: int = 1) -> tuple[
        np.ndarray, np.ndarray]:
    """Return the index of the cloud point nearest each query point and its distance.

    Parameters
    ----------
    query : (F, 3) float
        Query positions (metres), e.g. face centroids.
    xyz : (n, 3) float
        Cloud positions (metres), n >= 1.
    workers : int
        Threads for the k-d tree query (-1: all cores).

    Returns
    -------
    index : (F,) int64
        ``index[f]`` is the row of ``xyz`` closest to ``query[f]`` (ties go to
        the lowest index the tree returns first).
    distance : (F,) float64
        Euclidean distance to that point (metres).
    """
    q = check_points(query, "face_centroids", allow_empty=True)
    p = check_points(xyz, "xyz")
    if len(q) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    dist, idx = cKDTree(p).query(q, k=1, workers=workers)
    return idx.astype(np.int64), dist


def nearest_transfer(face_centroids: np.ndarray, xyz: np.ndarray, values: np.ndarray, *,
                     workers: int = 1) -> np.ndarray:
    """Return, for every face, the value(s) of the cloud point nearest its centroid.

    Parameters
    ----------
    face_centroids : (F, 3) float
        Face centroids (metres).
    xyz : (n, 3) float
        Cloud positions (metres).
    values : (n,) or (n, k) float
        Per-point values, e.g. ``mu`` or ``column_stack([mu, mu_var])``.
    workers : int
        Threads for the k-d tree query (-1: all cores).

    Returns
    -------
    (F,) or (F, k) float64
        ``values[nearest(face_centroids[f])]``: each output row is a copy of
        one input row, never an interpolation.

    Raises
    ------
    InputError
        When shapes disagree, the cloud is empty, or an array holds NaN.
    """
    p = check_points(xyz, "xyz")
    vals = np.asarray(values)
    if vals.ndim not in (1, 2):
        raise InputError(f"values: expected (n,) or (n, k) array, got {vals.shape}",
                         field="values", code="shape")
    vals = check_array(vals, "values", (len(p),) + ((None,) if vals.ndim == 2 else ()))
    idx, _ = nearest_index(face_centroids, p, workers=workers)
    return vals[idx]
