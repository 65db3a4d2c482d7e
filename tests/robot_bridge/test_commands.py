"""The fgrasp objects / explore / trial commands."""

import json

import numpy as np
import pytest

from fgrasp_app.cli import main
from friction_model.haptics import read_trace
from friction_model.pointcloud import read_cloud
from grasp_service.grasp import Grasp, grasps_to_dicts


def test_objects_lists_and_prints_ground_truth(capsys):
    assert main(["objects", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["objects"]) == 15
    assert main(["objects", "yellow_mug", "--json"]) == 0
    mug = json.loads(capsys.readouterr().out)
    assert {p["name"]: p["mu"] for p in mug["parts"]}["rubber_band"] == 0.9
    assert main(["objects", "teapot"]) == 2
    assert "unknown object 'teapot'" in capsys.readouterr().err


def test_explore_writes_trace_and_cloud(tmp_path, capsys):
    trace, cloud = tmp_path / "t.json", tmp_path / "c.ply"
    assert main(["explore", "--object", "sandpaper_board", "-o", str(trace), "--cloud",
                 str(cloud), "--views", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["parts_crossed"]) == {"sandpaper", "red_paper"}
    assert len(read_trace(str(trace))) == out["samples"] > 50
    assert len(read_cloud(str(cloud))) == out["points"]
    assert main(["explore", "--object", "sandpaper_board", "-o", str(trace), "--cloud",
                 str(cloud), "--start", "0.9", "0.3", "0.01", "--end", "0.95", "0.3",
                 "0.01", "--force"]) == 2
    assert "misses the object" in capsys.readouterr().err
    assert main(["explore", "--object", "sandpaper_board", "-o", str(trace), "--cloud",
                 str(cloud), "--press", "0", "0", "-1", "--force"]) == 2
    assert "--press goes with --start and --end" in capsys.readouterr().err
    # a press along the path is refused before the arm moves
    assert main(["explore", "--object", "sandpaper_board", "-o", str(trace), "--cloud",
                 str(cloud), "--views", "1", "--start", "0.45", "0", "0.013", "--end", "0.55",
                 "0", "0.013", "--press", "1", "0", "0", "--force"]) == 2
    assert "runs along it" in capsys.readouterr().err


def test_trial_reads_grasps_document(tmp_path, capsys):
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[-1, 0, 0], [0, 1, 0], [0, 0, -1]])
    T[:3, 3] = [1.5, 0, 0.3]
    g = Grasp(T, 0.07, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2), np.zeros(2), 0, "x")
    f = tmp_path / "g.json"
    f.write_text(json.dumps({"grasps": grasps_to_dicts([g])}))
    assert main(["trial", "--object", "yellow_mug", "--grasps", str(f), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["successes"] == 0
    assert doc["trials"][0]["stage"] == "unreachable"
    assert main(["trial", "--object", "yellow_mug", "--grasps", str(f),
                 "--grasp-force", "30"]) == 2
    assert "grasp_force" in capsys.readouterr().err


@pytest.mark.parametrize(("text", "message"), [("{", "not valid JSON"),
                                               ('{"grasps": 3}', "expected a list")])
def test_trial_bad_file(tmp_path, capsys, text, message):
    f = tmp_path / "g.json"
    f.write_text(text)
    assert main(["trial", "--object", "yellow_mug", "--grasps", str(f)]) == 2
    assert message in capsys.readouterr().err
