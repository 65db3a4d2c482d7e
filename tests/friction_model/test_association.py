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


def _tilted_plane(deg: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """Points of a plane through the origin tilted ``deg`` about y, and its normal."""
    a = np.radians(deg)
    n = np.array([np.sin(a), 0.0, np.cos(a)])
    u = np.array([np.cos(a), 0.0, -np.sin(a)])
    v = np.array([0.0, 1.0, 0.0])
    st = rng.uniform(-0.03, 0.03, (3000, 2))
    return st[:, :1] * u + st[:, 1:] * v + rng.normal(0, 2e-4, (3000, 1)) * n, n


def _trace_on(n: np.ndarray, mu: float, press, k: int = 20) -> HapticTrace:
    """A trace sliding along the plane's tangent ``t`` (x-ward), normal load 5 N."""
    t = np.cross([0.0, 1.0, 0.0], n)                       # tangent in the x-z plane
    f = 5.0 * n - mu * 5.0 * t                             # friction opposes the motion
    force = np.tile(f, (k, 1))
    xyz = np.linspace(-0.01, 0.01, k)[:, None] * t
    p = -np.asarray(press, float)
    fn = force @ p
    ft = np.linalg.norm(force - fn[:, None] * p, axis=1)
    return HapticTrace(xyz, ft, fn, np.arange(k) * 0.01, force)


def test_force_split_about_the_clouds_normal_recovers_mu_on_a_tilted_face():
    from friction_model.haptics import friction_samples, split_on_surface

    rng = np.random.default_rng(3)
    xyz, n = _tilted_plane(25.0, rng)
    trace = _trace_on(n, 0.3, [0.0, 0.0, -1.0])            # pressed straight down
    assert abs(np.median(friction_samples(trace)[0]) - 0.3) > 0.1   # about the press
    split = split_on_surface(trace, xyz, [0.0, 0.0, -1.0])
    assert np.allclose(friction_samples(split)[0], 0.3, atol=0.02)
    assert np.allclose(split.f_normal, 5.0, atol=0.1)
    # the JSON form keeps the force
    assert np.allclose(HapticTrace.from_dict(split.to_dict()).force, split.force)


def test_force_split_keeps_the_press_on_a_flat_face_and_without_force():
    from friction_model.haptics import split_on_surface

    rng = np.random.default_rng(4)
    xyz, n = _tilted_plane(3.0, rng)                       # within noise of the press
    trace = _trace_on(n, 0.5, [0.0, 0.0, -1.0])
    assert split_on_surface(trace, xyz, [0.0, 0.0, -1.0]) is trace
    bare = HapticTrace(trace.contact_xyz, trace.f_tangential, trace.f_normal, trace.t)
    xyz25, _ = _tilted_plane(25.0, rng)
    assert split_on_surface(bare, xyz25, [0.0, 0.0, -1.0]) is bare
    far = HapticTrace(trace.contact_xyz + [0.0, 0.0, 0.05], trace.f_tangential,
                      trace.f_normal, trace.t, trace.force)
    assert split_on_surface(far, xyz25, [0.0, 0.0, -1.0]) is far     # no point within 1 cm
    with pytest.raises(InputError, match="force"):
        HapticTrace(trace.contact_xyz, trace.f_tangential, trace.f_normal, trace.t,
                    np.zeros((3, 3)))


def _red_blue(cloud):
    """Red for x < 5 cm, blue beyond; the edge lies between x = 4.5 and 5 cm."""
    blue = cloud[:, 0] >= 0.0499
    return np.where(blue[:, None], [0.1, 0.1, 0.8], [0.8, 0.1, 0.1]), blue.astype(np.int64)


def test_a_starved_colour_gets_its_set_aside_samples_back():
    cloud = _grid()
    rgb, cls = _red_blue(cloud)
    far_red = cloud[np.isclose(cloud[:, 0], 0.02)][:12]     # 25 mm from the edge
    near_red = cloud[np.isclose(cloud[:, 0], 0.045)][:6]    # 5 mm: within the edge radius
    near_blue = cloud[np.isclose(cloud[:, 0], 0.05)][:8]    # 5 mm on the other side
    tr = _trace(np.r_[far_red, near_red, near_blue])
    plain = associate(tr, cloud, rgb, edge_radius=0.008)
    assert plain.readmitted is None
    assert plain.n_readmitted == 0
    assert plain.dropped_edge == 14                           # blue keeps nothing
    assert (cls[plain.point_index] == 0).all()
    a = associate(tr, cloud, rgb, edge_radius=0.008, point_class=cls, readmit_below=5,
                  readmit_edge_radius=0.004)
    # blue's 8 come back (no red point within 4 mm); red's 6 stay aside, red kept 12
    np.testing.assert_array_equal(a.sample_index, np.r_[0:12, 18:26])
    np.testing.assert_array_equal(a.readmitted, np.arange(20) >= 12)
    assert a.n_readmitted == 8
    assert a.dropped_edge == 6
    # a milder test that still sees the edge (6 mm > 5 mm) gives nothing back
    b = associate(tr, cloud, rgb, edge_radius=0.008, point_class=cls, readmit_below=5,
                  readmit_edge_radius=0.006)
    assert b.n_readmitted == 0
    assert b.dropped_edge == 14
    # nor when the samples would not bring the class to readmit_below
    c = associate(tr, cloud, rgb, edge_radius=0.008, point_class=cls, readmit_below=9,
                  readmit_edge_radius=0.004)
    assert c.n_readmitted == 0
    # readmit_below 0: nothing asked, nothing marked
    assert associate(tr, cloud, rgb, edge_radius=0.008, point_class=cls).readmitted is None


def test_readmission_parameters_are_checked():
    cloud = _grid()
    rgb, cls = _red_blue(cloud)
    tr = _trace(cloud[:5])
    for kw, field, match in (
            ({"readmit_below": -1}, "readmit_below", "readmit_below must be an int >= 0"),
            ({"readmit_below": 2.5}, "readmit_below", "readmit_below must be an int >= 0"),
            ({"readmit_edge_radius": 0.008}, "readmit_edge_radius",
             r"readmit_edge_radius must be a number of m in \[0, edge_radius 0.008\)"),
            ({"readmit_edge_radius": -0.001}, "readmit_edge_radius", "readmit_edge_radius"),
            ({"point_class": cls[:-1]}, "point_class",
             r"point_class must be \(400,\) ints, one per cloud point"),
            ({"point_class": cls.astype(float)}, "point_class", "point_class must be")):
        with pytest.raises(InputError, match=match) as info:
            associate(tr, cloud, rgb, edge_radius=0.008, **{"point_class": cls,
                                                            "readmit_below": 5, **kw})
        assert info.value.field == field
