"""Gaussian mixture regression of friction given colour (paper, eqs. 4-6).

For a joint mixture over ``(V, H)`` with ``V`` the visual input and ``H`` the
scalar friction, the conditional ``P(H | V)`` is again a mixture with
responsibilities ``h_c(V)``, per-component means ``m_c(V)`` and variances
``s_c``. We return its mean and its *full* variance

    var = sum_c h_c (s_c + m_c^2) - m^2 = sum_c h_c s_c + sum_c h_c (m_c - m)^2,

evaluated in the second, cancellation-free form. The authors' C++ keeps only
``sum_c h_c s_c``; :func:`condition` gives that too (``between=False``) so the
difference can be measured. Responsibilities are normalised in log space, so a
point far from every component does not underflow to 0/0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Conditional", "condition", "log_gaussian"]

_LOG_2PI = np.log(2.0 * np.pi)


@dataclass(frozen=True, eq=False)
class Conditional:
    """The conditional distribution ``P(H | V)`` at each input.

    Attributes
    ----------
    mean : (m,) float64
        Conditional mean of friction.
    var : (m,) float64
        Conditional variance (>= 0).
    responsibility : (m, C) float64
        ``h_c(V)``, rows summing to 1.
    component_mean : (m, C) float64
        ``m_c(V)``.
    component_var : (C,) float64
        ``s_c``.
    """

    mean: np.ndarray
    var: np.ndarray
    responsibility: np.ndarray
    component_mean: np.ndarray
    component_var: np.ndarray


def log_gaussian(x: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """Return ``log N(x_i | means_c, covariances_c)`` for every point and component.

    Parameters
    ----------
    x : (m, d) float
    means : (C, d) float
    covariances : (C, d, d) float, symmetric positive definite

    Returns
    -------
    (m, C) float64
    """
    d = x.shape[1]
    chol = np.linalg.cholesky(covariances)                       # (C, d, d)
    prec = np.linalg.inv(covariances)                             # (C, d, d), tiny
    # (x - m)' P (x - m) = x'Px - 2 x'Pm + m'Pm: two small matrix products for
    # all points and components at once instead of a (C, m, d) difference array.
    iu, ju = np.triu_indices(d)
    quad_w = prec[:, iu, ju] * np.where(iu == ju, 1.0, 2.0)      # (C, d(d+1)/2)
    pm = np.einsum("cij,cj->ci", prec, means)                     # (C, d)
    maha = ((x[:, iu] * x[:, ju]) @ quad_w.T - 2.0 * (x @ pm.T)
            + (pm * means).sum(axis=1))                           # (m, C)
    maha = np.maximum(maha, 0.0)
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    return -0.5 * (maha + logdet + d * _LOG_2PI)


def condition(x: np.ndarray, weights: np.ndarray, means: np.ndarray,
              covariances: np.ndarray, *, between: bool = True) -> Conditional:
    """Return ``P(H | V = x)`` for a mixture whose last dimension is ``H``.

    Parameters
    ----------
    x : (m, d) float
        Visual inputs (d = D - 1).
    weights : (C,) float
        Mixture weights ``pi_c``.
    means : (C, D) float
    covariances : (C, D, D) float
    between : bool
        Include the between-component spread ``sum_c h_c (m_c - m)^2`` in the
        variance (True, the paper's eq. 5), or only the mean within-component
        variance (False, the authors' implementation).

    Returns
    -------
    Conditional
    """
    d = x.shape[1]
    mu_v, mu_h = means[:, :d], means[:, d]
    s_vv, s_vh, s_hh = covariances[:, :d, :d], covariances[:, :d, d], covariances[:, d, d]
    beta = np.linalg.solve(s_vv, s_vh[:, :, None])[:, :, 0]       # (C, d)
    comp_var = np.maximum(s_hh - (s_vh * beta).sum(axis=1), 0.0)  # (C,)
    # m_c(x) = mu_h_c + (x - mu_v_c) . beta_c, for all points at once
    comp_mean = mu_h - (mu_v * beta).sum(axis=1) + x @ beta.T     # (m, C)
    with np.errstate(divide="ignore"):
        logw = np.log(weights)
    logp = log_gaussian(x, mu_v, s_vv) + logw
    # exp() of log-weights far below the row maximum would give subnormals
    # (slow, and no different from 0 at double precision once normalised)
    top = logp.max(axis=1, keepdims=True)
    rel = np.exp(np.maximum(logp - top, -600.0))
    resp = rel / rel.sum(axis=1, keepdims=True)
    mean = (resp * comp_mean).sum(axis=1)
    var = resp @ comp_var
    if between:
        var = var + (resp * (comp_mean - mean[:, None]) ** 2).sum(axis=1)
    return Conditional(mean=mean, var=var, responsibility=resp, component_mean=comp_mean,
                       component_var=comp_var)
