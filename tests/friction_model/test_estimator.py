"""FrictionEstimator: the estimator contract and its accuracy criteria."""

import numpy as np
import pytest

from friction_model import (
    FrictionEstimator,
    GMMRegularization,
    InputError,
    associate,
    estimate_friction,
    filter_cloud,
    supervoxels,
)
from tests.friction_model.friction_scenes import (
    cork_trivet_scene,
    noisy_three_material_scene,
    shaded_three_material_scene,
    three_material_scene,
    toy_blocks_scene,
    two_material_scene,
)


def _run(scene_fn, seed=0, **kw):
    scene, trace, _ = scene_fn(seed=seed)
    if scene_fn is noisy_three_material_scene:
        kw.setdefault("plane_distance", 0.01)
    est, summary = estimate_friction(scene.cloud, trace, seed=seed, **kw)
    # the estimate holds object points only; map them back to the truth
    idx = filter_cloud(scene.cloud, **{k: v for k, v in kw.items()
                                       if k == "plane_distance"}).index
    assert np.array_equal(est.cloud.xyz, scene.cloud.xyz[idx])
    part = scene.part[idx]
    touched = np.zeros(len(est), bool)
    touched[associate(trace, est.cloud.xyz).point_index] = True
    return scene, trace, est, summary, part, touched


@pytest.mark.parametrize(("scene_fn", "seed"), [(three_material_scene, 0),
                                                (three_material_scene, 3),
                                                (two_material_scene, 0),
                                                (noisy_three_material_scene, 1),
                                                (shaded_three_material_scene, 2)])
def test_accuracy_on_untouched_points_of_touched_materials(scene_fn, seed):
    scene, trace, est, summary, part, touched = _run(scene_fn, seed)
    assert (part >= 0).mean() > 0.995, "the filter left table or background points"
    on_object = part >= 0
    est_mu, est_sd, part, touched = est.mu[on_object], est.mu_sd[on_object], part[on_object], \
        touched[on_object]
    mu_true = scene.part_mu[part]
    touched_parts = np.unique(part[touched])
    new_parts = np.setdiff1d(np.unique(part), touched_parts)
    assert len(new_parts) == 1, "the scene must leave exactly one material untouched"
    sel = np.isin(part, touched_parts) & ~touched
    err = np.abs(est_mu[sel] - mu_true[sel])
    assert err.mean() <= 0.05
    assert (err <= 2.0 * est_sd[sel]).mean() >= 0.90
    # never-touched material of a new colour: at least 3x the uncertainty
    sd_new = np.median(est_sd[part == new_parts[0]])
    for p in touched_parts:
        assert sd_new >= 3.0 * np.median(est_sd[part == p])
    # the summary finds the touched materials' friction
    found = np.array([m["mu"] for m in summary["materials"]])
    for p in touched_parts:
        assert np.abs(found - scene.part_mu[p]).min() < 0.03


def test_toy_blocks_many_colours_one_friction():
    scene, _, est, summary, part, _ = _run(toy_blocks_scene)
    assert np.abs(est.mu - 0.4).max() <= 0.05
    assert all(abs(m["mu"] - 0.4) < 0.03 for m in summary["materials"])


def test_cork_trivet_one_colour_two_frictions_gives_high_variance():
    _, _, est, _, part, _ = _run(cork_trivet_scene)
    _, _, ref, _, _, _ = _run(three_material_scene)
    sd = est.mu_sd
    # half the gap between 0.35 and 0.65 is 0.15: the map must admit that spread
    assert np.median(sd) >= 0.1
    assert np.median(sd) >= 3.0 * np.median(ref.mu_sd[ref.explored])
    # and the mean lies between the two frictions, not at either one
    assert 0.4 < np.median(est.mu) < 0.6


def test_fixed_materials_matches_bic_choice_on_three_material_scene():
    _, _, est, summary, _, _ = _run(three_material_scene, n_materials=2)
    assert summary["n_materials"] == 2
    _, _, est_bic, summary_bic, _, _ = _run(three_material_scene)
    assert summary_bic["n_materials"] == 2
    np.testing.assert_allclose(est.mu, est_bic.mu, atol=1e-9)


def _fit_inputs():
    scene, trace, _ = three_material_scene()
    obj = scene.cloud.select(filter_cloud(scene.cloud).index)
    return obj, supervoxels(obj.xyz, obj.rgb).labels, trace


def test_estimator_contract():
    obj, regions, trace = _fit_inputs()
    est = FrictionEstimator(2, random_state=5)
    assert not [k for k in vars(est) if k.endswith("_")]
    with pytest.raises(InputError, match="not fitted"):
        est.predict(obj)
    assert est.fit(obj, regions, trace) is est
    for attr in ("weights_", "means_", "covariances_", "n_materials_", "converged_",
                 "n_iter_", "bic_", "association_", "explored_regions_", "explored_"):
        assert hasattr(est, attr)
    assert est.weights_.shape == (3,)
    assert est.means_.shape == (3, 4)
    assert est.covariances_.shape == (3, 4, 4)
    np.testing.assert_allclose(est.weights_.sum(), 1.0)
    mean = est.predict(obj)
    var = est.predict_var(obj)
    dist = est.predict_distribution(obj)
    np.testing.assert_array_equal(mean, dist.mean)
    np.testing.assert_array_equal(var, dist.var)
    assert (var > 0).all()
    assert (mean >= 0).all()
    # colours alone work as input too
    np.testing.assert_array_equal(est.predict(obj.rgb), mean)
    # the explored mask is exactly the union of regions holding a touched point
    touched_regions = np.unique(regions[est.association_.point_index])
    np.testing.assert_array_equal(est.explored_, np.isin(regions, touched_regions))
    with pytest.raises(TypeError):
        FrictionEstimator(2, 4)  # options after the first are keyword-only
    # the Supervoxels result itself is accepted as regions
    sv = supervoxels(obj.xyz, obj.rgb)
    np.testing.assert_array_equal(FrictionEstimator(2, random_state=5).fit(obj, sv, trace)
                                  .predict(obj), mean)


def test_random_state_resolved_at_fit_and_reproducible():
    obj, regions, trace = _fit_inputs()
    a = FrictionEstimator(random_state=7).fit(obj, regions, trace).predict(obj)
    b = FrictionEstimator(random_state=7).fit(obj, regions, trace).predict(obj)
    np.testing.assert_array_equal(a, b)
    gen = np.random.default_rng(1)
    est = FrictionEstimator(random_state=gen)
    assert est.random_state is gen  # stored as given, used only in fit
    est.fit(obj, regions, trace)


def test_between_component_term_raises_variance_where_components_disagree():
    obj, regions, trace = _fit_inputs()
    est = FrictionEstimator(2, random_state=0).fit(obj, regions, trace)
    full = est.predict_distribution(obj).var
    within = est.predict_distribution(obj, between=False).var
    assert (full >= within - 1e-15).all()
    # along the colour line from one material to the other, responsibilities
    # pass from one component to the next: there the spread term is large
    t = np.linspace(0.0, 1.0, 201)[:, None]
    line = (1 - t) * est.means_[0, :3] + t * est.means_[1, :3]
    d = est.predict_distribution(line)
    gap = d.var - est.predict_distribution(line, between=False).var
    spread = (d.responsibility * (d.component_mean - d.mean[:, None]) ** 2).sum(axis=1)
    np.testing.assert_allclose(gap, spread, atol=1e-12)
    assert gap.max() > 0.01


def test_fit_errors():
    obj, regions, trace = _fit_inputs()
    with pytest.raises(InputError, match="regions: expected"):
        FrictionEstimator().fit(obj, regions[:-1], trace)
    with pytest.raises(InputError, match="n_materials must be"):
        FrictionEstimator(0).fit(obj, regions, trace)
    with pytest.raises(InputError, match="0-255"):
        FrictionEstimator(2).fit(obj, regions, trace).predict(obj.rgb * 255.0)


def test_shading_term_keeps_darker_sides_with_their_material():
    scene, trace, _ = shaded_three_material_scene()
    obj = scene.cloud.select(filter_cloud(scene.cloud).index)
    part = scene.part[filter_cloud(scene.cloud).index]
    regions = supervoxels(obj.xyz, obj.rgb).labels
    side = (obj.xyz[:, 2] < scene.size[2] - 0.005) & (part == 0)  # red material's sides
    errs = {}
    for sd in (0.0, 0.15):
        est = FrictionEstimator(2, regularization=GMMRegularization(shading_sd=sd),
                                random_state=0).fit(obj, regions, trace)
        errs[sd] = np.abs(est.predict(obj)[side] - 0.3).mean()
    assert errs[0.15] < 0.02
    assert errs[0.0] > 0.1  # plain RGB: a darker side reads as an unseen colour
