"""One GraspPlanning request planned in-process: targets, friction, grasps, error codes."""

import numpy as np
import pytest
import trimesh

from fgrasp_core.checks import InputError
from grasp_service.planner import plan
from grasp_service.ros2.grasp_planning import Ros2Settings, answer_request, error_codes
from grasp_service.store import ObjectStore
from meshing.examples import two_material_mug

from . import rmw_client as rc

CODES = error_codes("jazzy")
FAST = dict(n_samples=300, top_k=3)


@pytest.fixture(scope="module")
def mug():
    return two_material_mug()


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, mug):
    d = tmp_path_factory.mktemp("ros2data")
    ObjectStore(d).put("mug", mug.to_ply())
    return str(d)


def answer(data_dir, payload, **settings):
    data, summary = answer_request(payload, Ros2Settings(**{**FAST, **settings}), data_dir)
    resp = rc.read_response(data, humble=settings.get("distro") == "humble")
    return resp, summary


def test_stored_object_gives_the_planners_grasps(data_dir, mug):
    resp, summary = answer(data_dir, rc.grasp_planning_request("mug"))
    code = resp["error_code"]
    assert code["val"] == CODES["SUCCESS"], code
    assert code["source"] == "friction_grasp"
    assert "planned with estimated friction" in code["message"]
    ref = plan(mug, friction="estimated", seed=0, support_z=0.0, **FAST)
    assert [g["grasp_quality"] for g in resp["grasps"]] == [g.quality for g in ref.grasps]
    for i, (got, g) in enumerate(zip(resp["grasps"], ref.grasps, strict=True)):
        assert got["id"] == f"mug/{i}"
        assert got["grasp_pose"]["header"]["frame_id"] == "world"
        approach = g.pose[:3, 2]
        # grasp_pose is the hand frame 0.1034 m behind the fingertip centre
        np.testing.assert_allclose(got["grasp_pose"]["pose"]["position"],
                                   g.pose[:3, 3] - 0.1034 * approach, atol=1e-12)
        q = got["grasp_pose"]["pose"]["orientation"]
        from scipy.spatial.transform import Rotation

        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), g.pose[:3, :3],
                                   atol=1e-9)
        np.testing.assert_allclose(got["pre_grasp_approach"]["vector"], approach, atol=1e-12)
        np.testing.assert_allclose(got["post_grasp_retreat"]["vector"], -approach, atol=1e-12)
        assert got["pre_grasp_approach"]["desired_distance"] == pytest.approx(0.10)
        pre, close = got["pre_grasp_posture"]["points"][0], got["grasp_posture"]["points"][0]
        assert got["grasp_posture"]["joint_names"] == ["panda_finger_joint1",
                                                       "panda_finger_joint2"]
        assert pre["positions"][0] == pytest.approx(min(g.width + 0.02, 0.08) / 2)
        assert close["positions"][0] < g.width / 2 < pre["positions"][0]
        assert close["effort"] == [20.0, 20.0]
        assert got["max_contact_force"] == 20.0
        assert got["allowed_touch_objects"] == ["mug"]
    assert summary["n_grasps"] == 3


def test_request_geometry_takes_the_stored_map(data_dir, mug):
    v, f = mug.mesh.vertices, mug.mesh.faces
    resp, _ = answer(data_dir, rc.grasp_planning_request("mug", vertices=v, triangles=f))
    assert resp["error_code"]["val"] == CODES["SUCCESS"], resp["error_code"]
    assert "with the map stored for 'mug'" in resp["error_code"]["message"]
    # the same mesh moved 0.3 m is not where the map was estimated
    resp, _ = answer(data_dir, rc.grasp_planning_request("mug", vertices=v, triangles=f,
                                                         pose_xyz=(0.3, 0.0, 0.0)))
    assert resp["error_code"]["val"] == CODES["FRAME_TRANSFORM_FAILURE"]
    assert "lies away from the friction map stored for 'mug'" in resp["error_code"]["message"]
    assert resp["grasps"] == []


def test_primitives_need_a_map_or_a_fallback(data_dir):
    box = [(1, (0.05, 0.05, 0.1))]
    resp, _ = answer(data_dir, rc.grasp_planning_request("box", primitives=box,
                                                         pose_xyz=(0, 0, 0.05)))
    assert resp["error_code"]["val"] == CODES["INVALID_OBJECT_NAME"]
    assert "--ros-fallback-mu" in resp["error_code"]["message"]
    resp, _ = answer(data_dir, rc.grasp_planning_request("box", primitives=box,
                                                         pose_xyz=(0, 0, 0.05)),
                     fallback_mu=0.6)
    assert resp["error_code"]["val"] == CODES["SUCCESS"], resp["error_code"]
    assert "uniform:0.6 friction" in resp["error_code"]["message"]
    assert len(resp["grasps"]) == 3
    # a uniform mode plans even a stored object without its map
    resp, _ = answer(data_dir, rc.grasp_planning_request("mug"), friction="uniform:0.3")
    assert "planned with uniform:0.3 friction" in resp["error_code"]["message"]


def test_uniform_friction_changes_the_ranking_not_the_geometry(data_dir, mug):
    lo, _ = answer(data_dir, rc.grasp_planning_request("mug"), friction="uniform:0.2")
    hi, _ = answer(data_dir, rc.grasp_planning_request("mug"), friction="uniform:0.8")
    q_lo = [g["grasp_quality"] for g in lo["grasps"]]
    q_hi = [g["grasp_quality"] for g in hi["grasps"]]
    assert q_lo == sorted(q_lo, reverse=True)
    assert max(q_hi) > max(q_lo)  # more friction, a larger wrench space


@pytest.mark.parametrize(("kw", "code", "match"), [
    (dict(object_id="nope"), "INVALID_OBJECT_NAME", "no object 'nope' is stored"),
    (dict(object_id=""), "INVALID_OBJECT_NAME", "the target has no id, no mesh"),
    (dict(object_id="../etc"), "INVALID_OBJECT_NAME", "is not a valid object id"),
    (dict(object_id="m", vertices=[(0, 0, 0), (1, 0, 0), (0, 1, 0)], triangles=[(0, 1, 5)]),
     "FAILURE", r"target.meshes\[0\]: a triangle uses vertex 5 of 3"),
    (dict(object_id="m", primitives=[(1, (0.05, 0.05))]), "FAILURE",
     r"a BOX needs 3 positive dimensions"),
    (dict(object_id="m", primitives=[(5, (0.1, 0.1))]), "FAILURE", "PRISM is not supported"),
    (dict(object_id="m", primitives=[(2, (0.03,))], pose_q=(0.0, 0.0, 0.0, 0.0)), "FAILURE",
     r"target.pose.orientation: quaternion \(x, y, z, w\) must have unit norm, got 0"),
    (dict(object_id="m", primitives=[(1, (0.5, 0.5, 0.5))]), "PLANNING_FAILED",
     "no grasp on the request's geometry.*width"),
])
def test_refusals(data_dir, kw, code, match):
    oid = kw.pop("object_id")
    resp, summary = answer(data_dir, rc.grasp_planning_request(oid, support_surfaces=(), **kw),
                           fallback_mu=0.5)
    assert resp["error_code"]["val"] == CODES[code], resp["error_code"]
    assert summary["code"] == code
    import re

    assert re.search(match, resp["error_code"]["message"]), resp["error_code"]["message"]
    assert resp["grasps"] == []


@pytest.mark.parametrize("payload", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" + b"\xff" * 9,
                                     rc.grasp_planning_request("mug")[:-3]])
def test_bad_cdr_is_a_communication_failure(data_dir, payload):
    resp, _ = answer(data_dir, payload)
    assert resp["error_code"]["val"] == CODES["COMMUNICATION_FAILURE"]
    assert resp["error_code"]["message"].startswith("request: payload:")


def test_humble_response_has_only_the_code(data_dir):
    resp, _ = answer(data_dir, rc.grasp_planning_request("mug"), distro="humble")
    assert resp["error_code"] == {"val": 1}
    assert len(resp["grasps"]) == 3


@pytest.mark.parametrize("rank", ["hold", "p_hold"])
def test_grasp_quality_is_the_score_the_settings_rank_by(data_dir, mug, rank):
    resp, _ = answer(data_dir, rc.grasp_planning_request("mug"), rank=rank, grasp_force=15.0,
                     density=800.0)
    code = resp["error_code"]
    assert code["val"] == CODES["SUCCESS"], code
    assert f"grasp_quality is {'p_hold' if rank == 'p_hold' else 'the hold margin'}" \
        in code["message"]
    # the planner's own ranking with the same grip force (the commanded one) and density
    ref = plan(mug, friction="estimated", seed=0, support_z=0.0, rank=rank, grip_force=15.0,
               density=800.0, **FAST)
    assert ref.grasps
    assert [g["grasp_quality"] for g in resp["grasps"]] == \
        [getattr(g, rank) for g in ref.grasps]
    scores = [g["grasp_quality"] for g in resp["grasps"]]
    assert scores == sorted(scores, reverse=True)
    # ranked by quality (the default) it is the Ferrari-Canny epsilon, in that order
    quality, _ = answer(data_dir, rc.grasp_planning_request("mug"))
    assert "Ferrari-Canny L1 epsilon" in quality["error_code"]["message"]


def test_ros_rank_and_density_options(tmp_path):
    import argparse

    from grasp_service.ros2.commands import add_ros2_args, ros2_settings

    p = argparse.ArgumentParser()
    add_ros2_args(p)
    s = ros2_settings(p.parse_args(["--ros2", "--ros-rank", "p_hold", "--ros-density", "700"]))
    assert (s.rank, s.density) == ("p_hold", 700.0)
    assert ros2_settings(p.parse_args(["--ros2"])).rank == "quality"
    with pytest.raises(InputError, match="--ros-rank needs --ros2"):
        ros2_settings(p.parse_args(["--ros-rank", "hold"]))
    with pytest.raises(InputError, match="--ros-density: density: must be a finite number"):
        ros2_settings(p.parse_args(["--ros2", "--ros-density", "-1"]))


def test_settings_are_checked():
    for kw, match in [(dict(domain=300), "--ros-domain: expected an integer in \\[0, 232\\]"),
                      (dict(name="bad name"), "--ros-name: 'bad name' is not a ROS name"),
                      (dict(node="a/b"), "--ros-node"),
                      (dict(distro="iron"), "--ros-distro: expected one of jazzy, humble"),
                      (dict(friction="bogus"), "friction mode 'bogus'"),
                      (dict(fallback_mu=-1.0), "--ros-fallback-mu: expected a friction"),
                      (dict(tcp_offset=2.0), "--ros-tcp-offset"),
                      (dict(frame="a b"), "--ros-frame"),
                      (dict(rank="weight"), "--ros-rank: expected one of quality, hold"),
                      (dict(density=float("nan")), "--ros-density"),
                      (dict(grasp_force=2000.0), "--ros-grasp-force: expected a value in")]:
        with pytest.raises(InputError, match=match):
            Ros2Settings(**kw)


def test_cone_and_cylinder_are_centred(data_dir):
    from grasp_service.ros2.cdr import ros2_types
    from grasp_service.ros2.grasp_planning import REQUEST, target_geometry

    types = ros2_types()
    for kind in (3, 4):
        req = types.decode(rc.grasp_planning_request("m", primitives=[(kind, (0.1, 0.03))]),
                           REQUEST)
        m = target_geometry(req.target, 10_000)
        assert isinstance(m, trimesh.Trimesh)
        np.testing.assert_allclose(m.bounds[:, 2], [-0.05, 0.05], atol=1e-12)
