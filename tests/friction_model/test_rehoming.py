"""Tests of the re-homing of a starved colour's samples (friction_model.rehoming): a
stroke along a narrow blue strip whose supervoxels are the red ones beside it."""

import numpy as np
import pytest

from friction_model import EstimatedCloud, HapticTrace, InputError, PointCloud
from friction_model.association import associate
from friction_model.color_classes import color_classes
from friction_model.params import ASSOCIATION, SPATIAL
from friction_model.rehoming import rehome_starved
from friction_model.spatial import spatial_update

Z = 0.05
RED, BLUE = (0.8, 0.1, 0.1), (0.1, 0.1, 0.8)
EDGES = (-0.06, -0.034, -0.014, 0.006, 0.026, 0.046, 0.066)


def _plate(strip_shade: float = 1.0):
    """Red for y < 0, blue for y >= 0; the regions are y-bands cut at ``EDGES`` and
    x < 0 / x >= 0, so the band [-0.014, 0.006) holds 14 mm of red and 6 mm of blue
    (its colour times ``strip_shade``: in shade)."""
    g = np.arange(-0.06, 0.06 + 1e-9, 0.002)
    x, y = np.meshgrid(g, g[g < 0.066])
    xyz = np.c_[x.ravel(), y.ravel(), np.full(x.size, Z)]
    blue = xyz[:, 1] >= 0
    rgb = np.where(blue[:, None], BLUE, RED)
    rgb[blue & (xyz[:, 1] < EDGES[3])] *= strip_shade
    region = np.searchsorted(EDGES, xyz[:, 1], side="right") * 2 + (xyz[:, 0] >= 0)
    n = len(xyz)
    return PointCloud(xyz, rgb, np.tile([0.0, 0.0, 1.0], (n, 1))), region, blue


def _stroke(y: float, mu: float, x0: float = -0.04, x1: float = 0.04, k: int = 40):
    x = np.linspace(x0, x1, k)
    return np.c_[x, np.full(k, y), np.full(k, Z)], np.full(k, mu * 5.0), np.full(k, 5.0)


def _trace(blue_mu: float, blue_samples: int = 40) -> HapticTrace:
    """A stroke over red far from the edge (mu 0.3) and one along the blue strip, 3 mm
    from the edge and 3 mm from the blue regions, reading ``blue_mu``."""
    parts = [_stroke(-0.045, 0.3), _stroke(0.003, blue_mu, k=blue_samples)]
    xyz = np.vstack([p[0] for p in parts])
    ft = np.concatenate([p[1] for p in parts])
    fn = np.concatenate([p[2] for p in parts])
    return HapticTrace(xyz, ft, fn, np.arange(len(xyz)) * 0.01)


def _classes(cloud, region):
    _, ridx = np.unique(region, return_inverse=True)
    return color_classes(cloud.rgb, region)[ridx.ravel()]


KW = {"min_samples": SPATIAL.min_class_samples, "distinct_mu": 0.1,
      "chroma_tolerance": SPATIAL.rehome_chroma_tolerance,
      "max_shift": ASSOCIATION.edge_radius}


def _kept(cloud, trace, point_class):
    return associate(trace, cloud.xyz, cloud.rgb, edge_radius=ASSOCIATION.edge_radius,
                     point_class=point_class, readmit_below=SPATIAL.min_class_samples)


def test_the_strips_samples_lie_in_red_regions_and_are_all_set_aside():
    cloud, region, blue = _plate()
    cls = _classes(cloud, region)
    red_class = cls[~blue & (cloud.xyz[:, 1] < -0.02)][0]
    blue_class = cls[cloud.xyz[:, 1] > 0.01][0]
    assert red_class != blue_class
    strip = blue & (cloud.xyz[:, 1] < 0.006)
    assert np.all(cls[strip] == red_class)          # the strip's regions are red's
    a = _kept(cloud, _trace(0.9), cls)
    assert np.all(cls[a.point_index] == red_class)  # nothing kept or re-admitted for blue
    assert a.dropped_edge == 40
    assert len(a.set_aside) == 40                    # kept for re-homing, in trace order
    np.testing.assert_array_equal(a.set_aside.sample_index, np.arange(40, 80))
    np.testing.assert_allclose(a.set_aside.mu, 0.9)


def test_a_starved_colour_gets_its_samples_moved_onto_its_own_regions():
    cloud, region, blue = _plate()
    cls = _classes(cloud, region)
    trace = _trace(0.9)
    a = _kept(cloud, trace, cls)
    b = rehome_starved(cloud.xyz, cloud.rgb, a, cls, **KW)
    new = slice(len(a), None)
    assert len(b) == len(a) + 40
    np.testing.assert_array_equal(b.point_index[: len(a)], a.point_index)
    blue_class = cls[cloud.xyz[:, 1] > 0.01][0]
    assert np.all(cls[b.point_index[new]] == blue_class)
    # the nearest point of a blue region: the first row of the band at y = 0.006
    np.testing.assert_allclose(cloud.xyz[b.point_index[new], 1], 0.006, atol=1e-9)
    np.testing.assert_allclose(b.mu[new], 0.9)
    assert b.readmitted is not None
    assert b.readmitted[new].all()
    assert b.dropped_edge == a.dropped_edge - 40
    assert len(b.set_aside) == 0


def test_the_spatial_model_learns_the_strips_friction_instead_of_the_prior():
    cloud, region, blue = _plate()
    n = len(cloud)
    explored = cloud.xyz[:, 1] < EDGES[1]            # the regions the red stroke ran over
    est = EstimatedCloud(cloud, np.full(n, 0.5), np.full(n, 0.2 ** 2), region, explored)
    far_blue = cloud.xyz[:, 1] > 0.03
    on = spatial_update(est, _trace(0.9))
    off = spatial_update(est, _trace(0.9), rehome_starved=False)
    # off: blue is a colour no stroke touched, at the unexplained SD and half-way to the
    # prior; on: it has the strip's reading and a smaller SD
    assert np.all(np.sqrt(off.mu_var[far_blue]) >= SPATIAL.unexplained_sd - 1e-9)
    assert np.median(on.mu[far_blue]) > 0.8
    assert np.median(np.sqrt(on.mu_var[far_blue])) < SPATIAL.unexplained_sd
    assert abs(np.median(off.mu[far_blue]) - 0.9) > 0.2
    # red is unchanged by it
    red = cloud.xyz[:, 1] < -0.02
    np.testing.assert_allclose(on.mu[red], off.mu[red])


def test_a_strip_in_shade_has_its_colour_by_chromaticity():
    # the strip at 0.6 of the blue's brightness: 0.33 from it in RGB, past the edge jump,
    # the same chromaticity
    cloud, region, _ = _plate(strip_shade=0.6)
    assert np.linalg.norm(np.subtract(BLUE, np.multiply(BLUE, 0.6))) > \
        ASSOCIATION.edge_color_jump
    cls = _classes(cloud, region)
    trace = _trace(0.9)
    a = _kept(cloud, trace, cls)
    b = rehome_starved(cloud.xyz, cloud.rgb, a, cls, **KW)
    assert len(b) == len(a) + 40
    np.testing.assert_allclose(cloud.xyz[b.point_index[len(a):], 1], 0.006, atol=1e-9)


def test_samples_that_read_like_the_touched_colour_are_not_moved():
    cloud, region, _ = _plate()
    cls = _classes(cloud, region)
    trace = _trace(0.35)               # within 0.1 of the red stroke's 0.3
    a = _kept(cloud, trace, cls)
    assert rehome_starved(cloud.xyz, cloud.rgb, a, cls, **KW) is a


def test_too_few_samples_or_too_far_from_the_colour_are_not_moved():
    cloud, region, _ = _plate()
    cls = _classes(cloud, region)
    few = _trace(0.9, blue_samples=SPATIAL.min_class_samples - 1)
    a = _kept(cloud, few, cls)
    assert rehome_starved(cloud.xyz, cloud.rgb, a, cls, **KW) is a
    trace = _trace(0.9)
    a = _kept(cloud, trace, cls)
    # the blue regions start 3 mm from the strip's samples
    assert rehome_starved(cloud.xyz, cloud.rgb, a, cls,
                          **{**KW, "max_shift": 0.002}) is a


def test_bad_point_classes_and_settings_are_named():
    cloud, region, _ = _plate()
    cls = _classes(cloud, region)
    trace = _trace(0.9)
    a = _kept(cloud, trace, cls)
    with pytest.raises(InputError, match="point_class must be"):
        rehome_starved(cloud.xyz, cloud.rgb, a, cls[:-1], **KW)
    n = len(cloud)
    est = EstimatedCloud(cloud, np.full(n, 0.5), np.full(n, 0.04), region, np.zeros(n, bool))
    with pytest.raises(InputError, match="rehome_starved must be True or False"):
        spatial_update(est, trace, rehome_starved="yes")
    with pytest.raises(InputError, match="rehome_distinct_mu must be a finite number"):
        spatial_update(est, trace, rehome_distinct_mu=-0.1)
