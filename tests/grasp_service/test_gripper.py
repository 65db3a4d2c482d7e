import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from grasp_service.gripper import GripperCollisionChecker, PandaHand


def test_hand_boxes_follow_the_opening():
    hand = PandaHand()
    centers, half = hand.boxes(np.array([0.02, 0.08]))
    # inner faces of the fingers sit at +/- opening / 2
    np.testing.assert_allclose(centers[:, 3, 1] - half[3, 1], [0.01, 0.04])
    np.testing.assert_allclose(centers[:, 2, 1] + half[2, 1], [-0.01, -0.04])
    # the palm lies behind (-z) the fingers
    assert centers[0, 0, 2] + half[0, 2] <= centers[0, 2, 2] - half[2, 2] + 1e-12


def test_collision_against_a_box():
    hand = PandaHand()
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    checker = GripperCollisionChecker(box.vertices, box.faces, hand)
    T = np.tile(np.eye(4), (4, 1, 1))
    T[1, 2, 3] = 0.5            # far away: free
    T[2, 1, 3] = 0.02 + 0.005   # a finger inside the box wall
    T[3, 2, 3] = 0.06           # pushed 6 cm along the approach: the palm hits the box
    hits = checker.in_collision(T, np.full(4, 0.06))
    # pose 0: the 5.4 cm fingers straddle the 4 cm box with 1 cm to spare each side
    assert hits.tolist() == [False, False, True, True]
    # closing the fingers onto the box (opening narrower than it) collides
    assert checker.in_collision(T[:1], np.array([0.03]))[0]


def test_lowest_point_of_a_top_down_hand():
    hand = PandaHand()
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach straight down
    T[2, 3] = 0.1
    low = hand.lowest_point(T[None], np.array([0.05]))[0]
    assert abs(low - (0.1 - hand.finger_offset())) < 1e-12


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"max_width": 0.0}, "max_width"), ({"max_width": 80.0}, "max_width"),
    ({"min_width": 0.09}, "min_width"), ({"clearance": -0.01}, "clearance"),
    ({"palm_margin": -0.001}, "palm_margin"), ({"palm_margin": 6.0}, "palm_margin"),
    ({"palm_margin": float("nan")}, "palm_margin"),
])
def test_hand_dimensions_out_of_range(kwargs, match):
    with pytest.raises(InputError, match=match):
        PandaHand(**kwargs)


def test_the_approach_path_is_checked_not_only_the_pose():
    hand = PandaHand()
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    checker = GripperCollisionChecker(box.vertices, box.faces, hand)
    T = np.eye(4)
    # gripper +z (approach) along world +x, its wrist 3 cm past the box: free where it
    # stands ...
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    T[0, 3] = 0.02 + 0.03 - hand.wrist_z + hand.wrist_size[2] / 2
    still = PandaHand(approach_distance=0.0)
    assert not GripperCollisionChecker(box.vertices, box.faces, still).in_collision(
        T[None], np.array([0.03]))[0]
    # ... but it came in through the box
    assert checker.in_collision(T[None], np.array([0.03]))[0]


@pytest.mark.parametrize("margin", [0.002, 0.006, 0.01])
def test_palm_margin_is_the_palm_faces_clearance_along_the_approach(margin):
    # A 4 cm cube, the hand coming straight down the z axis onto its top: pose z is the
    # grasp centre, the palm's face 39 mm above it. Clearance = face height - cube top.
    hand = PandaHand(palm_margin=margin)
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    checker = GripperCollisionChecker(box.vertices, box.faces, hand)
    clearances = np.array([0.5, 1.5, 3.0, 5.0, 7.0, 9.0, 11.0, 20.0]) * 1e-3
    T = np.tile(np.eye(4), (len(clearances), 1, 1))
    T[:, :3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:, 2, 3] = 0.02 + clearances + hand.palm_face_z      # palm_face_z < 0
    assert not checker.in_collision(T, np.full(len(T), 0.06)).any()
    np.testing.assert_array_equal(checker.palm_too_close(T), clearances < margin)


def test_no_palm_margin_never_rejects():
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    checker = GripperCollisionChecker(box.vertices, box.faces, PandaHand(palm_margin=0.0))
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 0.02 + 1e-4 + checker.hand.palm_face_z
    assert not checker.palm_too_close(T[None])[0]
    with pytest.raises(InputError, match="poses"):
        checker.palm_too_close(np.eye(4))
