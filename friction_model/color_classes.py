"""Colour classes: which regions of a cloud look like one material.

The stroke planner needs to know which surfaces one touch teaches the colour
model about, before (and between) fits. Shading changes a material's
brightness across the object by a third or more while its chromaticity stays
put, and regions cut across a material edge have a mean colour between two
materials. So :func:`color_classes` works on

- chromaticity ``(r, g) / (r + g + b)`` and log brightness ``ln((r + g + b) / 3)``;
- *pure* regions (chromaticity SD and log-brightness SD inside the region
  small; for a dark region only the latter, its chromaticity is noise) are
  linked when their mean chromaticities differ by at most
  ``chroma_tolerance`` and their brightness by at most a factor
  ``brightness_ratio``; the linked components are the classes (single
  linkage, so a smooth shading gradient stays one class);
- a *mixed* region (an edge region) never links classes: it joins the class
  of the pure region nearest to it in colour;
- both tolerances are at least ``noise_factor`` times the median chromaticity
  spread inside a region (the camera's colour noise): the simulated camera has
  none (8-bit quantisation only, a region's spread ~0.001), so two materials
  0.01 apart in chromaticity stay apart there, while a camera with 0.01 colour
  noise per channel gets the library's 0.03.
"""

from __future__ import annotations

import math

import numpy as np

from fgrasp_core.checks import InputError, check_positive

from .params import COLOUR

__all__ = ["color_classes", "chromaticity", "DEFAULT_CHROMA_TOLERANCE", "DEFAULT_BRIGHTNESS_RATIO"]

#: Largest chromaticity difference of two linked regions.
DEFAULT_CHROMA_TOLERANCE = COLOUR.chroma_tolerance
#: Largest brightness ratio of two linked regions.
DEFAULT_BRIGHTNESS_RATIO = COLOUR.brightness_ratio
_MIXED_CHROMA_SD = COLOUR.mixed_chroma_sd  # more chromaticity spread: an edge region
_MIXED_LOG_BRIGHTNESS_SD = COLOUR.mixed_log_brightness_sd  # ... or more log-brightness
_DARK = 1e-3                  # brightness floor (black has no chromaticity)
_DIM = COLOUR.dim  # mean brightness below which chromaticity spread is noise
_NOISE_FACTOR = COLOUR.noise_factor  # tolerances >= this times the median region spread


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """Return the (n, 2) chromaticity ``(r, g) / (r + g + b)`` of colours (n, 3) in [0, 1]:
    shading scales a material's colour, and leaves this as it is (black is floored)."""
    s = np.maximum(rgb.sum(axis=1), 3 * _DARK)
    return rgb[:, :2] / s[:, None]


def _features(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.maximum(rgb.sum(axis=1), 3 * _DARK)
    return chromaticity(rgb), np.log(s / 3.0)


def color_classes(rgb, region, *, chroma_tolerance: float = DEFAULT_CHROMA_TOLERANCE,
                  brightness_ratio: float = DEFAULT_BRIGHTNESS_RATIO) -> np.ndarray:
    """Return the (r,) colour class of each region, for regions in ``np.unique(region)`` order.

    Parameters
    ----------
    rgb : (n, 3) float
        Point colours in [0, 1].
    region : (n,) int
        Region label of each point.
    chroma_tolerance : float
        Largest chromaticity difference of two linked regions, > 0 (widened to the
        camera's noise, see the module docstring).
    brightness_ratio : float
        Largest brightness ratio of two linked regions, > 1.

    Returns
    -------
    (r,) int64
        Classes numbered from 0 in order of first appearance.

    Raises
    ------
    InputError
        Mismatched shapes or bad tolerances.
    """
    from scipy.sparse.csgraph import connected_components

    rgb = np.asarray(rgb, dtype=np.float64)
    region = np.asarray(region)
    if rgb.ndim != 2 or rgb.shape[1] != 3 or region.shape != (len(rgb),):
        raise InputError(f"rgb (n, 3) and region (n,) must match, got {rgb.shape} and "
                         f"{region.shape}", field="rgb", code="shape")
    check_positive(chroma_tolerance, "chroma_tolerance")
    if not (math.isfinite(float(brightness_ratio)) and brightness_ratio > 1.0):
        raise InputError(f"brightness_ratio must be a finite number > 1, got "
                         f"{brightness_ratio!r}", field="brightness_ratio", code="range")
    if len(rgb) == 0:
        return np.zeros(0, np.int64)
    _, ridx = np.unique(region, return_inverse=True)
    ridx = ridx.ravel()
    r = int(ridx.max()) + 1
    chroma, logb = _features(rgb)
    cnt = np.bincount(ridx, minlength=r).astype(float)

    def mean_sd(x):
        m = np.bincount(ridx, x, r) / cnt
        v = np.bincount(ridx, x * x, r) / cnt - m * m
        return m, np.sqrt(np.maximum(v, 0.0))

    (c0, c0_sd), (c1, c1_sd), (lb, lb_sd) = (mean_sd(chroma[:, 0]), mean_sd(chroma[:, 1]),
                                             mean_sd(logb))
    # (a dark region's point chromaticities are noisy: only its brightness spread counts)
    dark = lb < math.log(_DIM)
    chroma_sd = np.maximum(c0_sd, c1_sd)
    # the camera's own chromaticity noise (the typical spread inside a region) widens
    # both tolerances: a pure region of a noisy camera spreads as much as an edge
    # region of a clean one
    noise = _NOISE_FACTOR * float(np.median(chroma_sd[~dark])) if (~dark).any() else 0.0
    mixed_sd = max(_MIXED_CHROMA_SD, noise)
    tol = max(float(chroma_tolerance), noise)
    pure = ((chroma_sd <= mixed_sd) | dark) & (lb_sd <= _MIXED_LOG_BRIGHTNESS_SD)
    if not pure.any():
        pure[:] = True
    feat = np.column_stack([c0 / tol, c1 / tol,
                            lb / math.log(brightness_ratio)])        # link when Chebyshev <= 1
    p = np.flatnonzero(pure)
    d = np.abs(feat[p, None, :] - feat[None, p, :]).max(axis=2)
    _, comp = connected_components(d <= 1.0, directed=False)
    cls = np.empty(r, np.int64)
    cls[p] = comp
    mixed = np.flatnonzero(~pure)
    if len(mixed):
        dm = np.abs(feat[mixed, None, :] - feat[None, p, :]).max(axis=2)
        cls[mixed] = comp[np.argmin(dm, axis=1)]
    values, first = np.unique(cls, return_index=True)
    rank = np.argsort(np.argsort(first))
    return rank[np.searchsorted(values, cls)].astype(np.int64)
