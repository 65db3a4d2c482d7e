"""Association of haptic samples to cloud points (paper, section IV-B).

Each usable sample (normal force above the threshold, see
:func:`friction_model.haptics.friction_samples`) is given to the cloud point
nearest its contact point. Samples farther than ``max_distance`` from every
point are rejected: the finger was off the visible surface, or the trace is in
another frame or unit. Every rejection is counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .checks import InputError
from .haptics import DEFAULT_MIN_NORMAL_FORCE, HapticTrace, friction_samples

__all__ = ["Association", "associate", "DEFAULT_MAX_ASSOCIATION_DISTANCE"]

#: Largest contact-to-point distance (m) for a sample to be used: depth noise
#: (a few mm) plus the point spacing of a 5 mm voxel grid, with margin.
DEFAULT_MAX_ASSOCIATION_DISTANCE = 0.01


@dataclass(frozen=True, eq=False)
class Association:
    """Haptic samples matched to cloud points.

    Attributes
    ----------
    point_index : (j,) int64
        Cloud point of each used sample (a point may appear more than once).
    sample_index : (j,) int64
        Index of each used sample in the trace.
    mu : (j,) float64
        Coulomb friction ``|f_t| / |f_n|`` of each used sample.
    distance : (j,) float64
        Contact-to-point distance (m).
    n_samples : int
        Samples in the trace.
    dropped_low_force : int
        Samples dropped because ``|f_n|`` was under the threshold.
    dropped_far : int
        Samples dropped because no point was within ``max_distance``.
    """

    point_index: np.ndarray
    sample_index: np.ndarray
    mu: np.ndarray
    distance: np.ndarray
    n_samples: int
    dropped_low_force: int
    dropped_far: int

    def __len__(self) -> int:
        return len(self.point_index)


def associate(trace: HapticTrace, xyz: np.ndarray, *,
              max_distance: float = DEFAULT_MAX_ASSOCIATION_DISTANCE,
              min_normal_force: float = DEFAULT_MIN_NORMAL_FORCE) -> Association:
    """Return the samples of ``trace`` matched to their nearest point of ``xyz``.

    Parameters
    ----------
    trace : HapticTrace
        In the same frame as ``xyz`` (robot base), metres and newtons.
    xyz : (n, 3) float
        Cloud points in metres.
    max_distance : float
        Samples farther than this (m) from every point are rejected.
    min_normal_force : float
        Samples with ``|f_n|`` under this (N) are dropped.

    Raises
    ------
    InputError
        ``code="empty"`` when the trace has no sample, or none with enough
        normal force; ``code="units"`` when no sample lies within
        ``max_distance`` of the cloud (wrong frame or units).
    """
    from scipy.spatial import cKDTree

    k = len(trace)
    if k == 0:
        raise InputError("trace: has no samples", field="contact_xyz", code="empty")
    if len(xyz) == 0:
        raise InputError("cloud: has no points to associate samples with", field="xyz",
                         code="empty")
    if not max_distance > 0:
        raise InputError(f"max_distance must be > 0 m, got {max_distance}",
                         field="max_distance", code="range")
    mu, keep = friction_samples(trace, min_normal_force=min_normal_force)
    if not keep.any():
        raise InputError(
            f"trace: no usable sample: all {k} samples have |f_normal| < {min_normal_force} N "
            f"(largest {np.abs(trace.f_normal).max():.3g} N); is f_normal in newtons and was "
            f"the finger in contact?", field="f_normal", code="empty")
    idx = np.flatnonzero(keep)
    dist, nearest = cKDTree(xyz).query(trace.contact_xyz[idx], k=1)
    near = dist <= max_distance
    if not near.any():
        scale = np.abs(trace.contact_xyz).max() / max(np.abs(xyz).max(), 1e-12)
        hint = (" the contact points are ~1000x larger than the cloud: millimetres?"
                if 100 < scale < 1e4 else " is the trace in the robot base frame, in metres?")
        raise InputError(
            f"trace: no usable sample lies within {max_distance} m of the cloud (median "
            f"distance {np.median(dist):.3g} m over {len(idx)} samples);{hint}",
            field="contact_xyz", code="units")
    return Association(point_index=nearest[near].astype(np.int64),
                       sample_index=idx[near].astype(np.int64), mu=mu[near],
                       distance=dist[near], n_samples=k,
                       dropped_low_force=int(k - len(idx)), dropped_far=int((~near).sum()))
