import json

import numpy as np
import pytest

from fgrasp_app.cli import main
from tests.grasp_service.friction_meshes import standing_box, two_material_box


@pytest.fixture
def mesh_file(tmp_path):
    path = tmp_path / "box.ply"
    two_material_box().to_ply(path)
    return str(path)


def test_plan_json_document(mesh_file, capsys):
    assert main(["plan", mesh_file, "--friction", "estimated", "--samples", "300", "--top", "3",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) >= {"grasps", "rejections", "timing"}
    assert 1 <= len(doc["grasps"]) <= 3
    q = [g["quality"] for g in doc["grasps"]]
    assert q == sorted(q, reverse=True)
    assert len(doc["grasps"][0]["pose"]["orientation"]) == 4


def test_plan_says_on_stderr_when_no_grasp_is_predicted_to_hold(mesh_file, capsys):
    assert main(["plan", mesh_file, "--samples", "300", "--top", "3", "--rank", "p_hold",
                 "--object-mass", "60", "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["hold_summary"]["none_predicted_to_hold"] is True
    assert f"warning: {doc['hold_summary']['warning']}" in captured.err
    assert main(["plan", mesh_file, "--samples", "300", "--top", "3", "--rank", "p_hold",
                 "--object-mass", "0.05", "--json"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_plan_table_png_and_exports(mesh_file, tmp_path, capsys):
    png = tmp_path / "g.png"
    out = tmp_path / "g.json"
    assert main(["plan", mesh_file, "--samples", "200", "--png", str(png), "--export", "moveit",
                 "--export-out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rank" in text
    assert "rejected:" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(out.read_text())[0]["grasp_quality"] > 0
    # outputs are never overwritten unasked
    assert main(["plan", mesh_file, "--samples", "50", "--png", str(png)]) == 2
    assert "exists; pass --force to overwrite it" in capsys.readouterr().err


def test_plan_errors_exit_2_with_a_message(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "missing.ply")]) == 2
    assert "cannot read" in capsys.readouterr().err
    plain = tmp_path / "plain.ply"
    from fgrasp_core.ply import write_ply

    m = standing_box()
    v = m.vertices
    write_ply({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}, m.faces, path=plain)
    assert main(["plan", str(plain), "--friction", "estimated"]) == 2
    assert "no 'mu' property" in capsys.readouterr().err
    # a plain mesh plans with a uniform guess
    assert main(["plan", str(plain), "--friction", "uniform:0.6", "--samples", "100",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert all(np.allclose(g["contact_mu"], 0.6) for g in doc["grasps"])
    assert main(["plan", str(plain), "--friction", "uniform:0.6", "--samples", "0"]) == 2
    err = capsys.readouterr().err  # the flag the user typed, not the library's name
    assert "--samples must be an integer" in err
    assert "n_samples" not in err


def test_plan_ranks_by_hold_with_a_given_mass(mesh_file, capsys):
    assert main(["plan", mesh_file, "--samples", "300", "--top", "4", "--rank", "p_hold",
                 "--object-mass", "0.5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rank"] == "p_hold"
    assert doc["object_mass"]["kg"] == 0.5
    keys = [(g["p_hold"], g["hold"]) for g in doc["grasps"]]
    assert keys == sorted(keys, reverse=True)
    assert main(["plan", mesh_file, "--samples", "300", "--top", "3", "--density", "300",
                 "--grip-force", "10", "--patch-radius", "0.01"]) == 0
    text = capsys.readouterr().out
    assert "ranked by quality" in text
    assert "kg/m^3" in text
    assert "p_hold" in text
    assert "hold:" in text


@pytest.mark.parametrize(("flag", "value"), [
    ("--object-mass", "-1"), ("--object-mass", "nan"), ("--density", "0"),
    ("--grip-force", "inf"), ("--grip-force", "0"), ("--patch-radius", "-0.01")])
def test_plan_refuses_bad_hold_inputs(mesh_file, capsys, flag, value):
    assert main(["plan", mesh_file, "--samples", "50", flag, value]) == 2
    assert flag in capsys.readouterr().err


def test_plan_flags_are_checked_in_their_own_units(mesh_file, capsys):
    # --max-tilt takes degrees, and its error says so (not radians from the planner)
    assert main(["plan", mesh_file, "--max-tilt", "200"]) == 2
    err = capsys.readouterr().err
    assert "--max-tilt: must be an angle in [0, 180] degrees, got 200" in err
    assert "rad" not in err
    # --support-z names the flag, not the function that parses it
    with pytest.raises(SystemExit) as exc:
        main(["plan", mesh_file, "--support-z", "nonsense"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --support-z: expected a height in metres or 'none', got 'nonsense'" in err
    assert "_support_z" not in err


def test_plan_refuses_export_names_of_another_format(mesh_file, tmp_path, capsys):
    for export, name in (("graspnet", "g.json"), ("moveit", "m.npy"), ("graspnet", "g")):
        out = tmp_path / name
        assert main(["plan", mesh_file, "--samples", "50", "--export", export,
                     "--export-out", str(out)]) == 2
        assert "--export-out" in capsys.readouterr().err
        assert list(tmp_path.glob(f"{name}*")) == []   # nothing written, no g.json.npy
    assert main(["plan", mesh_file, "--samples", "50", "--png", str(tmp_path / "g.jpg")]) == 2
    assert "--png" in capsys.readouterr().err
    assert main(["plan", mesh_file, "--samples", "50", "--export-out",
                 str(tmp_path / "x.json")]) == 2
    assert "--export-out needs --export" in capsys.readouterr().err
    out = tmp_path / "g.npy"
    assert main(["plan", mesh_file, "--samples", "200", "--export", "graspnet",
                 "--export-out", str(out)]) == 0
    assert np.load(out).shape[1] == 17
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.ply", "g.npy"]


def test_uniform_table_shows_no_map_sd(mesh_file, capsys):
    assert main(["plan", mesh_file, "--friction", "uniform:0.5", "--samples", "300"]) == 0
    rows = [ln.split() for ln in capsys.readouterr().out.splitlines()[2:]
            if ln.split() and ln.split()[0].isdigit()]
    assert rows
    assert all(r[5:9] == ["0.50", "0.50", "-", "-"] for r in rows)  # after hold, p_hold
    # the estimated table shows the map's SD at each contact (var 0.01: SD 0.10)
    assert main(["plan", mesh_file, "--friction", "estimated", "--samples", "300"]) == 0
    rows = [ln.split() for ln in capsys.readouterr().out.splitlines()[2:]
            if ln.split() and ln.split()[0].isdigit()]
    assert rows
    assert all(r[7:9] == ["0.10", "0.10"] for r in rows)


def test_plan_and_cli_share_the_top_k_default(mesh_file, capsys):
    import inspect

    from fgrasp_app.cli import build_parser
    from grasp_service.client import GraspClient
    from grasp_service.planner import plan

    default = inspect.signature(plan).parameters["top_k"].default
    assert inspect.signature(GraspClient.plan).parameters["top_k"].default == default
    assert build_parser().parse_args(["plan", mesh_file]).top == default
