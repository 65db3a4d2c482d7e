"""Tests of the stroke planner's choice of face (friction_model.stroke_planning): the top,
a side face the robot can press, a short stroke on a curved object."""

from dataclasses import replace

import numpy as np
import pytest

from friction_model import EstimatedCloud, InputError, PointCloud
from friction_model.face_strokes import propose_stroke
from friction_model.params import SIDE, PlannerParams
from friction_model.stroke_gain import region_gains
from friction_model.stroke_planning import plan_random_stroke, plan_stroke, side_face_normals
from friction_model.uncertainty import point_areas
from robot_bridge.active_exploration import proposal_press_direction
from tests.friction_model.friction_scenes import cup_estimate

CUP_AXIS = np.array([0.5, 0.0])  # cup_estimate's axis (x, y), m
CUP_RADIUS = 0.04
#: Fewer candidates than the default's 1024 keep each face's search quick.
QUICK = PlannerParams(n_candidates=256)


@pytest.fixture(scope="module")
def cup():
    return cup_estimate()


@pytest.fixture(scope="module")
def cup_stroke(cup):
    return plan_stroke(cup, QUICK, seed=0)


def _off_axis(p):
    return np.linalg.norm(p[:2] - CUP_AXIS)


def test_a_cup_with_no_flat_top_gets_a_side_stroke_facing_the_robot(cup, cup_stroke):
    with pytest.raises(InputError, match="fits on the object's top surface"):
        propose_stroke(cup, QUICK, seed=0)
    p = cup_stroke
    assert abs(p.up[2]) < 1e-9                                   # a side face, pressed level
    assert p.up @ [-1.0, 0.0, 0.0] > np.cos(np.radians(SIDE.side_turn + 1))  # towards the base
    for end in (p.start, p.end):
        # on the outer wall, set side_offset outside it; above the lowest reachable height
        assert _off_axis(end) == pytest.approx(CUP_RADIUS + SIDE.side_offset, abs=0.003)
        assert end[2] >= SIDE.min_side_height - 1e-9
    # the lower floor wins because its stroke runs over both colours (red above 4 cm)
    assert min(p.start[2], p.end[2]) < 0.04 < max(p.start[2], p.end[2])
    assert np.linalg.norm(p.end - p.start) >= SIDE.side_min_length - 1e-9
    q = plan_stroke(cup_estimate(), QUICK, seed=0)                # the same for a seed
    np.testing.assert_array_equal(p.start, q.start)
    np.testing.assert_array_equal(p.end, q.end)


def test_the_random_baseline_strokes_the_cup_side_with_the_hand_level_first(cup):
    p = plan_random_stroke(cup, seed=0)
    assert abs(p.up[2]) < 1e-9
    assert min(p.start[2], p.end[2]) >= SIDE.level_hand_height - 1e-9
    assert _off_axis(p.start) == pytest.approx(CUP_RADIUS + SIDE.side_offset, abs=0.003)
    np.testing.assert_array_equal(p.start, plan_random_stroke(cup, seed=0).start)


def test_refused_side_strokes_are_avoided_on_their_face_only(cup, cup_stroke):
    p = cup_stroke
    ends = np.vstack([p.start, p.end]) - SIDE.side_offset * p.up   # the measured face's
    q = plan_stroke(cup, QUICK, seed=0, refused=[(ends, p.up)])
    for end in (q.start, q.end):
        assert np.linalg.norm(ends - end, axis=1).min() > SIDE.side_avoid
    # refused on the opposite face: this face's proposal is the one after a refusal
    # far away (a refusal turns the tilt test on, which may move it)
    r = plan_stroke(cup, QUICK, seed=0, refused=[(ends, -p.up)])
    far = plan_stroke(cup, QUICK, seed=0, refused=[(ends + 3.0, None)])
    np.testing.assert_array_equal(r.start, far.start)
    np.testing.assert_array_equal(r.end, far.end)


def test_a_face_given_in_the_params_is_the_only_one_tried(cup):
    with pytest.raises(InputError, match="fits on the object's top surface"):
        plan_stroke(cup, replace(QUICK, up=(0.0, 0.0, 1.0)), seed=0)
    p = plan_stroke(cup, replace(QUICK, up=(-1.0, 0.0, 0.0), top_angle=10.0), seed=0)
    assert p.up @ [-1.0, 0.0, 0.0] > 0.999


def test_side_face_normals_look_at_the_base_and_turn_from_it():
    xyz = np.array([[0.5, 0.5, 0.05], [0.5, 0.5, 0.06]])          # 45 deg round the base
    facing, turned = side_face_normals(xyz, (0.0, 90.0))
    np.testing.assert_allclose(facing, [-np.sqrt(0.5), -np.sqrt(0.5), 0.0], atol=1e-12)
    np.testing.assert_allclose(turned, [np.sqrt(0.5), -np.sqrt(0.5), 0.0], atol=1e-12)


def test_bad_input_is_named_before_any_face_is_tried(cup):
    # a bad length, margin or angle would fit the side faces (which widen them): an error
    with pytest.raises(InputError, match=r"length: need 0.01 <= min <= max <= 0.3"):
        plan_stroke(cup, PlannerParams(length=(0.1, 0.05)))
    with pytest.raises(InputError, match="length: expected"):
        plan_random_stroke(cup, PlannerParams(length=0.1))
    with pytest.raises(InputError, match="top_angle must be in"):
        plan_stroke(cup, PlannerParams(top_angle=95))
    for tilt in (0.0, 120.0, "30", True):
        with pytest.raises(InputError, match=r"max_end_tilt must be None or in \(0, 90\]"):
            plan_stroke(cup, PlannerParams(max_end_tilt=tilt))
    with pytest.raises(InputError, match="tilt_radius"):
        plan_random_stroke(cup, PlannerParams(tilt_radius=-0.01))
    with pytest.raises(InputError, match=r"reach: expected \(2, 3\)"):
        plan_stroke(cup, PlannerParams(reach=[0, 1]))
    with pytest.raises(InputError, match="expected an EstimatedCloud"):
        plan_stroke(cup.cloud)
    with pytest.raises(InputError, match="params: expected a PlannerParams"):
        plan_stroke(cup, {"length": (0.04, 0.15)})
    empty = EstimatedCloud(PointCloud(np.zeros((0, 3)), np.zeros((0, 3))), np.zeros(0),
                           np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool))
    with pytest.raises(InputError, match="has no points"):
        plan_random_stroke(empty)


def _box_known_top(n=16000, seed=0):
    """An EstimatedCloud of a 10 cm box 9 cm tall at x 0.5 whose top (red) one stroke
    has made known (SD 0.01) and whose sides (a blue band no stroke touched) are not
    (SD 0.6); and that stroke, along the top."""
    rng = np.random.default_rng(seed)
    top = np.c_[rng.uniform(0.45, 0.55, n // 2), rng.uniform(-0.05, 0.05, n // 2),
                np.full(n // 2, 0.09)]
    k = n // 8
    side = []
    for axis, value in ((0, 0.45), (0, 0.55), (1, -0.05), (1, 0.05)):
        p = np.c_[rng.uniform(0.45, 0.55, k), rng.uniform(-0.05, 0.05, k),
                  rng.uniform(0.004, 0.088, k)]
        p[:, axis] = value
        side.append(p)
    xyz = np.vstack([top, *side]) + rng.normal(0, 3e-4, (n, 3))
    on_top = np.r_[np.ones(n // 2, bool), np.zeros(n - n // 2, bool)]
    rgb = np.where(on_top[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    region = (np.floor(xyz[:, 0] / 0.02) * 1000 + np.floor(xyz[:, 1] / 0.02) * 10
              + np.floor(xyz[:, 2] / 0.02) + 5000 * on_top).astype(int)
    est = EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.4),
                         np.where(on_top, 1e-4, 0.36), region, on_top)
    stroke = np.array([[[0.46, 0.0, 0.09], [0.54, 0.0, 0.09]]])
    return est, stroke


def test_after_a_stroke_a_side_face_no_stroke_touched_beats_a_known_top():
    est, stroke = _box_known_top()
    touched = np.linspace(stroke[0, 0], stroke[0, 1], 40)
    # the first stroke (none before it) stays on the top when one fits there
    first = plan_stroke(est, seed=0)
    assert first.up[2] > 0.99
    # after it the top teaches nothing more: the blue side is stroked, pressed sideways
    second = plan_stroke(est, strokes=stroke, touched_xyz=touched, seed=0)
    assert abs(second.up[2]) < 0.2
    assert min(second.start[2], second.end[2]) < 0.085      # below the top's edge
    # the first round's rule (side_score_ratio inf): the top while a stroke fits there
    old = plan_stroke(est, strokes=stroke, touched_xyz=touched, seed=0,
                      side=replace(SIDE, side_score_ratio=float("inf")))
    assert old.up[2] > 0.99


def _box_blue_side(n=16000, seed=0, known_var=1e-4):
    """An EstimatedCloud of a 10 cm box 9 cm tall at x 0.5, red but for its +y side (blue,
    SD 0.6), and the one stroke along its top that made red known (variance
    ``known_var``: the colour model spreads one touch of red over all of it). The blue
    side is turned 90 deg from facing the robot's base (at the origin): the faces facing
    it are red."""
    rng = np.random.default_rng(seed)
    top = np.c_[rng.uniform(0.45, 0.55, n // 2), rng.uniform(-0.05, 0.05, n // 2),
                np.full(n // 2, 0.09)]
    k = n // 8
    side, blue = [], []
    for axis, value in ((0, 0.45), (0, 0.55), (1, -0.05), (1, 0.05)):
        p = np.c_[rng.uniform(0.45, 0.55, k), rng.uniform(-0.05, 0.05, k),
                  rng.uniform(0.004, 0.088, k)]
        p[:, axis] = value
        side.append(p)
        blue.append(np.full(k, axis == 1 and value > 0))
    xyz = np.vstack([top, *side]) + rng.normal(0, 3e-4, (n, 3))
    is_blue = np.r_[np.zeros(n // 2, bool), *blue]
    rgb = np.where(is_blue[:, None], [0.1, 0.1, 0.8], [0.8, 0.1, 0.1])
    on_top = np.r_[np.ones(n // 2, bool), np.zeros(n - n // 2, bool)]
    region = (np.floor(xyz[:, 0] / 0.02) * 1000 + np.floor(xyz[:, 1] / 0.02) * 10
              + np.floor(xyz[:, 2] / 0.02) + 5000 * on_top + 7000 * is_blue).astype(int)
    stroke = np.array([[[0.46, 0.0, 0.09], [0.54, 0.0, 0.09]]])
    touched = np.linspace(stroke[0, 0], stroke[0, 1], 40)
    explored = np.isin(region, region[np.linalg.norm(
        xyz[:, None] - touched[None, ::4], axis=2).min(axis=1) < 0.006])
    est = EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.4),
                         np.where(is_blue, 0.36, known_var), region, explored)
    return est, stroke, touched, is_blue


def _on_blue(est, is_blue, p, radius=0.006):
    """Share of the proposal's line within ``radius`` of a blue point, over its length."""
    line = np.linspace(p.start, p.end, 30)
    d = np.linalg.norm(line[:, None] - est.cloud.xyz[is_blue][None], axis=2).min(axis=1)
    return float(np.mean(d < radius))


def test_after_a_stroke_the_colour_it_missed_is_stroked_on_a_face_further_round():
    est, stroke, touched, is_blue = _box_blue_side()
    p = plan_stroke(est, QUICK, strokes=stroke, touched_xyz=touched, seed=0)
    # the blue +y side, 90 deg round from facing the base, pressed sideways along -y
    assert p.up @ [0.0, 1.0, 0.0] > 0.99
    assert _on_blue(est, is_blue, p) == 1.0
    assert p.score > 0
    assert p.new_regions
    # the rule before: only the first tier of faces that fits (the red ones facing the
    # base) competes with the top, and neither teaches anything: red again
    old = plan_stroke(est, QUICK, strokes=stroke, touched_xyz=touched, seed=0,
                      side=replace(SIDE, fallback_score_ratio=float("inf")))
    assert _on_blue(est, is_blue, old) == 0.0


def test_a_first_stroke_of_few_samples_still_leaves_a_gain_off_its_line():
    # the first stroke kept a few samples: what it touched is known as badly as the rest
    # (SD 0.6); a region informed is expected to reach informed_sd, so every region off
    # the stroke still gains and the second stroke leaves the first one's line
    est, stroke, touched, is_blue = _box_blue_side(known_var=0.36)
    g = region_gains(est, touched, QUICK)
    assert np.all(g.var_gain[~g.new] == 0)                       # touched: nothing left
    assert g.var_gain[g.new].min() > 0
    sd_informed = QUICK.informed_sd
    area = np.bincount(g.region_index, point_areas(est.cloud.xyz, QUICK.voxel_size))
    np.testing.assert_allclose(g.var_gain[g.new], area[g.new] * (0.36 - sd_informed ** 2))
    p = plan_stroke(est, QUICK, strokes=stroke, touched_xyz=touched, seed=0)
    assert p.score > 0
    assert set(p.regions) == set(p.new_regions)                   # off the first line
    # informed only as well as the explored ones are (the rule before): nothing gains
    # anywhere, and the choice is left to the tie-breaks
    old = replace(QUICK, informed_sd=1e3)
    assert np.all(region_gains(est, touched, old).var_gain == 0)
    assert plan_stroke(est, old, strokes=stroke, touched_xyz=touched, seed=0).score == 0


def test_informed_sd_must_be_positive():
    est, stroke, touched, _ = _box_blue_side(n=4000)
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(InputError, match="informed_sd") as exc:
            plan_stroke(est, replace(QUICK, informed_sd=bad), strokes=stroke, seed=0)
        assert exc.value.field == "informed_sd"


def _domed_cylinder(n=20000, seed=0):
    """An EstimatedCloud of a cylinder 4 cm in radius, 7 cm tall, under a hemispherical
    dome (no flat top a 4 cm stroke fits on), at (0.5, 0, 0); before any stroke."""
    rng = np.random.default_rng(seed)
    m = int(n * 0.6)
    theta = rng.uniform(0.0, 2 * np.pi, n)
    z = rng.uniform(0.004, 0.07, m)
    wall = np.c_[0.5 + 0.04 * np.cos(theta[:m]), 0.04 * np.sin(theta[:m]), z]
    phi = np.arccos(rng.uniform(0.0, 1.0, n - m))          # uniform over the dome's area
    dome = np.c_[0.5 + 0.04 * np.sin(phi) * np.cos(theta[m:]),
                 0.04 * np.sin(phi) * np.sin(theta[m:]), 0.07 + 0.04 * np.cos(phi)]
    xyz = np.vstack([wall, dome]) + rng.normal(0.0, 3e-4, (n, 3))
    return _round_object(xyz, 0.02, xyz[:, 2] > 0.04)


def _round_object(xyz, layer, red):
    """An EstimatedCloud before any stroke of the points ``xyz`` (n, 3) round the axis
    at (0.5, 0): regions 0.5 rad round by ``layer`` (m) tall, red where ``red`` (n,)
    bool, blue elsewhere."""
    n = len(xyz)
    region = (np.floor(np.arctan2(xyz[:, 1], xyz[:, 0] - 0.5) / 0.5) * 10
              + np.floor(xyz[:, 2] / layer)).astype(np.int64)
    rgb = np.where(red[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    return EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.5), np.full(n, 0.3), region,
                          np.zeros(n, bool))


def test_a_curved_object_with_no_flat_top_gets_a_side_stroke():
    est = _domed_cylinder()
    with pytest.raises(InputError, match="fits on the object's top surface"):
        propose_stroke(est, QUICK, seed=0)
    p = plan_stroke(est, QUICK, seed=0)
    assert abs(p.up[2]) < 0.2                                   # pressed sideways
    assert np.linalg.norm(p.end - p.start) >= SIDE.side_min_length - 1e-9
    assert min(p.start[2], p.end[2]) >= SIDE.min_side_height - 1e-9
    for end in (p.start, p.end):                                # on the wall
        assert np.linalg.norm(end[:2] - CUP_AXIS) == pytest.approx(0.04 + SIDE.side_offset,
                                                                   abs=0.003)


def test_an_object_no_face_of_which_takes_a_stroke_says_why_for_each():
    # a dome 2 cm tall and 4 cm across: no 4 cm top stroke, too low for a side stroke
    # above min_side_height, too round for a 2 cm one
    rng = np.random.default_rng(0)
    n = 6000
    theta = rng.uniform(0.0, 2 * np.pi, n)
    phi = np.arccos(rng.uniform(0.0, 1.0, n))
    xyz = np.c_[0.5 + 0.02 * np.sin(phi) * np.cos(theta), 0.02 * np.sin(phi) * np.sin(theta),
                0.02 * np.cos(phi)] + rng.normal(0.0, 3e-4, (n, 3))
    est = EstimatedCloud(PointCloud(xyz, np.full((n, 3), 0.5)), np.full(n, 0.5),
                         np.full(n, 0.3), (np.floor(theta / 0.5)).astype(np.int64),
                         np.zeros(n, bool))
    lowest = SIDE.min_side_height + SIDE.side_margin
    with pytest.raises(InputError, match=(
            rf"fits on the object's top surface.*no side stroke either: the object is "
            rf"0\.0[12]\d m tall and a side stroke needs {lowest:.3f} m \(min_side_height.*"
            rf"nor does a short top stroke of {SIDE.short_length:g} or "
            rf"{SIDE.shortest_length:g} m")) as exc:
        plan_stroke(est, QUICK, seed=0)
    assert exc.value.field == "length"


def _small_flat_topped_cone(n=12000, seed=0, top_radius=0.012, height=0.045):
    """An EstimatedCloud of a cone with 45-deg flanks at (0.5, 0), ``height`` (m) tall,
    cut flat at the top by a disc ``top_radius`` in radius: the disc is its only top,
    and the flanks are too steep for a top stroke and too flat for a side one."""
    rng = np.random.default_rng(seed)
    m = int(n * 0.85)
    z = height * (1.0 - np.sqrt(rng.uniform(0.0, 1.0, m)))      # uniform over the flank
    r = top_radius + (height - z)
    theta = rng.uniform(0.0, 2 * np.pi, m)
    flank = np.c_[0.5 + r * np.cos(theta), r * np.sin(theta), z]
    rho = top_radius * np.sqrt(rng.uniform(0.0, 1.0, n - m))
    alpha = rng.uniform(0.0, 2 * np.pi, n - m)
    disc = np.c_[0.5 + rho * np.cos(alpha), rho * np.sin(alpha), np.full(n - m, height)]
    xyz = np.vstack([flank, disc]) + rng.normal(0.0, 3e-4, (n, 3))
    return _round_object(xyz, 0.01, xyz[:, 1] > 0)


def test_a_small_flat_top_only_a_2cm_stroke_fits_on_gets_one_from_the_last_search():
    # the disc is 2.4 cm across: a 2 cm stroke with its 5 mm margins fits only near a
    # diameter, which none of the tiers' lines (lengths 2-15 cm, 1024 of them) is
    est = _small_flat_topped_cone()
    one = replace(SIDE, short_search_candidates=1)
    for seed in (0, 1):
        with pytest.raises(InputError, match="nor does a short top stroke"):
            plan_stroke(est, seed=seed, side=one)
        p = plan_stroke(est, QUICK, seed=seed)
        assert p.up @ [0.0, 0.0, 1.0] == pytest.approx(1.0)      # on the top
        assert p.length == SIDE.shortest_length                  # drawn at exactly that
        assert np.linalg.norm(p.end - p.start) == pytest.approx(p.length, abs=5e-4)
        for end in (p.start, p.end):                             # on the disc
            assert end[2] == pytest.approx(0.045, abs=0.001)
            assert np.linalg.norm(end[:2] - CUP_AXIS) <= 0.012 + 0.001
    # the random baseline searches as widely
    q = plan_random_stroke(est, QUICK, seed=0)
    assert q.length == SIDE.shortest_length


@pytest.mark.parametrize("value", [0, -5, 2.5, True, 10 ** 7])
def test_a_bad_short_search_candidates_is_named(value):
    with pytest.raises(InputError, match="short_search_candidates") as exc:
        plan_stroke(_small_flat_topped_cone(n=3000), QUICK, seed=0,
                    side=replace(SIDE, short_search_candidates=value))
    assert exc.value.field == "short_search_candidates"


def _lidless_block(height, n=12000, seed=0):
    """An EstimatedCloud of a block 8 cm (x) by 10 cm (y) at (0.5, 0), ``height`` tall,
    whose lid returned no depth (glossy black: the camera saw only its vertical walls),
    in two colours split at y = 0; before any stroke."""
    rng = np.random.default_rng(seed)
    xs, ys = (0.46, 0.54), (-0.05, 0.05)
    side = rng.integers(0, 4, n)
    u = rng.uniform(0.0, 1.0, n)
    z = rng.uniform(0.003, height, n)
    x = np.where(side < 2, np.where(side == 0, xs[0], xs[1]), xs[0] + u * (xs[1] - xs[0]))
    y = np.where(side < 2, ys[0] + u * (ys[1] - ys[0]), np.where(side == 2, ys[0], ys[1]))
    xyz = np.c_[x, y, z] + rng.normal(0.0, 3e-4, (n, 3))
    region = (np.floor((xyz[:, 0] - 0.46) / 0.02) * 100 + np.floor((xyz[:, 1] + 0.05) / 0.02) * 10
              + np.floor(xyz[:, 2] / 0.01)).astype(np.int64)
    rgb = np.where((xyz[:, 1] > 0)[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    return EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.5), np.full(n, 0.3), region,
                          np.zeros(n, bool))


def test_after_a_stroke_side_faces_compete_on_the_variance_they_remove(monkeypatch, cup):
    # of the cup's faces looking at the base, the one square to it has a line over both
    # colours, those turned side_turn either way lines removing twice the variance over
    # one colour. The first stroke prefers more colours; after it the score decides (what
    # the tiers already compete on)
    import friction_model.stroke_planning as planning

    red = np.unique(cup.region[cup.cloud.xyz[:, 2] > 0.045])
    blue = np.unique(cup.region[cup.cloud.xyz[:, 2] < 0.035])
    real = planning.propose_stroke

    def propose(estimated, face, **kw):
        p = real(estimated, face, **kw)
        if face.up is None or abs(face.up[2]) > 0.5:
            return p
        if face.up @ [-1.0, 0.0, 0.0] > 0.999:        # square to the base
            return replace(p, score=1.0, regions=(int(red[0]), int(blue[0])))
        return replace(p, score=2.0, regions=(int(red[0]), int(red[1])))

    monkeypatch.setattr(planning, "propose_stroke", propose)
    first = planning.plan_stroke(cup, QUICK, seed=0)
    assert first.score == 1.0                               # two colours first
    stroke = np.array([[first.start, first.end]])
    second = planning.plan_stroke(cup, QUICK, seed=0, strokes=stroke)
    assert second.score == 2.0                              # then the variance removed


def test_a_short_block_with_no_top_stroke_gets_a_level_side_stroke_low_on_its_wall():
    # 4 cm tall: a vertical side stroke above min_side_height does not fit (2 + 2.5 cm),
    # but a level one 2-4 cm above the table does, on the wall facing the robot
    est = _lidless_block(0.040)
    assert est.cloud.xyz[:, 2].max() < SIDE.min_side_height + SIDE.side_min_length
    with pytest.raises(InputError, match="no top surface"):
        propose_stroke(est, QUICK, seed=0)
    p = plan_stroke(est, QUICK, seed=0)
    assert p.up @ [-1.0, 0.0, 0.0] > np.cos(np.radians(SIDE.side_turn + 1))  # faces the base
    assert abs(p.up[2]) < 1e-9
    # pressed into the wall the cloud shows (the face's normal), not along the path
    np.testing.assert_allclose(proposal_press_direction(p), -p.up, atol=1e-12)
    for end in (p.start, p.end):
        assert end[0] == pytest.approx(0.46 - SIDE.side_offset, abs=0.003)   # on the wall
        assert -0.05 < end[1] < 0.05
        assert SIDE.min_side_height - 1e-9 <= end[2] <= 0.040 - SIDE.side_margin + 0.003
    assert abs(p.end[2] - p.start[2]) < 0.01                   # level: 1 cm of room
    assert np.linalg.norm(p.end - p.start) >= SIDE.side_min_length - 1e-9


def test_a_block_too_low_for_any_side_stroke_names_the_height_it_needs():
    # 2.4 cm tall: the wall's 4 mm above min_side_height leave the finger no room
    est = _lidless_block(0.024)
    lowest = SIDE.min_side_height + SIDE.side_margin
    with pytest.raises(InputError, match=(
            rf"no side stroke either: the object is 0\.02[45] m tall and a side stroke "
            rf"needs {lowest:.3f} m \(min_side_height {SIDE.min_side_height:g} m \+ "
            rf"side_margin {SIDE.side_margin:g} m")) as exc:
        plan_stroke(est, QUICK, seed=0)
    assert exc.value.field == "estimated"                     # the top's: no points


def _lying_tube(n=12000, seed=0, radius=0.02):
    """An EstimatedCloud of a tube of ``radius`` lying on the table along y at x = 0.5,
    12 cm long, its upper half seen with 1.5 mm of depth noise, one colour per 3 cm."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.0, np.pi, n)                   # from +x over the top to -x
    y = rng.uniform(-0.06, 0.06, n)
    xyz = np.c_[0.5 + radius * np.cos(a), y, radius + radius * np.sin(a)]
    xyz += rng.normal(0.0, 1.5e-3, (n, 3))
    region = np.floor((y + 0.06) / 0.03).astype(np.int64)
    rgb = np.where((region % 2 == 0)[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    return EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.5), np.full(n, 0.3), region,
                          np.zeros(n, bool))


def test_a_top_stroke_on_a_round_ridge_keeps_its_ends_where_the_finger_can_press():
    # on a lying tube the noisy fitted normals put points more than top_angle (30 deg)
    # round in its top, and a line along the ridge can end or pass 40-50 deg round,
    # where the robot refuses it (it follows max_press_tilt, 40 deg); once a stroke was
    # refused, max_end_tilt keeps the ends and midpoint within 30 deg of up as the
    # cloud's fitted plane shows it
    est = _lying_tube()
    far = [(np.array([[3.0, 3.0, 0.0], [3.0, 3.1, 0.0]]), None)]   # refused, elsewhere

    def worst_tilt(params, seed, refused=None):
        p = plan_stroke(est, params, seed=seed, refused=refused)
        assert p.up[2] == pytest.approx(1.0)
        # the tube's normal is radial: at x its tilt from up is asin((x - 0.5) / r)
        off = max(abs(q[0] - 0.5) for q in (p.start, 0.5 * (p.start + p.end), p.end))
        return np.degrees(np.arcsin(min(off / 0.02, 1.0)))

    on = [worst_tilt(QUICK, seed, far) for seed in range(6)]
    off = [worst_tilt(replace(QUICK, max_end_tilt=None), seed, far) for seed in range(6)]
    first = [worst_tilt(QUICK, seed) for seed in range(6)]
    assert max(on) <= QUICK.max_end_tilt + 4                   # the fitted plane's noise
    assert max(off) > SIDE.max_press_tilt                      # without it: refused
    assert first == off            # before any refusal the planner does not steer


def test_surface_tilt_is_the_angle_of_the_fitted_plane():
    from scipy.spatial import cKDTree

    from friction_model.stroke_geometry import surface_tilt

    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.05, 0.05, (4000, 2))
    t = np.radians(25.0)
    xyz = np.c_[xy, np.tan(t) * xy[:, 0]] + rng.normal(0.0, 3e-4, (4000, 3))
    tree = cKDTree(xyz)
    q = np.array([[0.0, 0.0, 0.0], [0.02, -0.01, np.tan(t) * 0.02], [0.3, 0.0, 0.0]])
    tilt = surface_tilt(xyz, tree, q, np.array([0.0, 0.0, 1.0]), 0.008)
    np.testing.assert_allclose(tilt[:2], 25.0, atol=2.5)
    assert np.isnan(tilt[2])                                   # no point within 8 mm
    side = surface_tilt(xyz, tree, q[:1], np.array([np.sin(t), 0.0, -np.cos(t)]), 0.008)
    assert side[0] == pytest.approx(0.0, abs=2.5)              # square to that press
