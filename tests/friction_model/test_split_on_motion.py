"""Tests of the force split about the finger's own motion
(friction_model.haptics.split_on_motion)."""

import math

import numpy as np
import pytest

from friction_model import InputError
from friction_model.association import associate
from friction_model.haptics import HapticTrace, concatenate_traces, split_on_motion

DOWN = np.array([0.0, 0.0, -1.0])


def _slide(mu, normal, direction, *, n=40, step=0.001, f_n=5.0, origin=(0.5, 0.0, 0.05),
           noise=0.0, seed=0):
    """A trace of a finger sliding ``n`` samples ``step`` m apart along ``direction``
    (in the face's plane) on a face of outward ``normal``, pressed straight down: the
    measured force is the face's reaction ``f_n`` along the normal plus friction ``mu
    f_n`` against the motion; the trace's own split is the press split."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    v = np.asarray(direction, float) - (np.dot(direction, normal)) * normal
    v /= np.linalg.norm(v)
    rng = np.random.default_rng(seed)
    xyz = np.asarray(origin) + np.arange(n)[:, None] * step * v
    xyz = xyz + rng.normal(0.0, noise, xyz.shape)
    force = np.tile(f_n * normal - mu * f_n * v, (n, 1))
    fn = force @ -DOWN
    ft = np.linalg.norm(force - fn[:, None] * -DOWN, axis=1)
    return HapticTrace(xyz, ft, fn, np.arange(n) * 0.01, force, np.tile(DOWN, (n, 1)))


@pytest.mark.parametrize(("tilt_along", "tilt_across"),
                         [(20.0, 0.0), (-15.0, 0.0), (0.0, 25.0), (10.0, 30.0)])
def test_a_tilted_face_reads_its_friction_where_the_press_split_does_not(tilt_along,
                                                                        tilt_across):
    a, b = math.radians(tilt_along), math.radians(tilt_across)
    # the face's normal tilted about y (along the path x) and about x (across it)
    normal = np.array([-math.sin(a), -math.sin(b) * math.cos(a), math.cos(a) * math.cos(b)])
    tr = _slide(0.4, normal, [1.0, 0.0, 0.0])
    press_mu = tr.f_tangential / tr.f_normal
    assert np.all(np.abs(press_mu - 0.4) > 0.05)              # the press split is off
    out = split_on_motion(tr)
    np.testing.assert_allclose(out.f_tangential / out.f_normal, 0.4, rtol=1e-9)
    np.testing.assert_allclose(out.f_normal, 5.0, rtol=1e-9)
    np.testing.assert_array_equal(out.contact_xyz, tr.contact_xyz)  # nothing else moves
    np.testing.assert_array_equal(out.force, tr.force)


def test_a_finger_moving_square_to_the_press_keeps_the_press_split():
    tr = _slide(0.7, [0.0, 0.0, 1.0], [0.6, 0.8, 0.0])
    out = split_on_motion(tr)
    np.testing.assert_allclose(out.f_tangential, tr.f_tangential, rtol=1e-9)
    np.testing.assert_allclose(out.f_normal, tr.f_normal, rtol=1e-9)


def test_depth_jitter_of_the_path_averages_out_over_the_window():
    normal = np.array([-math.sin(0.3), 0.0, math.cos(0.3)])
    tr = _slide(0.5, normal, [1.0, 0.0, 0.0], n=80, noise=1e-4)
    mu = split_on_motion(tr, window=0.004)
    m = mu.f_tangential / mu.f_normal
    assert np.median(m) == pytest.approx(0.5, abs=0.02)
    # one sample apart, the same jitter turns the direction further
    one = split_on_motion(tr, window=0.0011)
    assert np.abs(one.f_tangential / one.f_normal - 0.5).mean() > np.abs(m - 0.5).mean()


def test_strokes_of_a_concatenated_trace_each_take_their_own_direction():
    up_ramp = _slide(0.3, [-math.sin(0.35), 0.0, math.cos(0.35)], [1.0, 0.0, 0.0])
    # the second stroke runs back the other way, 5 cm off, on a face tilted across
    back = _slide(0.9, [0.0, math.sin(0.4), math.cos(0.4)], [-1.0, 0.0, 0.0],
                  origin=(0.56, 0.05, 0.05))
    out = split_on_motion(concatenate_traces([up_ramp, back]))
    mu = out.f_tangential / out.f_normal
    np.testing.assert_allclose(mu[:40], 0.3, rtol=1e-9)
    np.testing.assert_allclose(mu[40:], 0.9, rtol=1e-9)


def test_without_force_or_motion_the_trace_is_kept():
    tr = _slide(0.4, [-0.3, 0.0, 1.0], [1.0, 0.0, 0.0])
    bare = HapticTrace(tr.contact_xyz, tr.f_tangential, tr.f_normal, tr.t)
    assert split_on_motion(bare) is bare
    still = HapticTrace(np.tile(tr.contact_xyz[:1], (5, 1)), tr.f_tangential[:5],
                        tr.f_normal[:5], tr.t[:5], tr.force[:5], tr.press[:5])
    out = split_on_motion(still)
    np.testing.assert_array_equal(out.f_tangential, still.f_tangential)
    one = HapticTrace(tr.contact_xyz[:1], tr.f_tangential[:1], tr.f_normal[:1], tr.t[:1],
                      tr.force[:1], tr.press[:1])
    assert split_on_motion(one) is one


@pytest.mark.parametrize("window", [0.0, -0.004, float("nan"), float("inf"), "4 mm", True,
                                    None])
def test_a_bad_window_is_named(window):
    tr = _slide(0.4, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    with pytest.raises(InputError, match="motion_window") as exc:
        split_on_motion(tr, window=window)
    assert exc.value.field == "motion_window"


def test_the_association_reads_a_ramp_by_the_motion_split_unless_told_not_to():
    normal = np.array([-math.sin(0.35), 0.0, math.cos(0.35)])
    tr = _slide(0.3, normal, [1.0, 0.0, 0.0])
    xyz = tr.contact_xyz + np.array([0.0, 0.0, -0.001])      # the face under the path
    rgb = np.full((len(xyz), 3), 0.5)
    on = associate(tr, xyz, rgb, locate=False)
    off = associate(tr, xyz, rgb, locate=False, split_motion=False)
    np.testing.assert_allclose(on.mu, 0.3, rtol=1e-9)
    assert np.all(off.mu > 0.5)                                # tan(atan(0.3) + 20 deg)
