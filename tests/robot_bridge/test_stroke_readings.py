"""Stroke readings against the simulator's truth: the cloud-normal reading model of
:func:`friction_model.contact.locate_contacts` (the contact found along the fingertip's
ridge on the captured cloud, the force split about the cloud's normal there;
``split_on_normal``, off by default) reads the true friction where the
press-direction split does not."""

import numpy as np
import pytest

from friction_model.association import associate
from friction_model.contact import locate_contacts
from friction_model.filtering import filter_cloud
from robot_bridge.objects import true_friction
from robot_bridge.sim.pybullet_backend import PybulletBackend


@pytest.fixture(scope="module")
def board_run():
    with PybulletBackend("sandpaper_board", seed=0) as b:
        cloud = b.capture(3)
        obj = cloud.select(filter_cloud(cloud, seed=0).index)
        start, end = np.array([0.43, 0.0, 0.013]), np.array([0.57, 0.0, 0.013])
        tilt = np.radians(15.0)
        # pressed 15 deg off the face's normal, across the path: the press split reads
        # sqrt(mu^2 + sin^2 t) / cos t (0.41 for 0.3, 1.07 for 1.0)
        trace = b.explore(start, end, normal_force=5.0,
                          press_direction=[0.0, np.sin(tilt), -np.cos(tilt)])
        yield b, obj, trace


@pytest.mark.slow
def test_tilted_press_on_a_flat_board_reads_true_friction_with_the_cloud_normal(board_run):
    b, obj, trace = board_run
    assert trace.press is not None
    assert trace.tip_axis is not None
    np.testing.assert_allclose(np.linalg.norm(trace.tip_axis, axis=1), 0.0145)
    fit = locate_contacts(trace, obj.xyz, split_on_normal=True)
    assert fit.resplit.mean() > 0.8
    new = associate(fit.trace, obj.xyz, locate=False, split_motion=False)
    old = associate(trace, obj.xyz, locate=False, split_motion=False)
    # the default split, about the finger's motion, needs no normal and reads it too
    moving = associate(trace, obj.xyz, locate=False)
    for assoc, ok in ((new, True), (old, False), (moving, True)):
        truth = true_friction(b.spec, obj.xyz[assoc.point_index],
                              world_from_object=b.object_pose())
        for value in (0.3, 1.0):
            sel = truth == value
            assert sel.sum() > 30
            err = abs(np.median(assoc.mu[sel]) - value)
            if ok:
                assert err < 0.04, (value, np.median(assoc.mu[sel]))
            else:
                assert err > 0.05, (value, np.median(assoc.mu[sel]))
