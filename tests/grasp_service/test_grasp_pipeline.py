"""grasp_from_cloud and ``fgrasp grasp``: cloud + stroke -> ranked grasps in one call."""

import json

import numpy as np
import pytest

from fgrasp_app.cli import main
from fgrasp_core.checks import InputError
from friction_model.pipeline import estimate_friction
from grasp_service.grasp_pipeline import grasp_from_cloud
from grasp_service.planner import plan
from grasp_service.schema import VERSION, validate
from meshing import reconstruct
from meshing.friction_mesh import FrictionMesh
from tests.friction_model.friction_scenes import bands, box_scene, stroke


@pytest.fixture(scope="module")
def scene():
    """A 6 x 5 x 8 cm two-material box on the table (orange 0.45, purple 0.9), one stroke."""
    label_fn = bands([0.0])
    sc = box_scene(label_fn, [[0.9, 0.55, 0.1], [0.5, 0.1, 0.6]], [0.45, 0.9],
                   size=(0.06, 0.05, 0.08), seed=0)
    trace = stroke(sc, -0.025, 0.025, y=0.0, k=200, label_fn=label_fn, seed=1)
    return sc.cloud, trace


@pytest.fixture(scope="module")
def result(scene):
    return grasp_from_cloud(*scene, friction="lcb:2", top_k=5, seed=0)


def test_one_call_is_the_three_stages(scene, result):
    cloud, trace = scene
    est, _ = estimate_friction(cloud, trace, seed=0)
    fm = reconstruct(est, seed=0)
    ref = plan(fm, friction="lcb:2", top_k=5, seed=0)
    assert result.mesh.n_faces == fm.n_faces
    np.testing.assert_array_equal(result.mesh.face_mu, fm.face_mu)
    assert [g.quality for g in result.plan.grasps] == [g.quality for g in ref.grasps]
    assert result.plan.grasps, result.plan.explain()
    mus = sorted(m["mu"] for m in result.estimate_summary["materials"])
    assert mus == pytest.approx([0.45, 0.9], abs=0.05)
    assert set(result.timing) == {"estimate", "mesh", "plan", "total"}
    assert result.timing["total"] >= result.timing["mesh"] > 0


def test_reply_document_follows_its_schema(result):
    doc = result.to_dict()
    validate("grasp-reply", {"version": VERSION, "replica": "local", **doc})
    assert doc["mesh"]["n_faces"] == result.mesh.n_faces
    assert set(doc["stage_timing"]) == {"estimate", "mesh", "plan"}
    assert {"normals", "poisson", "decimate", "transfer"} <= set(doc["stage_timing"]["mesh"])
    assert "setup" in doc["stage_timing"]["plan"]


def test_the_main_job_ranks_by_p_hold_with_the_given_mass(scene, result):
    ranked = grasp_from_cloud(*scene, friction="lcb:2", top_k=5, seed=0,
                              plan_options={"rank": "p_hold", "object_mass": 0.25,
                                            "grip_force": 15.0})
    assert ranked.plan.rank == "p_hold"
    assert ranked.plan.object_mass.source == "object_mass"
    assert ranked.plan.object_mass.mass == 0.25
    keys = [(g.p_hold, g.hold) for g in ranked.plan.grasps]
    assert ranked.plan.grasps
    assert keys == sorted(keys, reverse=True)
    # the same candidates as the plan on the same mesh, ranked by p_hold
    ref = plan(ranked.mesh, friction="lcb:2", top_k=5, seed=0, rank="p_hold",
               object_mass=0.25, grip_force=15.0)
    assert [g.p_hold for g in ranked.plan.grasps] == [g.p_hold for g in ref.grasps]
    doc = ranked.to_dict()
    validate("grasp-reply", {"version": "fgrasp/2", "replica": "local", **doc})
    assert doc["hold_summary"]["rank"] == "p_hold"
    # without a mass the reconstructed mesh's volume x the default density, and it says so
    assert result.plan.object_mass.source == "default_density"
    assert all(g.hold is not None and g.p_hold is not None for g in result.plan.grasps)


def test_unknown_options_are_named(scene):
    with pytest.raises(InputError, match=r"plan_options: unknown option\(s\) speed"):
        grasp_from_cloud(*scene, plan_options={"speed": 2})
    with pytest.raises(InputError, match=r"mesh_options: unknown option\(s\) colour"):
        grasp_from_cloud(*scene, mesh_options={"colour": 1})
    # the hold inputs are checked before the estimate runs (no cloud, no trace: not reached)
    for opts, field in (({"object_mass": 0.0}, "object_mass"), ({"density": -3.0}, "density"),
                        ({"grip_force": float("nan")}, "grip_force"),
                        ({"rank": "weight"}, "rank"), ({"patch_radius": 0.5}, "patch_radius")):
        with pytest.raises(InputError) as exc:
            grasp_from_cloud(None, None, plan_options=opts)
        assert exc.value.field == field, opts


@pytest.fixture(scope="module")
def files(scene, tmp_path_factory):
    d = tmp_path_factory.mktemp("grasp")
    cloud, trace = scene
    cloud.to_ply(str(d / "cloud.ply"))
    (d / "trace.json").write_text(json.dumps(trace.to_dict()))
    return d


def test_command_prints_the_grasps_and_writes_the_mesh(files, scene, capsys):
    from friction_model.pointcloud import read_cloud

    # what the file holds (colours as bytes): the command's answer is the call's on it
    result = grasp_from_cloud(read_cloud(str(files / "cloud.ply")), scene[1], top_k=5)
    out = files / "mesh.ply"
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"), "--json",
                 "-o", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [g["quality"] for g in doc["grasps"]] == \
        pytest.approx([g.quality for g in result.plan.grasps])
    assert {"read", "estimate", "mesh", "plan", "write", "total"} <= set(doc["timing"])
    assert FrictionMesh.from_ply(str(out)).n_faces == doc["mesh"]["n_faces"]
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"), "-o",
                 str(out)]) == 2
    assert "mesh.ply: exists; pass --force to overwrite it" in capsys.readouterr().err
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"), "--top", "2",
                 "-o", str(out), "--force"]) == 0
    text = capsys.readouterr().out
    assert "friction mode: lcb:2" in text
    assert "materials: 0.45" in text
    assert "mesh:" in text
    assert "time (s):" in text


def test_command_ranks_by_p_hold(files, scene, capsys):
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"), "--rank",
                 "p_hold", "--object-mass", "0.25", "--top", "3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rank"] == "p_hold"
    assert doc["object_mass"]["kg"] == 0.25
    keys = [(g["p_hold"], g["hold"]) for g in doc["grasps"]]
    assert keys
    assert keys == sorted(keys, reverse=True)
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"), "--rank",
                 "hold", "--density", "600", "--top", "2"]) == 0
    text = capsys.readouterr().out
    assert "ranked by hold" in text
    assert "x 600 kg/m^3" in text


def test_command_warns_on_stderr_when_no_grasp_is_predicted_to_hold(files, capsys):
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"), "--rank",
                 "p_hold", "--object-mass", "80", "--top", "3"]) == 0
    captured = capsys.readouterr()
    assert "warning: none of the" in captured.err
    assert "predicted to hold (p_hold >= 0.5)" in captured.err
    assert "none of the" in captured.out              # the table's hold line says it too


@pytest.mark.parametrize(("flag", "value"), [
    ("--object-mass", "0"), ("--density", "nan"), ("--grip-force", "-5"),
    ("--torsion-radius", "1")])
def test_command_refuses_bad_hold_inputs_before_any_work(files, capsys, flag, value):
    # the trace path does not exist: the option is refused before anything is read
    assert main(["grasp", str(files / "cloud.ply"), str(files / "no-trace.json"), flag,
                 value]) == 2
    err = capsys.readouterr().err
    assert flag in err
    assert "no-trace.json" not in err


def test_command_errors_exit_2(files, capsys):
    assert main(["grasp", str(files / "missing.ply"), str(files / "trace.json")]) == 2
    assert "missing.ply" in capsys.readouterr().err
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"),
                 "--friction", "sticky"]) == 2
    assert "friction" in capsys.readouterr().err
    assert main(["grasp", str(files / "cloud.ply"), str(files / "trace.json"),
                 "--top", "0"]) == 2
    assert "--top: must be >= 1" in capsys.readouterr().err
