"""How the hand is held on a side face: the touching point, the pitch, the table clearance."""

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError
from robot_bridge.sim.exploration import TIP_OFFSET
from robot_bridge.sim.stroke_posture import (
    TABLE_CLEARANCE,
    _rotvec,
    _side_rotation,
    fingertip_contact,
    is_side_face,
    stroke_posture,
)

N = np.array([-1.0, 0.0, 0.0])      # a face looking back at the robot


def test_rotation_vector_matches_scipy_including_half_turns():
    mats = list(Rotation.random(300, random_state=4).as_matrix())
    mats += [Rotation.from_rotvec(v).as_matrix() for v in
             ([math.pi, 0, 0], [0, math.pi / 2 ** 0.5, math.pi / 2 ** 0.5], [0, 0, 1e-12])]
    for R in mats:
        assert np.allclose(Rotation.from_rotvec(_rotvec(R)).as_matrix(), R, atol=1e-7)


def test_side_faces_are_within_45_degrees_of_horizontal():
    assert is_side_face(N)
    assert is_side_face([0.0, 0.7, 0.69])
    assert not is_side_face([0.0, 0.0, 1.0])
    assert not is_side_face([0.0, 0.6, 0.8])


def test_the_touching_point_moves_from_the_flat_tip_to_its_rim_with_the_pitch():
    for pitch, want_x, want_z in ((0.0, 0.0, TIP_OFFSET), (20.0, 0.0055, TIP_OFFSET),
                                  (50.0, 0.0088, TIP_OFFSET - 0.0032)):
        R = _side_rotation(N, pitch, 1.0)
        assert abs(R[:, 1] @ [0, 0, 1]) < 1e-12          # closing axis horizontal
        c = fingertip_contact(R, N, TIP_OFFSET)
        assert abs(abs(c[0]) - want_x) < 1e-9
        assert abs(c[2] - want_z) < 1e-9
        # the touching point is the one farthest along the press
        world = R @ c
        assert world @ -N >= (R @ np.array([0.0, 0.0, TIP_OFFSET])) @ -N - 1e-12


@pytest.fixture(scope="module")
def mug_file(tmp_path_factory):
    """An 8 cm mug (48 facets): glaze, a silicone sleeve from 2 to 5 cm."""
    d = tmp_path_factory.mktemp("mug")
    tube = {"type": "tube", "outer_radius": 0.04, "inner_radius": 0.035, "segments": 48}
    doc = {"format": "fgrasp-object/1", "name": "mug8", "rest": {"xy": [0.5, 0.0]},
           "parts": [
               {"name": "glaze", "rgb": [0.9, 0.9, 0.85], "mu": 0.15, "mu_source": "test",
                "mass": 0.3, "shapes": [
                    {**tube, "length": 0.02, "position": [0, 0, 0.01]},
                    {**tube, "length": 0.03, "position": [0, 0, 0.065]},
                    {"type": "cylinder", "radius": 0.035, "length": 0.005,
                     "position": [0, 0, 0.0025]}]},
               {"name": "sleeve", "rgb": [0.8, 0.2, 0.2], "mu": 0.9, "mu_source": "test",
                "mass": 0.02, "shapes": [{**tube, "length": 0.03, "position": [0, 0, 0.035]}]}]}
    path = d / "mug8.json"
    path.write_text(json.dumps(doc))
    return str(path)


@pytest.mark.slow
def test_a_horizontal_stroke_2_cm_up_an_8_cm_mug_has_a_posture(mug_file):
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(mug_file) as mug:
        p = stroke_posture(mug.panda, [0.46, -0.008, 0.02], [0.46, 0.008, 0.02], N,
                           standoff=0.015, tip_offset=TIP_OFFSET)
    assert p.side
    assert 0 < p.pitch <= 50
    assert p.clearance >= TABLE_CLEARANCE
    assert abs(p.R[:, 1] @ [0, 0, 1]) < 1e-9              # closing axis horizontal
    assert p.R[:, 2] @ -N > 0.6                            # fingers towards the face


@pytest.mark.slow
def test_a_vertical_stroke_down_to_2_cm_on_an_8_cm_mug_reads_the_sleeve(mug_file):
    from friction_model.haptics import friction_samples
    from robot_bridge.objects import true_friction
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(mug_file, seed=1) as mug:
        pose = mug.object_pose()
        trace = mug.explore([0.46, 0.0, 0.05], [0.46, 0.0, 0.02], press_direction=-N)
        mu, keep = friction_samples(trace)
        truth = true_friction(mug.spec, trace.contact_xyz[keep], world_from_object=pose)
    sleeve = truth == 0.9
    assert sleeve.sum() > 40
    assert abs(np.median(mu[sleeve]) - 0.9) < 0.05
    assert trace.contact_xyz[:, 2].min() < 0.023          # ran down to 2 cm


@pytest.mark.slow
def test_a_stroke_below_what_the_arm_reaches_names_the_part_and_a_height(mug_file):
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(mug_file) as mug, pytest.raises(
            InputError, match=r"at 0\.012 m above the table: the arm's panda_\w+ would "
                              r"(come within|reach) \d+ mm .* lowest path height that works "
                              r"here is 0\.0[12]\d m"):
        mug.explore([0.46, 0.0, 0.05], [0.46, 0.0, 0.012], press_direction=-N)


@pytest.mark.slow
def test_the_planner_proposes_a_low_side_stroke_on_a_mug_with_no_flat_top(mug_file):
    from friction_model.active import prior_cloud, propose_stroke
    from robot_bridge.active import _on_faces
    from robot_bridge.objects.strokes import LEVEL_HAND_HEIGHT, MIN_SIDE_HEIGHT
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(mug_file, seed=0) as mug:
        cloud = mug.capture(3)
    p = _on_faces(propose_stroke, prior_cloud(cloud), seed=0)
    assert abs(p.up[2]) < 0.2                              # a side face, pressed sideways
    low = min(p.start[2], p.end[2])
    assert MIN_SIDE_HEIGHT - 1e-9 <= low < LEVEL_HAND_HEIGHT   # below the level hand
    assert max(p.start[2], p.end[2]) > 0.05 > low              # across the sleeve's edge


@pytest.mark.slow
def test_the_planner_keeps_the_hand_level_when_a_lower_stroke_crosses_no_more_colours():
    """The library mug's band is 5.5-8.5 cm up: a stroke from 5.7 cm crosses glaze, band
    and glaze as one from 2 cm does, so the level hand's is proposed (the pitched rim's
    2-10 cm stroke read the upper glaze 15 % low)."""
    from friction_model.active import prior_cloud, propose_stroke
    from robot_bridge.active import _on_faces
    from robot_bridge.objects.strokes import LEVEL_HAND_HEIGHT
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend("yellow_mug", seed=0) as mug:
        cloud = mug.capture(3)
    p = _on_faces(propose_stroke, prior_cloud(cloud), seed=0)
    assert abs(p.up[2]) < 0.2
    assert min(p.start[2], p.end[2]) >= LEVEL_HAND_HEIGHT - 1e-9
    assert max(p.start[2], p.end[2]) > 0.09                # over the band onto the glaze
