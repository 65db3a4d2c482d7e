"""Association of haptic samples to cloud points, with rejections counted."""

import numpy as np
import pytest

from friction_model import HapticTrace, InputError, associate


def _grid():
    g = np.arange(0, 0.1, 0.005)
    x, y = np.meshgrid(g, g, indexing="ij")
    return np.c_[x.ravel(), y.ravel(), np.full(x.size, 0.05)]


def _trace(xyz, fn=5.0, ft=2.0):
    k = len(xyz)
    return HapticTrace(xyz, np.full(k, ft), np.broadcast_to(fn, (k,)), np.arange(k) * 0.01)


def test_nearest_point_and_counts():
    cloud = _grid()
    contacts = np.array([[0.0101, 0.0199, 0.051], [0.05, 0.05, 0.05], [0.05, 0.05, 0.2],
                         [0.02, 0.02, 0.05]])
    fn = np.array([5.0, 5.0, 5.0, 0.1])
    a = associate(_trace(contacts, fn=fn), cloud, max_distance=0.01)
    want = [np.argmin(((cloud - c) ** 2).sum(1)) for c in contacts[:2]]
    np.testing.assert_array_equal(a.point_index, want)
    np.testing.assert_array_equal(a.sample_index, [0, 1])
    np.testing.assert_allclose(a.mu, [0.4, 0.4])
    assert a.dropped_far == 1
    assert a.dropped_low_force == 1
    assert a.n_samples == 4
    assert len(a) == 2
    assert (a.distance <= 0.01).all()


def test_no_usable_sample():
    with pytest.raises(InputError, match="no usable sample: all 3 samples have"):
        associate(_trace(_grid()[:3], fn=0.2), _grid())
    with pytest.raises(InputError, match="has no samples"):
        associate(_trace(np.zeros((0, 3))), _grid())


def test_trace_far_from_cloud():
    cloud = _grid()
    with pytest.raises(InputError, match="robot base frame, in metres") as exc:
        associate(_trace(cloud[:50] + [0.5, 0.0, 0.0]), cloud)
    assert exc.value.code == "units"
    with pytest.raises(InputError, match="millimetres"):
        associate(_trace(cloud[:50] * 1000.0), cloud)


def test_edge_samples_set_aside():
    cloud = _grid()
    rgb = np.where(cloud[:, :1] < 0.05, [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    line = np.c_[np.linspace(0.0, 0.095, 40), np.full(40, 0.05), np.full(40, 0.05)]
    tr = _trace(line)
    plain = associate(tr, cloud, rgb)
    assert plain.dropped_edge == 0
    a = associate(tr, cloud, rgb, edge_radius=0.006)
    x = line[a.sample_index, 0]
    # samples within ~6 mm of the edge at x = 0.0475 are set aside, the rest kept
    assert (np.abs(x - 0.0475) > 0.004).all()
    assert a.dropped_edge == 40 - len(a)
    assert 2 <= a.dropped_edge <= 8
    # a finely textured surface (every sample near an edge) keeps everything
    checker = np.where(((cloud[:, 0] / 0.005).round() % 2)[:, None] == 0, [0.9] * 3, [0.1] * 3)
    assert associate(tr, cloud, checker, edge_radius=0.006).dropped_edge == 0


def test_force_transients_dropped_and_counted():
    cloud = _grid()
    contacts = cloud[:20]
    fn = np.full(20, 5.0)
    fn[[3, 4]] = [22.0, 1.0]     # impact spike, lift-off over a step
    fn[7] = 0.2                  # below the absolute threshold
    a = associate(_trace(contacts, fn=fn), cloud, force_ratio=2.0)
    assert a.dropped_transient == 2
    assert a.dropped_low_force == 1
    assert not np.isin([3, 4, 7], a.sample_index).any()
    assert len(a) == 17
    b = associate(_trace(contacts, fn=fn), cloud)  # default: keep them
    assert b.dropped_transient == 0
    assert len(b) == 19


def test_implausible_friction_dropped_or_refused():
    cloud = _grid()
    ft = np.full(20, 2.0)
    ft[[2, 9]] = 40.0                     # mu = 8: a snag or a glitch
    tr = HapticTrace(cloud[:20], ft, np.full(20, 5.0), np.arange(20) * 0.01)
    a = associate(tr, cloud, max_mu=3.0)
    assert a.dropped_implausible == 2
    assert a.dropped_low_force == 0
    assert not np.isin([2, 9], a.sample_index).any()
    # tangential force in the wrong unit (mN): every ratio is absurd
    mn = HapticTrace(cloud[:20], np.full(20, 2000.0), np.full(20, 5.0), np.arange(20) * 0.01)
    with pytest.raises(InputError, match="are f_tangential and f_normal both in newtons"):
        associate(mn, cloud, max_mu=3.0)
