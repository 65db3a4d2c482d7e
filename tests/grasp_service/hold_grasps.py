"""Contact pairs for the hold tests: a top-down hand orientation and random nearly
antipodal grasps around it."""

import numpy as np
from scipy.spatial.transform import Rotation

# top-down, closing along world +x: x_g = y_world, y_g = x_world, z_g = -z_world
TOP_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def random_grasps(rng, b):
    """Nearly antipodal contact pairs with random tilted top-down poses."""
    p = rng.normal(scale=0.005, size=(b, 2, 3))
    p[:, 0, 0] -= 0.02
    p[:, 1, 0] += 0.02
    n = np.stack([np.array([1.0, 0, 0]) + rng.normal(scale=0.15, size=(b, 3)),
                  np.array([-1.0, 0, 0]) + rng.normal(scale=0.15, size=(b, 3))], axis=1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    R = Rotation.from_rotvec(rng.normal(scale=0.3, size=(b, 3))).as_matrix() @ TOP_DOWN
    T = np.tile(np.eye(4), (b, 1, 1))
    T[:, :3, :3] = R
    return p, n, T
