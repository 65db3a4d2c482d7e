"""Filtering: plane removal, distance crop, outliers; each returns the kept indices."""

import numpy as np
import pytest

from friction_model import (
    InputError,
    PointCloud,
    crop_distance,
    filter_cloud,
    ransac_plane,
    remove_outliers,
    remove_plane,
)


def _grey(n):
    return np.full((n, 3), 0.5)


def test_remove_plane_keeps_points_above_threshold():
    z = np.array([-0.01, 0.0, 0.005, 0.0081, 0.02, 0.3])
    xyz = np.c_[np.zeros(6), np.zeros(6), z]
    np.testing.assert_array_equal(remove_plane(xyz, distance=0.008), [3, 4, 5])
    np.testing.assert_array_equal(remove_plane(xyz), [3, 4, 5])  # default 5 mm


def test_remove_plane_unnormalised_tilted_plane():
    # plane x = 0.1 written as 2x - 0.2 = 0: "above" is x > 0.1
    xyz = np.c_[[0.0, 0.105, 0.2], np.zeros(3), np.zeros(3)]
    np.testing.assert_array_equal(remove_plane(xyz, (2.0, 0, 0, -0.2), distance=0.01), [2])


def test_ransac_finds_tilted_table_and_orients_normal_up():
    rng = np.random.default_rng(3)
    a = np.deg2rad(10.0)
    n_true = np.array([np.sin(a), 0.0, np.cos(a)])
    uv = rng.uniform(-0.4, 0.4, (4000, 2))
    e1 = np.array([np.cos(a), 0.0, -np.sin(a)])
    e2 = np.array([0.0, 1.0, 0.0])
    table = uv[:, :1] * e1 + uv[:, 1:] * e2 + rng.normal(0, 0.001, (4000, 1)) * n_true
    obj = rng.uniform(-0.05, 0.05, (800, 3)) + 0.1 * n_true
    xyz = np.vstack([table, obj])
    p = ransac_plane(xyz, distance=0.004, seed=1)
    assert np.degrees(np.arccos(p[:3] @ n_true)) < 2.0
    assert abs(p[3]) < 0.005
    res = filter_cloud(PointCloud(xyz, _grey(len(xyz))), plane="ransac", outlier_k=0)
    kept = np.isin(np.arange(len(xyz)), res.index)
    assert kept[4000:].mean() > 0.9
    assert kept[:4000].mean() < 0.01
    # the same seed gives the same plane
    np.testing.assert_array_equal(p, ransac_plane(xyz, distance=0.004, seed=1))


def test_crop_distance_is_a_ball():
    xyz = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0], [0.5, 0.5, 0.5]])
    np.testing.assert_array_equal(crop_distance(xyz, max_distance=1.0), [0, 1, 3])
    np.testing.assert_array_equal(crop_distance(xyz, max_distance=0.2, origin=(1, 1, 0)), [2])
    with pytest.raises(InputError, match="max_distance must be > 0"):
        crop_distance(xyz, max_distance=0.0)


def test_remove_outliers_drops_isolated_points_only():
    rng = np.random.default_rng(0)
    dense = rng.uniform(0, 0.1, (3000, 3))
    stray = rng.uniform(0.3, 1.0, (20, 3))
    kept = remove_outliers(np.vstack([dense, stray]), k=16, std_ratio=2.5)
    assert not np.isin(np.arange(3000, 3020), kept).any()
    assert np.isin(np.arange(3000), kept).mean() > 0.99


def test_outlier_grid_mode_agrees_with_per_point():
    rng = np.random.default_rng(4)
    surf = np.c_[rng.uniform(-0.1, 0.1, (40000, 2)), 0.05 + rng.normal(0, 0.0015, 40000)]
    stray = rng.uniform(-0.3, 0.3, (30, 3)) + [0, 0, 0.4]
    xyz = np.vstack([surf, stray])
    exact = remove_outliers(xyz)
    grid = remove_outliers(xyz, voxel=0.002)
    assert not np.isin(np.arange(40000, 40030), grid).any()
    assert np.isin(np.arange(40000), grid).mean() > 0.99
    agree = np.isin(np.arange(len(xyz)), exact) == np.isin(np.arange(len(xyz)), grid)
    assert agree.mean() > 0.99


def test_filter_cloud_counts_add_up():
    rng = np.random.default_rng(1)
    table = np.c_[rng.uniform(-0.3, 0.3, (2000, 2)), rng.normal(0, 0.002, 2000)]
    obj = np.c_[rng.uniform(-0.05, 0.05, (1500, 2)), rng.uniform(0.02, 0.1, 1500)]
    far = np.c_[rng.uniform(-1, 1, (100, 2)), np.full(100, 3.0)]
    xyz = np.vstack([table, obj, far])
    res = filter_cloud(PointCloud(xyz, _grey(len(xyz))))
    assert res.dropped["plane"] == 2000 - (table[:, 2] > 0.005).sum()
    assert res.dropped["distance"] == 100
    assert sum(res.dropped.values()) + len(res.index) == len(xyz)
    assert np.all(np.diff(res.index) > 0)
    np.testing.assert_array_equal(res.plane, [0, 0, 1, 0])
    assert res.index.dtype == np.int64


def test_filter_cloud_errors():
    rng = np.random.default_rng(2)
    flat = PointCloud(np.c_[rng.uniform(-0.2, 0.2, (500, 2)), np.zeros(500)], _grey(500))
    with pytest.raises(InputError, match="no points left after support-plane removal"):
        filter_cloud(flat)
    far = PointCloud(np.c_[rng.uniform(-0.2, 0.2, (500, 2)), np.full(500, 5.0)], _grey(500))
    with pytest.raises(InputError, match="no points left after distance crop"):
        filter_cloud(far)
    with pytest.raises(InputError, match="'ransac' or None"):
        filter_cloud(far, plane="table")
    with pytest.raises(InputError, match="normal .* is zero"):
        filter_cloud(far, plane=(0, 0, 0, 1))
    with pytest.raises(InputError, match="plane_distance must be >= 0"):
        filter_cloud(far, plane_distance=-0.01)
    with pytest.raises(InputError, match="outlier_std > 0"):
        filter_cloud(far, outlier_std=0.0)
    with pytest.raises(InputError, match="cloud: has no points"):
        filter_cloud(PointCloud(np.zeros((0, 3)), np.zeros((0, 3))))
    # skipping the plane keeps the table
    assert len(filter_cloud(flat, plane=None, outlier_k=0).index) == 500
