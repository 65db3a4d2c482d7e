"""EstimatedCloud: validation, region summary, PLY round trip."""

import numpy as np
import pytest

from fgrasp_core.ply import read_ply
from friction_model import EstimatedCloud, InputError, PointCloud, read_cloud


def _small(seed=0, n=50):
    rng = np.random.default_rng(seed)
    cloud = PointCloud(rng.uniform(-0.1, 0.1, (n, 3)), rng.uniform(0, 1, (n, 3)),
                       extra={"intensity": rng.uniform(0, 1, n)})
    return EstimatedCloud(cloud, rng.uniform(0.1, 1.0, n), rng.uniform(1e-4, 0.05, n),
                          rng.integers(0, 5, n), rng.uniform(0, 1, n) < 0.3)


def test_ply_round_trip(tmp_path):
    est = _small()
    path = str(tmp_path / "est.ply")
    data = est.to_ply(path)
    with open(path, "rb") as fh:
        assert fh.read() == data
    header = data[: data.index(b"end_header")].decode()
    for line in ("property float mu", "property float mu_var", "property int region",
                 "property uchar explored", "property uchar red"):
        assert line in header
    for src in (path, data):
        back = EstimatedCloud.from_ply(src)
        np.testing.assert_allclose(back.mu, est.mu, rtol=1e-6)
        np.testing.assert_allclose(back.mu_var, est.mu_var, rtol=1e-6)
        np.testing.assert_array_equal(back.region, est.region)
        np.testing.assert_array_equal(back.explored, est.explored)
        np.testing.assert_allclose(back.cloud.xyz, est.cloud.xyz)
        np.testing.assert_allclose(back.cloud.rgb, est.cloud.rgb, atol=0.5 / 255 + 1e-12)
        assert set(back.cloud.extra) == {"intensity"}
    # a plain cloud read sees the estimate as extra properties
    plain = read_cloud(path)
    np.testing.assert_allclose(plain.extra["mu"], est.mu, rtol=1e-6)
    np.testing.assert_allclose(plain.extra["mu_var"], est.mu_var, rtol=1e-6)
    assert read_ply(path).vertex["explored"].dtype == np.uint8


def test_from_ply_of_plain_cloud_names_missing_property():
    cloud = PointCloud(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(InputError, match="lacks vertex property mu, mu_var"):
        EstimatedCloud.from_ply(cloud.to_ply())


def test_validation():
    cloud = PointCloud(np.zeros((3, 3)), np.zeros((3, 3)))
    ok = dict(mu=np.ones(3), mu_var=np.ones(3), region=np.zeros(3, int), explored=np.ones(3))
    EstimatedCloud(cloud, **ok)
    with pytest.raises(InputError, match=r"mu: expected \(3,\)"):
        EstimatedCloud(cloud, **{**ok, "mu": np.ones(4)})
    with pytest.raises(InputError, match="friction coefficients must be >= 0"):
        EstimatedCloud(cloud, **{**ok, "mu": -np.ones(3)})
    with pytest.raises(InputError, match="variances must be >= 0"):
        EstimatedCloud(cloud, **{**ok, "mu_var": -np.ones(3)})
    with pytest.raises(InputError, match="NaN"):
        EstimatedCloud(cloud, **{**ok, "mu_var": np.array([0.1, np.nan, 0.1])})


def test_region_summary():
    xyz = np.array([[0, 0, 0], [2, 0, 0], [0, 0, 1.0], [0, 0, 3.0]])
    cloud = PointCloud(xyz, np.zeros((4, 3)))
    est = EstimatedCloud(cloud, [0.2, 0.4, 1.0, 1.0], [0.01, 0.03, 0.04, 0.0], [7, 7, 3, 3],
                         [True, False, False, False])
    s = est.region_summary()
    np.testing.assert_array_equal(s.region, [3, 7])
    np.testing.assert_array_equal(s.n_points, [2, 2])
    np.testing.assert_allclose(s.mu, [1.0, 0.3])
    np.testing.assert_allclose(s.mu_sd, [np.sqrt(0.02), np.sqrt(0.02)])
    np.testing.assert_array_equal(s.explored, [False, True])
    np.testing.assert_allclose(s.centroid, [[0, 0, 2.0], [1.0, 0, 0]])
    d = s.to_dicts()
    assert d[1] == {"region": 7, "n_points": 2, "mu": pytest.approx(0.3),
                    "mu_sd": pytest.approx(np.sqrt(0.02)), "explored": True,
                    "centroid": [1.0, 0.0, 0.0]}
    np.testing.assert_allclose(est.mu_sd, np.sqrt(est.mu_var))
