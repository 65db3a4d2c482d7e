"""The visuo-haptic GMM: fixed background, data split, BIC, convergence warning."""

import numpy as np
import pytest

from friction_model.gmm import (
    ConvergenceWarning,
    GMMRegularization,
    background_component,
    fit_gmm,
    select_gmm,
)


def _data(rng, colours, mus, n_vis=600, n_touch=80, noise=0.02, mu_noise=0.01):
    va, vb, mb = [], [], []
    for c, m in zip(colours, mus, strict=True):
        va.append(np.asarray(c) + rng.normal(0, noise, (n_vis, 3)))
        vb.append(np.asarray(c) + rng.normal(0, noise, (n_touch, 3)))
        mb.append(m + rng.normal(0, mu_noise, n_touch))
    return np.vstack(va), np.vstack(vb), np.concatenate(mb)


def test_background_is_fixed_and_weights_sum_to_one():
    rng = np.random.default_rng(0)
    va, vb, mb = _data(rng, [[0.8, 0.1, 0.1], [0.1, 0.1, 0.8]], [0.3, 0.8])
    scene = np.vstack([va, rng.uniform(0, 1, (200, 3))])
    reg = GMMRegularization()
    g = fit_gmm(va, vb, mb, scene, 2, rng=np.random.default_rng(1))
    bg_mean, bg_cov = background_component(scene, mb, reg)
    np.testing.assert_array_equal(g.means[-1], bg_mean)
    np.testing.assert_array_equal(g.covariances[-1], bg_cov)
    assert g.weights[-1] == reg.background_weight
    np.testing.assert_allclose(g.weights.sum(), 1.0)
    assert (np.linalg.eigvalsh(g.covariances) > 0).all()
    # the background is broad in friction and centred on the samples
    assert bg_cov[3, 3] >= reg.background_mu_sd**2
    np.testing.assert_allclose(bg_mean[3], mb.mean())
    # materials found
    np.testing.assert_allclose(np.sort(g.means[:2, 3]), [0.3, 0.8], atol=0.01)
    assert g.converged


def test_visual_statistics_come_from_explored_points():
    # the touched samples' colours are biased; the visual mean must follow A
    rng = np.random.default_rng(2)
    va = np.array([0.5, 0.5, 0.5]) + rng.normal(0, 0.05, (3000, 3))
    vb = np.array([0.55, 0.5, 0.5]) + rng.normal(0, 0.01, (40, 3))
    mb = 0.4 + rng.normal(0, 0.01, 40)
    plain = GMMRegularization(shading_sd=0.0)
    g = fit_gmm(va, vb, mb, va, 1, rng=np.random.default_rng(0), reg=plain)
    np.testing.assert_allclose(g.means[0, :3], va.mean(axis=0), atol=2e-3)
    np.testing.assert_allclose(np.diag(g.covariances[0, :3, :3]), 0.05**2, rtol=0.15)
    # the shading term adds spread along the mean colour's direction only
    shaded = fit_gmm(va, vb, mb, va, 1, rng=np.random.default_rng(0),
                     reg=GMMRegularization(shading_sd=0.2))
    m = shaded.means[0, :3]
    np.testing.assert_allclose(shaded.covariances[0, :3, :3] - g.covariances[0, :3, :3],
                               0.04 * np.outer(m, m), rtol=0.03)


def test_bic_picks_number_of_materials():
    rng = np.random.default_rng(3)
    one = _data(rng, [[0.5, 0.4, 0.3]], [0.5])
    g1, bics1 = select_gmm(*one, one[0], rng=np.random.default_rng(0))
    assert g1.n_materials == 1
    assert min(bics1, key=bics1.get) == 1
    two = _data(rng, [[0.8, 0.1, 0.1], [0.1, 0.1, 0.8]], [0.3, 0.8])
    g2, _ = select_gmm(*two, two[0], rng=np.random.default_rng(0))
    assert g2.n_materials == 2
    # same colour, two frictions: only the haptic data can tell, and does
    same = _data(rng, [[0.6, 0.45, 0.3], [0.6, 0.45, 0.3]], [0.35, 0.65])
    g3, _ = select_gmm(*same, same[0], rng=np.random.default_rng(0))
    assert g3.n_materials == 2


def test_non_convergence_warns_not_raises():
    rng = np.random.default_rng(4)
    data = _data(rng, [[0.8, 0.1, 0.1], [0.1, 0.1, 0.8]], [0.3, 0.8])
    with pytest.warns(ConvergenceWarning, match="did not converge in 1 iterations"):
        g = fit_gmm(*data, data[0], 2, rng=np.random.default_rng(0), max_iter=1)
    assert not g.converged
    assert g.n_iter == 1


def test_same_seed_same_fit():
    rng = np.random.default_rng(5)
    data = _data(rng, [[0.8, 0.1, 0.1], [0.1, 0.1, 0.8], [0.1, 0.8, 0.1]], [0.3, 0.8, 0.5])
    a = fit_gmm(*data, data[0], 3, rng=np.random.default_rng(9))
    b = fit_gmm(*data, data[0], 3, rng=np.random.default_rng(9))
    np.testing.assert_array_equal(a.means, b.means)
    np.testing.assert_array_equal(a.covariances, b.covariances)


def test_few_samples_keep_friction_uncertain():
    rng = np.random.default_rng(6)
    va = np.array([0.5, 0.4, 0.3]) + rng.normal(0, 0.02, (500, 3))
    sds = {}
    for k in (1, 300):
        vb = np.array([0.5, 0.4, 0.3]) + rng.normal(0, 0.02, (k, 3))
        mb = 0.4 + rng.normal(0, 0.01, k)
        g = fit_gmm(va, vb, mb, va, 1, rng=np.random.default_rng(0))
        sds[k] = float(np.sqrt(g.covariances[0, 3, 3]))
    reg = GMMRegularization()
    # one touch: prior weight 0.5 against 1 sample -> var ~ 0.5 sd0^2 / 1.5
    assert sds[1] == pytest.approx(np.sqrt(reg.haptic_prior_count * reg.background_mu_sd**2
                                           / (reg.haptic_prior_count + 1)), rel=0.05)
    # 300 samples: the prior's half a pseudo-sample is nearly gone (0.5 sd0^2 against
    # 300 samples of SD 0.01)
    assert sds[300] == pytest.approx(np.sqrt((reg.haptic_prior_count * reg.background_mu_sd**2
                                              + 300 * 0.01**2) / 300.5), rel=0.2)
    assert sds[300] < 0.1 * sds[1]


def test_bic_sweep_passes_on_only_the_chosen_fits_warning(recwarn):
    rng = np.random.default_rng(7)
    data = _data(rng, [[0.8, 0.1, 0.1], [0.1, 0.1, 0.8]], [0.3, 0.8])
    g, bics = select_gmm(*data, data[0], rng=np.random.default_rng(0), max_iter=3)
    # every candidate stops at 3 iterations; only the chosen one's warning is shown
    conv = [w for w in recwarn if issubclass(w.category, ConvergenceWarning)]
    assert len(bics) >= 2
    assert len(conv) == (0 if g.converged else 1)
    if conv:
        assert f"EM with {g.n_materials} material(s)" in str(conv[0].message)


def test_few_samples_over_two_colours_still_give_two_materials():
    # two strokes of a few samples each over two colours of one shade (a dark and a
    # light version): BIC may try, and picks, one material per colour, as long as
    # each has min_samples_per_material samples
    rng = np.random.default_rng(7)
    reg = GMMRegularization()
    k = reg.min_samples_per_material
    data = _data(rng, [[0.35, 0.25, 0.31], [0.84, 0.67, 0.60]], [1.14, 0.37], n_touch=k)
    g, bics = select_gmm(*data, data[0], rng=np.random.default_rng(0))
    assert 2 in bics
    assert g.n_materials == 2
    np.testing.assert_allclose(np.sort(g.means[:2, 3]), [0.37, 1.14], atol=0.02)
    # one sample fewer than the cap allows and the fit may not try two
    fewer = _data(rng, [[0.35, 0.25, 0.31], [0.84, 0.67, 0.60]], [1.14, 0.37], n_touch=k)
    cut = (fewer[0], fewer[1][: 2 * k - 1], fewer[2][: 2 * k - 1])
    _, bics = select_gmm(*cut, cut[0], rng=np.random.default_rng(0))
    assert 2 not in bics


def test_slope_ridge_shrinks_a_spurious_colour_slope():
    # one material of one friction, shaded from 0.7x to 1.3x; its few samples carry
    # noise that happens to correlate with brightness. With no ridge GMR extrapolates
    # that slope across the material; the ridge keeps the prediction flat.
    from friction_model.gmr import condition

    rng = np.random.default_rng(8)
    base = np.array([0.6, 0.3, 0.2])
    va = base * rng.uniform(0.7, 1.3, (800, 1))
    f = rng.uniform(0.95, 1.05, (8, 1))                 # the stroke saw a narrow band
    vb = base * f
    mb = 0.5 + 2.0 * (f[:, 0] - 1.0) + rng.normal(0, 0.005, 8)   # +-0.1 of "slope"
    spread = {}
    for ridge in (1e-8, 1e-1):
        g = fit_gmm(va, vb, mb, va, 1, rng=np.random.default_rng(0),
                    reg=GMMRegularization(slope_ridge=ridge))
        m = condition(va, g.weights, g.means, g.covariances).mean
        spread[ridge] = float(np.percentile(m, 95) - np.percentile(m, 5))
    assert spread[1e-8] > 0.3          # the slope taken from 8 samples, extrapolated
    assert spread[1e-1] < 0.02         # shrunk to the material's one friction
