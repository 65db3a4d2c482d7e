"""Object files that cannot be stroked: a stroke that misses, an object too small, a
material with no faces. Each is a clear error naming the field, never a traceback."""

import json

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from fgrasp_core.ply import write_ply
from robot_bridge.objects import choose_stroke, load_object
from robot_bridge.objects.validate import validate_object


def _box_file(tmp_path, half, **extra):
    doc = {"format": "fgrasp-object/1", "name": "block", "rest": {"xy": [0.5, 0.0]},
           "parts": [{"name": "wood", "rgb": [0.6, 0.4, 0.2], "mu": 0.4, "mu_source": "test",
                      "mass": 0.1, "shapes": [{"type": "box", "half_extents": half}]}],
           **extra}
    path = tmp_path / "block.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_a_file_stroke_that_misses_the_object(tmp_path, capsys):
    from fgrasp_app.cli import main

    path = _box_file(tmp_path, [0.05, 0.04, 0.02],
                     stroke={"start": [0.2, 0.0, 0.02], "end": [0.25, 0.0, 0.02]})
    with pytest.raises(InputError, match=r"^stroke: the object file's stroke .* misses the "
                                         r"object") as info:
        choose_stroke(load_object(path))
    assert info.value.field == "stroke"
    v = validate_object(path)
    assert [p.field for p in v.problems] == ["stroke"]
    assert main(["objects", "validate", path]) == 1
    out = capsys.readouterr()
    assert "misses the object" in out.out + out.err
    assert "Traceback" not in out.err
    # a stroke on the top face is fine
    ok = _box_file(tmp_path, [0.05, 0.04, 0.02],
                   stroke={"start": [-0.03, 0.0, 0.02], "end": [0.03, 0.0, 0.02]})
    assert validate_object(ok).ok
    start, end = choose_stroke(load_object(ok))
    assert np.allclose(end - start, [0.06, 0.0, 0.0])


def test_an_object_too_small_to_stroke(tmp_path, capsys):
    from fgrasp_app.cli import main

    path = _box_file(tmp_path, [0.01, 0.01, 0.01])
    with pytest.raises(InputError, match=r"'block' is too small or too curved to stroke: no "
                                         r"flat face is 0\.03 m long .* 0\.020 x 0\.020 x "
                                         r"0\.020 m\); give the object file a 'stroke'") as info:
        choose_stroke(load_object(path))
    assert info.value.field == "object"
    assert main(["explore", "--object", path, "-o", str(tmp_path / "t.json"),
                 "--cloud", str(tmp_path / "c.ply")]) == 2
    err = capsys.readouterr().err
    assert "too small or too curved to stroke" in err
    assert "Traceback" not in err
    assert not (tmp_path / "t.json").exists()


def test_a_material_with_no_faces(tmp_path, capsys):
    from fgrasp_app.cli import main

    v = np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.05]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    write_ply({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}, f,
              {"material": np.array([0, 0, 1, 1], np.int32)}, path=tmp_path / "tet.ply")
    mat = {"rgb": [0.5, 0.5, 0.5], "mu": 0.3, "mu_source": "test", "mass": 0.05}
    doc = {"format": "fgrasp-object/1", "name": "tet", "mesh": {"file": "tet.ply"},
           "materials": {"0": mat, "1": mat, "2": mat}}
    path = tmp_path / "tet.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"materials: 2 has no faces in 'tet\.ply'") as info:
        load_object(str(path))
    assert info.value.field == "materials"
    v = validate_object(path)
    assert [p.field for p in v.problems] == ["materials"]
    assert main(["objects", "--object", str(path)]) == 2
    err = capsys.readouterr().err
    assert "2 has no faces" in err
    assert "Traceback" not in err
