"""The Franka driver end to end: HardwareBackend -> zenoh -> driver -> FrankaBackend ->
franky-control -> libfranka protocol -> franky-sim (MuJoCo), all on loopback.

franky-sim reports a zero external wrench (O_F_ext_hat_K), so the stroke's forces come
from the bench's MuJoCo F/T sensor published as a WrenchStamped topic; the test of the
O_F_ext_hat_K path here shows that it reads nothing in franky-sim, and
test_franka_units.py checks that path on synthetic readings.
"""

from __future__ import annotations

import numpy as np
import pytest

from fgrasp_core.zenoh import open_session
from friction_model.haptics import friction_samples
from grasp_service.grasp import Grasp
from robot_bridge.backend import FailureStage
from robot_bridge.driver import serve_driver
from robot_bridge.franka.kinematics import HOME_Q
from robot_bridge.hardware import HardwareBackend
from robot_bridge.objects.geometry import part_index

from .test_driver_protocol import free_port

pytest.importorskip("franky")
pytest.importorskip("franky_sim")
pytestmark = pytest.mark.slow


def top_grasp(x, y, z, width):
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[-1, 0, 0], [0, 1, 0], [0, 0, -1]])
    T[:3, 3] = [x, y, z]
    return Grasp(T, width, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2), np.zeros(2), 0.0,
                 "test")


def _rig(object_name, *, ft: bool, clamped: bool = False):
    from robot_bridge.franka.backend import FrankaBackend
    from robot_bridge.franka.sim_world import FrankySimWorld
    from robot_bridge.franka.wrench import WrenchTopic

    world = FrankySimWorld(object_name, ft_key="fgrasp/test/ft" if ft else None,
                           clamped=clamped).start()
    closers = [world.close]
    try:
        wrench = None
        if ft:
            session = open_session(connect=[world.ft_endpoint], listen=[])
            closers.append(session.close)
            wrench = WrenchTopic(world.ft_key, session)
        backend = FrankaBackend(world.hostname, observer=world.observer(), wrench=wrench)
        closers.append(backend.close)
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        driver = serve_driver(backend, name="franka", listen=[endpoint])
        closers.append(driver.close)
        hw = HardwareBackend("franka", connect=[endpoint],
                             timeouts={"execute": 240, "explore": 240, "reset": 60})
        closers.append(hw.close)
    except BaseException:
        for c in reversed(closers):
            c()
        raise
    return world, backend, hw, closers


@pytest.fixture(scope="class")
def cup_rig():
    world, backend, hw, closers = _rig("black_cup", ft=False)
    yield world, backend, hw
    for c in reversed(closers):
        c()


@pytest.fixture(scope="class")
def board_rig():
    # clamped: the finger on the sandpaper (mu 1) would drag the light board along
    world, backend, hw, closers = _rig("sandpaper_board", ft=True, clamped=True)
    yield world, backend, hw
    for c in reversed(closers):
        c()


class TestGraspTrial:
    @pytest.fixture
    def rig(self, cup_rig):
        return cup_rig

    def test_ik_on_the_robot_model_round_trips(self, rig):
        _, backend, _ = rig
        for x, y, z in [(0.5, 0.0, 0.07), (0.4, 0.2, 0.2), (0.6, -0.15, 0.1)]:
            T = top_grasp(x, y, z, 0.05).pose
            sol = backend.ik(T)
            assert sol.ok
            np.testing.assert_allclose(backend.fk(sol.q), T, atol=2e-3)
            assert backend.limits.inside(sol.q)
        far = backend.ik(top_grasp(1.6, 0.0, 0.1, 0.05).pose)
        assert not far.ok
        assert far.position_error > 0.5

    def test_grasp_trial_through_the_driver_protocol(self, rig):
        world, _, hw = rig
        hw.reset(0)
        result = hw.execute(top_grasp(0.5, 0.0, 0.07, 0.06), grasp_force=20.0)
        if not result.success and "connection to the arm dropped" in result.reason:
            # franky-sim steps in a Python thread; on a loaded machine it can miss
            # libfranka's 1 s state deadline. That is the bench, not the grasp: the
            # driver has connected again (tested below), so the trial runs once more.
            hw.reset(0)
            result = hw.execute(top_grasp(0.5, 0.0, 0.07, 0.06), grasp_force=20.0)
        assert result.success, result.reason
        assert result.stage is FailureStage.NONE
        assert result.displacement < 0.005
        # the hand opened at the end: the cup dropped back onto the table
        assert world.observe().other

    def test_unreachable_grasp_reports_and_does_not_move(self, rig):
        _, backend, hw = rig
        q_before = np.asarray(backend.robot.current_joint_positions)
        result = hw.execute(top_grasp(1.6, 0.0, 0.1, 0.06), grasp_force=20.0)
        assert not result.success
        assert result.stage is FailureStage.UNREACHABLE
        assert "the arm did not move" in result.reason
        np.testing.assert_allclose(backend.robot.current_joint_positions, q_before, atol=1e-3)


    def test_a_dropped_connection_fails_the_trial_and_the_driver_connects_again(self, rig):
        world, backend, hw = rig
        hw.reset(0)
        robot_before = backend.robot
        world.drop_connection()
        result = hw.execute(top_grasp(0.5, 0.0, 0.07, 0.06), grasp_force=20.0)
        assert not result.success
        assert result.stage is FailureStage.APPROACH
        assert "the connection to the arm dropped" in result.reason
        assert backend.robot is not robot_before
        # the new connection works: the arm goes home and reports its joints
        hw.reset(0)
        np.testing.assert_allclose(backend.robot.current_joint_positions, HOME_Q, atol=5e-2)
        assert hw.state()["busy"] is False

    def test_capture_without_a_camera_is_refused_with_the_reason(self, rig):
        from fgrasp_core.checks import InputError

        _, _, hw = rig
        with pytest.raises(InputError, match="no camera source; capture is unavailable"):
            hw.capture(1)
        assert hw.state()["busy"] is False


class TestStroke:
    @pytest.fixture
    def rig(self, board_rig):
        return board_rig

    def test_stroke_over_the_ft_topic_measures_each_parts_friction(self, rig):
        world, _, hw = rig
        spec = world.spec
        start, end = np.array([0.56, 0.0, 0.013]), np.array([0.44, 0.0, 0.013])
        hw.reset(0)
        trace = hw.explore(start, end, normal_force=5.0)
        mu, keep = friction_samples(trace)
        assert keep.mean() > 0.9
        pts = trace.contact_xyz[keep]
        np.testing.assert_allclose(pts[:, 2], 0.013, atol=0.003)  # fingertip on the top face
        part = part_index(spec, pts, world_from_object=world.start_pose)
        seen = 0
        for i, p in enumerate(spec.parts):
            sel = part == i
            if sel.sum() < 50:
                continue
            seen += 1
            assert abs(np.median(mu[sel]) - p.mu) < 0.06, (p.name, np.median(mu[sel]), p.mu)
        assert seen >= 2

    def test_external_wrench_estimate_reads_nothing_in_franky_sim(self, rig):
        """franky-sim does not model O_F_ext_hat_K (always zero): a stroke measured with it
        gives no usable sample, and the driver says why in its log."""
        from robot_bridge.franka.wrench import ExternalWrenchEstimate

        _, backend, _ = rig
        topic, backend.wrench = backend.wrench, ExternalWrenchEstimate()
        try:
            backend.reset(0)
            trace = backend.explore([0.52, 0.0, 0.013], [0.49, 0.0, 0.013], normal_force=5.0)
        finally:
            backend.wrench = topic
        assert len(trace) > 20
        assert np.all(trace.f_normal < 0.5)
        assert not friction_samples(trace)[1].any()
