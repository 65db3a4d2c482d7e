"""Contacts located along the fingertip's ridge on the cloud, and the force split there.

Analytic scenes: a flat fingertip ridge (29 mm across the path, pressed straight
down) sliding along +x over planes of known friction and tilt, with the force a
Coulomb contact on the plane would give. The old reading (the recorded ridge
centre, the force split about the press) is checked to be wrong by a margin the
new one is within, so each test fails on the old code.
"""

import math

import numpy as np
import pytest

import friction_model.contact as contact
from fgrasp_core.checks import InputError
from friction_model.association import associate
from friction_model.contact import can_locate, clear_located, locate_contacts
from friction_model.haptics import HapticTrace, concatenate_traces, friction_samples, read_trace

HALF = 0.0145   # half the ridge (m)


def _plane(normal, rng, n=6000, size=0.06, noise=0.0005):
    """Points of the plane through the origin with unit ``normal``, ~1 mm spacing."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.cross(normal, [0.0, 1.0, 0.0] if abs(normal[1]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    uv = rng.uniform(-size, size, (n, 2))
    return uv[:, :1] * a + uv[:, 1:] * b + rng.normal(0.0, noise, (n, 1)) * normal


def _stroke(touch, normal, mu, fn=5.0, slide=(1.0, 0.0, 0.0), ridge=(0.0, HALF, 0.0),
            recorded=None):
    """A trace whose samples touch at ``touch`` (k, 3) on a face of outward ``normal``
    with Coulomb friction ``mu``, the finger pressing down and sliding along ``slide``."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    s = np.asarray(slide, float)
    s = s - (s @ normal) * normal
    s /= np.linalg.norm(s)
    k = len(touch)
    force = np.tile(fn * normal - mu * fn * s, (k, 1))     # on the finger: friction opposes
    press = np.tile([0.0, 0.0, -1.0], (k, 1))
    up = np.array([0.0, 0.0, 1.0])
    f_n = force @ up
    f_t = np.linalg.norm(force - np.outer(f_n, up), axis=1)
    xyz = touch if recorded is None else recorded
    return HapticTrace(xyz, f_t, f_n, np.arange(k) * 0.01, force, press,
                       np.tile(ridge, (k, 1)))


def _on_plane(normal, x, y):
    """Points (k, 3) of the plane through the origin at ``x, y``."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    return np.column_stack([x, y, -(n[0] * x + n[1] * y) / n[2]])


@pytest.mark.parametrize(("tilt_deg", "mu"), [(12.0, 0.3), (-12.0, 0.3), (15.0, 0.8), (-10.0, 1.1)])
def test_tilt_in_the_sliding_plane_is_read_with_the_cloud_normal(tilt_deg, mu):
    """The face leans along the path: the flat tip touches with its rim across the whole
    ridge, and the press split reads tan(atan(mu) +- tilt); the cloud-normal split reads mu."""
    rng = np.random.default_rng(1)
    t = math.radians(tilt_deg)
    normal = np.array([-math.sin(t), 0.0, math.cos(t)])
    pts = _plane(normal, rng)
    x = np.linspace(-0.02, 0.02, 30)
    touch = _on_plane(normal, x, np.zeros_like(x))
    trace = _stroke(touch, normal, mu)
    old, _ = friction_samples(trace)
    expected_old = math.tan(math.atan(mu) + t)     # uphill when the face leans to -x
    assert np.median(old) == pytest.approx(expected_old, abs=0.02)
    assert abs(np.median(old) - mu) > 0.1
    fit = locate_contacts(trace, pts, split_on_normal=True)
    new, _ = friction_samples(fit.trace)
    assert np.median(new) == pytest.approx(mu, abs=0.03)
    assert np.all(np.abs(new - mu) < 0.04 * (1 + mu**2))    # ~1.3 deg of fitted normal
    assert fit.resplit.all()
    assert np.nanmedian(fit.tilt) == pytest.approx(abs(tilt_deg), abs=1.5)
    # the default reading splits about the finger's motion, which follows the face
    # (friction_model.params: split_on_motion; contact_resplit is off)
    assoc = associate(trace, pts)
    assert assoc.n_resplit == 0
    assert np.median(assoc.mu) == pytest.approx(mu, abs=1e-6)
    pressed = associate(trace, pts, split_motion=False)
    assert np.median(pressed.mu) == pytest.approx(expected_old, abs=0.02)
    split = associate(fit.trace, pts, locate=False)
    assert np.median(split.mu) == pytest.approx(mu, abs=0.03)


def test_flat_face_keeps_the_press_split_and_the_point():
    """Square to the press, the cloud's noisy normal is not believed (under min_angle) and
    the contact stays where it was recorded: nothing changes."""
    rng = np.random.default_rng(2)
    pts = _plane([0.0, 0.0, 1.0], rng)
    x = np.linspace(-0.02, 0.02, 20)
    touch = _on_plane([0, 0, 1], x, np.zeros_like(x))
    trace = _stroke(touch, [0, 0, 1], 0.5)
    fit = locate_contacts(trace, pts, split_on_normal=True)
    assert not fit.resplit.any()
    assert np.max(fit.moved) < 0.004
    np.testing.assert_allclose(friction_samples(fit.trace)[0], 0.5, atol=1e-9)


def test_tilt_across_the_path_moves_the_contact_to_the_ridges_upper_end():
    """The face leans across the path by 10 deg: the ridge touches with its upper end,
    14.5 mm from the recorded centre. Two materials meet along the path 8 mm beside
    the recorded centre: the old association gives every sample to the lower one, the
    located contacts to the one touched."""
    rng = np.random.default_rng(3)
    t = math.radians(10.0)
    normal = np.array([0.0, -math.sin(t), math.cos(t)])     # rises towards +y
    pts = _plane(normal, rng)
    x = np.linspace(-0.02, 0.02, 25)
    centre = _on_plane(normal, x, np.zeros_like(x))
    touch = centre + np.array([0.0, HALF, 0.0]) + np.array([0.0, 0.0, HALF * math.tan(t)])
    trace = _stroke(touch, normal, 0.6, recorded=centre)
    fit = locate_contacts(trace, pts, split_on_normal=True)
    np.testing.assert_allclose(fit.trace.contact_xyz[:, 1], HALF, atol=0.003)
    side_b = pts[:, 1] > 0.008                   # material B, beside the centre's A
    assert np.all(side_b[associate(trace, pts).point_index])
    assert not np.any(side_b[associate(trace, pts, locate=False).point_index])
    # the tilt across the path does not change the ratio much (the friction is along
    # the path), but the located normal's split is exact
    np.testing.assert_allclose(friction_samples(fit.trace)[0], 0.6, atol=0.04)


def test_convex_cylinder_contact_is_where_the_face_is_square_to_the_press():
    """A cylinder (r 3 cm) along the path, the ridge centred 8 mm off its crest: the flat
    tip touches the crest, where the face's normal is the press, so the contact moves to
    the crest and the press split stands (a curved face the press split reads right)."""
    rng = np.random.default_rng(4)
    r = 0.03
    th = rng.uniform(-1.2, 1.2, 8000)
    xx = rng.uniform(-0.05, 0.05, 8000)
    pts = np.column_stack([xx, r * np.sin(th), r * np.cos(th) - r])
    x = np.linspace(-0.02, 0.02, 20)
    crest = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    trace = _stroke(crest, [0, 0, 1], 0.4, recorded=crest + np.array([0.0, 0.008, 0.0]))
    fit = locate_contacts(trace, pts)
    assert np.all(np.abs(fit.trace.contact_xyz[:, 1]) < 0.003)
    np.testing.assert_allclose(friction_samples(fit.trace)[0], 0.4, atol=0.04)


def _fields(fit):
    return (fit.trace.contact_xyz, fit.trace.f_normal, fit.trace.f_tangential, fit.tilt,
            fit.resplit, fit.mixed, fit.moved)


def test_a_sample_is_located_once_per_cloud_and_the_answer_is_the_same(monkeypatch):
    """A plane leaning 12 deg along the path, two colours meeting beside it, one stroke
    then a second: the second call locates only the new stroke's samples; the answer
    equals locating every sample; a cloud with one point moved, other colours or other
    parameters is located again."""
    rng = np.random.default_rng(5)
    normal = np.array([math.sin(math.radians(12.0)), 0.0, math.cos(math.radians(12.0))])
    pts = _plane(normal, rng)
    rgb = np.where((pts[:, 1] > 0.004)[:, None], [0.8, 0.2, 0.1], [0.1, 0.3, 0.8])
    x = np.linspace(-0.02, 0.02, 20)
    on = _on_plane(normal, x, np.zeros_like(x))
    first = _stroke(on, normal, 0.4)
    second = _stroke(on + [0.0, -0.01, 0.0], normal, 0.7)
    both = concatenate_traces([first, second])
    calls = []
    real = contact._locate_one
    monkeypatch.setattr(contact, "_locate_one", lambda *a: calls.append(a[1]) or real(*a))

    clear_located()
    alone = locate_contacts(both, pts, rgb=rgb, split_on_normal=True)
    assert len(calls) == 40
    assert alone.resplit.any()
    assert alone.mixed.any()
    clear_located()
    calls.clear()
    locate_contacts(first, pts, rgb=rgb, split_on_normal=True)
    again = locate_contacts(both, pts, rgb=rgb, split_on_normal=True)
    assert sorted(calls) == list(range(20)) + list(range(20, 40))   # first's, then second's
    for a, b in zip(_fields(again), _fields(alone), strict=True):
        np.testing.assert_array_equal(a, b)
    calls.clear()
    moved = pts.copy()
    moved[0, 2] += 1e-6
    locate_contacts(first, moved, rgb=rgb, split_on_normal=True)
    locate_contacts(first, pts, rgb=rgb[::-1].copy(), split_on_normal=True)
    locate_contacts(first, pts, rgb=rgb, split_on_normal=False)
    assert len(calls) == 60
    # the store of one cloud is bounded: past its size it starts again
    monkeypatch.setattr(contact, "_CACHED_SAMPLES", 30)
    clear_located()
    calls.clear()
    locate_contacts(first, pts, rgb=rgb, split_on_normal=True)
    locate_contacts(second, pts, rgb=rgb, split_on_normal=True)    # 40 > 30: cleared
    locate_contacts(second, pts, rgb=rgb, split_on_normal=True)    # kept
    assert len(calls) == 40
    assert len(next(iter(contact._located.values()))) == 20
    clear_located()


def test_trace_fields_round_trip_and_concatenate():
    normal = [0.0, 0.0, 1.0]
    x = np.linspace(0, 0.02, 5)
    tr = _stroke(_on_plane(normal, x, 0 * x), normal, 0.5)
    back = read_trace(tr.to_json())
    np.testing.assert_array_equal(back.press, tr.press)
    np.testing.assert_array_equal(back.tip_axis, tr.tip_axis)
    both = concatenate_traces([tr, back])
    assert can_locate(both)
    assert len(both.force) == 10
    bare = HapticTrace(tr.contact_xyz, tr.f_tangential, tr.f_normal, tr.t)
    assert not can_locate(concatenate_traces([tr, bare]))


def test_bad_fields_are_named():
    x = np.linspace(0, 0.02, 4)
    tr = _stroke(_on_plane([0, 0, 1], x, 0 * x), [0, 0, 1], 0.5)
    with pytest.raises(InputError, match="press: each row must be a unit vector"):
        HapticTrace(tr.contact_xyz, tr.f_tangential, tr.f_normal, tr.t, tr.force,
                    2 * tr.press, tr.tip_axis)
    with pytest.raises(InputError, match="tip_axis"):
        HapticTrace(tr.contact_xyz, tr.f_tangential, tr.f_normal, tr.t, tr.force,
                    tr.press, tr.tip_axis[:2])
    bare = HapticTrace(tr.contact_xyz, tr.f_tangential, tr.f_normal, tr.t)
    with pytest.raises(InputError, match="needs its force, press and tip_axis"):
        locate_contacts(bare, np.zeros((10, 3)))
    with pytest.raises(InputError, match="half_width must be > 0"):
        locate_contacts(tr, np.zeros((10, 3)), half_width=0.0)
    with pytest.raises(InputError, match="min_angle < max_angle"):
        locate_contacts(tr, np.zeros((10, 3)), min_angle=60.0, max_angle=50.0)
