"""Where along its fingertip a stroke touched the captured surface, and the normal there.

A flat fingertip held square to the press touches a curved or tilted face not
at its centre but where the face stands proudest towards it: the closed Panda
fingertips form a 29 mm ridge across the path, so on a face tilted across the
path the contact sits at the ridge's upper end, up to 14.5 mm from the point
forward kinematics records, often on the neighbouring material. And where the
ridge touches with its end or its rim rather than flat, the contact's normal is
the face's, not the press: a tilt ``a`` in the sliding plane reads
``tan(atan(mu) + a)``.

:func:`locate_contacts` uses only what the robot has: the commanded press
direction, the ridge from forward kinematics (the trace's ``press`` and
``tip_axis``), the measured force vector and the captured cloud. For each sample
the cloud points under the ridge (within ``half_width`` of it across, along the
whole ridge) are the candidates; their height along ``-press`` is fitted by a
quadratic along the ridge (the depth noise averages out over some hundred
points), and the contact is the middle of the stretch of ridge where that fit
stands within ``height_tolerance`` of its highest: the centre on a face square
to the press, the upper end on a tilted one, the crest on a convex one. The normal is the
plane fitted to the cloud within ``normal_radius`` of that contact; when it is
tilted from the press by more than ``min_angle`` (noise of the fit below) and
less than ``max_angle`` (an edge or a stray point beyond), the measured force is
split about it instead of the press.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_points

from .haptics import HapticTrace, plane_normal
from .params import ASSOCIATION

__all__ = ["ContactFit", "locate_contacts", "can_locate", "clear_located"]

_GRID = 59              # positions along the ridge (0.5 mm apart on the Panda's)
_TOP_PERCENTILE = 98.0  # the proudest points under the ridge (one stray sample aside)
_MIN_CANDIDATES = 3     # fewer cloud points under the ridge: the sample keeps its point
_MIN_PLANE_POINTS = 6   # fewer points round a contact: no normal is fitted
_CACHED_CLOUDS = 4      # clouds whose located samples are kept (see locate_contacts)
_CACHED_SAMPLES = 20_000    # located samples kept per cloud at most (~0.5 kB each: 10 MB)

#: Located samples by cloud: {cloud key: {sample key: (xyz, f_n, f_t, tilt, resplit,
#: mixed)}}, the last _CACHED_CLOUDS clouds used, oldest first.
_located: OrderedDict[bytes, dict[bytes, tuple]] = OrderedDict()
_located_lock = threading.Lock()


@dataclass(frozen=True, eq=False)
class ContactFit:
    """A trace with its contacts located on the cloud, and what changed.

    Attributes
    ----------
    trace : HapticTrace
        ``contact_xyz`` moved to the located contacts, ``f_normal`` /
        ``f_tangential`` split about the cloud's normal where it was believed.
    moved : (k,) float64
        Distance (m) each contact moved.
    tilt : (k,) float64
        Degrees between the fitted normal and the press (NaN where none was fitted).
    resplit : (k,) bool
        Samples whose force was split about the fitted normal.
    mixed : (k,) bool
        Samples whose possibly-touching stretch of the ridge covers two colours
        (only when colours were given; all False otherwise).
    """

    trace: HapticTrace
    moved: np.ndarray
    tilt: np.ndarray
    resplit: np.ndarray
    mixed: np.ndarray


def _touching(s: np.ndarray, h: np.ndarray, half: float, tolerance: float,
              relief: float):
    """Return ``(s, h, lo, hi)``: the contact along the ridge, its height, and the stretch
    ``[lo, hi]`` of the ridge that may be touching, from a quadratic in ``s`` fitted to
    the heights ``h`` of the points under the ridge; None when the fit fails.

    Where the fitted surface varies less than ``relief`` over the ridge the cloud cannot
    tell which part touches (a face square to the press): the contact is the ridge's
    centre and the whole ridge may be touching. Otherwise the stretch is where the fit
    stands within ``tolerance`` of its highest point, the contact its middle."""
    A = np.column_stack([np.ones_like(s), s, s * s])
    coef, *_ = np.linalg.lstsq(A, h, rcond=None)
    if not np.all(np.isfinite(coef)):
        return None
    grid = np.linspace(-half, half, _GRID)
    hg = coef[0] + coef[1] * grid + coef[2] * grid * grid
    if np.ptp(hg) < relief:
        return 0.0, float(coef[0]), -half, half
    top = grid[hg >= hg.max() - tolerance]
    s_at = float(top.mean())
    return s_at, float(coef[0] + coef[1] * s_at + coef[2] * s_at * s_at), float(top[0]), \
        float(top[-1])


def clear_located() -> None:
    """Forget every located sample :func:`locate_contacts` keeps."""
    with _located_lock:
        _located.clear()


def _cloud_store(pts: np.ndarray, rgb, params: tuple) -> dict:
    """Return the located samples kept for the cloud ``pts`` (n, 3), ``rgb`` ((n, 3) or
    None) and the locator's ``params``, a new empty store when none is kept; it becomes
    the most recent of the :data:`_CACHED_CLOUDS` kept."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(np.ascontiguousarray(pts, np.float64).tobytes())
    digest.update(b"no rgb" if rgb is None else np.ascontiguousarray(rgb, np.float64).tobytes())
    digest.update(repr(params).encode())
    key = digest.digest()
    with _located_lock:
        store = _located.pop(key, None)
        _located[key] = store = {} if store is None else store
        while len(_located) > _CACHED_CLOUDS:
            _located.popitem(last=False)
    return store


def _locate_one(trace, i, half, pts, tree, rgb, half_width, height_tolerance, normal_radius,
                split_on_normal, min_angle, max_angle, relief, depth_band, color_jump,
                color_share) -> tuple:
    """Return ``(xyz (3,), f_normal, f_tangential, tilt, resplit, mixed)`` of sample ``i``
    of ``trace``, whose ridge is ``half`` m long on either side (see
    :func:`locate_contacts`, whose parameters the others are)."""
    c, up = trace.contact_xyz[i], -trace.press[i]
    xyz_new = c.copy()
    fn, ft = float(trace.f_normal[i]), float(trace.f_tangential[i])
    reach = np.sqrt(half**2 + half_width**2) + height_tolerance
    mixed = False
    idx = np.asarray(tree.query_ball_point(c, float(reach) + depth_band), int)
    if len(idx) >= _MIN_CANDIDATES and half > 0:
        rel = pts[idx] - c
        h = rel @ up
        u = trace.tip_axis[i] / half
        along = rel @ u
        across = rel - np.outer(h, up) - np.outer(along, u)
        under = (np.abs(along) <= half) & (np.linalg.norm(across, axis=1) <= half_width)
        if under.sum() >= _MIN_CANDIDATES:
            under &= h >= np.percentile(h[under], _TOP_PERCENTILE) - depth_band
        if under.sum() >= _MIN_CANDIDATES and np.ptp(along[under]) > half:
            fit = _touching(along[under], h[under], half, height_tolerance, relief)
            if fit is not None:
                s_at, h_at, lo, hi = fit
                xyz_new = c + s_at * u + h_at * up
                if rgb is not None:
                    foot = idx[under & (along >= lo - half_width)
                               & (along <= hi + half_width)]
                    if len(foot) >= _MIN_CANDIDATES:
                        col = rgb[foot]
                        far = np.linalg.norm(col - np.median(col, axis=0), axis=1)
                        mixed = float(np.mean(far > color_jump)) >= color_share
    near = tree.query_ball_point(xyz_new, normal_radius)
    if len(near) < _MIN_PLANE_POINTS:
        return xyz_new, fn, ft, np.nan, False, mixed
    n, cos = plane_normal(pts[near], up)
    tilt = float(np.degrees(np.arccos(min(cos, 1.0))))
    cos_min, cos_max = np.cos(np.radians(min_angle)), np.cos(np.radians(max_angle))
    if split_on_normal and cos_max <= cos <= cos_min:
        f = trace.force[i]
        fn = float(f @ n)
        ft = float(np.linalg.norm(f - fn * n))
        return xyz_new, fn, ft, tilt, True, mixed
    return xyz_new, fn, ft, tilt, False, mixed


def can_locate(trace: HapticTrace) -> bool:
    """Return True when ``trace`` carries what :func:`locate_contacts` needs (``force``,
    ``press`` and ``tip_axis``)."""
    return trace.force is not None and trace.press is not None and trace.tip_axis is not None


def locate_contacts(trace: HapticTrace, xyz, *,
                    half_width: float = ASSOCIATION.contact_half_width,
                    height_tolerance: float = ASSOCIATION.contact_height_tolerance,
                    normal_radius: float = ASSOCIATION.contact_normal_radius,
                    split_on_normal: bool = ASSOCIATION.contact_resplit,
                    min_angle: float = ASSOCIATION.contact_min_angle,
                    max_angle: float = ASSOCIATION.surface_normal_max_angle,
                    relief: float = ASSOCIATION.contact_relief,
                    depth_band: float = ASSOCIATION.contact_depth_band,
                    rgb=None, color_jump: float = ASSOCIATION.edge_color_jump,
                    color_share: float = ASSOCIATION.edge_share, tree=None) -> ContactFit:
    """Return ``trace`` with each contact moved to where its ridge touched the cloud.

    Parameters
    ----------
    trace : HapticTrace
        With ``force``, ``press`` and ``tip_axis`` (:func:`can_locate`).
    xyz : (n, 3) float
        The captured object points (m, base frame, the trace's frame).
    half_width : float
        m across the ridge (along the path) a cloud point may lie from it and count
        as under it.
    height_tolerance : float
        m below the proudest candidate a candidate may stand and still be touched.
    normal_radius : float
        m round the located contact of the plane fitted for its normal.
    split_on_normal : bool
        Split the force about the cloud's normal at the located contact (else every
        sample keeps the press split and only its contact moves).
    min_angle, max_angle : float
        Degrees between that normal and the press outside which the press split stands.
    relief : float
        m the surface fitted under the ridge must vary over it before one stretch of
        the ridge is taken to touch rather than the whole of it.
    depth_band : float
        m behind the proudest points under the ridge beyond which points belong to
        another face (the top behind a side face's rim) and are left out.
    rgb : (n, 3) float, optional
        The points' colours in [0, 1]: a sample whose possibly-touching stretch covers
        points of two colours (at least ``color_share`` of them more than
        ``color_jump`` in RGB from the stretch's median colour) is marked ``mixed``:
        the ridge may have touched either material.
    tree : scipy.spatial.cKDTree, optional
        A k-d tree of ``xyz`` the caller already built (built here otherwise).

    Notes
    -----
    Each sample is located from its own fields and the cloud alone, so a sample seen
    before on the same cloud (the same bytes of ``xyz`` and ``rgb``, the same parameters)
    is not located again: the results are kept for the last few clouds. An active
    exploration refits on all its strokes after each new one, and the estimator and the
    spatial update both associate the same strokes; each sample is located once. The
    answer is the same, bit for bit, as locating every sample (:func:`clear_located`
    empties the store).

    Raises
    ------
    InputError
        A trace without those fields, an empty cloud, bad parameters.
    """
    from scipy.spatial import cKDTree

    if rgb is not None:
        rgb = check_array(rgb, "rgb", (len(np.asarray(xyz)), 3))
    if not can_locate(trace):
        raise InputError("trace: locating contacts needs its force, press and tip_axis",
                         field="tip_axis", code="missing")
    pts = check_points(xyz, "xyz")
    for name, v in (("half_width", half_width), ("height_tolerance", height_tolerance),
                    ("normal_radius", normal_radius)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be > 0 m, got {v}", field=name, code="range")
    if not 0 <= min_angle < max_angle <= 90:
        raise InputError(f"need 0 <= min_angle < max_angle <= 90 deg, got {min_angle}, "
                         f"{max_angle}", field="min_angle", code="range")
    k = len(trace)
    params = (half_width, height_tolerance, normal_radius, bool(split_on_normal), min_angle,
              max_angle, relief, depth_band, color_jump, color_share)
    store = _cloud_store(pts, rgb, params)
    rows = np.ascontiguousarray(np.column_stack(
        [trace.contact_xyz, trace.f_tangential, trace.f_normal, trace.force, trace.press,
         trace.tip_axis]), dtype=np.float64)
    keys = [rows[i].tobytes() for i in range(k)]
    with _located_lock:
        found = [store.get(key) for key in keys]
    missing = [i for i in range(k) if found[i] is None]
    if missing:
        if tree is None:
            tree = cKDTree(pts)
        half = np.linalg.norm(trace.tip_axis, axis=1)
        for i in missing:
            found[i] = _locate_one(trace, i, float(half[i]), pts, tree, rgb, half_width,
                                   height_tolerance, normal_radius, bool(split_on_normal),
                                   min_angle, max_angle, relief, depth_band, color_jump,
                                   color_share)
        with _located_lock:
            if len(store) + len(missing) > _CACHED_SAMPLES:
                store.clear()       # a service estimating many strokes on one cloud
            store.update((keys[i], found[i]) for i in missing[:_CACHED_SAMPLES])
    if k:
        xyz_new = np.array([f[0] for f in found], float).reshape(k, 3)
        fn, ft, tilt = (np.array([f[j] for f in found], float) for j in (1, 2, 3))
        resplit, mixed = (np.array([f[j] for f in found], bool) for j in (4, 5))
    else:
        xyz_new, fn, ft, tilt = trace.contact_xyz.copy(), np.zeros(0), np.zeros(0), np.zeros(0)
        resplit, mixed = np.zeros(0, bool), np.zeros(0, bool)
    moved = np.linalg.norm(xyz_new - trace.contact_xyz, axis=1)
    out = HapticTrace(xyz_new, ft, fn, trace.t, trace.force, trace.press, trace.tip_axis)
    return ContactFit(trace=out, moved=moved, tilt=tilt, resplit=resplit, mixed=mixed)
