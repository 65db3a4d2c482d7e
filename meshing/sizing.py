"""How fine a mesh the grasp planner needs: Poisson depth and face count from the object's
size and the gripper's scale.

A parallel-jaw finger touches the object over a pad whose contact patch has a
radius of a few millimetres (the planner's soft-finger ``contact_radius``,
5 mm for the Panda's pads); detail much smaller than that changes neither where
a finger can rest nor the wrench it can apply, and a depth camera's noise
(about 1.5 mm at 0.75 m for a Kinect) makes it invisible anyway. So:

- the Poisson grid's cell is at most half the contact radius
  (:data:`CELLS_PER_FEATURE` cells across it), which fixes the octree depth for
  an object of a given size (:func:`choose_depth`), within
  :data:`AUTO_DEPTH_RANGE` and a bound on the grid's cell count;
- the reconstructed surface is decimated to a mean face area of
  ``feature_size**2 / FACE_AREA_DIVISOR`` (:func:`target_faces`): a few
  thousand faces on a mug, which quadric decimation places where the surface
  bends.
"""

from __future__ import annotations

import math

import numpy as np

from fgrasp_core.checks import InputError

from .params import MESHING

__all__ = ["CELLS_PER_FEATURE", "AUTO_DEPTH_RANGE", "POISSON_SCALE",
           "MAX_GRID_CELLS", "FACE_AREA_DIVISOR", "FACE_COUNT_RANGE", "choose_depth",
           "cell_size", "target_faces", "check_feature_size"]

#: Poisson cells across one ``feature_size``.
CELLS_PER_FEATURE = 2.0
#: Depths :func:`choose_depth` picks from (at depth 8 a mug's cells are 0.5 mm,
#: a third of the camera's noise).
AUTO_DEPTH_RANGE = (5, 8)
#: The Poisson grid spans this many times the cloud's largest extent
#: (PoissonRecon's and open3d's default ``scale``).
POISSON_SCALE = 1.1
#: At most this many grid cells (the FFT solver's memory: ~100 MB of complex
#: arrays); larger objects get a coarser depth.
MAX_GRID_CELLS = 4_000_000
#: Target mean face area is ``feature_size**2 / FACE_AREA_DIVISOR``.
FACE_AREA_DIVISOR = 4.0
#: :func:`target_faces` stays within this range.
FACE_COUNT_RANGE = (1000, 20000)


def check_feature_size(feature_size) -> float:
    """Return ``feature_size`` (m) after checking it is a length in [0.5 mm, 5 cm]."""
    try:
        f = float(feature_size)
    except (TypeError, ValueError):
        raise InputError(f"feature_size: expected a length in metres, got {feature_size!r}",
                         field="feature_size", code="format") from None
    if not (math.isfinite(f) and 5e-4 <= f <= 0.05):
        raise InputError(f"feature_size: expected a length in [0.0005, 0.05] m (the finger "
                         f"pad's contact radius), got {feature_size!r}",
                         field="feature_size", code="range")
    return f


def cell_size(extent: np.ndarray, depth: int) -> float:
    """Return the Poisson cell (m) at ``depth`` for a cloud of bounding-box ``extent`` (3,) m:
    ``POISSON_SCALE * max(extent) / 2**depth``."""
    return POISSON_SCALE * float(np.max(extent)) / 2.0 ** int(depth)


def choose_depth(extent: np.ndarray, feature_size: float = MESHING.feature_size) -> int:
    """Return the Poisson depth for a cloud of bounding-box ``extent`` (3,) m.

    The shallowest depth in :data:`AUTO_DEPTH_RANGE` whose cell is at most
    ``feature_size / CELLS_PER_FEATURE``, made shallower while the grid over the
    bounding box would exceed :data:`MAX_GRID_CELLS`.

    Examples
    --------
    A mug 0.08 x 0.07 x 0.11 m with the Panda's 5 mm pads: cells of at most
    2.5 mm need ``1.1 * 0.11 / 2**d <= 0.0025``, so depth 6 (1.9 mm cells).
    """
    ext = np.asarray(extent, dtype=np.float64)
    fine = check_feature_size(feature_size) / CELLS_PER_FEATURE
    lo, hi = AUTO_DEPTH_RANGE
    need = math.ceil(math.log2(max(POISSON_SCALE * float(ext.max()) / fine, 1.0)))
    depth = min(max(need, lo), hi)
    while depth > lo and np.prod(np.ceil(ext / cell_size(ext, depth)) + 1) > MAX_GRID_CELLS:
        depth -= 1
    return int(depth)


def target_faces(area: float, feature_size: float = MESHING.feature_size) -> int:
    """Return the face count to decimate a surface of ``area`` m^2 to: a mean face area of
    ``feature_size**2 / FACE_AREA_DIVISOR``, within :data:`FACE_COUNT_RANGE`."""
    f = check_feature_size(feature_size)
    n = math.ceil(float(area) * FACE_AREA_DIVISOR / (f * f))
    return int(min(max(n, FACE_COUNT_RANGE[0]), FACE_COUNT_RANGE[1]))
