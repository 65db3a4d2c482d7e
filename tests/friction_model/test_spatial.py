"""Tests of the spatial refinement of an estimate (friction_model.spatial)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from friction_model import EstimatedCloud, HapticTrace, InputError, PointCloud, estimate_friction
from friction_model.haptics import concatenate_traces
from friction_model.spatial import spatial_update
from friction_model.uncertainty import area_weighted_sd
from tests.friction_model.friction_scenes import cork_trivet_scene, stroke, three_material_scene


def _truth(scene, est):
    idx = cKDTree(scene.cloud.xyz).query(est.cloud.xyz)[1]
    return scene.mu_true[idx]


def _cork(n):
    scene, trace, label_fn = cork_trivet_scene()
    traces = [trace] + [stroke(scene, -0.09, 0.09, y=y, label_fn=label_fn, seed=5 + i)
                        for i, y in enumerate((0.06, -0.06))]
    tr = concatenate_traces(traces[:n])
    est, _ = estimate_friction(scene.cloud, tr, seed=0)
    return scene, tr, est


def test_one_colour_two_materials_separated_by_where_samples_lie():
    scene, tr, est = _cork(3)
    truth = _truth(scene, est)
    ok = np.isfinite(truth)
    ref = spatial_update(est, tr)
    err_gmr = np.abs(est.mu - truth)[ok & ~est.explored].mean()
    err = np.abs(ref.mu - truth)[ok & ~ref.explored].mean()
    assert err_gmr > 0.12          # colour alone: one blended value
    assert err < 0.05              # three strokes across: each half found
    # same points, regions and explored mask
    np.testing.assert_array_equal(ref.region, est.region)
    np.testing.assert_array_equal(ref.explored, est.explored)
    # honest: most of the truth lies within two predicted SDs
    assert np.mean(np.abs(ref.mu - truth)[ok] <= 2 * ref.mu_sd[ok]) > 0.85


def test_more_strokes_leave_less_uncertainty():
    sds = [area_weighted_sd(spatial_update(e, t)) for _, t, e in (_cork(1), _cork(2), _cork(3))]
    assert sds[0] > sds[1] > sds[2]


def test_far_surface_keeps_the_residual_spread():
    scene, tr, est = _cork(1)       # one stroke along y = 0
    ref = spatial_update(est, tr, residual_sd=0.1, length_scale=0.02)
    far = np.abs(ref.cloud.xyz[:, 1]) > 0.08
    near = np.abs(ref.cloud.xyz[:, 1]) < 0.01
    # far from the stroke: GMR variance plus tau^2 (nothing learnt there)
    np.testing.assert_allclose(ref.mu_var[far].min(), (est.mu_var[far] + 0.01).min(), rtol=0.05)
    assert np.median(ref.mu_sd[near]) < 0.5 * np.median(ref.mu_sd[far])


def test_well_explained_colours_are_left_alone():
    scene, trace, _ = three_material_scene()
    est, _ = estimate_friction(scene.cloud, trace, seed=0)
    ref = spatial_update(est, trace)
    truth = _truth(scene, est)
    ok = np.isfinite(truth)
    # the touched colours were right already: the update changes them little
    touched = ok & (np.abs(truth - 0.5) > 0.01)
    assert np.abs(ref.mu - est.mu)[touched].mean() < 0.02
    assert np.all(ref.mu >= 0)


def test_spatial_update_errors():
    scene, tr, est = _cork(1)
    with pytest.raises(InputError, match="expected an EstimatedCloud"):
        spatial_update(est.cloud, tr)
    with pytest.raises(InputError, match="expected a HapticTrace"):
        spatial_update(est, {"t": []})
    with pytest.raises(InputError, match="length_scale must be a finite number > 0"):
        spatial_update(est, tr, length_scale=0)
    with pytest.raises(InputError, match="residual_sd must be a number"):
        spatial_update(est, tr, residual_sd="big")
    far = HapticTrace(tr.contact_xyz + 5.0, tr.f_tangential, tr.f_normal, tr.t)
    with pytest.raises(InputError, match="no usable sample lies within 0.01 m"):
        spatial_update(est, far)
    empty = EstimatedCloud(PointCloud(np.zeros((0, 3)), np.zeros((0, 3))), np.zeros(0),
                           np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool))
    with pytest.raises(InputError, match="has no points"):
        spatial_update(empty, tr)


def test_nearest_mean_keeps_a_same_colour_edge_sharper_than_the_gp_mean():
    scene, tr, est = _cork(2)
    truth = _truth(scene, est)
    un = np.isfinite(truth) & ~est.explored
    err = {m: np.abs(spatial_update(est, tr, mean=m).mu - truth)[un].mean()
           for m in ("nearest", "gp")}
    assert err["nearest"] < err["gp"]
    assert err["nearest"] < 0.05
    # the variance is the GP's either way
    np.testing.assert_allclose(spatial_update(est, tr, mean="nearest").mu_var,
                               spatial_update(est, tr, mean="gp").mu_var)


def test_samples_taken_across_an_edge_are_gated_out():
    scene, trace, label_fn = three_material_scene()
    est, _ = estimate_friction(scene.cloud, trace, seed=0)
    # 30 samples reading 1.0 on one spot of the red band (mu 0.3), where the colour
    # model is sure: a finger on a neighbouring part, associated with the wrong side
    spot = est.cloud.xyz[np.argmin(np.linalg.norm(est.cloud.xyz[:, :2] - [-0.06, 0.02],
                                                  axis=1))]
    k = 30
    bad = HapticTrace(np.tile(spot, (k, 1)), np.full(k, 5.0), np.full(k, 5.0),
                      trace.t[-1] + 0.01 * np.arange(1, k + 1))
    ref = spatial_update(est, concatenate_traces([trace, bad]))
    near = np.linalg.norm(est.cloud.xyz - spot, axis=1) < 0.01
    assert label_fn(spot[None])[0] == 0
    assert np.abs(ref.mu[near] - est.mu[near]).max() < 0.05


def test_mean_must_be_nearest_or_gp():
    scene, tr, est = _cork(1)
    with pytest.raises(InputError, match="mean must be 'nearest' or 'gp'"):
        spatial_update(est, tr, mean="kriging")


def test_a_colour_no_stroke_touched_gets_at_least_the_unexplained_sd():

    from friction_model.spatial import unexplained_colour_floor

    rng = np.random.default_rng(0)
    n = 400
    xyz = rng.uniform(0, 0.1, (n, 3))
    red = xyz[:, 0] < 0.05
    rgb = np.where(red[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    region = (xyz[:, 0] // 0.025).astype(int)                 # 4 regions, 2 of each colour
    var = np.full(n, 0.01)
    explored = region == 0                                    # one red region touched
    est = EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.5), var, region, explored)
    out = unexplained_colour_floor(est, 0.6, prior_weight=0.0)
    assert np.allclose(out.mu_var[red], 0.01)                 # red is explained, all of it
    assert np.allclose(out.mu_var[~red], 0.36)                # blue was never touched
    assert np.array_equal(out.mu, est.mu)
    wide = EstimatedCloud(est.cloud, est.mu, np.full(n, 0.5), region, explored)
    assert np.allclose(unexplained_colour_floor(wide, 0.6, prior_weight=0.0).mu_var,
                       0.5)                                   # only raised
    prior = EstimatedCloud(est.cloud, est.mu, var, region, np.zeros(n, bool))
    assert unexplained_colour_floor(prior, 0.6) is prior
    assert unexplained_colour_floor(est, 0.0, prior_weight=0.0) is est
    with pytest.raises(InputError, match="unexplained_sd must be a finite number >= 0"):
        unexplained_colour_floor(est, -0.1)


def test_an_unexplained_colour_moves_towards_the_prior_friction():
    from friction_model.spatial import spatial_update, unexplained_colour_floor

    rng = np.random.default_rng(1)
    n = 400
    xyz = rng.uniform(0, 0.1, (n, 3))
    red = xyz[:, 0] < 0.05
    rgb = np.where(red[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    region = (xyz[:, 0] // 0.025).astype(int)
    est = EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.3), np.full(n, 0.01), region,
                         region == 0)
    # blue was never touched: the colour model lends it red's 0.3; w = 1 takes the
    # prior's friction instead, w = 0.5 half way; red keeps its own either way
    full = unexplained_colour_floor(est, 0.6, prior_weight=1.0, prior_mu=0.65)
    assert np.allclose(full.mu[~red], 0.65)
    assert np.allclose(full.mu[red], 0.3)
    half = unexplained_colour_floor(est, 0.6, prior_weight=0.5, prior_mu=0.65)
    assert np.allclose(half.mu[~red], 0.475)
    assert np.allclose(half.mu_var[~red], 0.36)
    for kw, match in (({"prior_weight": 1.5}, r"prior_weight must be a number in \[0, 1\]"),
                      ({"prior_weight": True}, "prior_weight must be a number"),
                      ({"prior_mu": -0.1}, "prior_mu must be a finite number >= 0"),
                      ({"prior_mu": float("nan")}, "prior_mu must be a finite number")):
        with pytest.raises(InputError, match=match) as info:
            unexplained_colour_floor(est, 0.6, **kw)
        assert info.value.field == next(iter(kw))
    scene, trace, _ = three_material_scene()
    e, _ = estimate_friction(scene.cloud, trace, seed=0)
    with pytest.raises(InputError, match="unexplained_prior_weight must be a number") as info:
        spatial_update(e, trace, unexplained_prior_weight=-1)
    assert info.value.field == "unexplained_prior_weight"


def _two_colour_plate(seed: int = 0):
    """A 10 x 10 cm plate of 2500 points: red (x < 5 cm) and blue, 16 regions of 2.5 cm."""
    rng = np.random.default_rng(seed)
    g = (np.arange(50) + 0.5) * 0.002
    x, y = np.meshgrid(g, g, indexing="ij")
    xyz = np.column_stack([x.ravel(), y.ravel(), rng.normal(0, 1e-4, x.size)])
    red = xyz[:, 0] < 0.05
    rgb = np.where(red[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    region = (xyz[:, 0] // 0.025).astype(int) * 4 + (xyz[:, 1] // 0.025).astype(int)
    return PointCloud(xyz, rgb), region, red


def _samples(points: np.ndarray, mu: float, t0: float = 0.0) -> HapticTrace:
    k = len(points)
    return HapticTrace(points, np.full(k, 5.0 * mu), np.full(k, 5.0), t0 + 0.01 * np.arange(k))


def test_a_colour_with_one_stray_sample_is_still_unexplained():
    from friction_model.spatial import unexplained_colour_floor

    cloud, region, red = _two_colour_plate()
    n = len(cloud)
    explored = np.isin(region, [0, 8])           # a red region and a blue one
    est = EstimatedCloud(cloud, np.full(n, 0.3), np.full(n, 0.01), region, explored)
    on_red = np.flatnonzero(region == 0)[:40]
    on_blue = np.flatnonzero(region == 8)[:1]    # one sample across the edge
    idx = np.r_[on_red, on_blue]
    # every explored region counts: blue keeps red's variance
    same = unexplained_colour_floor(est, 0.6, prior_weight=0.0, sample_index=idx, min_samples=1)
    assert np.allclose(same.mu_var, 0.01)
    out = unexplained_colour_floor(est, 0.6, prior_weight=0.5, prior_mu=0.65, sample_index=idx,
                                   min_samples=5)
    assert np.allclose(out.mu_var[~red], 0.36)   # the prior's variance, unexplained_sd^2
    assert np.allclose(out.mu[~red], 0.475)
    assert np.allclose(out.mu_var[red], 0.01)    # 40 samples: red is explained
    assert np.array_equal(out.mu[red], est.mu[red])
    for kw, match in (({"min_samples": 0}, "min_samples must be an int >= 1, got 0"),
                      ({"min_samples": 2.5}, "min_samples must be an int >= 1"),
                      ({"min_samples": True}, "min_samples must be an int >= 1"),
                      ({"sample_index": np.array([n])}, r"sample_index must be \(k,\) ints "
                       r"in \[0, 2500\)"),
                      ({"sample_index": np.array([0.5])}, "sample_index must be")):
        with pytest.raises(InputError, match=match) as info:
            unexplained_colour_floor(est, 0.6, **{"sample_index": idx, **kw})
        assert info.value.field == next(iter(kw))


def test_a_never_touched_material_gets_the_prior_variance_through_the_whole_estimate():
    from friction_model.estimator import FrictionEstimator
    from friction_model.params import SPATIAL

    cloud, region, red = _two_colour_plate()
    xyz = cloud.xyz
    # a stroke of 100 samples on red, and one stray sample on blue (a contact located
    # across the edge): the mixture makes no material of one sample in 101
    line = np.flatnonzero(red & (np.abs(xyz[:, 0] - 0.021) < 1e-3) & (xyz[:, 1] > 0.01)
                          & (xyz[:, 1] < 0.09))
    on_red = xyz[np.resize(line, 100)]
    stray = xyz[[np.argmin(np.linalg.norm(xyz[:, :2] - [0.08, 0.05], axis=1))]]
    trace = concatenate_traces([_samples(on_red, 0.3), _samples(stray, 0.9, t0=2.0)])
    fe = FrictionEstimator(random_state=0).fit(cloud, region, trace)
    assert fe.n_materials_ == 1
    dist = fe.predict_distribution(cloud)
    colour = EstimatedCloud(cloud, dist.mean, dist.var, region, fe.explored_)
    assert np.median(colour.mu_sd[~red]) < 0.2           # red's component lends its variance
    before = spatial_update(colour, trace, min_class_samples=1, reading_error_sd=0.0)
    after = spatial_update(colour, trace, min_class_samples=5, reading_error_sd=0.0)
    assert np.median(before.mu_sd[~red]) < 0.3
    np.testing.assert_allclose(after.mu_var[~red], SPATIAL.unexplained_sd ** 2)
    np.testing.assert_array_equal(after.mu_var[red], before.mu_var[red])
    assert np.median(after.mu_sd[~red]) >= 3 * np.median(after.mu_sd[red])


def test_the_reading_error_adds_its_variance_to_each_observation():
    # one region, one colour: the GP has one observation, the median residual r0 of n
    # samples with no spread, noise N = noise_sd^2 / n + reading_error_sd^2, and every
    # point's variance is p N / (p + N) with p = v + tau^2 (v the colour model's)
    cloud, _, _ = _two_colour_plate()
    n_pts = len(cloud)
    cloud = PointCloud(cloud.xyz, np.tile([0.5, 0.5, 0.5], (n_pts, 1)))
    region = np.zeros(n_pts, np.int64)
    v, tau, sn, m0, mu, n = 0.02, 0.2, 0.1, 0.3, 0.5, 40
    est = EstimatedCloud(cloud, np.full(n_pts, m0), np.full(n_pts, v), region,
                         np.ones(n_pts, bool))
    trace = _samples(cloud.xyz[np.arange(0, n_pts, n_pts // n)[:n]], mu)
    p = v + tau ** 2
    for e in (0.0, 0.05, 0.1):
        out = spatial_update(est, trace, residual_sd=tau, noise_sd=sn, reading_error_sd=e,
                             mean="gp", edge_radius=0.0, force_ratio=None)
        noise = sn ** 2 / n + e ** 2
        np.testing.assert_allclose(out.mu_var, p * noise / (p + noise), rtol=1e-6)
        np.testing.assert_allclose(out.mu, m0 + p / (p + noise) * (mu - m0), rtol=1e-6)
    with pytest.raises(InputError, match="reading_error_sd must be a finite number >= 0"):
        spatial_update(est, trace, reading_error_sd=-0.1)
    with pytest.raises(InputError, match="min_class_samples must be an int >= 1"):
        spatial_update(est, trace, min_class_samples=0)


def test_a_colour_starved_by_the_edge_test_gets_its_measured_friction_with_more_variance():
    from friction_model.estimator import FrictionEstimator
    from friction_model.params import SPATIAL

    cloud, region, red = _two_colour_plate()
    xyz = cloud.xyz

    def column(x, lo, hi):
        return np.flatnonzero((np.abs(xyz[:, 0] - x) < 1e-3) & (xyz[:, 1] > lo)
                              & (xyz[:, 1] < hi))

    on_red = _samples(xyz[np.resize(column(0.021, 0.01, 0.09), 100)], 0.3)
    # 40 samples of mu 0.9 on blue 4 mm past the edge (inside the 8 mm edge radius,
    # outside the 4 mm re-admission radius), or the same 40 well inside blue
    near = concatenate_traces([on_red, _samples(xyz[np.resize(column(0.053, 0.03, 0.07), 40)],
                                                0.9, t0=2.0)])
    far = concatenate_traces([on_red, _samples(xyz[np.resize(column(0.079, 0.03, 0.07), 40)],
                                               0.9, t0=2.0)])

    def estimate(trace, on, sd=SPATIAL.readmit_reading_sd, in_mixture=False):
        fe = FrictionEstimator(random_state=0, readmit_starved=in_mixture).fit(cloud, region,
                                                                               trace)
        d = fe.predict_distribution(cloud)
        colour = EstimatedCloud(cloud, d.mean, d.var, region, fe.explored_)
        return spatial_update(colour, trace, readmit_starved=on, readmit_reading_sd=sd), fe

    without, fe = estimate(near, False)
    assert fe.n_materials_ == 1                      # the mixture saw red only
    np.testing.assert_allclose(without.mu_var[~red], SPATIAL.unexplained_sd ** 2)  # the prior
    with_fix, _ = estimate(near, True)
    assert abs(np.median(with_fix.mu[~red]) - 0.9) < 0.02
    well, _ = estimate(far, True)                    # nothing to re-admit there
    assert abs(np.median(well.mu[~red]) - 0.9) < 0.02
    # the re-admitted readings are less certain than well-placed ones, and by the added
    # error only: with readmit_reading_sd 0 they are as certain as their count makes them
    assert np.median(with_fix.mu_sd[~red]) > np.median(well.mu_sd[~red]) + 0.005
    plain, _ = estimate(near, True, sd=0.0)
    assert np.median(plain.mu_sd[~red]) < np.median(with_fix.mu_sd[~red]) - 0.005
    # red, far from blue in colour, is all but untouched by it
    np.testing.assert_allclose(with_fix.mu_var[red], without.mu_var[red], rtol=1e-2)
    # in the mixture too, the re-admitted samples make blue a material of its own
    mixed, fe = estimate(near, True, in_mixture=True)
    assert fe.association_.n_readmitted == 40
    assert fe.n_materials_ == 2
    assert abs(np.median(mixed.mu[~red]) - 0.9) < 0.02
    with pytest.raises(InputError, match="readmit_reading_sd must be a finite number >= 0") \
            as info:
        spatial_update(with_fix, near, readmit_reading_sd=-0.1)
    assert info.value.field == "readmit_reading_sd"


def test_samples_outside_the_explored_regions_still_make_their_colour_touched():
    # samples re-admitted for a starved colour lie in regions the mixture did not
    # explore; the floor counts them all the same, and counts nothing else
    from friction_model.spatial import unexplained_colour_floor

    cloud, region, red = _two_colour_plate()
    n = len(cloud)
    est = EstimatedCloud(cloud, np.full(n, 0.3), np.full(n, 0.01), region, np.isin(region, [0]))
    on_red = np.flatnonzero(region == 0)[:40]
    on_blue = np.flatnonzero(region == 9)[:6]            # blue, unexplored
    out = unexplained_colour_floor(est, 0.6, prior_weight=0.5, sample_index=np.r_[on_red,
                                                                              on_blue])
    np.testing.assert_array_equal(out.mu_var, est.mu_var)
    less = unexplained_colour_floor(est, 0.6, prior_weight=0.5,
                                    sample_index=np.r_[on_red, on_blue[:4]])
    assert np.allclose(less.mu_var[~red], 0.36)


def test_a_region_of_few_scattered_samples_lends_its_neighbours_a_shrunk_residual():
    # one colour, 16 regions; region 0 holds 40 samples reading 0.5, region 15 (the far
    # corner) one sample or three scattered ones with median 0.9. The "nearest" mean gives
    # each region its nearest touched region's median residual r shrunk by the sampling
    # reliability p / (p + max(noise_sd^2, spread^2) / n), p = v + tau^2
    cloud, region, _ = _two_colour_plate()
    n_pts = len(cloud)
    cloud = PointCloud(cloud.xyz, np.tile([0.5, 0.5, 0.5], (n_pts, 1)))
    v, tau, sn, m0 = 0.02, 0.2, 0.1, 0.3
    p = v + tau ** 2
    est = EstimatedCloud(cloud, np.full(n_pts, m0), np.full(n_pts, v), region,
                         np.isin(region, [0, 15]))
    a = np.flatnonzero(region == 0)
    b = np.flatnonzero(region == 15)
    many = _samples(cloud.xyz[a[:40]], 0.5)
    kw = {"residual_sd": tau, "noise_sd": sn, "reading_error_sd": 0.0, "edge_radius": 0.0,
          "force_ratio": None, "max_mu": None}
    for readings in ([0.9], [0.3, 0.9, 1.5]):
        k = len(readings)
        few = HapticTrace(np.tile(cloud.xyz[b[len(b) // 2]], (k, 1)),
                          5.0 * np.asarray(readings), np.full(k, 5.0), 1.0 + 0.01 * np.arange(k))
        trace = concatenate_traces([many, few])
        spread = 1.4826 * np.median(np.abs(np.asarray(readings) - 0.9))
        shrink = p / (p + max(sn ** 2, spread ** 2) / k)
        on = spatial_update(est, trace, **kw)
        off = spatial_update(est, trace, shrink_sparse=False, **kw)
        np.testing.assert_allclose(off.mu[b], 0.9, rtol=1e-6)
        np.testing.assert_allclose(on.mu[b], m0 + shrink * (0.9 - m0), rtol=1e-6)
        # 40 samples without spread keep nearly all of theirs: p / (p + sn^2 / 40)
        np.testing.assert_allclose(on.mu[a], m0 + p / (p + sn ** 2 / 40) * 0.2, rtol=1e-6)
        # the variance is the GP's either way
        np.testing.assert_allclose(on.mu_var, off.mu_var)
    assert shrink < 0.2 < p / (p + sn ** 2) < 1.0      # three scattered ones lend little
    with pytest.raises(InputError, match="shrink_sparse must be True or False") as info:
        spatial_update(est, trace, shrink_sparse="yes")
    assert info.value.field == "shrink_sparse"


def test_a_colour_the_colour_model_calls_background_gets_the_unexplained_sd_in_a_touched_class():
    """One red plate in two halves 40 cm apart, one colour class: 100 samples on the left
    half; the colour model gives the right half the background's SD (0.45, its colour
    like no learned material, as when a class joins two colours) or a learned material's
    (0.2). The spatial model alone leaves the right half, out of the samples' reach, at
    the prior variance ``0.45^2 + residual_sd^2`` (SD 0.49); the point-wise floor raises
    it to unexplained_sd and leaves its friction, the touched half and a learned
    material's SD as they were."""
    from friction_model.params import SPATIAL
    from friction_model.spatial import background_like_floor

    cloud, region, left = _two_colour_plate()
    xyz = cloud.xyz + np.where(left, 0.0, 0.4)[:, None] * [1.0, 0.0, 0.0]
    cloud = PointCloud(xyz, np.tile([0.8, 0.1, 0.1], (len(cloud), 1)))
    line = np.flatnonzero(left & (np.abs(xyz[:, 0] - 0.011) < 1e-3) & (xyz[:, 1] > 0.01)
                          & (xyz[:, 1] < 0.09))
    trace = _samples(xyz[np.resize(line, 100)], 0.3)
    n = len(cloud)
    explored = np.isin(region, np.unique(region[line]))
    far = ~left
    for colour_sd, raised in ((0.45, True), (0.2, False)):
        var = np.where(left, 0.01, colour_sd ** 2)
        colour = EstimatedCloud(cloud, np.full(n, 0.3), var, region, explored)
        out = spatial_update(colour, trace, reading_error_sd=0.0)
        kept = spatial_update(colour, trace, reading_error_sd=0.0, background_like_sd=1e9)
        np.testing.assert_allclose(kept.mu_var[far], colour_sd ** 2 + SPATIAL.residual_sd ** 2,
                                   rtol=0.01)
        if raised:
            np.testing.assert_allclose(out.mu_sd[far], SPATIAL.unexplained_sd)
        else:
            np.testing.assert_array_equal(out.mu_var[far], kept.mu_var[far])
        np.testing.assert_array_equal(out.mu, kept.mu)
        np.testing.assert_array_equal(out.mu_var[explored], kept.mu_var[explored])
    # a point of an explored region keeps its variance, whatever the colour model said
    wide = EstimatedCloud(cloud, np.full(n, 0.3), np.full(n, 0.25), region, explored)
    floored = background_like_floor(wide, wide.mu_var, 0.6)
    assert np.allclose(floored.mu_var[explored], 0.25)
    assert np.allclose(floored.mu_var[~explored], 0.36)
    assert background_like_floor(wide, wide.mu_var, 0.0) is wide
    with pytest.raises(InputError, match="colour_var") as info:
        background_like_floor(wide, wide.mu_var[:-1], 0.6)
    assert info.value.field == "colour_var"
    with pytest.raises(InputError, match="background_like_sd") as info:
        spatial_update(colour, trace, background_like_sd=0.0)
    assert info.value.field == "background_like_sd"
