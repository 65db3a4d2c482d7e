"""Rotation matrix <-> xyzw quaternion of one pose, for the simulator's pybullet calls.

The simulator converts a pose at every physics step (the stroke's IK target, the wrist
sensor's hand frame, forward kinematics), about 10^5 times in a study. scipy's
``Rotation`` takes 40-120 us per single conversion (array checks, dispatch); these take
about 5 us with plain floats. They are scipy's arithmetic, operation for operation
(Markley's method for matrix -> quaternion, then normalised; the normalised quaternion's
products for quaternion -> matrix), so the results are bit for bit scipy's
(``tests/robot_bridge/test_quaternions.py`` checks it), and the simulation's outcomes do not
change. A matrix that is not a rotation to 1e-13 (scipy orthogonalises it first) or
left-handed (scipy raises) goes to scipy itself.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quat_from_matrix", "matrix_from_quat"]

#: Largest deviation of ``R R^T`` from the identity this module converts itself; scipy
#: orthogonalises a matrix only past 1e-12, so below this both take the same path.
_ORTHOGONAL_TOL = 1e-13


def quat_from_matrix(R) -> list[float]:
    """Return the unit xyzw quaternion of the (3, 3) rotation matrix ``R`` (a list of 4
    floats), as ``scipy.spatial.transform.Rotation.from_matrix(R).as_quat()``."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(R, dtype=np.float64).tolist()
    gram = (m00 * m00 + m01 * m01 + m02 * m02 - 1.0, m10 * m10 + m11 * m11 + m12 * m12 - 1.0,
            m20 * m20 + m21 * m21 + m22 * m22 - 1.0, m00 * m10 + m01 * m11 + m02 * m12,
            m00 * m20 + m01 * m21 + m02 * m22, m10 * m20 + m11 * m21 + m12 * m22)
    det = (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
           + m02 * (m10 * m21 - m11 * m20))
    if max(map(abs, gram)) > _ORTHOGONAL_TOL or not det > 0.0:
        from scipy.spatial.transform import Rotation

        return list(map(float, Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()))
    m = ((m00, m01, m02), (m10, m11, m12), (m20, m21, m22))
    trace = m00 + m11 + m22
    # the largest of the diagonal and the trace picks the stable formula (first on ties)
    choice, largest = 0, m00
    if m11 > largest:
        choice, largest = 1, m11
    if m22 > largest:
        choice, largest = 2, m22
    if trace > largest:
        choice = 3
    q = [0.0, 0.0, 0.0, 0.0]
    if choice != 3:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q[i] = 1 - trace + 2 * m[i][i]
        q[j] = m[j][i] + m[i][j]
        q[k] = m[k][i] + m[i][k]
        q[3] = m[k][j] - m[j][k]
    else:
        q[0] = m[2][1] - m[1][2]
        q[1] = m[0][2] - m[2][0]
        q[2] = m[1][0] - m[0][1]
        q[3] = 1 + trace
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm]


def matrix_from_quat(q_xyzw) -> list[list[float]]:
    """Return the (3, 3) rotation matrix (nested lists) of the xyzw quaternion ``q_xyzw``
    (normalised first), as ``Rotation.from_quat(q_xyzw).as_matrix()``."""
    x, y, z, w = (float(v) for v in q_xyzw)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0.0 or not math.isfinite(norm):
        from scipy.spatial.transform import Rotation  # raises on a zero quaternion

        return Rotation.from_quat(np.asarray(q_xyzw, dtype=np.float64)).as_matrix().tolist()
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return [[x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
            [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
            [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2]]
