"""Hostile and careless input at the robot bridge: object files, the fgrasp command line
(one line and exit 2 for any bad input file), and the outputs no command overwrites unasked."""

import json

import numpy as np
import pytest
import trimesh

from fgrasp_app.cli import main
from fgrasp_core.checks import InputError
from robot_bridge.objects.library import load_object
from robot_bridge.objects.validate import validate_object

BOXES = {"format": "fgrasp-object-simple/1", "name": "two",
         "parts": [{"name": "a", "rgb": [0.5, 0.5, 0.5], "mu": 0.5, "mu_source": "test",
                    "mass": 0.1, "shapes": [{"type": "box", "half_extents": [0.02, 0.02, 0.02],
                                             "position": [0, 0, 0.02]}]}]}
TUBE = {"type": "tube", "outer_radius": 0.03, "inner_radius": 0.02, "length": 0.05}


def _file(tmp_path, doc, name="obj.json") -> str:
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return str(p)


def _with(**changes):
    doc = json.loads(json.dumps(BOXES))
    for path, value in changes.items():
        node = doc
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node[k]
        node[int(keys[-1]) if keys[-1].isdigit() else keys[-1]] = value
    return doc


@pytest.mark.parametrize(("doc", "field"), [
    (_with(parts__0__shapes=[{**TUBE, "segments": 1e308}]), "parts[0].shapes[0].segments"),
    (_with(parts__0__shapes=[{**TUBE, "outer_radius": 1e9}]), "parts[0].shapes[0].outer_radius"),
    (_with(rest={"xy": [1e9, 0]}), "rest.xy[0]"),
    (_with(rest={"yaw_deg": 1e300}), "rest.yaw_deg"),
    (_with(parts__0__shapes__0__position=[5.0, 0, 0]), "parts[0].shapes[0].position[0]"),
    (_with(parts=5), "parts"),
])
def test_object_values_out_of_range_are_problems(tmp_path, doc, field):
    result = validate_object(_file(tmp_path, doc))
    assert not result.ok
    assert field in {p.field for p in result.problems}, result.problems


def test_object_file_bytes_and_numbers_that_json_would_take(tmp_path):
    p = tmp_path / "obj.json"
    p.write_bytes(json.dumps(BOXES).encode().replace(b"test", b"t\xffst"))
    (problem,) = validate_object(p).problems
    assert (problem.code, "not UTF-8 text" in problem.message) == ("format", True)
    p.write_text(json.dumps(_with(parts__0__shapes__0__position=[float("nan"), 0, 0])))
    (problem,) = validate_object(p).problems
    assert problem.code == "nan"
    assert problem.field == "parts[0].shapes[0].position[0]"


def test_loader_bounds_the_values_the_schema_cannot_see(tmp_path):
    doc = _with(parts__0__shapes=[{**TUBE, "segments": 4.5}])
    with pytest.raises(InputError, match="segments: must be a whole number"):
        load_object(doc)
    with pytest.raises(InputError, match="segments: must be >= 2 and <= 256"):
        load_object(_with(parts__0__shapes=[{**TUBE, "segments": 1e308}]))
    with pytest.raises(InputError, match="rest.xy must be finite and within 1 m"):
        load_object(_with(rest={"xy": [float("nan"), 0.0]}))
    with pytest.raises(InputError, match="position and rpy must be finite"):
        load_object(_with(parts__0__shapes__0__position=[0, float("inf"), 0]))
    assert len(load_object(_with(parts__0__shapes=[{**TUBE, "segments": 256}])).parts[0]
               .primitives) == 256


def _bad_ply(tmp_path):
    p = tmp_path / "bad.ply"
    p.write_bytes(b"ply\nformat ascii 1.0\nelement junk 999999999999\nend_header\n")
    return str(p)


def _bad_json(tmp_path):
    p = tmp_path / "bad.json"
    p.write_bytes(b'{"grasps": [' + b"[" * 5000 + b"]" * 5000 + b"]}")
    return str(p)


@pytest.mark.parametrize("argv", [
    lambda t: ["plan", _bad_ply(t), "--samples", "10"],
    lambda t: ["compare", _bad_ply(t), "--uniform", "0.5"],
    lambda t: ["mesh", _bad_ply(t), "-o", str(t / "m.ply")],
    lambda t: ["estimate", _bad_ply(t), _bad_json(t), "-o", str(t / "e.ply")],
    lambda t: ["trial", "--object", "yellow_mug", "--grasps", _bad_json(t)],
    lambda t: ["trial", "--object", _bad_json(t), "--grasps", _bad_json(t)],
    lambda t: ["explore", "--object", _bad_json(t), "-o", str(t / "t.json"),
               "--cloud", str(t / "c.ply")],
    lambda t: ["serve", "--config", _bad_json(t), "--listen", "tcp/127.0.0.1:1"],
])
def test_a_bad_input_file_is_one_line_and_exit_2(tmp_path, capsys, argv):
    assert main(argv(tmp_path)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    assert ": error: " in err


def test_outputs_are_not_overwritten_without_force(tmp_path, capsys):
    kept = tmp_path / "kept.json"
    kept.write_text("mine")
    grasps = tmp_path / "g.json"
    grasps.write_text('{"grasps": []}')
    # refused before any simulation or planning starts
    assert main(["explore", "--object", "yellow_mug", "-o", str(kept),
                 "--cloud", str(tmp_path / "c.ply")]) == 2
    assert "-o " in capsys.readouterr().err
    assert main(["explore", "--object", "yellow_mug", "-o", str(tmp_path / "t.json"),
                 "--cloud", str(kept)]) == 2
    assert "--cloud " in capsys.readouterr().err
    assert main(["trial", "--object", "yellow_mug", "--grasps", str(grasps), "-o",
                 str(kept)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    (tmp_path / "demo").mkdir()
    (tmp_path / "demo" / "mug.ply").write_text("mine")
    assert main(["demo", "-o", str(tmp_path / "demo")]) == 2
    assert "not empty; pass --force" in capsys.readouterr().err
    assert main(["experiment", "paper", "-o", str(tmp_path / "demo")]) == 2
    assert kept.read_text() == "mine"
    assert (tmp_path / "demo" / "mug.ply").read_text() == "mine"


def test_a_failed_demo_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "demo-out"
    assert main(["demo", "-o", str(out), "--samples", "0"]) == 2
    assert not out.exists()


def test_an_inward_wound_mesh_is_turned_outward_and_says_so(caplog):
    from grasp_service.planner import plan
    from meshing.friction_mesh import FrictionMesh

    box = trimesh.creation.box((0.05, 0.05, 0.1)).subdivide_to_size(0.01)
    box.apply_translation([0, 0, 0.05])
    good = FrictionMesh.uniform(box, 0.5)
    inward = box.copy()
    inward.invert()
    assert inward.volume < 0
    with caplog.at_level("WARNING", logger="meshing.friction_mesh"):
        fixed = FrictionMesh(inward, np.full(len(inward.faces), 0.5), np.zeros(len(inward.faces)))
    assert fixed.reoriented
    assert not good.reoriented
    assert "wound inward" in caplog.text
    assert fixed.mesh.volume > 0
    assert inward.volume < 0  # the caller's mesh is not changed
    a = plan(good, n_samples=200, seed=0, friction="uniform:0.5")
    b = plan(fixed, n_samples=200, seed=0, friction="uniform:0.5")
    assert a.n_valid == b.n_valid > 0
