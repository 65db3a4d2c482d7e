"""Association of haptic samples to cloud points (paper, section IV-B).

Each usable sample (normal force above the threshold, see
:func:`friction_model.haptics.friction_samples`) is given to the cloud point
nearest its contact point. Samples farther than ``max_distance`` from every
point are rejected: the finger was off the visible surface, or the trace is in
another frame or unit. Every rejection is counted.

Optionally (``edge_radius > 0`` with colours given) samples that land near a
colour edge are set aside too: depth noise seen at a slant, the finger's
contact patch and calibration put the visual and the haptic boundary a few
millimetres apart, so there a sample's colour and its friction often belong
to different materials. Left in, such samples make a spurious component (the
colour of one material with the friction of the other) that drags the
estimate of the whole material. If every sample is near an edge (a finely
textured object), none is set aside.

Setting aside can starve a colour the stroke did cross: a narrow band, or a
stroke run beside an edge, leaves every sample of that colour within the edge
radius, and the colour is then treated as never touched. Given each point's
colour class (``point_class``), :func:`associate` re-admits, only for a class
that would otherwise keep fewer than ``readmit_below`` samples, the set-aside
samples of that class whose point has the class's own colour and no colour
edge within the smaller
``readmit_edge_radius`` (and, unless ``readmit_footprint``, a one-coloured
fingertip footprint), and only when that brings the class to ``readmit_below``.
They are marked (:attr:`Association.readmitted`) so that the spatial model can
give their reading the larger error of a sample near an edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_points
from fgrasp_core.tolerances import DIVISION_FLOOR

from .contact import can_locate, locate_contacts
from .haptics import HapticTrace, friction_samples, split_on_motion
from .params import ASSOCIATION

__all__ = ["Association", "SetAside", "associate"]


@dataclass(frozen=True, eq=False)
class SetAside:
    """Samples the edge tests of :func:`associate` set aside.

    Attributes
    ----------
    point_index : (a,) int64
        The cloud point nearest each one's contact.
    sample_index : (a,) int64
        Its index in the trace.
    mu : (a,) float64
        Its Coulomb friction ``|f_t| / |f_n|``.
    contact_xyz : (a, 3) float64
        Its contact (m, as located on the cloud when the association locates contacts).
    """

    point_index: np.ndarray
    sample_index: np.ndarray
    mu: np.ndarray
    contact_xyz: np.ndarray

    def __len__(self) -> int:
        return len(self.point_index)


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
    dropped_edge : int
        Samples set aside because they landed near a colour edge.
    dropped_transient : int
        Samples dropped because their normal force left the stroke's steady
        band (see ``force_ratio`` of :func:`associate`).
    dropped_implausible : int
        Samples dropped because their friction exceeded ``max_mu``.
    n_resplit : int
        Samples of the trace whose force was split about the cloud's normal at
        their located contact (:func:`friction_model.contact.locate_contacts`).
    readmitted : (j,) bool or None
        True for a used sample that the edge tests set aside and that was re-admitted
        for its starved colour class (see the module docstring); None when
        re-admission was not asked for.
    set_aside : SetAside or None
        The samples the edge tests set aside and did not re-admit; None when the edge
        test did not run.
    """

    point_index: np.ndarray
    sample_index: np.ndarray
    mu: np.ndarray
    distance: np.ndarray
    n_samples: int
    dropped_low_force: int
    dropped_far: int
    dropped_edge: int = 0
    dropped_transient: int = 0
    dropped_implausible: int = 0
    n_resplit: int = 0
    readmitted: np.ndarray | None = None
    set_aside: SetAside | None = None

    @property
    def n_readmitted(self) -> int:
        """Used samples re-admitted for a starved colour class."""
        return 0 if self.readmitted is None else int(self.readmitted.sum())

    def __len__(self) -> int:
        return len(self.point_index)


def associate(trace: HapticTrace, xyz: np.ndarray, rgb: np.ndarray | None = None, *,
              max_distance: float = ASSOCIATION.max_distance,
              min_normal_force: float = ASSOCIATION.min_normal_force,
              edge_radius: float = 0.0,
              edge_color_jump: float = ASSOCIATION.edge_color_jump,
              force_ratio: float | None = None,
              max_mu: float | None = None,
              locate: bool = ASSOCIATION.locate_contacts,
              footprint_edges: bool = ASSOCIATION.footprint_edges,
              point_class: np.ndarray | None = None,
              readmit_below: int = 0,
              readmit_edge_radius: float = ASSOCIATION.readmit_edge_radius,
              readmit_footprint: bool = ASSOCIATION.readmit_footprint,
              split_motion: bool = ASSOCIATION.split_on_motion,
              motion_window: float = ASSOCIATION.motion_window) -> Association:
    """Return the samples of ``trace`` matched to their nearest point of ``xyz``.

    Parameters
    ----------
    trace : HapticTrace
        In the same frame as ``xyz`` (robot base), metres and newtons.
    xyz : (n, 3) float
        Cloud points in metres.
    rgb : (n, 3) float or None
        Their colours in [0, 1]; needed only for the edge test.
    max_distance : float
        Samples farther than this (m) from every point are rejected.
    min_normal_force : float
        Samples with ``|f_n|`` under this (N) are dropped.
    edge_radius : float
        Set aside samples with, within this radius (m) of their point, at
        least 10 % of the neighbours more than ``edge_color_jump`` away in
        RGB. 0 (default) keeps them.
    edge_color_jump : float
    force_ratio : float or None
        The stroke is force-controlled: samples whose ``|f_n|`` is more than
        this factor away from the median of the usable samples (lift-off at a
        step, an impact spike) are transients and are dropped. None (default)
        keeps them.
    max_mu : float or None
        Samples with ``mu`` above this are dropped as implausible. None
        (default) keeps them.
    locate : bool
        When the trace carries its force, press direction and fingertip ridge,
        first move each contact to where the ridge touched ``xyz`` and split its
        force about the cloud's normal there
        (:func:`friction_model.contact.locate_contacts`); a trace without them is
        used as it is.
    footprint_edges : bool
        With ``locate``, colours and ``edge_radius > 0``: a sample is also set aside
        as an edge one when the stretch of the fingertip that may have touched covers
        two colours (``ContactFit.mixed``).
    point_class : (n,) int or None
        Colour class of every point of ``xyz``
        (:func:`friction_model.color_classes.color_classes` of its region); needed
        only for re-admission.
    readmit_below : int
        >= 0. With ``point_class`` and the edge test on: a colour class keeping
        fewer than this many samples after the edge tests gets back its set-aside
        samples that pass the milder test below, when they bring it to this many
        (:attr:`Association.readmitted`). 0 (default) re-admits none.
    readmit_edge_radius : float
        >= 0, m, < ``edge_radius``: a set-aside sample is re-admitted only with no
        colour edge (as ``edge_radius``'s test) within this radius of its point; 0
        skips that test.
    readmit_footprint : bool
        Whether a sample set aside because its fingertip footprint covers two
        colours may be re-admitted.
    split_motion : bool
        When the trace carries its force, split it about the finger's direction of
        motion (:func:`friction_model.haptics.split_on_motion`, over ``motion_window``
        m of path) before anything else, replacing the split the trace carries (the
        press split, or one a caller made about the cloud's normal); off, the trace's
        own split stands.
    motion_window : float
        m, > 0.

    Raises
    ------
    InputError
        ``code="empty"`` when the trace has no sample, or none with enough
        normal force; ``code="units"`` when no sample lies within
        ``max_distance`` of the cloud (wrong frame or units); ``code="range"`` for
        a bad ``readmit_below`` or ``readmit_edge_radius``, ``code="shape"`` for a
        ``point_class`` that does not match ``xyz``.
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
    _check_readmit(readmit_below, readmit_edge_radius, edge_radius)
    if point_class is not None:
        point_class = np.asarray(point_class)
        if point_class.shape != (len(xyz),) or not np.issubdtype(point_class.dtype,
                                                                  np.integer):
            raise InputError(f"point_class must be ({len(xyz)},) ints, one per cloud point, "
                             f"got shape {point_class.shape} dtype {point_class.dtype}",
                             field="point_class", code="shape")
    n_resplit = 0
    mixed = None
    tree = None
    if split_motion:
        trace = split_on_motion(trace, window=motion_window)
    if locate and can_locate(trace):
        tree = cKDTree(check_points(xyz, "xyz"))     # one tree for the locator and below
        with_rgb = footprint_edges and edge_radius > 0 and rgb is not None
        fit = locate_contacts(trace, xyz, rgb=rgb if with_rgb else None,
                              color_jump=edge_color_jump, tree=tree)
        trace, n_resplit = fit.trace, int(fit.resplit.sum())
        mixed = fit.mixed if with_rgb else None
    mu, keep = friction_samples(trace, min_normal_force=min_normal_force)
    if not keep.any():
        raise InputError(
            f"trace: no usable sample: all {k} samples have |f_normal| < {min_normal_force} N "
            f"(largest {np.abs(trace.f_normal).max():.3g} N); is f_normal in newtons and was "
            f"the finger in contact?", field="f_normal", code="empty")
    idx = np.flatnonzero(keep)
    dropped_transient = 0
    if force_ratio is not None and force_ratio > 1:
        fn = np.abs(trace.f_normal[idx])
        ref = np.median(fn)
        steady = (fn >= ref / force_ratio) & (fn <= ref * force_ratio)
        dropped_transient = int((~steady).sum())
        idx, mu = idx[steady], mu[steady]
    dropped_implausible = 0
    if max_mu is not None:
        sane = mu <= max_mu
        dropped_implausible = int((~sane).sum())
        if not sane.any():
            raise InputError(
                f"trace: no usable sample: all {len(mu)} samples with enough normal force "
                f"give |f_t|/|f_n| > {max_mu} (median {np.median(mu):.3g}); are f_tangential "
                f"and f_normal both in newtons?", field="f_tangential", code="range")
        idx, mu = idx[sane], mu[sane]
    if tree is None:
        tree = cKDTree(xyz)
    dist, nearest = tree.query(trace.contact_xyz[idx], k=1)
    near = dist <= max_distance
    if not near.any():
        scale = np.abs(trace.contact_xyz).max() / max(np.abs(xyz).max(), DIVISION_FLOOR)
        hint = (" the contact points are ~1000x larger than the cloud: millimetres?"
                if 100 < scale < 1e4 else " is the trace in the robot base frame, in metres?")
        raise InputError(
            f"trace: no usable sample lies within {max_distance} m of the cloud (median "
            f"distance {np.median(dist):.3g} m over {len(idx)} samples);{hint}",
            field="contact_xyz", code="units")
    point, sample = nearest[near].astype(np.int64), idx[near].astype(np.int64)
    mu_k, dist_k = mu[near], dist[near]
    dropped_edge = 0
    readmitted = None if point_class is None or readmit_below == 0 else \
        np.zeros(len(point), bool)
    set_aside = None
    if edge_radius > 0 and rgb is not None and len(point):
        edge = near_colour_edge(tree, xyz, rgb, point, edge_radius, edge_color_jump)
        footprint = mixed[sample] if mixed is not None else np.zeros(len(point), bool)
        edge |= footprint
        if not edge.all():
            back = np.zeros(len(point), bool)
            if readmitted is not None and edge.any():
                back = _readmit_starved(tree, xyz, rgb, point, edge, footprint,
                                        point_class, readmit_below,
                                        readmit_edge_radius, edge_color_jump,
                                        readmit_footprint)
            keep_k = ~edge | back
            dropped_edge = int((~keep_k).sum())
            set_aside = SetAside(point_index=point[~keep_k], sample_index=sample[~keep_k],
                                 mu=mu_k[~keep_k],
                                 contact_xyz=trace.contact_xyz[sample[~keep_k]])
            point, sample, mu_k, dist_k = (point[keep_k], sample[keep_k], mu_k[keep_k],
                                           dist_k[keep_k])
            if readmitted is not None:
                readmitted = back[keep_k]
    return Association(point_index=point, sample_index=sample, mu=mu_k, distance=dist_k,
                       n_samples=k,
                       dropped_low_force=(int(k - len(idx)) - dropped_transient
                                          - dropped_implausible),
                       dropped_far=int((~near).sum()), dropped_edge=dropped_edge,
                       dropped_transient=dropped_transient,
                       dropped_implausible=dropped_implausible, n_resplit=n_resplit,
                       readmitted=readmitted, set_aside=set_aside)


def _check_readmit(below, radius, edge_radius) -> None:
    if isinstance(below, bool) or not isinstance(below, int | np.integer) or below < 0:
        raise InputError(f"readmit_below must be an int >= 0, got {below!r}",
                         field="readmit_below", code="range")
    if isinstance(radius, bool) or not isinstance(radius, int | float) \
            or not np.isfinite(radius) or radius < 0 or (edge_radius > 0
                                                          and radius >= edge_radius):
        raise InputError(f"readmit_edge_radius must be a number of m in [0, edge_radius "
                         f"{edge_radius}), got {radius!r}", field="readmit_edge_radius",
                         code="range")


def _readmit_starved(tree, xyz, rgb, point, edge, footprint, point_class, below, radius,
                     jump, allow_footprint) -> np.ndarray:
    """Return (j,) True for the set-aside samples given back to their starved class.

    A class (``point_class`` of each sample's point) is starved when fewer than
    ``below`` of its samples survived the edge tests (``edge`` False); its set-aside
    samples whose point has the class's own colour (within ``jump`` of the class's
    median: a region cut across an edge joins one class with points of both colours)
    and no colour edge within ``radius`` (and, unless ``allow_footprint``, a
    one-coloured footprint) come back, all of them, when they bring the class to
    ``below``.
    """
    cls = point_class[point]
    kept = np.bincount(cls[~edge], minlength=int(point_class.max()) + 1)
    cand = edge & (kept[cls] < below)
    if not allow_footprint:
        cand &= ~footprint
    for c in np.unique(cls[cand]):
        own = np.median(rgb[point_class == c], axis=0)
        of_c = cand & (cls == c)
        cand[of_c] = ((rgb[point[of_c]] - own) ** 2).sum(axis=1) <= jump ** 2
    if radius > 0 and cand.any():
        idx = np.flatnonzero(cand)
        cand[idx[near_colour_edge(tree, xyz, rgb, point[idx], radius, jump)]] = False
    if not cand.any():
        return cand
    gain = np.bincount(cls[cand], minlength=len(kept))
    enough = kept + gain >= below
    return cand & enough[cls]


def near_colour_edge(tree, xyz, rgb, point, radius, jump) -> np.ndarray:
    """Return (j,) True where a sample's point has a colour edge within ``radius``."""
    k = min(ASSOCIATION.edge_k, len(xyz))
    d, nb = tree.query(xyz[point], k=k, distance_upper_bound=radius)
    valid = np.isfinite(d)
    nb = np.where(valid, nb, 0)
    far = ((rgb[nb] - rgb[point][:, None, :]) ** 2).sum(axis=2) > jump**2
    share = (far & valid).sum(axis=1) / np.maximum(valid.sum(axis=1), 1)
    return share >= ASSOCIATION.edge_share
