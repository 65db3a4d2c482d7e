"""Grasps in other toolkits' shapes: moveit_msgs/Grasp JSON and graspnetAPI's 17-column rows."""

from __future__ import annotations

import numpy as np

from .grasp import Grasp, pose_to_msg
from .gripper import PANDA_MAX_WIDTH

__all__ = ["to_moveit", "to_graspnet", "GRASPNET_HEIGHT", "GRASPNET_DEPTH"]

#: graspnetAPI's finger height and depth (m) for the Panda hand.
GRASPNET_HEIGHT = 0.02
GRASPNET_DEPTH = 0.02
_PANDA_FINGER_JOINTS = ["panda_finger_joint1", "panda_finger_joint2"]


def _vector3(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def to_moveit(grasps: list[Grasp], *, frame_id: str = "world", approach_distance: float = 0.10,
              retreat_distance: float = 0.10, max_contact_force: float = 20.0) -> list[dict]:
    """Return moveit_msgs/Grasp-shaped dicts (JSON-ready), best first.

    ``grasp_pose`` is the gripper frame of this project (Panda TCP midway
    between the pads, +z approach); a MoveIt setup planning for
    ``panda_hand`` must offset it by the hand-to-TCP transform (0.1034 m
    along z). The approach is along the gripper's +z, the retreat straight up
    (world +z). Finger postures are the per-finger joint positions (half the width).
    """
    out = []
    for i, g in enumerate(grasps):
        pose = pose_to_msg(g.pose)
        px, py, pz = pose["position"]
        qx, qy, qz, qw = pose["orientation"]
        open_half = PANDA_MAX_WIDTH / 2
        closed_half = max(0.0, g.width / 2)
        out.append({
            "id": f"grasp_{i}",
            "pre_grasp_posture": {"joint_names": _PANDA_FINGER_JOINTS,
                                  "points": [{"positions": [open_half, open_half]}]},
            "grasp_posture": {"joint_names": _PANDA_FINGER_JOINTS,
                              "points": [{"positions": [closed_half, closed_half],
                                          "effort": [max_contact_force / 2] * 2}]},
            "grasp_pose": {"header": {"frame_id": frame_id},
                           "pose": {"position": {"x": px, "y": py, "z": pz},
                                    "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}},
            "grasp_quality": float(g.quality),
            "pre_grasp_approach": {
                "direction": {"header": {"frame_id": frame_id},
                              "vector": _vector3(g.pose[:3, 2])},
                "desired_distance": approach_distance, "min_distance": approach_distance / 2},
            "post_grasp_retreat": {
                "direction": {"header": {"frame_id": frame_id},
                              "vector": {"x": 0.0, "y": 0.0, "z": 1.0}},
                "desired_distance": retreat_distance, "min_distance": retreat_distance / 2},
            "max_contact_force": max_contact_force,
            "allowed_touch_objects": [],
        })
    return out


def to_graspnet(grasps: list[Grasp], *, object_id: int = -1) -> np.ndarray:
    """Return graspnetAPI ``GraspGroup`` rows ``(n, 17)``.

    Columns: ``[score, width, height, depth, R (9, row-major), t (3), object_id]``.
    graspnet's gripper frame approaches along ``R[:, 0]`` and closes along
    ``R[:, 1]``; ours approaches along +z and closes along +y, so
    ``R_graspnet = [z, y, -x]`` (right-handed). ``t`` is the grasp centre.
    """
    rows = np.zeros((len(grasps), 17))
    for i, g in enumerate(grasps):
        R = g.pose[:3, :3]
        R_gn = np.column_stack([R[:, 2], R[:, 1], -R[:, 0]])
        rows[i, 0] = g.quality
        rows[i, 1] = g.width
        rows[i, 2] = GRASPNET_HEIGHT
        rows[i, 3] = GRASPNET_DEPTH
        rows[i, 4:13] = R_gn.reshape(-1)
        rows[i, 13:16] = g.pose[:3, 3]
        rows[i, 16] = object_id
    return rows
