import numpy as np
import pytest

from fgrasp_core.checks import InputError
from meshing import nearest_transfer
from meshing.transfer import nearest_index


def _brute(query, xyz):
    d2 = ((query[:, None, :] - xyz[None, :, :]) ** 2).sum(axis=2)
    return d2.argmin(axis=1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_brute_force_nearest(seed):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-0.05, 0.05, (400, 3))
    query = rng.uniform(-0.06, 0.06, (300, 3))
    mu = rng.uniform(0, 1.5, 400)
    out = nearest_transfer(query, xyz, mu)
    np.testing.assert_array_equal(out, mu[_brute(query, xyz)])
    idx, dist = nearest_index(query, xyz)
    np.testing.assert_array_equal(idx, _brute(query, xyz))
    np.testing.assert_allclose(dist, np.linalg.norm(query - xyz[idx], axis=1))


def test_multi_column_values_travel_together():
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 0.1, (50, 3))
    vals = np.column_stack([np.arange(50.0), np.arange(50.0) ** 2])
    out = nearest_transfer(xyz + 1e-6, xyz, vals)      # each query next to its own point
    np.testing.assert_array_equal(out, vals)
    assert out.shape == (50, 2)
    np.testing.assert_array_equal(out[:, 1], out[:, 0] ** 2)


def test_output_values_are_copies_of_input_values():
    rng = np.random.default_rng(4)
    xyz = rng.uniform(0, 0.1, (200, 3))
    mu = rng.choice([0.2, 1.0], 200)
    out = nearest_transfer(rng.uniform(0, 0.1, (1000, 3)), xyz, mu)
    assert set(np.unique(out)) <= {0.2, 1.0}


def test_no_faces_gives_empty_result():
    out = nearest_transfer(np.zeros((0, 3)), np.zeros((5, 3)), np.ones(5))
    assert out.shape == (0,)


def test_bad_input_is_named():
    xyz = np.zeros((5, 3))
    with pytest.raises(InputError, match=r"values: expected \(5,\) array, got \(4,\)"):
        nearest_transfer(np.zeros((2, 3)), xyz, np.ones(4))
    with pytest.raises(InputError, match=r"values: expected \(n,\) or \(n, k\) array"):
        nearest_transfer(np.zeros((2, 3)), xyz, np.ones((5, 2, 2)))
    with pytest.raises(InputError, match=r"xyz: is empty"):
        nearest_transfer(np.zeros((2, 3)), np.zeros((0, 3)), np.ones(0))
    with pytest.raises(InputError, match=r"face_centroids: expected \(n, 3\) array"):
        nearest_transfer(np.zeros((2, 2)), xyz, np.ones(5))
    with pytest.raises(InputError, match=r"values: 1 entries are NaN"):
        nearest_transfer(np.zeros((2, 3)), xyz, np.array([1, 2, np.nan, 4, 5.0]))
