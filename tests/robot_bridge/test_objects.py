"""The object library: loading, ground truth, strokes."""

import json

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from robot_bridge.objects import (
    check_stroke,
    choose_stroke,
    hand_placed_stroke,
    list_objects,
    load_object,
    part_index,
    raycast,
    sample_surface,
    true_friction,
)


def test_fifteen_objects_load_with_sources():
    names = list_objects()
    assert len(names) == 15
    for n in names:
        o = load_object(n)
        assert o.parts
        assert all(p.mu_source for p in o.parts)
        assert np.all(o.mu > 0)
        assert o.mass > 0
        assert abs(o.world_from_object()[2, 3] + o.bounds()[0, 2]) < 1e-12


def test_true_friction_matches_sampled_parts():
    for n in ("yellow_mug", "brush", "cork_trivet"):
        o = load_object(n)
        pts, _, part = sample_surface(o, 2000, seed=3)
        T = o.world_from_object()
        world = pts @ T[:3, :3].T + T[:3, 3]
        assert np.array_equal(true_friction(o, world, world_from_object=T), o.mu[part])


def test_true_friction_far_points_are_nan():
    o = load_object("book")
    mu = true_friction(o, [[0, 0, 0.5], [0, 0, 0.033]], max_distance=0.01)
    assert np.isnan(mu[0])
    assert mu[1] == pytest.approx(0.3)
    assert part_index(o, [[0, 0, 0.5]], max_distance=0.01)[0] == -1


def test_raycast_analytic_hits():
    o = load_object("yellow_mug")
    t, part = raycast(o, [[0, -0.2, 0.07], [0, -0.2, 0.1], [0, -0.2, 0.3]],
                      [[0, 1, 0]] * 3)
    assert t[0] == pytest.approx(0.2 - 0.033)    # the band, flush with the wall
    assert t[1] == pytest.approx(0.2 - 0.033)    # glaze above the band
    # a ray along the seam between two boxes still hits
    t_seam, _ = raycast(o, [[0, -0.2, 0.055]], [[0, 1, 0]])
    assert t_seam[0] == pytest.approx(0.2 - 0.033)
    names = [o.parts[i].name for i in part[:2]]
    assert names == ["rubber_band", "body"]
    assert part[2] == -1
    assert np.isinf(t[2])


def test_same_colour_different_friction_and_many_colours_one_friction():
    trivet = load_object("cork_trivet")
    assert np.abs(trivet.parts[0].rgb - trivet.parts[1].rgb).max() < 0.06
    assert trivet.parts[0].mu >= 2 * trivet.parts[1].mu
    blocks = load_object("toy_blocks")
    assert len({tuple(p.rgb) for p in blocks.parts}) == 6
    assert len(set(blocks.mu)) == 1


def test_unknown_object_and_bad_file(tmp_path):
    with pytest.raises(InputError, match="unknown object 'teapot'.*yellow_mug"):
        load_object("teapot")
    bad = json.loads(load_object("book").source and open(load_object("book").source).read())
    bad["parts"][0]["mu"] = -1
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(bad))
    with pytest.raises(InputError, match=r"parts\[0\]\.mu: must be > 0"):
        load_object(str(f))
    del bad["parts"][0]["mu_source"]
    bad["parts"][0]["mu"] = 0.3
    f.write_text(json.dumps(bad))
    with pytest.raises(InputError, match="mu_source"):
        load_object(str(f))
    f.write_text("{")
    with pytest.raises(InputError, match="not valid JSON"):
        load_object(str(f))


def test_choose_stroke_crosses_materials():
    for n, want in (("sandpaper_board", {"sandpaper", "red_paper"}),
                    ("yellow_mug", {"body", "rubber_band"})):
        o = load_object(n)
        s, e = choose_stroke(o)
        chk = check_stroke(o, s, e)
        assert want <= {o.parts[i].name for i in chk.part if i >= 0}
        assert chk.on_object == 1.0


def test_hand_placed_stroke_presses_into_the_face_under_it():
    # the board's stroke runs on its top face: straight down; the mug's down its side:
    # horizontal, into the side (towards the mug's axis)
    s, e, press = hand_placed_stroke("sandpaper_board")
    np.testing.assert_allclose(press, [0.0, 0.0, -1.0], atol=1e-6)
    mug = load_object("yellow_mug")
    T = mug.world_from_object()
    s, e, press = hand_placed_stroke(mug, T)
    np.testing.assert_array_equal((s, e), choose_stroke(mug, T))
    assert abs(press[2]) < 0.05
    assert np.linalg.norm(press) == pytest.approx(1.0)
    to_axis = T[:2, 3] - s[:2]
    assert press[:2] @ to_axis / np.linalg.norm(to_axis) > 0.95
    np.testing.assert_allclose(press, -check_stroke(mug, s, e, T).normal)


def test_stroke_that_misses_is_refused():
    o = load_object("book")
    with pytest.raises(InputError, match="misses the object"):
        check_stroke(o, [0.9, 0.3, 0.03], [0.9, 0.4, 0.03])
    with pytest.raises(InputError, match="length"):
        check_stroke(o, [0.5, 0.0, 0.033], [0.5, 0.0, 0.033])


def _mug_side(deg: float, z: float = 0.07) -> np.ndarray:
    """A point on the library mug's outer wall (radius 3.3 cm, at (0.5, 0)), ``deg``
    round from the side facing the robot's base."""
    a = np.radians(deg)
    return np.array([0.5 - 0.033 * np.cos(a), 0.033 * np.sin(a), z])


def test_a_chord_round_a_curved_side_is_made_when_pressed_within_the_tilt_limit():
    from robot_bridge.objects.strokes import MAX_PRESS_TILT

    mug = load_object("yellow_mug")
    start, end = _mug_side(-24.0), _mug_side(24.0)       # on facets 60 deg apart (12-gon)
    with pytest.raises(InputError, match="ends differ by more than 30"):
        check_stroke(mug, start, end)                     # no press: one face only
    c = check_stroke(mug, start, end, press_direction=[1.0, 0.0, 0.0])
    assert np.allclose(c.normal, [-1.0, 0.0, 0.0])        # the press, not the model
    assert MAX_PRESS_TILT < 45.0
    with pytest.raises(InputError, match=r"tilted 60 deg from the press direction; a "
                                         r"finger pressing along it follows at most 40"):
        check_stroke(mug, _mug_side(-52.0), _mug_side(52.0), press_direction=[1.0, 0, 0])
