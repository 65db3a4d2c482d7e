"""Tests of the stroke planner on one face (friction_model.face_strokes, stroke_geometry,
stroke_gain) and the multi-stroke bookkeeping (friction_model.uncertainty,
friction_model.haptics.concatenate_traces)."""

import json

import numpy as np
import pytest

from friction_model import EstimatedCloud, HapticTrace, InputError, PointCloud, estimate_friction
from friction_model.face_strokes import propose_stroke, random_stroke
from friction_model.haptics import concatenate_traces
from friction_model.params import PlannerParams
from friction_model.stroke_geometry import estimate_normals, top_surface
from friction_model.uncertainty import area_weighted_sd, point_areas, prior_cloud
from tests.friction_model.friction_scenes import three_material_scene

H = 0.05  # box height of the synthetic object


def _box_object(n=6000, seed=0, size=(0.2, 0.1, H)):
    """Object points of a box (top and four sides), regions on a 2 cm grid."""
    rng = np.random.default_rng(seed)
    lx, ly, h = size
    n_top = n // 2
    top = np.c_[rng.uniform(-lx / 2, lx / 2, n_top), rng.uniform(-ly / 2, ly / 2, n_top),
                np.full(n_top, h)]
    m = n - n_top
    side = np.c_[rng.choice([-lx / 2, lx / 2], m), rng.uniform(-ly / 2, ly / 2, m),
                 rng.uniform(0.006, h, m)]
    xyz = np.vstack([top, side]) + rng.normal(0, 0.0005, (n, 3))
    region = (np.floor((xyz[:, 0] + lx / 2) / 0.02) * 10
              + np.floor((xyz[:, 1] + ly / 2) / 0.02)).astype(np.int64)
    region[n_top:] += 1000
    return xyz, region


def _estimated(var_fn, explored_fn=None, seed=0):
    xyz, region = _box_object(seed=seed)
    n = len(xyz)
    var = var_fn(xyz)
    explored = np.zeros(n, bool) if explored_fn is None else explored_fn(xyz)
    return EstimatedCloud(PointCloud(xyz, np.full((n, 3), 0.5)), np.full(n, 0.4), var, region,
                          explored)


def _on_top(p):
    return abs(p[2] - H) < 0.004 and abs(p[0]) <= 0.1 and abs(p[1]) <= 0.05


# ---------------------------------------------------------------------- traces
def _trace(k, t0=0.0, x=0.0):
    return HapticTrace(np.c_[np.full(k, x), np.zeros(k), np.full(k, H)], np.full(k, 2.0),
                       np.full(k, 5.0), t0 + 0.01 * np.arange(k))


def test_concatenate_traces_keeps_every_sample_with_increasing_times():
    a, b, c = _trace(10), _trace(5, x=0.02), _trace(1, x=0.04)
    tr = concatenate_traces([a, b, c])
    assert len(tr) == 16
    assert np.all(np.diff(tr.t) > 0)
    np.testing.assert_array_equal(tr.contact_xyz[10:15], b.contact_xyz)
    np.testing.assert_allclose(tr.t[:10], a.t)
    assert tr.t[10] == pytest.approx(a.t[-1] + 0.01)
    assert concatenate_traces(a) is a


def test_concatenate_traces_errors():
    with pytest.raises(InputError, match="at least one stroke"):
        concatenate_traces([])
    with pytest.raises(InputError, match=r"traces\[1\]: expected a HapticTrace"):
        concatenate_traces([_trace(3), "x"])


# ---------------------------------------------------------------------- areas
def test_point_areas_share_each_voxel():
    # 4 points in one 5 mm voxel, 1 in another: the voxels stand for equal areas
    xyz = np.array([[0.001, 0.001, 0], [0.002, 0.001, 0], [0.001, 0.002, 0], [0.003, 0.003, 0],
                    [0.011, 0.001, 0]])
    a = point_areas(xyz, 0.005)
    np.testing.assert_allclose(a, np.array([0.25, 0.25, 0.25, 0.25, 1.0]) * 0.005 ** 2)
    # voxels told apart along every axis (one int64 key each): a point moved along y or z
    # leaves its voxel
    moved = xyz + np.array([[0, 0, 0], [0, 0.005, 0], [0, 0, 0.005], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(point_areas(moved, 0.005),
                               np.array([0.5, 1.0, 1.0, 0.5, 1.0]) * 0.005 ** 2)
    # a cloud too wide for one int64 per voxel keeps the row-wise voxels
    far = np.vstack([xyz, [[1e9, 1e9, 1e9]]])
    np.testing.assert_allclose(point_areas(far, 0.005),
                               np.array([0.25, 0.25, 0.25, 0.25, 1.0, 1.0]) * 0.005 ** 2)


def test_area_weighted_sd_is_not_fooled_by_density():
    # a dense patch (sd 0.1) and a sparse patch of the same size (sd 0.3)
    rng = np.random.default_rng(3)
    dense = np.c_[rng.uniform(0, 0.05, (4000, 2)), np.zeros(4000)]
    sparse = np.c_[rng.uniform(0.1, 0.15, (1000, 2)), np.zeros(1000)]
    xyz = np.vstack([dense, sparse])
    sd = np.r_[np.full(4000, 0.1), np.full(1000, 0.3)]
    n = len(xyz)
    est = EstimatedCloud(PointCloud(xyz, np.full((n, 3), 0.5)), np.full(n, 0.5), sd ** 2,
                         np.zeros(n, np.int64), np.zeros(n, bool))
    assert area_weighted_sd(est) == pytest.approx(0.2, abs=0.005)
    assert np.mean(sd) == pytest.approx(0.14)  # what an unweighted mean would say


def test_area_weighted_sd_errors():
    empty = EstimatedCloud(PointCloud(np.zeros((0, 3)), np.zeros((0, 3))), np.zeros(0),
                           np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool))
    with pytest.raises(InputError, match="has no points"):
        area_weighted_sd(empty)
    est = _estimated(lambda x: np.full(len(x), 0.01))
    with pytest.raises(InputError, match="voxel_size must be a finite number > 0"):
        area_weighted_sd(est, voxel_size=0)


# ---------------------------------------------------------------------- top surface
def test_estimated_normals_find_the_top():
    xyz, _ = _box_object()
    n = estimate_normals(xyz)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    top = top_surface(PointCloud(xyz, np.full((len(xyz), 3), 0.5)))
    is_top = np.abs(xyz[:, 2] - H) < 0.002
    assert np.mean(top[is_top]) > 0.9
    inner = is_top & (np.abs(xyz[:, 0]) < 0.09) & (np.abs(xyz[:, 1]) < 0.04)
    assert np.mean(top[inner]) > 0.98
    sides = xyz[:, 2] < H - 0.01
    assert np.mean(top[sides]) < 0.03


# ---------------------------------------------------------------------- proposals
def test_proposal_goes_where_the_variance_is():
    est = _estimated(lambda x: np.where(x[:, 0] > 0.03, 0.04, 0.0004))
    p = propose_stroke(est, seed=0)
    assert _on_top(p.start)
    assert _on_top(p.end)
    line = p.start + np.linspace(0, 1, 100)[:, None] * (p.end - p.start)
    assert np.mean(line[:, 0] > 0.02) > 0.8  # the 2 cm regions holding x > 0.03
    assert 0.04 - 1e-9 <= p.length <= 0.12 + 1e-9
    assert np.linalg.norm(p.end - p.start) == pytest.approx(p.length, abs=0.002)
    assert p.score > 0
    assert p.expected_sd_reduction > 0
    assert p.n_points_covered > 20
    assert len(p.new_regions) >= 2
    json.dumps(p.to_dict())


def test_proposal_is_deterministic_for_a_seed():
    est = _estimated(lambda x: 0.01 + 0.02 * (x[:, 0] + 0.1))
    a, b = propose_stroke(est, seed=4), propose_stroke(est, seed=4)
    np.testing.assert_array_equal(a.start, b.start)
    np.testing.assert_array_equal(a.end, b.end)
    c = propose_stroke(est, seed=5)
    assert not np.array_equal(a.start, c.start)


def test_proposal_avoids_what_was_touched():
    var = lambda x: np.where(x[:, 0] > 0.0, 0.04, 0.02)  # noqa: E731
    free = propose_stroke(_estimated(var), seed=1)
    assert max(free.start[0], free.end[0]) > 0.0
    # the right half explored: the stroke goes left, though the variance there is lower
    explored = _estimated(var, explored_fn=lambda x: x[:, 0] > -0.005)
    p = propose_stroke(explored, seed=1)
    assert max(p.start[0], p.end[0]) < 0.0
    # the same through touched_xyz (contact points of a previous stroke grid)
    gx, gy = np.meshgrid(np.arange(-0.005, 0.1, 0.004), np.arange(-0.05, 0.05, 0.004))
    touched = np.c_[gx.ravel(), gy.ravel(), np.full(gx.size, H)]
    q = propose_stroke(_estimated(var), touched_xyz=touched, seed=1)
    assert max(q.start[0], q.end[0]) < 0.005


def test_proposal_stays_in_reach():
    est = _estimated(lambda x: np.where(x[:, 0] > 0.03, 0.04, 0.0004))
    reach = [[-0.1, -0.1, 0.0], [0.0, 0.1, 0.2]]
    p = propose_stroke(est, PlannerParams(reach=reach), seed=0)
    assert p.start[0] <= 0.0
    assert p.end[0] <= 0.0
    with pytest.raises(InputError, match="no straight stroke of 0.04 m"):
        propose_stroke(est, PlannerParams(reach=[[1, 1, 1], [2, 2, 2]]))


def test_focus_pulls_the_stroke_to_the_contacts():
    est = _estimated(lambda x: np.full(len(x), 0.01))
    focus = np.array([[-0.09, 0.04, H - 0.01]])
    p = propose_stroke(est, PlannerParams(focus_radius=0.02), focus_xyz=focus, seed=0)
    assert p.focus_distance <= 0.02
    assert np.isnan(propose_stroke(est, seed=0).focus_distance)


def test_random_stroke_lies_on_the_top_and_repeats_for_a_seed():
    est = _estimated(lambda x: np.full(len(x), 0.01))
    a, b = random_stroke(est, seed=2), random_stroke(est, seed=2)
    np.testing.assert_array_equal(a.start, b.start)
    assert _on_top(a.start)
    assert _on_top(a.end)
    starts = np.array([random_stroke(est, seed=s).start for s in range(6)])
    assert np.ptp(starts[:, 0]) > 0.02  # spread over the surface


def test_proposal_errors():
    est = _estimated(lambda x: np.full(len(x), 0.01))
    with pytest.raises(InputError, match="expected an EstimatedCloud"):
        propose_stroke(est.cloud)
    with pytest.raises(InputError, match=r"length: need 0.01 <= min <= max <= 0.3"):
        propose_stroke(est, PlannerParams(length=(0.1, 0.05)))
    with pytest.raises(InputError, match="length: expected"):
        propose_stroke(est, PlannerParams(length=0.1))
    with pytest.raises(InputError, match="n_candidates must be an integer"):
        propose_stroke(est, PlannerParams(n_candidates=0))
    with pytest.raises(InputError, match="finger_radius must be a finite number > 0"):
        propose_stroke(est, PlannerParams(finger_radius=-1))
    with pytest.raises(InputError, match=r"reach: expected \(2, 3\)"):
        propose_stroke(est, PlannerParams(reach=[0, 1]))
    with pytest.raises(InputError, match="min <= max"):
        propose_stroke(est, PlannerParams(reach=[[1, 1, 1], [0, 0, 0]]))
    with pytest.raises(InputError, match="revisit_weight must be in"):
        propose_stroke(est, PlannerParams(revisit_weight=2))
    with pytest.raises(InputError, match="up: must be a non-zero"):
        propose_stroke(est, PlannerParams(up=(0, 0, 0)))
    with pytest.raises(InputError, match="top_angle must be in"):
        propose_stroke(est, PlannerParams(top_angle=95))
    with pytest.raises(InputError, match="focus_weight must be"):
        propose_stroke(est, PlannerParams(focus_weight=-1), focus_xyz=[[0, 0, H]])
    with pytest.raises(InputError, match="touched_xyz: expected"):
        propose_stroke(est, touched_xyz=[[0, 0]])
    with pytest.raises(InputError, match="margin must be"):
        propose_stroke(est, PlannerParams(margin=-0.1))
    with pytest.raises(InputError, match="max_tries must be an integer"):
        random_stroke(est, max_tries=0)
    # a vertical wall has no top surface
    rng = np.random.default_rng(0)
    wall = np.c_[np.zeros(500), rng.uniform(0, 0.1, 500), rng.uniform(0, 0.1, 500)]
    w = EstimatedCloud(PointCloud(wall, np.full((500, 3), 0.5)), np.zeros(500),
                       np.full(500, 0.01), np.zeros(500, np.int64), np.zeros(500, bool))
    with pytest.raises(InputError, match="no top surface"):
        propose_stroke(w)
    # a top smaller than the shortest stroke
    with pytest.raises(InputError, match="no straight stroke"):
        propose_stroke(est, PlannerParams(length=(0.25, 0.3)))


# ---------------------------------------------------------------------- with the estimator
def test_after_a_stroke_missing_green_the_next_one_crosses_it():
    scene, trace, label_fn = three_material_scene()
    est, _ = estimate_friction(scene.cloud, trace, seed=0)
    p = propose_stroke(est, touched_xyz=trace.contact_xyz, seed=0)
    line = p.start + np.linspace(0, 1, 50)[:, None] * (p.end - p.start)
    assert np.mean(label_fn(line) == 2) > 0.5  # mostly on the untouched green band


def test_prior_cloud_is_the_object_equally_unknown():
    scene, _, _ = three_material_scene()
    prior = prior_cloud(scene.cloud)
    assert 0.9 * scene.object_mask.sum() < len(prior) <= scene.object_mask.sum() + 50
    assert np.all(prior.mu_var == 1.0)
    assert not prior.explored.any()
    assert len(np.unique(prior.region)) > 10
    assert area_weighted_sd(prior) == pytest.approx(1.0)
    p = propose_stroke(prior, seed=0)
    assert abs(p.start[2] - scene.size[2]) < 0.005
    assert p.length > 0.06


def test_first_stroke_from_geometry_crosses_every_colour():
    scene, _, label_fn = three_material_scene()
    prior = prior_cloud(scene.cloud)

    def colours(w, seed):
        p = propose_stroke(prior, PlannerParams(color_weight=w), seed=seed)
        line = p.start + np.linspace(0, 1, 100)[:, None] * (p.end - p.start)
        return len(np.unique(label_fn(line)))

    with_colour = [colours(0.5, s) for s in range(6)]
    area_only = [colours(0.0, s) for s in range(6)]
    assert with_colour.count(3) >= 5
    assert with_colour.count(3) >= area_only.count(3)


def test_color_weight_errors():
    est = _estimated(lambda x: np.full(len(x), 0.01))
    with pytest.raises(InputError, match=r"color_weight must be in \[0, 1\]"):
        propose_stroke(est, PlannerParams(color_weight=1.5))
    with pytest.raises(InputError, match="color_tolerance must be a finite number > 0"):
        propose_stroke(est, PlannerParams(color_tolerance=0))


# ---------------------------------------------------------------------- gaps, directions
def _without(est, mask):
    """``est`` with the points of ``mask`` removed."""
    keep = ~mask
    c = est.cloud
    return EstimatedCloud(PointCloud(c.xyz[keep], c.rgb[keep]), est.mu[keep], est.mu_var[keep],
                          est.region[keep], est.explored[keep])


def test_a_short_gap_in_the_cloud_is_bridged_a_long_one_is_not():
    est = _estimated(lambda x: np.ones(len(x)))
    top = np.abs(est.cloud.xyz[:, 2] - H) < 0.003
    # a 2 cm strip of the top unseen (a thin blade inside the table filter's distance)
    gap2 = _without(est, top & (np.abs(est.cloud.xyz[:, 0]) < 0.01))
    p = propose_stroke(gap2, PlannerParams(length=(0.14, 0.15)), seed=0)
    assert _on_top(p.start)
    assert _on_top(p.end)
    assert min(p.start[0], p.end[0]) < -0.01 < 0.01 < max(p.start[0], p.end[0])  # across
    # 6 cm unseen: neither side holds a 14 cm stroke and the gap is too long to cross
    gap6 = _without(est, top & (np.abs(est.cloud.xyz[:, 0]) < 0.03))
    with pytest.raises(InputError, match="no straight stroke"):
        propose_stroke(gap6, PlannerParams(length=(0.14, 0.15)), seed=0)


def test_a_line_whose_extended_end_runs_off_the_face_is_invalid_without_being_sampled():
    from friction_model.stroke_geometry import (
        _sampled_lines,
        sample_fractions,
        stroke_surface,
        validate_lines,
    )

    est = _estimated(lambda x: np.ones(len(x)))
    params = PlannerParams()
    surf = stroke_surface(est, np.array([0.0, 0.0, 1.0]), params.top_angle, params)
    # the top is 20 x 10 cm about the origin: lines along x at y = 0, centred further and
    # further out, the last ones reaching past its edge (ends extended by the margin)
    cx = np.linspace(0.0, 0.09, 10)
    centre = np.c_[cx, np.zeros(10)] @ surf.frame[:2, :2].T
    direction = np.tile(np.array([1.0, 0.0]) @ surf.frame[:2, :2].T, (10, 1))
    length = np.full(10, 0.06)
    ok, start, end = validate_lines(surf, centre, direction, length, params.margin, None,
                                    params)
    off = cx + 0.03 + params.margin > 0.1 + surf.support     # the extended end is past it
    assert off.any()
    assert not off.all()
    assert not ok[off].any()
    assert ok[~off].all()
    # off-face lines keep their ends on the line, at height 0
    np.testing.assert_allclose((start[off] @ surf.frame.T)[:, 2], 0.0, atol=1e-12)
    # on the lines it samples, the answer is that of sampling every line whole
    ok_all, start_all, end_all = _sampled_lines(surf, centre, direction, length, params.margin,
                                                None, params,
                                                sample_fractions(length, params.margin))
    np.testing.assert_array_equal(ok, ok_all)
    np.testing.assert_array_equal(start[ok], start_all[ok])
    np.testing.assert_array_equal(end[ok], end_all[ok])
    assert start[ok][:, 2] == pytest.approx(H, abs=0.003)


def _after_stroke_along_x(mu_fn=None):
    """The box after one stroke along y = 0: that strip explored and known."""
    def explored(x):
        return (np.abs(x[:, 1]) < 0.01) & (np.abs(x[:, 2] - H) < 0.003)
    est = _estimated(lambda x: np.where(explored(x), 1e-4, 0.04), explored)
    if mu_fn is not None:
        est = EstimatedCloud(est.cloud, mu_fn(est.cloud.xyz), est.mu_var, est.region,
                             est.explored)
    return est, [[[-0.07, 0.0, H], [0.07, 0.0, H]]]


def _abs_cos_to_x(p):
    d = p.end - p.start
    return abs(d[0]) / np.linalg.norm(d)


def test_strokes_turn_away_from_earlier_ones_until_an_edge_within_a_colour_is_found():
    est, strokes = _after_stroke_along_x()
    kw = {"touched_xyz": None, "seed": 0}
    turn = PlannerParams(length=(0.04, 0.15), direction_diversity=1.0)
    parallel = propose_stroke(est, PlannerParams(length=(0.04, 0.15)), **kw)
    turned = propose_stroke(est, turn, strokes=strokes, **kw)
    assert _abs_cos_to_x(parallel) > 0.9        # the longest untouched strip runs along x
    assert _abs_cos_to_x(turned) < 0.5
    assert turned.length < 0.1                   # across the 10 cm width
    # the first stroke found two frictions on the one colour: trace the edge, do not turn
    edge, _ = _after_stroke_along_x(lambda x: np.where(x[:, 0] < 0, 0.25, 0.5))
    again = propose_stroke(edge, turn, strokes=strokes, **kw)
    assert _abs_cos_to_x(again) > 0.9


def test_refused_ends_are_avoided():
    est = _estimated(lambda x: np.ones(len(x)))
    p = propose_stroke(est, seed=0)
    avoid = np.vstack([p.start, p.end])
    q = propose_stroke(est, PlannerParams(avoid_radius=0.03), seed=0, avoid_xyz=avoid)
    for end in (q.start, q.end):
        assert np.linalg.norm(avoid - end, axis=1).min() > 0.03


def test_direction_and_avoid_errors():
    est = _estimated(lambda x: np.full(len(x), 0.01))
    with pytest.raises(InputError, match=r"strokes: expected shape \(k, 2, 3\)"):
        propose_stroke(est, strokes=[[0, 0, H], [0.1, 0, H]])
    with pytest.raises(InputError, match="strokes: a stroke starts where it ends"):
        propose_stroke(est, strokes=[[[0, 0, H], [0, 0, H]]])
    with pytest.raises(InputError, match="strokes: contains NaN"):
        propose_stroke(est, strokes=[[[0, 0, H], [np.nan, 0, H]]])
    with pytest.raises(InputError, match=r"direction_diversity must be in \[0, 1\]"):
        propose_stroke(est, PlannerParams(direction_diversity=1.5))
    with pytest.raises(InputError, match="avoid_xyz: expected"):
        propose_stroke(est, avoid_xyz=[[0, 0]])
    with pytest.raises(InputError, match="avoid_radius must be a finite number > 0"):
        propose_stroke(est, PlannerParams(avoid_radius=0))
