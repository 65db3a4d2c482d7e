"""Traces from rosbag2 recordings (written by rosbags, sqlite3 and mcap) against known strokes."""

import json

import numpy as np
import pytest

from fgrasp_app.cli import main
from fgrasp_core.checks import InputError
from friction_model.haptics import friction_samples, read_trace
from robot_bridge.recordings.bag_trace import derive_normal, split_forces, trace_from_bag
from tests.robot_bridge.bag_fixtures import BASE_IN_WORLD, F_N, MU, write_stroke_bag

pytest.importorskip("rosbags")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_tf_trace_recovers_contact_points_and_friction(tmp_path, storage):
    bag = tmp_path / "stroke"
    t, xyz, _ = write_stroke_bag(bag, storage=storage)
    r = trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf", tip_frame="fingertip",
                       base_frame="base", press_direction=(0, 0, -1))
    assert r.wrench_rotation == "tf"
    assert r.dropped == len(t) - len(r.trace)
    # every wrench sample inside the 100 Hz pose span is kept, at its stamp
    np.testing.assert_allclose(r.trace.t, t[:len(r.trace)] - t[0], atol=1e-6)
    np.testing.assert_allclose(r.trace.contact_xyz, xyz[:len(r.trace)], atol=1e-6)
    np.testing.assert_allclose(r.trace.f_normal, F_N, atol=1e-4)
    np.testing.assert_allclose(r.trace.f_tangential, MU * F_N, atol=1e-4)
    mu, keep = friction_samples(r.trace)
    assert keep.all()
    np.testing.assert_allclose(mu, MU, atol=1e-4)


def test_tf_root_is_the_default_base_frame(tmp_path):
    bag = tmp_path / "stroke"
    _, xyz, _ = write_stroke_bag(bag)
    r = trace_from_bag(bag, wrench_topic="ft/wrench", pose_topic="/tf", tip_frame="fingertip")
    assert r.base_frame == "world"
    np.testing.assert_allclose(r.trace.contact_xyz, xyz[:len(r.trace)] + BASE_IN_WORLD,
                               atol=1e-6)


def test_derived_normal_on_a_tilted_face(tmp_path):
    """No press direction: the normal comes from the forces and the path, on a 30 deg face."""
    normal = np.array([0.0, np.sin(np.radians(30)), np.cos(np.radians(30))])
    bag = tmp_path / "tilted"
    write_stroke_bag(bag, normal=normal, direction=(1, 0, 0))
    r = trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf", tip_frame="fingertip",
                       base_frame="base")
    assert r.normal_from == "derived"
    np.testing.assert_allclose(r.normal, normal, atol=1e-6)
    np.testing.assert_allclose(r.trace.f_tangential / r.trace.f_normal, MU, atol=1e-4)
    # pressing straight down instead would be wrong by the tilt: the split shows it
    wrong = trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf",
                           tip_frame="fingertip", base_frame="base", press_direction=(0, 0, -1))
    assert abs(np.median(wrong.trace.f_tangential / wrong.trace.f_normal) - MU) > 0.1


def test_pose_topic_with_a_sensor_aligned_with_the_tip(tmp_path):
    bag = tmp_path / "pose"
    _, xyz, _ = write_stroke_bag(bag, with_tf=False, wrench_frame="fingertip")
    with pytest.raises(InputError, match="pass --wrench-in-tip-frame"):
        trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tip_pose")
    r = trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tip_pose",
                       wrench_in_tip_frame=True, press_direction=(0, 0, -2))
    assert r.base_frame == "base"
    assert r.wrench_rotation == "tip"
    np.testing.assert_allclose(r.trace.contact_xyz, xyz[:len(r.trace)], atol=1e-6)
    np.testing.assert_allclose(r.trace.f_tangential / r.trace.f_normal, MU, atol=1e-4)


def test_pose_topic_with_forces_already_in_the_base_frame(tmp_path):
    bag = tmp_path / "base"
    write_stroke_bag(bag, with_tf=False, wrench_frame="base")
    r = trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tip_pose")
    assert r.wrench_rotation == "base"
    np.testing.assert_allclose(r.trace.f_normal, F_N, atol=1e-4)


def test_tare_removes_the_sensor_offset(tmp_path):
    bag = tmp_path / "untared"
    bias = (1.5, -0.7, 9.9)  # the hand's weight and drift, in the sensor frame
    write_stroke_bag(bag, bias=bias, free_time=0.2)
    untared = trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf",
                             tip_frame="fingertip", base_frame="base",
                             press_direction=(0, 0, -1))
    assert abs(np.median(untared.trace.f_normal) - F_N) > 1.0
    r = trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf", tip_frame="fingertip",
                       base_frame="base", press_direction=(0, 0, -1), tare_seconds=0.15)
    contact = r.trace.f_normal > 0.5
    np.testing.assert_allclose(r.trace.f_normal[contact], F_N, atol=1e-4)
    np.testing.assert_allclose(r.trace.f_tangential[contact], MU * F_N, atol=1e-4)


def test_split_and_derive_are_exact_on_synthetic_forces():
    rng = np.random.default_rng(2235)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    d = np.cross(n, rng.normal(size=3))
    d /= np.linalg.norm(d)
    s = np.linspace(0, 0.04, 50)
    xyz = s[:, None] * d
    force = np.tile(3.0 * n - 0.9 * d, (50, 1))
    np.testing.assert_allclose(derive_normal(xyz, force), n, atol=1e-9)
    fn, ft = split_forces(force, n)
    np.testing.assert_allclose(fn, 3.0)
    np.testing.assert_allclose(ft, 0.9)
    with pytest.raises(InputError, match="moved 0.0 mm while in contact"):
        derive_normal(np.zeros((50, 3)), force)
    with pytest.raises(InputError, match="too few to derive"):
        derive_normal(xyz, np.zeros((50, 3)))


# -- bad input ----------------------------------------------------------------------------


def test_missing_topic_names_the_topics_present(tmp_path):
    bag = tmp_path / "stroke"
    write_stroke_bag(bag)
    with pytest.raises(InputError, match=r"no topic '/wrench'; the bag has /ft/wrench "
                                         r"\(geometry_msgs/msg/WrenchStamped\)"):
        trace_from_bag(bag, wrench_topic="/wrench", pose_topic="/tf", tip_frame="fingertip")
    with pytest.raises(InputError, match="is geometry_msgs/msg/PoseStamped, expected "
                                         "geometry_msgs/msg/WrenchStamped"):
        trace_from_bag(bag, wrench_topic="/tip_pose", pose_topic="/tf", tip_frame="fingertip")
    with pytest.raises(InputError, match="no frame 'finger'; the tree has base, fingertip"):
        trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf", tip_frame="finger")
    with pytest.raises(InputError, match="needs --tip-frame"):
        trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf")
    no_tf = tmp_path / "no_tf"
    write_stroke_bag(no_tf, with_tf=False)
    with pytest.raises(InputError, match="no /tf or /tf_static topic"):
        trace_from_bag(no_tf, wrench_topic="/ft/wrench", pose_topic="/tf", tip_frame="x")


def test_out_of_order_stamps_are_refused(tmp_path):
    bag = tmp_path / "shuffled"
    write_stroke_bag(bag, shuffle_wrench=True)
    with pytest.raises(InputError, match=r"stamps of '/ft/wrench' go backwards at message "
                                         r"101 .*out of order"):
        trace_from_bag(bag, wrench_topic="/ft/wrench", pose_topic="/tf", tip_frame="fingertip")


def test_not_a_bag(tmp_path):
    with pytest.raises(InputError, match="no such bag"):
        trace_from_bag(tmp_path / "nope", wrench_topic="/w", pose_topic="/tf")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "metadata.yaml").write_text("not: a bag")
    with pytest.raises(InputError, match="not a readable rosbag"):
        trace_from_bag(tmp_path / "junk", wrench_topic="/w", pose_topic="/tf")


# -- the command --------------------------------------------------------------------------


def test_command_writes_the_trace_and_refuses_to_overwrite(tmp_path, capsys):
    bag = tmp_path / "stroke"
    write_stroke_bag(bag, storage="mcap")
    out = tmp_path / "trace.json"
    argv = ["trace", "from-bag", str(bag), "--wrench", "/ft/wrench", "--pose", "/tf",
            "--tip-frame", "fingertip", "--base-frame", "base", "--press-direction", "0", "0",
            "-1", "-o", str(out), "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["mu_median"] == pytest.approx(MU, abs=1e-4)
    assert len(read_trace(str(out))) == doc["samples"] > 400
    before = out.read_bytes()
    assert main(argv) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main([*argv, "--force"]) == 0


def test_command_error_leaves_no_file(tmp_path, capsys):
    bag = tmp_path / "shuffled"
    write_stroke_bag(bag, shuffle_wrench=True)
    out = tmp_path / "trace.json"
    assert main(["trace", "from-bag", str(bag), "--wrench", "/ft/wrench", "--pose", "/tf",
                 "--tip-frame", "fingertip", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fgrasp trace: error:")
    assert "go backwards" in err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == [bag]
