"""The simulator's pose conversions are scipy's, bit for bit (robot_bridge.sim.quaternions):
the fast path must not change a single simulated outcome."""

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robot_bridge.sim.quaternions import matrix_from_quat, quat_from_matrix
from robot_bridge.sim.scene import pose_from_pb, pose_to_pb


def _bits(values) -> bytes:
    return np.asarray(values, dtype=np.float64).tobytes()      # -0.0 and 0.0 differ here


def _signed_permutations():
    """The 24 right-handed signed permutation matrices: ties in the diagonal, zeros."""
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[np.arange(3), perm] = signs
            if np.linalg.det(M) > 0:
                yield M


def test_matrix_to_quaternion_is_scipys_bit_for_bit():
    mats = [*Rotation.random(5000, random_state=3).as_matrix(), *_signed_permutations()]
    # near the 180-degree turns every branch of Markley's method is taken
    mats += [Rotation.from_rotvec(np.pi * (1 - 1e-9) * a).as_matrix() for a in np.eye(3)]
    for R in mats:
        assert _bits(quat_from_matrix(R)) == _bits(Rotation.from_matrix(R).as_quat()), R
    branches = {int(np.argmax([*np.diag(R), np.trace(R)])) for R in mats}
    assert branches == {0, 1, 2, 3}


def test_quaternion_to_matrix_is_scipys_bit_for_bit():
    qs = [*np.random.default_rng(4).normal(size=(5000, 4)), [0.0, 0.0, 0.0, 1.0],
          [0.0, 0.0, 0.0, -2.5], [1e-150, 0.0, 0.0, 1e-150]]
    for q in qs:
        ref = Rotation.from_quat(np.asarray(q, dtype=np.float64)).as_matrix()
        assert _bits(matrix_from_quat(q)) == _bits(ref), q


def test_what_is_not_a_rotation_gets_scipys_answer_or_error():
    # 1e-9 off orthogonal: scipy orthogonalises it first, and so does the conversion
    R = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix() + 1e-9
    assert _bits(quat_from_matrix(R)) == _bits(Rotation.from_matrix(R).as_quat())
    with pytest.raises(ValueError, match="determinant"):
        quat_from_matrix(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="zero norm"):
        matrix_from_quat([0.0, 0.0, 0.0, 0.0])


def test_pybullet_pose_round_trip():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.1, 2.0, -0.4]).as_matrix()
    T[:3, 3] = [0.5, -0.1, 0.2]
    pos, q = pose_to_pb(T)
    assert all(isinstance(v, float) for v in [*pos, *q])
    np.testing.assert_allclose(pose_from_pb(pos, q), T, atol=1e-15)
