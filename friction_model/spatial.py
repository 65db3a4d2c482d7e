"""Spatial refinement of an estimate: nearby surface of like colour has like friction.

The visuo-haptic model predicts friction from colour alone, so two materials of
one colour (the paper's cork trivet, half covered with wallpaper of nearly the
same colour) get one blended estimate however many strokes are run. This
module adds what several strokes do know: where each sample was taken. The
residual ``r = mu - mu_gmr`` is modelled per region (supervoxel) as a Gaussian
process over the regions' centroids and mean colours::

    cov(r_i, r_j) = (s_i s_j + tau^2) exp(-d_ij / l) exp(-c_ij^2 / (2 l_c^2))

with ``s_i`` the GMR standard deviation of region i, ``tau`` the spread that
colour does not explain (``residual_sd``), ``d_ij`` the centroid distance (m),
``c_ij`` the RGB distance, ``l`` and ``l_c`` the two length scales. Each
touched region is observed through the median of its samples (noise
``max(noise_sd^2, robust SD^2) / n + reading_error_sd^2``, the robust SD from the
median absolute deviation, so a few samples associated across a material edge do
not shift it; the last term is the reading's own error, shared by all the samples
of a region, which more samples do not average away).
A region whose median lies more than three prior SDs (``sqrt(s_i^2 + tau^2)``)
from the colour model is left out: its samples were taken across an edge. The
posterior mean is added to every point of the region; each point's variance becomes
``(mu_var + tau^2)`` times the region's posterior-to-prior variance ratio, so
surface far from every stroke keeps at least ``tau^2`` of uncertainty and
touched surface is as certain as its samples. The default ``"nearest"`` mean
spreads each touched region's median within its colour class, shrunk towards
the colour model as far as its few or scattered samples leave it unsure
(``shrink_sparse``).

The spatial factor is the exponential (Matern-1/2) kernel: friction changes in
steps at material edges, and a smooth squared-exponential kernel extrapolated
such a field over-confidently (2-SD coverage 0.70 against 0.93 on the
synthetic cork trivet with three strokes). Only regions are correlated, never
the points inside one, so the cost is one Cholesky factorisation of the
touched regions (a few hundred at most).
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_positive

from .association import associate
from .color_classes import color_classes as colour_classes_of
from .estimated_cloud import EstimatedCloud
from .haptics import HapticTrace
from .params import ASSOCIATION, SPATIAL
from .rehoming import rehome_starved as rehome

__all__ = ["spatial_update", "unexplained_colour_floor", "background_like_floor",
           "DEFAULT_LENGTH_SCALE", "DEFAULT_COLOR_SCALE", "DEFAULT_RESIDUAL_SD",
           "DEFAULT_UNEXPLAINED_SD", "DEFAULT_UNEXPLAINED_PRIOR_WEIGHT", "DEFAULT_PRIOR_MU",
           "DEFAULT_READING_ERROR_SD", "DEFAULT_MIN_CLASS_SAMPLES", "DEFAULT_BACKGROUND_LIKE_SD"]

#: Spatial correlation length (m) of the friction residual.
DEFAULT_LENGTH_SCALE = SPATIAL.length_scale
#: Colour correlation length (RGB distance in [0, 1]^3).
DEFAULT_COLOR_SCALE = SPATIAL.color_scale
#: Friction spread (SD) colour does not explain, before any nearby stroke.
DEFAULT_RESIDUAL_SD = SPATIAL.residual_sd
#: Friction SD of surface whose colour class no stroke touched (see
#: :func:`unexplained_colour_floor`).
DEFAULT_UNEXPLAINED_SD = SPATIAL.unexplained_sd
#: Weight of the prior's friction on surface whose colour class no stroke touched.
DEFAULT_UNEXPLAINED_PRIOR_WEIGHT = SPATIAL.unexplained_prior_weight
#: Friction of a material nothing is known about.
DEFAULT_PRIOR_MU = SPATIAL.prior_mu
#: SD of a region's median reading about the region's true friction that more
#: samples do not average away (association, normal, sensor bias).
DEFAULT_READING_ERROR_SD = SPATIAL.reading_error_sd
#: Samples a colour class must hold before it counts as touched.
DEFAULT_MIN_CLASS_SAMPLES = SPATIAL.min_class_samples
#: Colour-model friction SD from which a point is like no learned material
#: (:func:`background_like_floor`).
DEFAULT_BACKGROUND_LIKE_SD = SPATIAL.background_like_sd
#: Share of the prior variance the spatial model must remove from a region before the
#: strokes count as having informed it (:func:`background_like_floor`).
_UNINFORMED_SHARE = 0.05
_JITTER = 1e-10
_GATE = SPATIAL.gate  # prior SDs beyond which an observation is an association error
_NEAREST_POWER = SPATIAL.nearest_power  # inverse-distance power of the "nearest" mean


def spatial_update(estimated: EstimatedCloud, trace: HapticTrace, *,
                   length_scale: float = DEFAULT_LENGTH_SCALE,
                   color_scale: float = DEFAULT_COLOR_SCALE,
                   residual_sd: float = DEFAULT_RESIDUAL_SD, noise_sd: float = SPATIAL.noise_sd,
                   mean: str = "nearest", unexplained_sd: float = DEFAULT_UNEXPLAINED_SD,
                   unexplained_prior_weight: float = DEFAULT_UNEXPLAINED_PRIOR_WEIGHT,
                   reading_error_sd: float = DEFAULT_READING_ERROR_SD,
                   min_class_samples: int = DEFAULT_MIN_CLASS_SAMPLES,
                   max_distance: float = ASSOCIATION.max_distance,
                   min_normal_force: float = ASSOCIATION.min_normal_force,
                   edge_radius: float = ASSOCIATION.edge_radius,
                   force_ratio: float | None = ASSOCIATION.force_ratio,
                   max_mu: float | None = ASSOCIATION.max_mu,
                   readmit_starved: bool = ASSOCIATION.readmit_starved,
                   readmit_reading_sd: float = SPATIAL.readmit_reading_sd,
                   shrink_sparse: bool = SPATIAL.shrink_sparse,
                   background_like_sd: float = DEFAULT_BACKGROUND_LIKE_SD,
                   rehome_starved: bool = SPATIAL.rehome_starved,
                   rehome_distinct_mu: float = SPATIAL.rehome_distinct_mu) -> EstimatedCloud:
    """Return ``estimated`` with friction and variance corrected by where the samples lie.

    Parameters
    ----------
    estimated : EstimatedCloud
        The colour model's estimate (e.g. :func:`friction_model.estimate_friction`'s).
    trace : HapticTrace
        Every stroke so far (:func:`friction_model.haptics.concatenate_traces`).
    length_scale : float
        m, > 0.
    color_scale : float
        RGB distance, > 0.
    residual_sd : float
        > 0, see the module docstring.
    noise_sd : float
        SD of one friction sample, > 0.
    mean : {"nearest", "gp"}
        How the residual's mean spreads from the touched regions: ``"nearest"``
        interpolates it within each colour class
        (:func:`friction_model.color_classes.color_classes`) with
        inverse-distance weights ``d^-8``, nearly the nearest touched region's
        (friction changes in steps at an edge); ``"gp"`` takes the GP
        posterior mean, which reverts to the colour model between strokes and
        blurs an edge within one colour (cork trivet, unexplored MAE after
        three active strokes: 0.054 against 0.038 with ``"nearest"``). The
        variance is the GP's either way.
    unexplained_sd : float
        Friction SD at least given to every colour class no stroke touched
        (:func:`unexplained_colour_floor`; 0 leaves the GP's).
    unexplained_prior_weight : float
        In [0, 1]: how far such a class's friction moves towards the prior's
        (:func:`unexplained_colour_floor`; 0 keeps the colour model's).
    max_distance, min_normal_force, edge_radius, force_ratio, max_mu
        Association of samples to points, as in :func:`friction_model.estimate_friction`.
    readmit_starved : bool
        Give a colour class with fewer than ``min_class_samples`` samples after the
        edge tests back its set-aside samples away from the edge
        (:func:`friction_model.association.associate`'s ``readmit_below``).
    readmit_reading_sd : float
        >= 0: SD added to the reading error of a region in proportion to the share
        of its samples that were re-admitted so (their friction may be the
        neighbouring material's); a re-admitted class whose regions are all left out
        by the gate stays unexplained.
    shrink_sparse : bool
        With ``mean="nearest"``, spread each touched region's median residual ``m``
        shrunk to ``m v / (v + max(noise_sd^2, spread^2) / n)``: ``v = s^2 + tau^2``
        its prior variance, ``n`` its samples and ``spread`` their robust SD. A region
        of a few scattered samples then lends its neighbours little of its median; one
        of many keeps all of it (see ``SPATIAL.shrink_sparse``).
    rehome_starved : bool
        With ``readmit_starved``, also give a starved colour class the set-aside samples
        whose point has its colour but lies in a region of another class (a supervoxel
        across the edge), moved to the nearest point of its own regions, when their
        median reading differs by more than ``rehome_distinct_mu`` from every touched
        class's (:func:`friction_model.rehoming.rehome_starved`); they count as
        re-admitted.
    rehome_distinct_mu : float
        >= 0, friction.
    background_like_sd : float
        > 0: a point the strokes did not inform (in a region no stroke explored, whose
        variance the GP lowered by less than 5 %) whose colour-model SD is at least this
        gets at least ``unexplained_sd`` too, whatever its colour class
        (:func:`background_like_floor`).

    Returns
    -------
    EstimatedCloud
        Same points, regions and ``explored`` mask; new ``mu`` (>= 0) and ``mu_var``.

    Raises
    ------
    InputError
        Bad parameters, an empty cloud, or no sample near the cloud.
    """
    from scipy.linalg import cho_factor, cho_solve

    if not isinstance(estimated, EstimatedCloud):
        raise InputError(f"estimated: expected an EstimatedCloud, got "
                         f"{type(estimated).__name__}", field="estimated", code="format")
    if not isinstance(trace, HapticTrace):
        raise InputError(f"trace: expected a HapticTrace, got {type(trace).__name__}",
                         field="trace", code="format")
    if len(estimated) == 0:
        raise InputError("estimated: has no points", field="estimated", code="empty")
    if mean not in ("nearest", "gp"):
        raise InputError(f"mean must be 'nearest' or 'gp', got {mean!r}", field="mean",
                         code="range")
    ls = check_positive(length_scale, "length_scale")
    cs = check_positive(color_scale, "color_scale")
    tau = check_positive(residual_sd, "residual_sd")
    sn = check_positive(noise_sd, "noise_sd")
    _check_unexplained_sd(unexplained_sd)
    _check_fraction(unexplained_prior_weight, "unexplained_prior_weight")
    read_sd = _check_non_negative(reading_error_sd, "reading_error_sd")
    _check_min_samples(min_class_samples)
    readmit_sd = _check_non_negative(readmit_reading_sd, "readmit_reading_sd")
    if not isinstance(shrink_sparse, bool | np.bool_):
        raise InputError(f"shrink_sparse must be True or False, got {shrink_sparse!r}",
                         field="shrink_sparse", code="range")
    like = check_positive(background_like_sd, "background_like_sd")
    if not isinstance(rehome_starved, bool | np.bool_):
        raise InputError(f"rehome_starved must be True or False, got {rehome_starved!r}",
                         field="rehome_starved", code="range")
    rehome_mu = _check_non_negative(rehome_distinct_mu, "rehome_distinct_mu")
    floor = {"sd": unexplained_sd, "prior_weight": unexplained_prior_weight,
             "min_samples": min_class_samples}
    cloud = estimated.cloud
    labels, ridx = np.unique(estimated.region, return_inverse=True)
    ridx = ridx.ravel()
    r = len(labels)
    region_class = colour_classes_of(cloud.rgb, estimated.region)   # (r,) per region
    readmit = {}
    if readmit_starved:
        readmit = {"point_class": region_class[ridx], "readmit_below": min_class_samples}
    assoc = associate(trace, cloud.xyz, cloud.rgb, max_distance=max_distance,
                      min_normal_force=min_normal_force, edge_radius=edge_radius,
                      edge_color_jump=ASSOCIATION.edge_color_jump, force_ratio=force_ratio,
                      max_mu=max_mu, **readmit)
    if len(assoc) == 0:
        raise InputError(f"trace: no sample lies within {max_distance} m of the cloud",
                         field="trace", code="range")
    if readmit_starved and rehome_starved:
        assoc = rehome(cloud.xyz, cloud.rgb, assoc, region_class[ridx],
                       min_samples=min_class_samples, distinct_mu=rehome_mu,
                       chroma_tolerance=SPATIAL.rehome_chroma_tolerance,
                       max_shift=edge_radius)
    back = assoc.readmitted if assoc.readmitted is not None else np.zeros(len(assoc), bool)
    floor["sample_index"] = assoc.point_index
    cnt = np.bincount(ridx, minlength=r).astype(float)
    centroid = np.stack([np.bincount(ridx, cloud.xyz[:, a], r) for a in range(3)], 1) / cnt[:, None]
    colour = np.stack([np.bincount(ridx, cloud.rgb[:, a], r) for a in range(3)], 1) / cnt[:, None]
    gmr_var = np.bincount(ridx, estimated.mu_var, r) / cnt
    s = np.sqrt(gmr_var)

    # observations: the median residual of the samples in each touched region (a
    # few samples taken across a material edge and associated with the wrong side
    # would shift a mean; the colour model treats them as outliers too)
    sreg = ridx[assoc.point_index]
    res = assoc.mu - estimated.mu[assoc.point_index]
    obs, n_o, median_o, spread = _grouped_median(sreg, res)
    # a region whose samples lie further from the colour model than its prior
    # allows was touched across an edge (the finger on a thicker handle, the
    # samples associated with the blade beside it): it is left out
    keep = np.abs(median_o) <= _GATE * np.sqrt(gmr_var[obs] + tau ** 2)
    if back.any():
        # a re-admitted sample in a region the gate leaves out does not make its class
        # touched: its reading was not believed
        gated = np.zeros(r, bool)
        gated[obs[~keep]] = True
        floor["sample_index"] = assoc.point_index[~(back & gated[sreg])]
    def floors(mu: np.ndarray, var: np.ndarray, informed: np.ndarray) -> EstimatedCloud:
        """The refined estimate with the unexplained colour's and the background-like
        colours' SD floors."""
        return background_like_floor(unexplained_colour_floor(
            EstimatedCloud(cloud, mu, var, estimated.region, estimated.explored), **floor),
            estimated.mu_var, unexplained_sd, like, informed=informed)

    if not keep.any():
        return floors(estimated.mu.copy(), estimated.mu_var + tau ** 2, estimated.explored)
    obs, n_o, median_o, spread = obs[keep], n_o[keep], median_o[keep], spread[keep]
    back_share = np.bincount(sreg, back.astype(float), r)[obs] / n_o
    noise = np.maximum(sn ** 2, spread ** 2) / n_o + read_sd ** 2 + back_share * readmit_sd ** 2

    def kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d2 = np.sum((centroid[a, None, :] - centroid[None, b, :]) ** 2, axis=2)
        c2 = np.sum((colour[a, None, :] - colour[None, b, :]) ** 2, axis=2)
        amp = s[a, None] * s[None, b] + tau ** 2
        return amp * np.exp(-np.sqrt(d2) / ls - 0.5 * c2 / cs ** 2)

    K_oo = kernel(obs, obs) + np.diag(noise + _JITTER)
    allr = np.arange(r)
    K_ao = kernel(allr, obs)                                  # (r, o)
    fac = cho_factor(K_oo, lower=True)
    if mean == "gp":
        post_mean = K_ao @ cho_solve(fac, median_o)
    else:
        value = median_o
        if shrink_sparse:
            prior_o = s[obs] ** 2 + tau ** 2
            value = median_o * prior_o / (prior_o + np.maximum(sn ** 2, spread ** 2) / n_o)
        post_mean = _nearest_mean(centroid, region_class, obs, value)
    prior_var = s ** 2 + tau ** 2
    post_var = prior_var - np.einsum("ij,ji->i", K_ao, cho_solve(fac, K_ao.T))
    ratio = np.clip(post_var / prior_var, 0.0, 1.0)
    mu = np.maximum(estimated.mu + post_mean[ridx], 0.0)
    var = (estimated.mu_var + tau ** 2) * ratio[ridx]
    # the strokes told the GP something about a region when its variance fell by more
    # than _UNINFORMED_SHARE of the prior's
    return floors(mu, var, estimated.explored | (ratio[ridx] < 1.0 - _UNINFORMED_SHARE))


def background_like_floor(estimated: EstimatedCloud, colour_var: np.ndarray, sd: float,
                          like_sd: float = DEFAULT_BACKGROUND_LIKE_SD, *,
                          informed: np.ndarray | None = None) -> EstimatedCloud:
    """Return ``estimated`` with the friction SD raised to at least ``sd`` on every point
    the strokes did not inform (``informed`` (n,) bool False; default: outside the
    explored regions) whose colour-model variance ``colour_var`` (n,) is at least
    ``like_sd^2``; its friction is left as it is.

    The colour model predicts a colour like none of the materials it learned from the
    background component, whose friction SD is at least
    ``GMMRegularization.background_mu_sd``: it knows the colour is unexplained. The
    class floor (:func:`unexplained_colour_floor`) misses such a point when its colour
    class also holds a touched colour (single linkage through regions that straddle an
    edge can join two colours far apart); the spatial model then gives it the prior
    variance, ``colour_var + residual_sd^2``, below ``sd^2``. A point whose variance the
    spatial model lowered (samples of its colour nearby, re-admitted ones included) was
    informed and keeps it.
    """
    colour_var = check_array(colour_var, "colour_var", (len(estimated),))
    informed = estimated.explored if informed is None else \
        check_array(informed, "informed", (len(estimated),)).astype(bool)
    raise_sd = ~informed & (colour_var >= like_sd ** 2) & (estimated.mu_var < sd ** 2)
    if sd == 0 or not raise_sd.any():
        return estimated
    var = np.where(raise_sd, sd ** 2, estimated.mu_var)
    return EstimatedCloud(estimated.cloud, estimated.mu, var, estimated.region,
                          estimated.explored)


def _check_non_negative(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not np.isfinite(value) or value < 0:
        raise InputError(f"{name} must be a finite number >= 0, got {value!r}", field=name,
                         code="range")
    return float(value)


def _check_unexplained_sd(sd) -> None:
    _check_non_negative(sd, "unexplained_sd")


def _check_min_samples(n, name: str = "min_class_samples") -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise InputError(f"{name} must be an int >= 1, got {n!r}", field=name, code="range")
    return int(n)


def unexplained_colour_floor(estimated: EstimatedCloud,
                             sd: float = DEFAULT_UNEXPLAINED_SD, *,
                             prior_weight: float = DEFAULT_UNEXPLAINED_PRIOR_WEIGHT,
                             prior_mu: float = DEFAULT_PRIOR_MU,
                             sample_index: np.ndarray | None = None,
                             min_samples: int = DEFAULT_MIN_CLASS_SAMPLES) -> EstimatedCloud:
    """Return ``estimated`` with the friction SD of every colour class no stroke touched
    raised to at least ``sd`` and its friction drawn towards the prior's.

    The colour model predicts such a colour from the nearest material it learned (a
    grey of steel for a grey of rubber), with that material's small variance; but a
    colour no sample explains may be any material. Each region's colour class is
    :func:`friction_model.color_classes.color_classes`; a class with no explored
    region (or, given ``sample_index``, with fewer than ``min_samples`` samples on
    its points, explored or not) is unexplained and its points get
    ``mu_var >= sd^2`` and ``mu = (1 - w) mu + w prior_mu`` (``w = prior_weight``; 0
    keeps the colour model's ``mu``).
    Nothing changes without an explored region (a prior), or with ``sd`` and ``w`` 0.

    Why a sample count: a stroke running along a material edge leaves one or two
    samples on the far side (a 12 mm fingertip ridge, contacts located to a few mm).
    The mixture makes no material of so few samples
    (``GMMRegularization.min_material_share``), so the far colour's explored points
    are absorbed into the touched material's component and GMR lends them its
    small variance, although their friction was never observed.

    Parameters
    ----------
    estimated : EstimatedCloud
    sd : float
        >= 0, friction SD.
    prior_weight : float
        In [0, 1]: how far an unexplained colour's friction moves from the colour
        model's towards ``prior_mu``.
    prior_mu : float
        >= 0, the friction of a material nothing is known about (the median of the
        household range, :data:`DEFAULT_PRIOR_MU`).
    sample_index : (k,) int, optional
        The cloud point each associated sample lies on
        (:attr:`friction_model.association.Association.point_index`); None: a class
        is touched when any of its regions is explored.
    min_samples : int
        >= 1: samples a class must hold to count as touched (with ``sample_index``).

    Returns
    -------
    EstimatedCloud

    Raises
    ------
    InputError
        ``sd`` negative, ``prior_weight`` outside [0, 1], ``prior_mu`` negative,
        ``min_samples`` not an int >= 1, ``sample_index`` outside the cloud.
    """
    _check_unexplained_sd(sd)
    min_samples = _check_min_samples(min_samples, "min_samples")
    w = _check_fraction(prior_weight, "prior_weight")
    _check_non_negative(prior_mu, "prior_mu")
    if (sd == 0 and w == 0) or not estimated.explored.any():
        return estimated
    labels, ridx = np.unique(estimated.region, return_inverse=True)
    ridx = ridx.ravel()
    cls = colour_classes_of(estimated.cloud.rgb, estimated.region)
    explored_region = np.bincount(ridx, estimated.explored.astype(float), len(labels)) > 0
    n_cls = int(cls.max()) + 1
    touched = np.zeros(n_cls, bool)
    touched[cls[explored_region]] = True
    if sample_index is not None:
        idx = np.asarray(sample_index)
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer) or (
                len(idx) and (idx.min() < 0 or idx.max() >= len(estimated))):
            raise InputError(f"sample_index must be (k,) ints in [0, {len(estimated)}), got "
                             f"shape {idx.shape} dtype {idx.dtype}", field="sample_index",
                             code="range")
        # the samples decide, explored or not: those re-admitted for a starved class
        # (associate's readmit_below) lie in regions the mixture did not explore
        touched = np.bincount(cls[ridx[idx]], minlength=n_cls) >= min_samples
    unexplained = ~touched[cls[ridx]]
    if not unexplained.any():
        return estimated
    var = np.where(unexplained, np.maximum(estimated.mu_var, sd ** 2), estimated.mu_var)
    mu = np.where(unexplained, (1.0 - w) * estimated.mu + w * prior_mu, estimated.mu)
    return EstimatedCloud(estimated.cloud, mu, var, estimated.region, estimated.explored)


def _check_fraction(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not 0.0 <= float(value) <= 1.0:
        raise InputError(f"{name} must be a number in [0, 1], got {value!r}", field=name,
                         code="range")
    return float(value)


def _nearest_mean(centroid: np.ndarray, classes: np.ndarray, obs: np.ndarray,
                  value: np.ndarray) -> np.ndarray:
    """Return (r,) residuals interpolated from the observed regions ``obs`` of each
    region's colour class, with weights ``d^-_NEAREST_POWER`` (0 for a class none
    of whose regions was observed)."""
    d = np.linalg.norm(centroid[:, None, :] - centroid[None, obs, :], axis=2)
    # relative distances (to the nearest observation) keep the powers finite
    same = classes[:, None] == classes[None, obs]
    d_min = np.min(np.where(same, d, np.inf), axis=1, keepdims=True)
    ratio = np.where(same, np.maximum(d, 1e-4) / np.maximum(d_min, 1e-4), np.inf)
    w = np.where(same, ratio ** -float(_NEAREST_POWER), 0.0)
    total = w.sum(axis=1)
    return np.where(total > 0, (w @ value) / np.where(total > 0, total, 1.0), 0.0)


def _grouped_median(group: np.ndarray, x: np.ndarray):
    """Return (groups (o,), counts (o,), medians (o,), robust SDs (o,)) of ``x`` by ``group``.

    The robust SD is 1.4826 times the median absolute deviation.
    """
    order = np.lexsort((x, group))
    g, xs = group[order], x[order]
    groups, first, counts = np.unique(g, return_index=True, return_counts=True)

    def median(v):
        return 0.5 * (v[first + (counts - 1) // 2] + v[first + counts // 2])

    med = median(xs)
    dev = np.abs(xs - np.repeat(med, counts))
    dev_sorted = dev[np.lexsort((dev, g))]
    return groups, counts.astype(float), med, 1.4826 * median(dev_sorted)
