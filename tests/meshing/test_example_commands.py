"""``fgrasp example``: the bundled friction mesh a new user starts from."""

import json

import numpy as np
import pytest

from fgrasp_app.cli import main
from meshing import FrictionMesh
from meshing.examples import two_material_mug


def test_example_mug_is_the_demo_mug(tmp_path, capsys):
    out = tmp_path / "mug.ply"
    assert main(["example", "mug", "-o", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["faces"] == 5888
    assert doc["mu"] == [0.1, 1.0]
    written, built = FrictionMesh.from_ply(str(out)), two_material_mug()
    np.testing.assert_allclose(written.face_mu, built.face_mu, atol=1e-6)  # float32 in PLY
    np.testing.assert_allclose(written.face_mu_var, built.face_mu_var, atol=1e-6)
    np.testing.assert_allclose(written.mesh.vertices, built.mesh.vertices)
    assert out.read_bytes() == built.to_ply()          # the same bytes on every call


def test_example_keeps_what_exists_and_refuses_other_formats(tmp_path, capsys):
    out = tmp_path / "mug.ply"
    out.write_bytes(b"mine")
    assert main(["example", "mug", "-o", str(out)]) == 2
    assert "exists; pass --force to overwrite it" in capsys.readouterr().err
    assert out.read_bytes() == b"mine"
    assert main(["example", "mug", "-o", str(out), "--force"]) == 0
    assert "5888 faces" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["example", "teapot", "-o", str(tmp_path / "t.ply")])
    assert main(["example", "mug", "-o", str(tmp_path / "mug.obj")]) == 2
    assert "name ends in '.obj'" in capsys.readouterr().err
    assert main(["example", "mug", "-o", str(tmp_path / "no" / "mug.ply")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_the_written_mug_plans(tmp_path, capsys):
    out = tmp_path / "mug.ply"
    assert main(["example", "mug", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["plan", str(out), "--samples", "300", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grasps"]
    assert all(mu == [1.0, 1.0] for mu in
                                 (g["contact_mu"] for g in doc["grasps"][:1]))
