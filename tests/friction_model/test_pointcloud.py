import numpy as np
import pytest

from fgrasp_core.checks import InputError
from friction_model.estimated_cloud import EstimatedCloud
from friction_model.pointcloud import PointCloud, read_cloud


def _cloud(n=50, seed=0, views=2):
    rng = np.random.default_rng(seed)
    vp = rng.uniform(-1, 1, (views, 3))
    return PointCloud(rng.uniform(0, 0.1, (n, 3)), rng.uniform(0, 1, (n, 3)),
                      extra={"view": rng.integers(0, views, n).astype(np.int32)},
                      viewpoints=vp)


def test_viewpoints_travel_through_ply_exactly_and_viewers_see_comments(tmp_path):
    c = _cloud()
    data = c.to_ply(str(tmp_path / "c.ply"))
    header = data.split(b"end_header")[0].decode()
    assert header.count("comment viewpoint ") == 2
    back = read_cloud(str(tmp_path / "c.ply"))
    np.testing.assert_array_equal(back.viewpoints, c.viewpoints)     # repr: exact floats
    np.testing.assert_array_equal(back.extra["view"], c.extra["view"])
    assert read_cloud(PointCloud(c.xyz, c.rgb).to_ply()).viewpoints is None


def test_select_and_transform_keep_viewpoints():
    c = _cloud()
    sub = c.select(np.arange(10))
    np.testing.assert_array_equal(sub.viewpoints, c.viewpoints)
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0.5, 0.0, 0.1]
    moved = c.transformed(T)
    np.testing.assert_allclose(moved.viewpoints, c.viewpoints @ T[:3, :3].T + T[:3, 3])
    # the direction from a point to its camera turns with the cloud
    d0 = c.viewpoints[c.extra["view"]] - c.xyz
    d1 = moved.viewpoints[moved.extra["view"]] - moved.xyz
    np.testing.assert_allclose(d1, d0 @ T[:3, :3].T, atol=1e-12)


def test_estimated_cloud_keeps_the_viewpoints():
    c = _cloud()
    n = len(c)
    est = EstimatedCloud(c, np.full(n, 0.4), np.full(n, 0.01), np.zeros(n, np.int64),
                         np.zeros(n, bool))
    back = EstimatedCloud.from_ply(est.to_ply())
    np.testing.assert_array_equal(back.cloud.viewpoints, c.viewpoints)


def test_bad_viewpoints_are_named():
    c = _cloud()
    with pytest.raises(InputError, match=r"viewpoints: expected \(n, 3\) array"):
        PointCloud(c.xyz, c.rgb, viewpoints=np.zeros((2, 2)))
    with pytest.raises(InputError, match=r"viewpoints: expected \(m, 3\) camera centres with"):
        PointCloud(c.xyz, c.rgb, viewpoints=np.zeros((0, 3)))
    with pytest.raises(InputError, match=r"'view': expected integer camera indices in \[0, 1\)"):
        PointCloud(c.xyz, c.rgb, extra=dict(c.extra), viewpoints=c.viewpoints[:1])
    data = c.to_ply().replace(b"comment viewpoint ", b"comment viewpoint x", 1)
    with pytest.raises(InputError, match=r"<bytes>: bad viewpoint comment"):
        read_cloud(data)
