"""Grasps placed by hand for the simulator tests."""

import numpy as np

from grasp_service.grasp import Grasp


def top_grasp(x, y, z, width=0.07) -> Grasp:
    """A grasp at (x, y, z) m approaching straight down (-z), closing along world y."""
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[-1, 0, 0], [0, 1, 0], [0, 0, -1]])
    T[:3, 3] = [x, y, z]
    return Grasp(T, width, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2), np.zeros(2),
                 0.0, "test")
