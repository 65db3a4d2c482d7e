"""The planner's hand model (grasp_service.gripper.PandaHand) against the simulated Panda's.

The planner checks a grasp for collisions with boxes; the simulator collides
the convex hulls of the URDF's hand and finger meshes. Every point of those
hulls must lie inside the boxes (a hand part the planner does not know about
lands on the object: a palm modelled 5 mm too far back put it on cup rims),
and the boxes must not stand much beyond the hulls where the hand meets the
object (the palm's face, the fingertips, the fingers' inner faces).
"""

import numpy as np
import pytest

from grasp_service.gripper import LEGACY_HAND, PandaHand

pb = pytest.importorskip("pybullet")

# Sub-millimetre slack for the meshes' own rounding.
_TOL = 2.5e-4


def _hull_points(opening: float) -> dict[int, np.ndarray]:
    """Return {link: (n, 3) collision-mesh vertices in the grasp-target frame} of the
    URDF Panda's hand (8) and fingers (9, 10) at ``opening`` m."""
    import pybullet_data
    import trimesh

    from robot_bridge.sim.panda import GRIPPER_LINK, HAND_LINK

    cid = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        robot = pb.loadURDF("franka_panda/panda.urdf", useFixedBase=True, physicsClientId=cid)
        for j in (9, 10):
            pb.resetJointState(robot, j, opening / 2, physicsClientId=cid)

        def frame(pos, quat):
            T = np.eye(4)
            T[:3, :3] = np.reshape(pb.getMatrixFromQuaternion(quat), (3, 3))
            T[:3, 3] = pos
            return T

        g = pb.getLinkState(robot, GRIPPER_LINK, computeForwardKinematics=True,
                            physicsClientId=cid)
        G = frame(g[4], g[5])
        out = {}
        for link in (HAND_LINK, 9, 10):
            (shape,) = pb.getCollisionShapeData(robot, link, physicsClientId=cid)
            assert shape[2] == pb.GEOM_MESH
            st = pb.getLinkState(robot, link, computeForwardKinematics=True,
                                 physicsClientId=cid)
            # a collision shape's frame is given relative to the link's inertial frame
            T = frame(st[0], st[1]) @ frame(shape[5], shape[6])
            v = trimesh.load(shape[4].decode(), force="mesh").vertices * np.asarray(shape[3])
            world = v @ T[:3, :3].T + T[:3, 3]
            out[link] = (world - G[:3, 3]) @ G[:3, :3]
        return out
    finally:
        pb.disconnect(cid)


def _inside_any_box(points: np.ndarray, centers: np.ndarray, half: np.ndarray) -> np.ndarray:
    inside = np.abs(points[:, None, :] - centers[None]) <= half[None] + _TOL
    return inside.all(axis=2).any(axis=1)


@pytest.mark.parametrize("opening", [0.0, 0.04, 0.08])
def test_the_boxes_contain_the_simulated_hand(opening):
    hand = PandaHand()
    centers, half = hand.boxes(np.array([opening]))
    for link, pts in _hull_points(opening).items():
        outside = ~_inside_any_box(pts, centers[0], half)
        assert not outside.any(), (
            f"link {link}: {outside.sum()} collision-mesh points outside the planner's "
            f"boxes, e.g. {np.round(pts[outside][:3] * 1000, 1).tolist()} mm")


def test_the_boxes_fit_where_the_hand_meets_the_object():
    hand = PandaHand()
    opening = 0.06
    hulls = _hull_points(opening)
    centers, half = hand.boxes(np.array([opening]))
    palm_face = centers[0, 0, 2] + half[0, 2]
    # the palm's face is the hand body's point nearest the object (largest z) ...
    assert abs(palm_face - hulls[8][:, 2].max()) < 1e-3
    # ... the fingertips end where the fingers do ...
    tip = centers[0, 2, 2] + half[2, 2]
    assert abs(tip - max(hulls[9][:, 2].max(), hulls[10][:, 2].max())) < 1e-3
    # ... and the fingers' inner faces lie at +/- opening / 2
    assert abs(np.abs(hulls[9][:, 1]).min() - opening / 2) < 5e-4
    assert abs(np.abs(hulls[10][:, 1]).min() - opening / 2) < 5e-4


def test_the_first_releases_palm_stood_too_far_back():
    # the first release's model: the palm's face 44 mm behind the grasp centre
    centers, half = LEGACY_HAND.boxes(np.array([0.06]))
    hulls = _hull_points(0.06)
    assert not _inside_any_box(hulls[8], centers[0], half).all()
    assert hulls[8][:, 2].max() - (centers[0, 0, 2] + half[0, 2]) > 0.004
