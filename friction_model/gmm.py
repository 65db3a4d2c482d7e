"""The visuo-haptic Gaussian mixture over (r, g, b, mu) (paper, section III and IV-C).

``C = n + 1`` components: ``n`` materials, fitted by EM, and one background
component built from the whole scene (all visual features, a broad haptic
spread) that EM never changes. Two data sets feed EM:

* ``A``: the colours of all points of the *explored* regions (visual only);
* ``B``: the touched samples, colour and friction together.

Responsibilities on ``A`` come from the visual marginals, on ``B`` from the
joint density. A material's visual mean and covariance are estimated on
``A``, its friction mean, friction variance and colour-friction
cross-covariance on ``B`` (a stroke touches few points of each region, so the
colour statistics would be poor from ``B`` alone). Blocks estimated on
different sets need not form a positive definite matrix, so ``B`` enters
through the regression of friction on colour (slope ``beta`` and residual
variance ``s2``, ridge-regularised), carried onto ``A``'s colour covariance:
``S_vh = S_vv beta`` and ``S_hh = s2 + beta' S_vv beta``. The conditional
``P(mu | colour)`` that GMR uses is thus the one the touched samples show.
Beyond the paper: each material's colour covariance gets a term along its own
colour direction (illumination changes), and its ``s2`` a weak conjugate prior
(few samples do not make a material known). The fitted log-likelihood is the
sum of the two parts; BIC uses it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from fgrasp_core.tolerances import DIVISION_FLOOR

from .gmr import log_gaussian
from .params import MIXTURE

__all__ = [
    "ConvergenceWarning",
    "GMMRegularization",
    "DEFAULT_REGULARIZATION",
    "VisuoHapticGMM",
    "background_component",
    "fit_gmm",
    "select_gmm",
]


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before the log-likelihood settled."""


#: Field metadata of the values tuned on the generated objects of
#: :data:`friction_model.params.TUNING_SEEDS` (the rest were set on the library objects);
#: :func:`friction_model.params.describe` reports it.
_TUNED = {"chosen": "tuned"}


@dataclass(frozen=True)
class GMMRegularization:
    """Every constant that keeps the mixture well posed, in one place.

    Attributes
    ----------
    visual_var_floor : float
        Added to each material's colour covariance diagonal: 8-bit colour
        quantisation is ``(1/255)^2 / 12`` and camera colour noise is larger.
    shading_sd : float
        Relative change of illumination a material's colour may show: each
        material's colour covariance gets ``shading_sd^2 m m'`` added, ``m``
        its mean colour, i.e. spread along the colour's own direction only.
        A side face lit at a slant is a darker copy of the top face (in the
        simulated camera 20-27 % darker); without this term it would read as
        an unseen colour. 0 gives the paper's plain RGB model.
    haptic_var_floor : float
        Smallest friction variance of a material ((0.01)^2): the Coulomb
        estimate is never better than about 1 % of a typical mu.
    background_visual_var_floor : float
        Added (isotropically) to the background's colour covariance, so it
        stays broad in every direction even when the scene's colours lie on a
        line (black and steel: all grey) and the sample covariance is singular.
    background_mu_sd : float
        Smallest friction standard deviation of the background component:
        an uninformative prior over household friction (0.1 - 1.5; a uniform
        one over that range has SD 0.40). Tuned on the generated objects of
        seeds 0-29 (``benchmarks/tune_generalise.py``) over 0.25 / 0.35 /
        0.45: 0.45 (the library's value was 0.25).
    haptic_prior_count : float
        Pseudo-samples of variance ``background_mu_sd^2`` mixed into each
        material's friction variance (given colour): with 300 samples the
        effect is nil, with one sample the material's sd is ~0.14 instead of
        the floor, since one touch cannot tell noise from friction.
    background_weight : float
        Fixed mixture weight of the background component.
    min_samples_per_material : int
        BIC does not try more materials than ``touched samples // this``. Tuned
        on the generated objects of seeds 0-29 over 10 / 5 / 3
        (``benchmarks/tune_generalise.py --estimator``): 5. With the library's
        10, a 20-sample stroke over two colours (a dark and a light version of
        one shade) could only be one material, and GMR drew a line through the
        two: unexplored MAE 0.106 against 0.015 with two materials.
    slope_ridge : float
        Ridge (colour variance, RGB^2) added to the touched samples' colour
        covariance in the regression of friction on colour: the slope of a
        material's friction over its colour is shrunk towards 0 unless the
        samples span a colour range well beyond ``sqrt(slope_ridge)``. Tuned on
        seeds 0-29 over 2e-4 (the visual floor, the library's) / 1e-2: 1e-2 (a
        stroke sees a narrow band of a material's shading, and the slope of its
        few noisy samples, extrapolated over the rest, put 0.26-0.66 on one
        material of 0.37).
    min_material_share : float
        A fit in which some material holds less than this share of the touched
        samples is not a candidate: a material is one the stroke felt, and an
        empty component (a colour cluster of the explored regions with no
        sample) would report the prior as a friction.
    """

    visual_var_floor: float = 2e-4
    shading_sd: float = 0.15
    haptic_var_floor: float = 1e-4
    background_visual_var_floor: float = 1e-2
    background_mu_sd: float = field(default=0.45, metadata=_TUNED)
    haptic_prior_count: float = 0.5
    background_weight: float = 0.05
    min_samples_per_material: int = field(default=5, metadata=_TUNED)
    slope_ridge: float = field(default=1e-2, metadata=_TUNED)
    min_material_share: float = 0.02


#: The regularisation used unless a caller passes its own.
DEFAULT_REGULARIZATION = GMMRegularization()


@dataclass(frozen=True, eq=False)
class VisuoHapticGMM:
    """A fitted mixture over (r, g, b, mu); the last component is the background.

    Attributes
    ----------
    weights : (C,) float64
    means : (C, 4) float64
    covariances : (C, 4, 4) float64
    n_materials : int
        ``C - 1``.
    converged : bool
    n_iter : int
    log_likelihood : float
        Total log-likelihood of ``A`` (visual) and ``B`` (joint).
    n_observations : int
        ``len(A) + len(B)``.
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    n_materials: int
    converged: bool
    n_iter: int
    log_likelihood: float
    n_observations: int

    @property
    def n_parameters(self) -> int:
        """Free parameters (the background is fixed): mean 4, covariance 10, weight 1."""
        return 15 * self.n_materials - 1

    @property
    def bic(self) -> float:
        """Bayesian information criterion ``-2 log L + p log N`` (lower is better)."""
        return -2.0 * self.log_likelihood + self.n_parameters * np.log(self.n_observations)


def background_component(v_scene: np.ndarray, mu: np.ndarray,
                         reg: GMMRegularization) -> tuple[np.ndarray, np.ndarray]:
    """Return the background mean (4,) and covariance (4, 4).

    Visual mean and covariance of the whole scene (plus an isotropic floor), friction
    mean of all samples, friction variance ``max(var(mu), background_mu_sd^2)``
    and no colour-friction correlation.
    """
    mean = np.r_[v_scene.mean(axis=0), mu.mean()]
    cov = np.zeros((4, 4))
    cv = np.cov(v_scene, rowvar=False) if len(v_scene) > 1 else np.zeros((3, 3))
    cov[:3, :3] = cv + reg.background_visual_var_floor * np.eye(3)
    cov[3, 3] = max(float(mu.var()), reg.background_mu_sd**2)
    return mean, cov


def _kmeans(x: np.ndarray, k: int, rng: np.random.Generator, n_init: int = 3,
            n_iter: int = 30) -> np.ndarray:
    """Return k-means labels (k-means++ seeding, best of ``n_init``)."""
    best, best_cost = None, np.inf
    for _ in range(n_init):
        centres = x[[rng.integers(len(x))]]
        for _ in range(1, k):
            d2 = ((x[:, None, :] - centres[None]) ** 2).sum(-1).min(axis=1)
            p = d2 / d2.sum() if d2.sum() > 0 else None
            centres = np.vstack([centres, x[rng.choice(len(x), p=p)]])
        for _ in range(n_iter):
            d2 = ((x[:, None, :] - centres[None]) ** 2).sum(-1)
            lab = d2.argmin(axis=1)
            new = np.array([x[lab == c].mean(axis=0) if (lab == c).any() else centres[c]
                            for c in range(k)])
            if np.allclose(new, centres):
                break
            centres = new
        cost = d2.min(axis=1).sum()
        if cost < best_cost:
            best, best_cost = lab, cost
    return best


def _weighted_moments(x: np.ndarray, r: np.ndarray):
    """Return per-component weight sums (C,), means (C, d), covariances (C, d, d)."""
    nk = r.sum(axis=0) + DIVISION_FLOOR
    mean = (r.T @ x) / nk[:, None]
    diff = x[None, :, :] - mean[:, None, :]                       # (C, m, d)
    cov = ((diff * r.T[:, :, None]).transpose(0, 2, 1) @ diff) / nk[:, None, None]
    return nk, mean, cov


def _m_step(va, rA, b, rB, reg: GMMRegularization):
    """Return material weights, means (n, 4), covariances (n, 4, 4)."""
    n = rA.shape[1]
    _, mv, cv = _weighted_moments(va, rA)
    cv = cv + reg.visual_var_floor * np.eye(3) + reg.shading_sd**2 * (mv[:, :, None]
                                                                      * mv[:, None, :])
    nb, mb, cb = _weighted_moments(b, rB)
    means = np.concatenate([mv, mb[:, 3:]], axis=1)
    # Friction given colour, regressed on the touched samples (B) with a ridge
    # of the visual floor: slope beta and residual variance s2 (>= 0 by
    # construction). Carried onto A's colour covariance, the joint block keeps
    # exactly that conditional and is positive definite.
    b_vv, b_vh, b_hh = cb[:, :3, :3], cb[:, :3, 3], cb[:, 3, 3]
    beta = np.linalg.solve(b_vv + reg.slope_ridge * np.eye(3), b_vh[:, :, None])[:, :, 0]
    s2 = (b_hh - 2.0 * (beta * b_vh).sum(axis=1)
          + np.einsum("ci,cij,cj->c", beta, b_vv, beta))
    # conjugate (inverse-gamma) prior: nu0 pseudo-samples at the background's
    # friction variance, so a material seen by few samples stays uncertain
    nu0 = reg.haptic_prior_count
    s2 = (nu0 * reg.background_mu_sd**2 + nb * np.maximum(s2, 0.0)) / (nu0 + nb)
    s2 = np.maximum(s2, reg.haptic_var_floor)
    s_vh = (cv @ beta[:, :, None])[:, :, 0]
    covs = np.zeros((n, 4, 4))
    covs[:, :3, :3] = cv
    covs[:, :3, 3] = covs[:, 3, :3] = s_vh
    covs[:, 3, 3] = s2 + (beta * s_vh).sum(axis=1)
    weights = nb / nb.sum()
    return weights, means, covs


#: EM iterations without a new best log-likelihood after which a cycling fit stops.
_PATIENCE = 15

#: Log-weights below this relative to the row maximum count as zero: exp()
#: of anything much lower underflows to subnormals, which are ~15x slower.
_LOG_FLOOR = -600.0


def _exp_rel(x: np.ndarray) -> np.ndarray:
    """``exp(x)`` for log-weights relative to a row maximum (x <= 0)."""
    return np.exp(np.maximum(x, _LOG_FLOOR))


def _logsumexp(x: np.ndarray) -> np.ndarray:
    """Row-wise log-sum-exp (m, 1) of an (m, C) array with finite entries."""
    top = x.max(axis=1, keepdims=True)
    return top + np.log(_exp_rel(x - top).sum(axis=1, keepdims=True))


def _e_step(v_all, n_a, mu_b, weights, means, covs):
    """Return responsibilities on A and B and the total log-likelihood.

    ``v_all`` stacks A's colours over B's. B's joint density is factored as
    ``N(v | visual marginal) N(mu | m_c(v), s_c)`` so that one visual density
    evaluation serves both sets.
    """
    logw = np.log(np.maximum(weights, 1e-300))
    logp = log_gaussian(v_all, means[:, :3], covs[:, :3, :3]) + logw      # (a + b, C)
    vb = v_all[n_a:]
    s_vh = covs[:, :3, 3]
    beta = np.linalg.solve(covs[:, :3, :3], s_vh[:, :, None])[:, :, 0]    # (C, 3)
    s_c = covs[:, 3, 3] - (beta * s_vh).sum(axis=1)
    m_c = means[:, 3] - (means[:, :3] * beta).sum(axis=1) + vb @ beta.T  # (b, C)
    logp[n_a:] += -0.5 * ((mu_b[:, None] - m_c) ** 2 / s_c + np.log(2.0 * np.pi * s_c))
    z = _logsumexp(logp)
    r = _exp_rel(logp - z)
    return r[:n_a], r[n_a:], float(z.sum())


def fit_gmm(v_explored: np.ndarray, v_touched: np.ndarray, mu_touched: np.ndarray,
            v_scene: np.ndarray, n_materials: int, *, rng: np.random.Generator,
            max_iter: int = MIXTURE.max_iter, tol: float = MIXTURE.tol,
            reg: GMMRegularization = DEFAULT_REGULARIZATION,
            background: tuple[np.ndarray, np.ndarray] | None = None) -> VisuoHapticGMM:
    """Return the visuo-haptic mixture with ``n_materials`` + 1 components fitted by EM.

    Parameters
    ----------
    v_explored : (a, 3) float
        Colours of the points of the explored regions (set A).
    v_touched : (b, 3) float
        Colours of the touched points, one row per sample (set B).
    mu_touched : (b,) float
        Friction of each sample.
    v_scene : (s, 3) float
        Colours of the whole scene, for the background component.
    n_materials : int
        Material components (>= 1).
    rng : numpy.random.Generator
        For the k-means initialisation.
    max_iter : int
    tol : float
        Stop when the mean log-likelihood per observation changes less.
    reg : GMMRegularization
    background : ((4,), (4, 4)) or None
        The background mean and covariance when already computed by
        :func:`background_component` (they depend on the data only).

    Warns
    -----
    ConvergenceWarning
        When ``max_iter`` is reached first.
    """
    b = np.column_stack([v_touched, mu_touched])
    bg_mean, bg_cov = (background if background is not None
                       else background_component(v_scene, mu_touched, reg))
    pi_bg = reg.background_weight
    n_obs = len(v_explored) + len(b)
    # Initial material responsibilities on B: k-means on standardised features.
    scale = b.std(axis=0) + 1e-6
    lab = _kmeans(b / scale, n_materials, rng) if n_materials > 1 else np.zeros(len(b), int)
    rB = np.eye(n_materials)[lab]
    _, mv0, cv0 = _weighted_moments(v_touched, rB)
    # A's first responsibilities from the colours of B's clusters.
    la = log_gaussian(v_explored, mv0, cv0 + reg.visual_var_floor * np.eye(3))
    rA = _exp_rel(la - _logsumexp(la))
    v_all = np.vstack([v_explored, v_touched])
    prev, converged, it = -np.inf, False, 0
    best_ll, best, since_best = -np.inf, None, 0
    for it in range(1, max_iter + 1):  # noqa: B007 - n_iter is reported
        w, means, covs = _m_step(v_explored, rA, b, rB, reg)
        weights = np.r_[(1.0 - pi_bg) * w, pi_bg]
        all_means = np.vstack([means, bg_mean])
        all_covs = np.concatenate([covs, bg_cov[None]], axis=0)
        rA_full, rB_full, ll = _e_step(v_all, len(v_explored), mu_touched, weights, all_means,
                                       all_covs)
        # The background takes its share of each point; the materials share the rest.
        rA, rB = rA_full[:, :-1], rB_full[:, :-1]
        if abs(ll - prev) <= tol * n_obs:
            converged = True
            break
        prev = ll
        # A and B are fitted by different statistics, so the likelihood need not
        # rise monotonically; when it cycles, keep the best state seen.
        if ll > best_ll + tol * n_obs:
            best_ll, best, since_best = ll, (weights, all_means, all_covs), 0
        else:
            since_best += 1
            if since_best >= _PATIENCE:
                break
    if not converged:
        if best is not None and best_ll > ll:
            (weights, all_means, all_covs), ll = best, best_ll
        why = (f"stopped after {it} iterations without improving for {_PATIENCE}"
               if it < max_iter else f"did not converge in {max_iter} iterations")
        warnings.warn(f"EM with {n_materials} material(s) {why}", ConvergenceWarning,
                      stacklevel=2)
    return VisuoHapticGMM(weights=weights, means=all_means, covariances=all_covs,
                          n_materials=n_materials, converged=converged, n_iter=it,
                          log_likelihood=ll, n_observations=n_obs)


def select_gmm(v_explored, v_touched, mu_touched, v_scene, *,
               max_materials: int = MIXTURE.max_materials,
               rng: np.random.Generator, max_iter: int = MIXTURE.max_iter,
               tol: float = MIXTURE.tol,
               reg: GMMRegularization = DEFAULT_REGULARIZATION
               ) -> tuple[VisuoHapticGMM, dict[int, float]]:
    """Return the mixture whose number of materials minimises BIC, and every BIC.

    ``n`` runs over ``1 .. min(max_materials, samples // min_samples_per_material)``
    and stops once two ``n`` in a row are worse than the best so far (more
    components then only split materials further; one worse ``n`` alone can
    be an EM local optimum). A :class:`ConvergenceWarning` is passed on only
    for the chosen ``n``.
    """
    top = max(1, min(max_materials, len(v_touched) // reg.min_samples_per_material))
    best, bics, caught = None, {}, {}
    bg = background_component(v_scene, mu_touched, reg)
    for n in range(1, top + 1):
        # candidates that lose the BIC contest may warn; only the winner's matters
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always", ConvergenceWarning)
            g = fit_gmm(v_explored, v_touched, mu_touched, v_scene, n, rng=rng,
                        max_iter=max_iter, tol=tol, reg=reg, background=bg)
        caught[n] = [r for r in rec if issubclass(r.category, ConvergenceWarning)]
        for r in rec:
            if not issubclass(r.category, ConvergenceWarning):
                warnings.warn_explicit(r.message, r.category, r.filename, r.lineno)
        bics[n] = g.bic
        supported = n == 1 or g.weights[:-1].min() >= reg.min_material_share * (
            1.0 - reg.background_weight)
        if supported and (best is None or g.bic < best.bic):
            best = g
        elif n >= best.n_materials + 2:
            break
    for r in caught[best.n_materials]:
        warnings.warn(str(r.message), ConvergenceWarning, stacklevel=2)
    return best, bics
