"""The pybullet backend: capture, stroke, grasp trials, bad input, connections."""

import numpy as np
import pybullet as pb
import pytest

from fgrasp_core.checks import InputError
from friction_model.haptics import friction_samples
from robot_bridge.backend import FailureStage
from robot_bridge.objects import load_object, signed_distance, true_friction
from robot_bridge.objects.geometry import part_index
from robot_bridge.sim.pybullet_backend import PybulletBackend
from tests.robot_bridge.grasps import top_grasp


@pytest.fixture(scope="module")
def mug():
    with PybulletBackend("yellow_mug", seed=0) as b:
        yield b


@pytest.fixture(scope="module")
def board():
    with PybulletBackend("sandpaper_board", seed=0) as b:
        yield b


def test_capture_cloud_on_the_true_surface(mug):
    from robot_bridge.sim.camera import capture

    # the camera's own labels (the simulator's ground truth; the backend keeps them)
    cloud, part = capture(mug.scene, 3, mug.rng, K=mug.intrinsics, return_parts=True)
    T = mug.object_pose()
    obj = part >= 0
    assert obj.sum() > 3000
    sd, nearest = signed_distance(mug.spec, cloud.xyz[obj], world_from_object=T)
    assert np.median(np.abs(sd)) < 0.002            # Kinect noise ~1.3 mm at 0.75 m
    assert np.mean(nearest == part[obj]) > 0.9
    table = cloud.xyz[~obj]
    assert abs(np.median(table[:, 2])) < 0.002      # the table top is z = 0
    # the capture knows its cameras: one viewpoint per view, each point's view faces it
    np.testing.assert_allclose(cloud.viewpoints, [T[:3, 3] for T in mug.camera_poses(3)])
    view = cloud.extra["view"]
    assert set(np.unique(view)) == {0, 1, 2}
    to_cam = cloud.viewpoints[view] - cloud.xyz
    assert (to_cam[:, 2] > 0).all()                 # every camera looks down at its points
    # colours follow the parts (shading only darkens them)
    for i, p in enumerate(mug.spec.parts):
        seen = cloud.rgb[part == i].mean(axis=0)
        others = [q.rgb for j, q in enumerate(mug.spec.parts) if not np.allclose(q.rgb, p.rgb)]
        cos = seen @ p.rgb / np.linalg.norm(seen) / np.linalg.norm(p.rgb)
        assert cos > 0.98
        for o in others:
            assert cos > seen @ o / np.linalg.norm(seen) / np.linalg.norm(o)


def test_capture_is_deterministic_per_seed():
    with PybulletBackend("book", seed=5) as a, PybulletBackend("book", seed=5) as b:
        ca, cb = a.capture(1), b.capture(1)
        assert np.array_equal(ca.xyz, cb.xyz)
    with PybulletBackend("book", seed=6) as c:
        assert not np.array_equal(c.capture(1).xyz, ca.xyz)


@pytest.mark.slow
def test_stroke_measures_true_friction_on_flat_parts(board):
    start, end = np.array([0.43, 0.0, 0.013]), np.array([0.57, 0.0, 0.013])
    trace = board.explore(start, end, normal_force=5.0)
    mu, keep = friction_samples(trace)
    truth = true_friction(board.spec, trace.contact_xyz[keep],
                          world_from_object=board.object_pose())
    assert np.median(np.abs(trace.f_normal[keep] - 5.0)) < 0.3
    for value in (0.3, 1.0):
        sel = truth == value
        assert sel.sum() > 50
        assert abs(np.median(mu[sel]) - value) < 0.05
    # the contact points follow the path on the surface
    assert np.abs(trace.contact_xyz[:, 2] - 0.013).max() < 0.003
    # the simulator's record of the part pressed at each sample (ground truth, not in the
    # trace) agrees with the part under the contact away from the boundary
    pressed = board.pressed_parts[-1]
    assert pressed.shape == (len(trace),)
    part = part_index(board.spec, trace.contact_xyz, world_from_object=board.object_pose())
    assert np.mean(pressed[keep] == part[keep]) > 0.9
    assert set(pressed[keep].tolist()) == set(part[keep].tolist())
    assert len(set(part[keep].tolist())) == 2          # both materials of the path


@pytest.mark.slow
def test_stroke_splits_the_force_about_the_commanded_press_not_the_face_normal(board):
    """Pressed 10 deg off the face normal (tilted across the path), the wrist force is
    split about the commanded direction, as on a real robot: f_t / f_n reads
    sqrt(mu^2 + sin^2 t) / cos t, not the true mu the face normal would give."""
    start, end = np.array([0.43, 0.0, 0.013]), np.array([0.57, 0.0, 0.013])
    tilt = np.radians(10.0)
    trace = board.explore(start, end, normal_force=5.0,
                          press_direction=[0.0, np.sin(tilt), -np.cos(tilt)])
    mu, keep = friction_samples(trace)
    truth = true_friction(board.spec, trace.contact_xyz[keep],
                          world_from_object=board.object_pose())
    for value in (0.3, 1.0):
        sel = truth == value
        assert sel.sum() > 50
        expected = np.sqrt(value**2 + np.sin(tilt) ** 2) / np.cos(tilt)
        assert abs(np.median(mu[sel]) - expected) < 0.025
    assert np.median(mu[truth == 0.3]) > 0.34     # the face normal would give 0.30


def test_stroke_bad_input(board):
    with pytest.raises(InputError, match="misses the object"):
        board.explore(np.array([0.8, 0.3, 0.013]), np.array([0.9, 0.3, 0.013]))
    with pytest.raises(InputError, match="normal_force"):
        board.explore(np.array([0.45, 0, 0.013]), np.array([0.55, 0, 0.013]), normal_force=50)
    with pytest.raises(InputError, match="press_direction .*runs along it"):
        board.explore(np.array([0.45, 0, 0.013]), np.array([0.55, 0, 0.013]),
                      press_direction=[1.0, 0.0, 0.0])
    with pytest.raises(InputError, match="press_direction: must not be the zero vector"):
        board.explore(np.array([0.45, 0, 0.013]), np.array([0.55, 0, 0.013]),
                      press_direction=[0.0, 0.0, 0.0])


@pytest.mark.slow
def test_grasp_on_rubber_holds_same_grasp_on_glaze_slips(mug):
    # at 8 N a finger the band (mu 0.9) can carry 14 N, the glaze (mu 0.1) 1.6 N: the 0.30 kg
    # mug weighs 2.9 N (at the full 20 N the glaze carries 4 N and the same grasp holds)
    held = mug.execute(top_grasp(0.5, 0.0, 0.075), grasp_force=8.0)    # pads on the band
    assert held.success, held.reason
    assert held.stage is FailureStage.NONE
    assert held.displacement < 0.005
    again = mug.execute(top_grasp(0.5, 0.0, 0.075), grasp_force=8.0)   # a fresh world
    assert again.displacement == held.displacement                     # bit-identical
    slipped = mug.execute(top_grasp(0.5, 0.0, 0.098), grasp_force=8.0)  # 23 mm higher: glaze
    assert not slipped.success
    assert slipped.stage in (FailureStage.LIFT, FailureStage.ROTATE, FailureStage.HOLD)
    assert slipped.displacement > 0.02
    assert slipped.reason


@pytest.mark.slow
def test_fast_trial_settings_agree_with_the_first_release_and_step_less(mug):
    from robot_bridge.sim.execution import LEGACY_TRIAL_PARAMS

    # at 8 N, as above: the band holds the mug, the glaze lets it slip (at the full 20 N
    # the glaze carries the mug's sourced 0.3 kg too)
    grasps = {"band": (top_grasp(0.5, 0.0, 0.075), True),        # holds
              "glaze": (top_grasp(0.5, 0.0, 0.098), False),      # slips
              "air": (top_grasp(0.5, 0.12, 0.075), False)}       # closes on nothing
    new = mug           # the module's world: seed 0, today's trial settings
    with PybulletBackend("yellow_mug", seed=0, trial_params=LEGACY_TRIAL_PARAMS) as old:
        for name, (g, ok) in grasps.items():
            steps = {}
            for label, robot in (("old", old), ("new", new)):
                robot.reset(0)
                r = robot.execute(g, grasp_force=8.0)
                assert r.success is ok, (name, label, r.reason)
                steps[label] = robot.panda.steps
            assert steps["new"] < steps["old"], (name, steps)
            if ok:   # a whole trial: the hold, the close and the settles end early
                assert steps["new"] <= steps["old"] - 300, (name, steps)
        # the restored snapshot is the same world each time: bit-identical repeats
        a = new.execute(grasps["band"][0])
        b = new.execute(grasps["band"][0])
        assert a.displacement == b.displacement
        # the first release rebuilds the world and lets the arm touch the object
        assert old._snapshot is None
        assert new._snapshot is not None


def test_unreachable_grasp_fails_without_moving(mug):
    before = mug.panda.steps
    r = mug.execute(top_grasp(1.5, 0.0, 0.3))
    assert not r.success
    assert r.stage is FailureStage.UNREACHABLE
    assert "no IK solution" in r.reason
    assert "did not move" in r.reason
    assert mug.panda.steps - before <= int(0.2 * 240) + 1   # only the fresh world's settling


def test_bad_forces_and_widths(mug):
    with pytest.raises(InputError, match=r"grasp_force: must be in \(0, 20\]"):
        mug.execute(top_grasp(0.5, 0, 0.075), grasp_force=40)
    wide = mug.execute(top_grasp(0.5, 0, 0.075, width=0.12))
    assert not wide.success
    assert wide.stage is FailureStage.APPROACH
    assert "120 mm wide" in wide.reason


def test_unknown_object_and_connections_closed():
    n0 = len([c for c in range(64) if pb.isConnected(c)])
    with pytest.raises(InputError, match="unknown object"):
        PybulletBackend("teapot")
    b = PybulletBackend("toy_blocks")
    assert len([c for c in range(64) if pb.isConnected(c)]) == n0 + 2
    b.close()
    b.close()
    assert len([c for c in range(64) if pb.isConnected(c)]) == n0
    with pytest.raises(RuntimeError, match="closed"):
        b.capture()


@pytest.mark.slow
def test_same_seed_same_calls_bit_identical():
    start, end = np.array([0.45, 0.0, 0.013]), np.array([0.53, 0.0, 0.013])
    traces = []
    for _ in range(2):
        with PybulletBackend("sandpaper_board", seed=3) as b:
            traces.append(b.explore(start, end))
    a, c = traces
    assert np.array_equal(a.contact_xyz, c.contact_xyz)
    assert np.array_equal(a.f_tangential, c.f_tangential)
    with PybulletBackend("sandpaper_board", seed=4) as b:
        assert not np.array_equal(b.explore(start, end).f_tangential, a.f_tangential)


def test_trials_start_from_a_fresh_world(mug):
    g = top_grasp(0.5, 0.0, 0.30)   # closes on air above the mug
    r1, r2 = mug.execute(g), mug.execute(g)
    assert r1.stage is FailureStage.CLOSE
    assert "closed on nothing" in r1.reason
    assert r1.displacement == r2.displacement
    assert np.allclose(mug.object_pose(), mug.spec.world_from_object(), atol=1e-3)


@pytest.mark.slow
def test_side_stroke_on_the_cup_and_the_wrist_sensor_reads_the_contacts(monkeypatch):
    from robot_bridge.objects import choose_stroke, hand_press_direction
    from robot_bridge.sim import exploration

    pairs = []
    read = exploration._Sensor.read

    def spy(self):
        f = read(self)
        pairs.append((f, self.contact_force()))
        return f

    monkeypatch.setattr(exploration._Sensor, "read", spy)
    with PybulletBackend("black_cup", seed=2) as cup:
        pose = cup.object_pose()
        start, end = choose_stroke(cup.spec, pose)
        assert abs(start[2] - end[2]) > 0.03          # up the side, pressed sideways
        press = hand_press_direction(cup.spec, start, end, pose)
        assert abs(press[2]) < 0.05                   # pressed horizontally
        trace = cup.explore(start, end, press_direction=press)
        # held still during the stroke and not knocked on the way home
        assert np.allclose(cup.object_pose(), pose, atol=1e-3)
        mu, keep = friction_samples(trace)
        truth = true_friction(cup.spec, trace.contact_xyz[keep], world_from_object=pose)
    for value in (0.1, 0.9):                           # glazed body, rubber band
        assert (truth == value).sum() > 20
        assert abs(np.median(mu[truth == value]) - value) < 0.05
    touching = [(f, c) for f, c in pairs if np.linalg.norm(c) > 1.0]
    err = np.array([np.linalg.norm(f - c) for f, c in touching])
    assert len(err) > 100
    assert np.median(err) < 0.2    # sensor noise is 0.05 N per axis


def test_connections_closed_when_the_world_fails_to_build(monkeypatch):
    from robot_bridge.sim import pybullet_backend

    def broken(*args, **kwargs):
        raise RuntimeError("no world today")

    n0 = len([c for c in range(64) if pb.isConnected(c)])
    monkeypatch.setattr(pybullet_backend, "build_scene", broken)
    with pytest.raises(RuntimeError, match="no world today"):
        PybulletBackend("book")
    assert len([c for c in range(64) if pb.isConnected(c)]) == n0
    with pytest.raises(InputError, match="world_from_object"):
        PybulletBackend("book", world_from_object=np.zeros((4, 4)))


def test_stroke_too_low_for_the_arm_is_refused_before_moving():
    with PybulletBackend("black_cup") as cup:
        pose = cup.object_pose()
        steps = cup.panda.steps
        # pressed into the cup's side (the normal there points 12.5 deg off -x), 8 mm up
        # the fingertip's own rim would scrape the table whatever the pitch
        with pytest.raises(InputError, match=r"at 0\.008 m above the table: the arm's "
                           r"panda_(left|right)finger would (come within|reach) \d+ mm (of|into) "
                           r"the table .* the lowest path height that works here is "
                           r"0\.0[1-3]\d m"):
            cup.explore(np.array([0.47, 0.008, 0.008]), np.array([0.47, 0.008, 0.06]),
                        press_direction=[0.9762, -0.2169, 0.0])
        assert np.allclose(cup.object_pose(), pose, atol=1e-6)
        assert cup.panda.steps <= steps + 48    # at most the rebuilt world's settling


def test_stroke_out_of_reach_is_refused_before_moving():
    far = load_object("black_cup").world_from_object()
    far[:2, 3] = [0.88, 0.5]                  # on the table's corner, 1.01 m from the base
    radial = far[:3, 3] * [1, 1, 0] / np.linalg.norm(far[:2, 3])
    with PybulletBackend("black_cup", world_from_object=far) as cup:
        side = cup.object_pose()[:3, 3] * [1, 1, 0] - 0.03 * radial
        steps = cup.panda.steps
        with pytest.raises(InputError, match="out of the arm's reach"):
            cup.explore(side + [0, 0, 0.06], side + [0, 0, 0.09], press_direction=radial)
        assert cup.panda.steps <= steps + 48


@pytest.mark.slow
def test_a_stroke_round_the_mugs_curved_side_is_made_and_measured(mug):
    """A horizontal chord round the band (end normals 60 deg apart on the 12-sided
    model) was refused as 'not on one face'; pressed radially it is made, and the band
    reads its 0.9 (the flat pad touches where the face's normal is the press), with the
    force recorded for every sample."""
    def side(deg):
        a = np.radians(deg)
        return np.array([0.5 - 0.0335 * np.cos(a), 0.0335 * np.sin(a), 0.07])

    trace = mug.explore(side(-25.0), side(25.0), press_direction=[1.0, 0.0, 0.0])
    mu = friction_samples(trace)[0]
    assert len(mu) > 20
    assert abs(np.median(mu) - 0.9) < 0.15
    assert trace.force.shape == (len(trace), 3)
    assert np.allclose(trace.force @ [-1.0, 0.0, 0.0], trace.f_normal)
