"""Tests of what the stroke planner credits a line with (friction_model.stroke_gain):
with ``PlannerParams.credit_kept_samples`` a colour is taught only over the stretches
whose samples the association keeps; with ``PlannerParams.teach_brushed`` a colour's
regions the finger passed count in what teaching that colour gives."""

from dataclasses import replace

import numpy as np
import pytest

from friction_model import EstimatedCloud, InputError, PointCloud
from friction_model.association import associate
from friction_model.face_strokes import propose_stroke
from friction_model.haptics import HapticTrace
from friction_model.params import ASSOCIATION, PLANNER
from friction_model.stroke_gain import line_cover, line_scores, region_gains
from friction_model.stroke_geometry import SAMPLE_STEP, stroke_surface

UP = np.array([0.0, 0.0, 1.0])
Z = 0.05
#: The raw credit: the share is the length itself, nothing left out for being short.
RAW = replace(PLANNER, full_color_length=1e3, min_color_length=0.0)


def _plate(two_colours=True, spacing=0.002):
    """A flat plate at height Z, red for y < 0 and blue for y >= 0 (or all red)."""
    g = np.arange(-0.06, 0.06 + 1e-9, spacing)
    x, y = np.meshgrid(g, g * 0.8)
    xyz = np.c_[x.ravel(), y.ravel(), np.full(x.size, Z)]
    blue = (xyz[:, 1] >= 0) & two_colours
    rgb = np.where(blue[:, None], [0.1, 0.1, 0.8], [0.8, 0.1, 0.1])
    region = (np.floor(xyz[:, 0] / 0.02) * 100 + np.floor(xyz[:, 1] / 0.02)).astype(int)
    n = len(xyz)
    up = np.tile(UP, (n, 1))
    return EstimatedCloud(PointCloud(xyz, rgb, up), np.full(n, 0.5), np.full(n, 0.36), region,
                          np.zeros(n, bool)), blue


def _credit(est, start, end, credit_kept: bool) -> dict:
    """Return {colour: credited length (m)} of one line, red and blue."""
    params = replace(RAW, credit_kept_samples=credit_kept)
    gain = region_gains(est, None, params)
    surf = stroke_surface(est, UP, params.top_angle, params)
    _, taught = line_cover(surf, np.array([start]), np.array([end]),
                           params.min_region_points, gain, params)
    cls = gain.color_id[gain.region_index]
    blue = est.cloud.rgb[:, 2] > 0.5
    return {name: float(taught[0, cls[on][0]] * 1e3)
            for name, on in (("red", ~blue), ("blue", blue)) if on.any()}


def test_a_line_along_a_colour_edge_teaches_neither_colour():
    est, _ = _plate()
    start, end = np.array([-0.04, 0.002, Z]), np.array([0.04, 0.002, Z])
    raw = _credit(est, start, end, credit_kept=False)
    kept = _credit(est, start, end, credit_kept=True)
    # the finger covers both colours all along: the old credit gave each most of the line
    assert raw["red"] > 0.06
    assert raw["blue"] > 0.06
    assert kept == {"red": 0.0, "blue": 0.0}


def test_the_association_keeps_no_sample_of_a_stroke_along_the_edge():
    """What the credit stands for: every sample of that line is an edge one."""
    est, _ = _plate()
    t = np.linspace(0.0, 1.0, 160)
    contact = np.c_[-0.04 + 0.08 * t, np.full_like(t, 0.002), np.full_like(t, Z)]
    # one far sample off the edge, so that the association sets the edge ones aside
    contact = np.vstack([contact, [0.0, -0.04, Z]])
    k = len(contact)
    trace = HapticTrace(t=np.arange(k) * 0.01, contact_xyz=contact,
                        f_normal=np.full(k, 5.0), f_tangential=np.full(k, 2.5))
    a = associate(trace, est.cloud.xyz, est.cloud.rgb, edge_radius=ASSOCIATION.edge_radius,
                  locate=False)
    assert a.dropped_edge == k - 1
    assert len(a) == 1


def test_a_line_crossing_an_edge_is_credited_up_to_the_edge_radius():
    est, _ = _plate()
    start, end = np.array([0.0, -0.04, Z]), np.array([0.0, 0.04, Z])
    raw = _credit(est, start, end, credit_kept=False)
    kept = _credit(est, start, end, credit_kept=True)
    for c in ("red", "blue"):
        # each half is 4 cm less the 3 mm end trim; the points the edge test flags (a
        # tenth of their 8 mm neighbourhood across the edge) lie within ~6 mm of it
        assert raw[c] == pytest.approx(0.04 - PLANNER.end_trim, abs=2 * SAMPLE_STEP)
        assert raw[c] - 0.008 <= kept[c] <= raw[c] - 0.003


def test_on_one_colour_the_kept_credit_is_the_old_one():
    est, _ = _plate(two_colours=False)
    start, end = np.array([-0.04, 0.0, Z]), np.array([0.04, 0.01, Z])
    assert _credit(est, start, end, True) == _credit(est, start, end, False)


def _far_from_edge(p) -> float:
    """Share of the proposal's line farther than the edge radius from the colour edge."""
    y = np.linspace(p.start, p.end, 50)[:, 1]
    return float(np.mean(np.abs(y) > ASSOCIATION.edge_radius))


def test_the_proposal_on_two_colours_no_longer_follows_the_edge():
    est, _ = _plate()
    params = replace(PLANNER, n_candidates=256, color_weight=1.0, length=(0.04, 0.06),
                     credit_kept_samples=True)
    for seed in range(3):
        old = propose_stroke(est, replace(params, credit_kept_samples=False), seed=seed)
        new = propose_stroke(est, params, seed=seed)
        # credited with both colours, the old line ran along the edge, where the
        # association keeps nothing; the new one keeps most of its samples
        assert _far_from_edge(old) < 0.2
        assert _far_from_edge(new) > 0.5


def test_teaching_a_colour_counts_its_regions_the_finger_passed():
    # red (y < 0) known from a stroke, blue unexplained (var 0.36); a first stroke ran along
    # x = -0.05 and passed over blue's end there without keeping a sample on it
    est, blue = _plate()
    xyz = est.cloud.xyz
    var = np.where(blue, 0.36, 0.01)
    explored = ~blue & (xyz[:, 0] < -0.04)
    est = EstimatedCloud(est.cloud, est.mu, var, est.region, explored)
    brushed_xyz = np.c_[np.full(30, -0.05), np.linspace(-0.04, 0.04, 30), np.full(30, Z)]
    on = region_gains(est, brushed_xyz, replace(PLANNER, teach_brushed=True))
    off = region_gains(est, brushed_xyz, replace(PLANNER, teach_brushed=False))
    blue_region = np.bincount(on.region_index, blue.astype(float)) > 0
    passed = blue_region & ~on.new
    assert passed.any()
    assert (blue_region & on.new).any()
    # the crossing gain of a touched region is revisit_weight (0) times its own either way
    np.testing.assert_array_equal(on.var_gain, off.var_gain)
    assert np.all(on.var_gain[passed] == 0.0)
    assert np.all(on.class_var_gain[passed] > 0.0)
    assert off.class_var_gain is None
    # a line that crosses no region and teaches all of blue: w times the class gain
    k = int(on.color_id.max()) + 1
    cls_blue = int(on.color_id[blue_region][0])
    cover = np.zeros((1, len(on.labels)), bool)
    taught = np.zeros((1, k))
    taught[0, cls_blue] = 1.0
    w = 0.5
    s_on, _ = line_scores(cover, taught, on, w)
    s_off, _ = line_scores(cover, taught, off, w)
    same = on.color_id == cls_blue
    np.testing.assert_allclose(s_on, w * on.class_var_gain[same].sum())
    np.testing.assert_allclose(s_off, w * off.var_gain[same].sum())
    np.testing.assert_allclose(s_on - s_off, w * on.class_var_gain[passed].sum())


@pytest.mark.parametrize(("field", "value", "match"), [
    ("credit_kept_samples", "yes", "credit_kept_samples must be True or False"),
    ("teach_brushed", 1, "teach_brushed must be True or False"),
    ("kept_sample_radius", 0.0, "kept_sample_radius"),
    ("kept_sample_radius", float("nan"), "kept_sample_radius")])
def test_bad_kept_sample_settings_are_named(field, value, match):
    est, _ = _plate()
    with pytest.raises(InputError, match=match):
        propose_stroke(est, replace(PLANNER, **{field: value}))
