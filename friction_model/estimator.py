"""The visuo-haptic friction estimator, with the scikit-learn estimator contract.

``FrictionEstimator(...).fit(cloud, regions, trace)`` associates the stroke's
samples to the cloud, marks the explored regions, fits the mixture of
:mod:`friction_model.gmm` (choosing the number of materials by BIC when it is
not given) and keeps it in attributes ending in ``_``. ``predict`` gives the
GMR mean friction of any colours, ``predict_var`` / ``predict_distribution``
its full conditional variance.
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError, check_colors, check_vector

from .association import Association, associate
from .color_classes import color_classes
from .gmm import DEFAULT_REGULARIZATION, GMMRegularization, fit_gmm, select_gmm
from .gmr import Conditional, condition
from .haptics import HapticTrace
from .params import ASSOCIATION, MIXTURE, SPATIAL
from .pointcloud import PointCloud

__all__ = ["FrictionEstimator"]


class FrictionEstimator:
    """Friction and its uncertainty at every point from colour plus one stroke.

    Parameters
    ----------
    n_materials : int or None
        Material components; chosen by BIC over ``1 .. max_materials`` when None.
    max_materials : int
        Largest number of materials BIC tries.
    max_iter : int
        EM iterations per fit.
    tol : float
        EM stops when the mean log-likelihood per observation changes less.
    max_distance : float
        Association radius (m), see :func:`friction_model.association.associate`.
    min_normal_force : float
        Samples with less normal force (N) are dropped.
    edge_radius : float
        Samples within this distance (m) of a colour edge are set aside (see
        :func:`friction_model.association.associate`); 0 keeps them all.
    edge_color_jump : float
        RGB distance that counts as an edge.
    force_ratio : float or None
        Samples whose normal force is more than this factor from the stroke's
        median are transients and are dropped; None keeps them.
    max_mu : float or None
        Samples with a larger friction ratio are dropped as implausible.
    readmit_starved : bool
        Give a colour class left with fewer than ``SPATIAL.min_class_samples``
        samples by the edge tests back its set-aside samples away from the edge
        (``readmit_below`` of :func:`friction_model.association.associate`) in the
        mixture's fit; off by default (``MIXTURE.readmit_starved``), the spatial
        model (:func:`friction_model.spatial.spatial_update`) uses them.
    max_visual_points : int
        At most this many explored-region colours (drawn at random) enter EM;
        the colour statistics are settled long before, and EM cost is linear
        in it.
    regularization : GMMRegularization
        Every variance floor and the background's constants.
    random_state : int, numpy.random.Generator or None
        Seed of the k-means initialisation and the subsampling; resolved at
        ``fit`` time.

    Attributes
    ----------
    weights_ : (C,) float64
        Mixture weights; the last component is the background.
    means_ : (C, 4) float64
        Component means over (r, g, b, mu).
    covariances_ : (C, 4, 4) float64
    n_materials_ : int
    converged_ : bool
    n_iter_ : int
    bic_ : dict of int -> float
        BIC of every number of materials tried.
    association_ : Association
        The samples used and the counts dropped.
    explored_regions_ : (r,) int64
        Labels of the regions the stroke touched.
    explored_ : (n,) bool
        Which points of the fitted cloud lie in an explored region.
    """

    def __init__(self, n_materials: int | None = None, *,
                 max_materials: int = MIXTURE.max_materials,
                 max_iter: int = MIXTURE.max_iter, tol: float = MIXTURE.tol,
                 max_distance: float = ASSOCIATION.max_distance,
                 min_normal_force: float = ASSOCIATION.min_normal_force,
                 edge_radius: float = ASSOCIATION.edge_radius,
                 edge_color_jump: float = ASSOCIATION.edge_color_jump,
                 force_ratio: float | None = ASSOCIATION.force_ratio,
                 max_mu: float | None = ASSOCIATION.max_mu,
                 readmit_starved: bool = MIXTURE.readmit_starved,
                 max_visual_points: int = MIXTURE.max_visual_points,
                 regularization: GMMRegularization = DEFAULT_REGULARIZATION,
                 random_state=None):
        self.n_materials = n_materials
        self.max_materials = max_materials
        self.max_iter = max_iter
        self.tol = tol
        self.max_distance = max_distance
        self.min_normal_force = min_normal_force
        self.edge_radius = edge_radius
        self.edge_color_jump = edge_color_jump
        self.force_ratio = force_ratio
        self.max_mu = max_mu
        self.readmit_starved = readmit_starved
        self.max_visual_points = max_visual_points
        self.regularization = regularization
        self.random_state = random_state

    def fit(self, cloud: PointCloud, regions, trace: HapticTrace | Association
            ) -> FrictionEstimator:
        """Fit the mixture to ``cloud`` (object points), its regions and a stroke.

        Parameters
        ----------
        cloud : PointCloud
            The filtered object cloud (n points).
        regions : (n,) int or Supervoxels
            Region label of every point (e.g. ``supervoxels(...).labels``).
        trace : HapticTrace or Association
            The stroke, or samples already associated to ``cloud``.

        Returns
        -------
        self
        """
        n = len(cloud)
        if n == 0:
            raise InputError("cloud: has no points", field="xyz", code="empty")
        regions = check_vector(getattr(regions, "labels", regions), "regions", n,
                               dtype=np.int64)
        if self.n_materials is not None and not (isinstance(self.n_materials, int | np.integer)
                                                 and self.n_materials >= 1):
            raise InputError(f"n_materials must be an int >= 1 or None, got "
                             f"{self.n_materials!r}", field="n_materials", code="range")
        rng = np.random.default_rng(self.random_state)
        if isinstance(trace, Association):
            assoc = trace
        else:
            readmit = {}
            if self.readmit_starved:
                _, ridx = np.unique(regions, return_inverse=True)
                readmit = {"point_class": color_classes(cloud.rgb, regions)[ridx.ravel()],
                           "readmit_below": SPATIAL.min_class_samples}
            assoc = associate(trace, cloud.xyz, cloud.rgb, max_distance=self.max_distance,
                              min_normal_force=self.min_normal_force,
                              edge_radius=self.edge_radius,
                              edge_color_jump=self.edge_color_jump,
                              force_ratio=self.force_ratio, max_mu=self.max_mu, **readmit)
        explored_regions = np.unique(regions[assoc.point_index])
        explored = np.isin(regions, explored_regions)
        va = cloud.rgb[explored]
        if len(va) > self.max_visual_points:
            va = va[np.sort(rng.choice(len(va), self.max_visual_points, replace=False))]
        vb = cloud.rgb[assoc.point_index]
        kw = {"rng": rng, "max_iter": self.max_iter, "tol": self.tol,
              "reg": self.regularization}
        if self.n_materials is None:
            gmm, bics = select_gmm(va, vb, assoc.mu, cloud.rgb,
                                   max_materials=self.max_materials, **kw)
        else:
            gmm = fit_gmm(va, vb, assoc.mu, cloud.rgb, int(self.n_materials), **kw)
            bics = {gmm.n_materials: gmm.bic}
        self.weights_ = gmm.weights
        self.means_ = gmm.means
        self.covariances_ = gmm.covariances
        self.n_materials_ = gmm.n_materials
        self.converged_ = gmm.converged
        self.n_iter_ = gmm.n_iter
        self.bic_ = bics
        self.association_ = assoc
        self.explored_regions_ = explored_regions
        self.explored_ = explored
        return self

    def _inputs(self, cloud) -> np.ndarray:
        if not hasattr(self, "means_"):
            raise InputError("FrictionEstimator is not fitted: call fit(cloud, regions, "
                             "trace) first", field="estimator", code="state")
        rgb = cloud.rgb if isinstance(cloud, PointCloud) else cloud
        return check_colors(rgb, "rgb")

    def predict_distribution(self, cloud, *, between: bool = True) -> Conditional:
        """Return the conditional distribution of friction at every point.

        Parameters
        ----------
        cloud : PointCloud or (m, 3) float
            Points (only their colour is used) or colours in [0, 1].
        between : bool
            Include the between-component spread in the variance (default; the
            paper's eq. 5). False gives the authors' within-only variance.

        Returns
        -------
        Conditional
            ``mean`` (m,) clipped at 0 (friction is never negative), ``var`` (m,),
            ``responsibility`` (m, C) with the background last.
        """
        cond = condition(self._inputs(cloud), self.weights_, self.means_, self.covariances_,
                         between=between)
        return Conditional(mean=np.maximum(cond.mean, 0.0), var=cond.var,
                           responsibility=cond.responsibility,
                           component_mean=cond.component_mean,
                           component_var=cond.component_var)

    def predict(self, cloud) -> np.ndarray:
        """Return the conditional mean friction (m,) at every point (>= 0)."""
        return self.predict_distribution(cloud).mean

    def predict_var(self, cloud) -> np.ndarray:
        """Return the full conditional variance of friction (m,) at every point."""
        return self.predict_distribution(cloud).var

    def materials(self) -> list[dict]:
        """Return the material components as JSON-ready dicts (mu, sd, weight, rgb)."""
        self._inputs(np.zeros((0, 3)))
        out = []
        for c in range(self.n_materials_ + 1):
            out.append({"mu": float(self.means_[c, 3]),
                        "sd": float(np.sqrt(self.covariances_[c, 3, 3])),
                        "weight": float(self.weights_[c]),
                        "rgb": [float(x) for x in self.means_[c, :3]],
                        "background": c == self.n_materials_})
        return out
