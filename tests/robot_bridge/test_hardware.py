"""HardwareBackend end to end over loopback zenoh.

Against the scripted FakeBackend (from fake_driver.py) served in-process
or as a driver process, and against the pybullet backend in a driver process.
"""

from __future__ import annotations

import signal
import threading
import time

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from fgrasp_core.zenoh import open_session
from friction_model.haptics import friction_samples
from grasp_service.grasp import Grasp
from robot_bridge.backend import FailureStage, RobotBackend
from robot_bridge.driver import serve_driver
from robot_bridge.hardware import (
    HardwareBackend,
    RobotBusy,
    RobotDriverError,
    RobotUnavailable,
    Timeouts,
    list_drivers,
)
from robot_bridge.wire import DriverLimits
from tests.loopback import endpoint, free_port
from tests.robot_bridge import fake_driver as P


def _served(backend=None, limits=None, **hw_kwargs):
    """Yield (HardwareBackend, driver, fake backend) on a fresh port."""
    backend = backend if backend is not None else P.FakeBackend()
    port = free_port()
    drv = serve_driver(backend, name="sim", listen=[endpoint(port)], limits=limits)
    try:
        hw = HardwareBackend("sim", connect=[endpoint(port)], **hw_kwargs)
    except BaseException:
        drv.close()
        raise
    return hw, drv, backend


@pytest.fixture
def rig():
    hw, drv, backend = _served()
    try:
        yield hw, drv, backend
    finally:
        hw.close()
        drv.close()


# -- the interface, over the wire ------------------------------------------------------

def test_is_a_robot_backend_and_reports_state(rig):
    hw, _, _ = rig
    assert isinstance(hw, RobotBackend)
    state = hw.state()
    assert state["name"] == "sim"
    assert state["busy"] is False


def test_round_trips_every_operation(rig):
    hw, _, backend = rig
    np.testing.assert_allclose(hw.object_pose(), P.expected_pose(), atol=1e-12)

    cloud = hw.capture(3)
    want = P.expected_cloud(3, 0)
    np.testing.assert_array_equal(cloud.xyz, want.xyz)
    np.testing.assert_allclose(cloud.rgb, want.rgb, atol=1e-12)

    trace = hw.explore(np.array([0.45, 0.1, 0.1]), [0.55, 0.1, 0.1], normal_force=6.0)
    np.testing.assert_array_equal(trace.f_normal, P.expected_trace([0.45, 0.1, 0.1],
                                                                   [0.55, 0.1, 0.1], 6.0).f_normal)
    mu, keep = friction_samples(trace)
    assert keep.all()
    np.testing.assert_allclose(mu, 0.4, atol=1e-12)

    grasp = P.make_grasp(0.5)
    result = hw.execute(grasp, grasp_force=15.0)
    assert result.grasp is grasp  # the caller's object comes back, not a re-decoded copy
    assert result.success is True
    assert result.stage is FailureStage.NONE
    failed = hw.execute(P.make_grasp(0.1))
    assert (failed.success, failed.stage, failed.displacement) == (False, FailureStage.ROTATE,
                                                                   0.02)
    assert failed.reason == "slipped while rotating"

    hw.reset(seed=11)
    assert backend.seed == 11
    assert [c[0] for c in backend.calls] == ["object_pose", "capture", "explore", "execute",
                                             "execute", "reset"]
    assert backend.calls[3][1] == (15.0,)
    assert backend.calls[4][1] == (20.0,)  # default grasp force


def test_driver_reported_bad_input_is_input_error_with_field(rig):
    hw, _, backend = rig
    with pytest.raises(InputError, match=r"normal_force: 99 N is outside \(0, 30\] N") as exc:
        hw.explore([0.45, 0.1, 0.1], [0.55, 0.1, 0.1], normal_force=99.0)
    assert exc.value.field == "normal_force"
    assert exc.value.code == "range"
    with pytest.raises(InputError, match="start and end coincide") as exc:
        hw.explore([0.45, 0.1, 0.1], [0.45, 0.1, 0.1])
    assert exc.value.field == "path"
    with pytest.raises(InputError, match=r"views: 40 is outside \[1, 16\]"):
        hw.capture(40)
    # the press direction crosses the wire; this backend presses straight down only
    with pytest.raises(InputError, match="presses straight down only") as exc:
        hw.explore([0.45, 0.1, 0.1], [0.55, 0.1, 0.1], press_direction=[0.0, 1.0, 0.0])
    assert exc.value.field == "press_direction"
    assert hw.state()["busy"] is False  # still serving


def test_local_input_checks_send_nothing(rig):
    hw, _, backend = rig
    with pytest.raises(InputError, match=r"start: expected \(3,\) array, got \(2,\)"):
        hw.explore([0.1, 0.2], [0.1, 0.2, 0.3])
    with pytest.raises(InputError, match="normal_force: must be finite"):
        hw.explore([0.1, 0.2, 0.3], [0.2, 0.2, 0.3], normal_force=float("nan"))
    with pytest.raises(InputError, match=r"press_direction \[1.0, 0.0, 0.0\]: the path runs"):
        hw.explore([0.1, 0.2, 0.3], [0.2, 0.2, 0.3], press_direction=[2.0, 0.0, 0.0])
    with pytest.raises(InputError, match="grasp: expected a Grasp, got dict"):
        hw.execute(P.make_grasp().to_dict())
    with pytest.raises(InputError, match="views: expected an integer"):
        hw.capture("three")
    with pytest.raises(InputError, match="seed: expected an integer"):
        hw.reset(seed=-1)
    assert backend.calls == []


def test_internal_driver_failure_is_robot_driver_error(rig):
    hw, _, _ = rig
    with pytest.raises(RobotDriverError, match="RuntimeError: sensor cable unplugged") as exc:
        hw.explore([0.45, 0.1, 0.1], [0.55, 0.1, 0.1], normal_force=13.0)
    assert exc.value.code == "internal"
    assert not isinstance(exc.value, InputError)
    assert hw.object_pose().shape == (4, 4)  # the driver keeps serving


# -- no driver, timeouts, busy, closed: errors, never a hang -------------------------------

def test_unknown_robot_name_fails_at_once_naming_the_drivers_seen(rig):
    hw, drv, _ = rig
    t0 = time.monotonic()
    with pytest.raises(RobotUnavailable, match="no driver named 'franka'.*drivers answering "
                                               "there: sim"):
        HardwareBackend("franka", connect=hw.connect)
    assert time.monotonic() - t0 < 1.5


def test_no_driver_at_all_fails_after_connect_timeout():
    port = free_port()  # nothing listens there
    t0 = time.monotonic()
    with pytest.raises(RobotUnavailable, match="no zenoh peer reachable within 0.5 s"):
        HardwareBackend("sim", connect=[endpoint(port)], timeouts={"connect": 0.5})
    assert time.monotonic() - t0 < 3.0


def test_peer_without_driver_fails_after_connect_timeout():
    port = free_port()
    hub = open_session(listen=[endpoint(port)])  # a zenoh peer that serves no robot
    try:
        t0 = time.monotonic()
        with pytest.raises(RobotUnavailable,
                           match="no driver answers on fgrasp/default/robot/sim/state"):
            HardwareBackend("sim", connect=[endpoint(port)], timeouts={"connect": 0.5})
        assert time.monotonic() - t0 < 3.0
    finally:
        hub.close()


def test_unchecked_backend_without_driver_fails_each_call_quickly():
    port = free_port()
    hub = open_session(listen=[endpoint(port)])
    try:
        with HardwareBackend("sim", connect=[endpoint(port)], wait=False) as hw:
            t0 = time.monotonic()
            with pytest.raises(RobotUnavailable, match="sim' capture .*no driver answers"):
                hw.capture()
            assert time.monotonic() - t0 < 1.0
    finally:
        hub.close()


def test_reply_timeout_raises_and_driver_stays_responsive():
    hw, drv, backend = _served(P.FakeBackend(delay=1.5), timeouts={"execute": 0.3})
    try:
        t0 = time.monotonic()
        with pytest.raises(RobotUnavailable, match=r"execute .*no reply within 0.3 s"):
            hw.execute(P.make_grasp())
        assert time.monotonic() - t0 < 1.0
        state = hw.state()  # the motion goes on; state says so
        assert state["busy"] is True
        assert state["current"] == "execute"
    finally:
        hw.close()
        drv.close()


def test_full_queue_raises_robot_busy():
    hw, drv, backend = _served(P.FakeBackend(delay=0.8), limits=DriverLimits(queue_limit=0))
    try:
        t = threading.Thread(target=hw.capture, args=(1,))
        t.start()
        time.sleep(0.2)
        with pytest.raises(RobotBusy, match="is running 'capture'.*retry later"):
            hw.explore([0.45, 0.1, 0.1], [0.55, 0.1, 0.1])
        t.join(10)
    finally:
        hw.close()
        drv.close()


def test_back_to_back_motions_are_never_busy_and_state_is_idle_after_each_reply():
    # the driver book-keeps before it replies, so a caller that waits for each reply
    # never races its own previous motion, even with no queue at all
    hw, drv, backend = _served(limits=DriverLimits(queue_limit=0))
    try:
        for _ in range(25):
            hw.object_pose()
            assert hw.state()["busy"] is False
            with pytest.raises(InputError, match="coincide"):
                hw.explore([0.45, 0.1, 0.1], [0.45, 0.1, 0.1])
            assert hw.state()["busy"] is False
        assert hw.state()["served"] == 50
    finally:
        hw.close()
        drv.close()


def test_closed_backend_refuses_calls_and_close_twice_is_safe(rig):
    hw, _, _ = rig
    hw.close()
    hw.close()
    with pytest.raises(RobotUnavailable, match="closed"):
        hw.object_pose()


def test_shared_session_is_left_open_and_drivers_are_listed(rig):
    hw, drv, _ = rig
    with serve_driver(P.FakeBackend(), name="arm2", session=drv._session):
        session = open_session(connect=hw.connect)
        try:
            with HardwareBackend("arm2", session=session) as other:
                assert other.state()["name"] == "arm2"
                assert [s["name"] for s in other.drivers()] == ["arm2", "sim"]
            assert [s["name"] for s in list_drivers(session)] == ["arm2", "sim"]  # still open
        finally:
            session.close()


@pytest.mark.parametrize(("value", "message"), [
    ({"capture": -1}, r"timeouts.capture: expected a finite number of seconds > 0"),
    ({"lunch": 3}, "timeouts: unknown field.*lunch"),
    ("soon", "timeouts: expected Timeouts, a dict or a number"),
])
def test_bad_timeouts(value, message):
    with pytest.raises(InputError, match=message):
        Timeouts.coerce(value)


def test_one_number_sets_every_operation_timeout():
    t = Timeouts.coerce(4)
    assert (t.state, t.capture, t.execute, t.connect) == (4.0, 4.0, 4.0, Timeouts().connect)


def test_bad_names_and_endpoints():
    with pytest.raises(InputError, match="name: 'a/b' must be one key chunk"):
        HardwareBackend("a/b")
    with pytest.raises(InputError, match="prefix: 'x/\\*' must be"):
        HardwareBackend("sim", prefix="x/*")
    with pytest.raises(InputError, match="connect: 'tcp/127.0.0.1' is not a zenoh endpoint"):
        HardwareBackend("sim", connect=["tcp/127.0.0.1"])
    with pytest.raises(InputError, match="connect: expected a list of endpoints, got one"):
        HardwareBackend("sim", connect="tcp/127.0.0.1:7448")


# -- a driver process: killed mid-motion, the caller still gets an answer ------------------

def test_driver_process_killed_mid_motion_gives_an_error_not_a_hang(tmp_path):
    port = free_port()
    with P.driver_process("--backend", f"{P.FAKE_DRIVER_FILE}:slow_fake", "--name", "sim",
                          "--listen", endpoint(port), tmp_path=tmp_path) as (dp, _):
        with HardwareBackend("sim", connect=[endpoint(port)],
                             timeouts={"execute": 8.0}) as hw:
            killer = threading.Timer(0.5, dp.proc.send_signal, args=(signal.SIGKILL,))
            killer.start()
            t0 = time.monotonic()
            with pytest.raises(RobotUnavailable):
                hw.execute(P.make_grasp())
            assert time.monotonic() - t0 < 8.5
            killer.join()
            with pytest.raises(RobotUnavailable):
                hw.state()


# -- end to end with the pybullet backend in a driver process ------------------------------

MUG = "yellow_mug"


def mug_side_grasp(world_from_object: np.ndarray, z: float, radius: float) -> Grasp:
    """A grasp approaching the mug along +x (the handle is on +x, away from the palm),
    closing along y at height ``z`` across a body of ``radius``."""
    c = world_from_object[:3, 3]
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    pose[:3, 3] = [c[0], c[1], z]
    contacts = np.array([[c[0], c[1] - radius, z], [c[0], c[1] + radius, z]])
    return Grasp(pose, 2 * radius, contacts, np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]),
                 np.array([0.5, 0.5]), np.zeros(2), 0.1, "uniform:0.5")


def _session(robot: RobotBackend, *, as_on_the_wire: bool = False):
    """The sequence run on both backends: pose, capture, one stroke, two trials.

    Inputs come from the library's rest pose, not from the measured one, so both
    runs get the same numbers; ``as_on_the_wire`` passes the grasps through their
    JSON form as the driver receives them (a pose travels as a quaternion, and the
    simulated rotate test is sensitive to its last bits).
    """
    from robot_bridge.objects.library import load_object
    from robot_bridge.objects.strokes import choose_stroke, hand_press_direction

    rest = load_object(MUG).world_from_object()
    grasps = [mug_side_grasp(rest, 0.07, 0.0355),   # rubber band, mu 0.9
              mug_side_grasp(rest, 0.097, 0.033)]   # glazed ceramic, mu 0.1
    if as_on_the_wire:
        grasps = [Grasp.from_dict(g.to_dict()) for g in grasps]
    T = robot.object_pose()
    cloud = robot.capture(3)
    start, end = choose_stroke(MUG, rest)
    trace = robot.explore(start, end, normal_force=5.0,
                          press_direction=hand_press_direction(MUG, start, end, rest))
    band, glaze = (robot.execute(g) for g in grasps)
    return T, cloud, trace, band, glaze


@pytest.mark.slow
def test_pybullet_driver_end_to_end_matches_in_process_backend(tmp_path):
    pybullet_backend = pytest.importorskip("robot_bridge.sim.pybullet_backend")
    port = free_port()
    with P.driver_process("--backend", "pybullet", "--object", MUG, "--seed", "5",
                          "--name", "sim", "--listen", endpoint(port), tmp_path=tmp_path,
                          ready_timeout=60) as (dp, ready):
        assert ready["backend"] == "PybulletBackend"
        # generous timeouts: a stroke took over 30 s with both cores shared by 6 jobs; what
        # is tested is that the wire gives what the simulator gives, not how fast
        with HardwareBackend("sim", connect=[endpoint(port)],
                             timeouts={"connect": 10, "capture": 120, "explore": 120,
                                       "execute": 120}) as hw:
            T, cloud, trace, band, glaze = _session(hw)

            # the backend's own refusals cross the wire with their field; it keeps serving
            with pytest.raises(InputError, match="normal_force") as exc:
                hw.explore(trace.contact_xyz[0], trace.contact_xyz[-1], normal_force=25.0,
                           press_direction=[1.0, 0.0, 0.0])   # up the mug's side
            assert exc.value.field == "normal_force"
            far = T[:3, 3] + [0.0, 0.3, 0.05]
            with pytest.raises(InputError):
                hw.explore(far, far + [0.05, 0.0, 0.0])
            assert hw.state()["busy"] is False
            assert hw.state()["served"] == 7

    # what came over the wire is what the simulator gives in-process (deterministic per seed)
    with pybullet_backend.PybulletBackend(MUG, seed=5) as sim:
        T0, cloud0, trace0, band0, glaze0 = _session(sim, as_on_the_wire=True)
    np.testing.assert_allclose(T, T0, atol=1e-9)
    assert len(cloud) == len(cloud0) > 10_000
    np.testing.assert_array_equal(cloud.xyz, cloud0.xyz)
    np.testing.assert_allclose(cloud.rgb, cloud0.rgb, atol=1e-12)
    np.testing.assert_array_equal(cloud.extra["view"], cloud0.extra["view"])
    assert set(cloud.extra) == {"view"}    # no ground truth travels with a capture
    np.testing.assert_array_equal(trace.contact_xyz, trace0.contact_xyz)
    np.testing.assert_array_equal(trace.f_normal, trace0.f_normal)
    np.testing.assert_array_equal(trace.f_tangential, trace0.f_tangential)
    for wire, local in ((band, band0), (glaze, glaze0)):
        assert (wire.success, wire.stage, wire.reason) == (local.success, local.stage,
                                                           local.reason)
        assert wire.displacement == pytest.approx(local.displacement, abs=1e-12)

    # and it is physics, not a script: the trace carries measured forces, the band
    # grasp holds, the same grasp on the glaze slips under the rotation (the paper's case)
    assert (cloud.xyz[:, 2] > 0.05).sum() > 1000   # the mug stands out of the table plane
    assert len(trace) >= 1
    assert np.isfinite(trace.f_normal).all()
    assert np.abs(trace.f_normal).max() > 0.5
    assert band.success is True
    assert band.stage is FailureStage.NONE
    assert glaze.success is False
    assert glaze.stage in (FailureStage.ROTATE, FailureStage.HOLD, FailureStage.LIFT)
    assert glaze.displacement > band.displacement


# -- the command line on a driver ------------------------------------------------------

def test_explore_and_trial_commands_run_on_a_robot_driver(tmp_path, capsys):
    import json

    from fgrasp_app.cli import main
    from friction_model import PointCloud
    from friction_model.haptics import read_trace
    from grasp_service.grasp import grasps_to_dicts

    backend = P.FakeBackend()
    port = free_port()
    with serve_driver(backend, name="arm7", listen=[endpoint(port)]):
        robot = ["--robot", "arm7", "--connect", endpoint(port)]
        trace_path, cloud_path = tmp_path / "trace.json", tmp_path / "cloud.ply"
        assert main(["explore", *robot, "--start", "0.45", "0.1", "0.1", "--end", "0.55",
                     "0.1", "0.1", "--views", "2", "--normal-force", "6", "-o",
                     str(trace_path), "--cloud", str(cloud_path), "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["robot"] == "arm7"
        assert out["samples"] == 40
        want = P.expected_trace([0.45, 0.1, 0.1], [0.55, 0.1, 0.1], 6.0)
        np.testing.assert_allclose(read_trace(trace_path).f_normal, want.f_normal)
        assert len(PointCloud.from_ply(cloud_path)) == len(P.expected_cloud(2, 0))
        grasps = tmp_path / "grasps.json"
        grasps.write_text(json.dumps({"grasps": grasps_to_dicts([P.make_grasp(0.5),
                                                                 P.make_grasp(0.1)])}))
        assert main(["trial", *robot, "--grasps", str(grasps), "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["successes"] == 1          # the fake holds with mu >= 0.3 only
        assert [t["success"] for t in out["trials"]] == [True, False]
    assert [c[0] for c in backend.calls].count("explore") == 1
    # without a model of the object the stroke must be given
    assert main(["explore", *robot, "-o", str(trace_path), "--cloud", str(cloud_path),
                 "--force"]) == 2
    assert "give --start and --end" in capsys.readouterr().err
    # the simulator needs an object
    assert main(["trial", "--grasps", str(grasps)]) == 2
    assert "--object is required in the simulator" in capsys.readouterr().err
