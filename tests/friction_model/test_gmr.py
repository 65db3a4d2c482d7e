"""GMR: conditional mean and full variance against per-point references."""

import numpy as np
from scipy.stats import multivariate_normal

from friction_model.gmr import condition, log_gaussian


def _random_mixture(rng, c=3, d=3):
    means = rng.uniform(0, 1, (c, d + 1))
    a = rng.normal(0, 0.2, (c, d + 1, d + 1))
    covs = a @ a.transpose(0, 2, 1) + 0.01 * np.eye(d + 1)
    w = rng.dirichlet(np.ones(c))
    return w, means, covs


def _reference(x, w, means, covs):
    """Per-point loop with scipy densities and the textbook formula."""
    d = x.shape[1]
    mean, var = np.empty(len(x)), np.empty(len(x))
    for i, xi in enumerate(x):
        h = np.array([w[c] * multivariate_normal(means[c, :d], covs[c, :d, :d]).pdf(xi)
                      for c in range(len(w))])
        h /= h.sum()
        m = np.array([means[c, d] + covs[c, d, :d] @ np.linalg.solve(covs[c, :d, :d],
                                                                     xi - means[c, :d])
                      for c in range(len(w))])
        s = np.array([covs[c, d, d] - covs[c, d, :d] @ np.linalg.solve(covs[c, :d, :d],
                                                                       covs[c, :d, d])
                      for c in range(len(w))])
        mean[i] = h @ m
        var[i] = h @ (s + m**2) - mean[i] ** 2
    return mean, var


def test_matches_per_point_reference():
    for seed in range(5):
        rng = np.random.default_rng(seed)
        w, means, covs = _random_mixture(rng)
        x = rng.uniform(0, 1, (40, 3))
        got = condition(x, w, means, covs)
        m, v = _reference(x, w, means, covs)
        np.testing.assert_allclose(got.mean, m, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got.var, v, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(got.responsibility.sum(axis=1), 1.0)


def test_single_gaussian_is_linear_regression():
    cov = np.array([[0.04, 0.01], [0.01, 0.01]])
    got = condition(np.array([[0.0], [0.5], [1.0]]), np.array([1.0]), np.array([[0.5, 0.3]]),
                    cov[None])
    np.testing.assert_allclose(got.mean, 0.3 + 0.25 * np.array([-0.5, 0.0, 0.5]))
    np.testing.assert_allclose(got.var, 0.01 - 0.01**2 / 0.04)


def test_between_component_term_two_equal_inputs():
    # two components with the same visual law: h = weights everywhere,
    # var = p s1 + (1 - p) s2 + p (1 - p) (m1 - m2)^2
    covs = np.array([np.diag([0.01, 0.0004]), np.diag([0.01, 0.0009])])
    means = np.array([[0.5, 0.35], [0.5, 0.65]])
    w = np.array([0.3, 0.7])
    got = condition(np.array([[0.4], [0.5]]), w, means, covs)
    want = 0.3 * 0.0004 + 0.7 * 0.0009 + 0.3 * 0.7 * 0.3**2
    np.testing.assert_allclose(got.var, want)
    within = condition(np.array([[0.4]]), w, means, covs, between=False).var
    np.testing.assert_allclose(within, 0.3 * 0.0004 + 0.7 * 0.0009)


def test_far_input_does_not_underflow():
    covs = np.array([np.eye(4) * 1e-4, np.eye(4) * 0.1])
    means = np.array([[0.1, 0.1, 0.1, 0.3], [0.5, 0.5, 0.5, 0.6]])
    got = condition(np.array([[5.0, -3.0, 9.0]]), np.array([0.95, 0.05]), means, covs)
    assert np.isfinite(got.mean).all()
    np.testing.assert_allclose(got.responsibility, [[0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(got.var, 0.1)


def test_log_gaussian_matches_scipy():
    rng = np.random.default_rng(4)
    _, means, covs = _random_mixture(rng, c=2, d=2)
    x = rng.normal(0, 1, (10, 3))
    got = log_gaussian(x, means, covs)
    for c in range(2):
        np.testing.assert_allclose(got[:, c], multivariate_normal(means[c], covs[c]).logpdf(x))
