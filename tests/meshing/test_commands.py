import json

import numpy as np
import pytest

from fgrasp_app.cli import build_parser
from fgrasp_core.checks import InputError
from friction_model.pointcloud import PointCloud
from meshing import FrictionMesh
from tests.meshing.meshing_clouds import TOP, sphere_cloud


def _run(argv):
    args = build_parser().parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def cloud_ply(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "cloud.ply"
    cloud, _ = sphere_cloud(1500, seed=0)
    cloud.to_ply(str(path))
    return path


def test_mesh_writes_a_friction_mesh_and_json_summary(cloud_ply, tmp_path, capsys):
    out = tmp_path / "mesh.ply"
    assert _run(["mesh", str(cloud_ply), "-o", str(out), "--depth", "5", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    fm = FrictionMesh.from_ply(str(out))
    assert summary["faces"] == fm.n_faces
    assert summary["vertices"] == len(fm.mesh.vertices)
    assert summary["watertight"] is fm.mesh.is_watertight
    assert summary["mu"]["max"] == pytest.approx(TOP[0])
    assert summary["mu"]["min"] == pytest.approx(0.2)
    assert summary["mu_source"] == "cloud"
    assert {"read", "normals", "poisson", "trim", "crop", "clean", "transfer",
            "write"} <= set(summary["timing"])


def test_mesh_table_and_png(cloud_ply, tmp_path, capsys):
    out, png = tmp_path / "mesh.ply", tmp_path / "mesh.png"
    assert _run(["mesh", str(cloud_ply), "-o", str(out), "--depth", "5", "--png",
                 str(png)]) == 0
    text = capsys.readouterr().out
    assert "faces" in text
    assert "watertight  " in text
    assert "mu          0.200 .. 1.000" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_existing_output_is_not_overwritten_without_force(cloud_ply, tmp_path):
    out = tmp_path / "mesh.ply"
    out.write_bytes(b"keep me")
    with pytest.raises(InputError, match=r"-o .*mesh.ply: exists; pass --force to overwrite it"):
        _run(["mesh", str(cloud_ply), "-o", str(out), "--depth", "5"])
    assert out.read_bytes() == b"keep me"
    assert _run(["mesh", str(cloud_ply), "-o", str(out), "--depth", "5", "--force",
                 "--json"]) == 0
    assert FrictionMesh.from_ply(str(out)).n_faces > 0


def test_missing_mu_points_to_estimate_and_default_mu(tmp_path, capsys):
    cloud, _ = sphere_cloud(800, seed=1)
    bare = tmp_path / "bare.ply"
    PointCloud(cloud.xyz, cloud.rgb).to_ply(str(bare))
    out = tmp_path / "mesh.ply"
    with pytest.raises(InputError, match=r"no per-point 'mu'.*fgrasp estimate.*--default-mu"):
        _run(["mesh", str(bare), "-o", str(out), "--depth", "5"])
    assert not out.exists()
    assert _run(["mesh", str(bare), "-o", str(out), "--depth", "5", "--default-mu", "0.6",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mu_source"] == "default"
    assert (FrictionMesh.from_ply(str(out)).face_mu == np.float32(0.6)).all()


def test_bad_files_and_paths_are_named(tmp_path):
    with pytest.raises(InputError, match=r"nope\.ply: cannot read"):
        _run(["mesh", str(tmp_path / "nope.ply"), "-o", str(tmp_path / "m.ply")])
    with pytest.raises(InputError, match=r"directory .* does not exist"):
        _run(["mesh", "x.ply", "-o", str(tmp_path / "no" / "m.ply")])
    garbage = tmp_path / "g.ply"
    garbage.write_bytes(b"not a ply")
    with pytest.raises(InputError, match=r"not a PLY file"):
        _run(["mesh", str(garbage), "-o", str(tmp_path / "m.ply")])
    nan = tmp_path / "nan.ply"
    cloud, _ = sphere_cloud(300, seed=2)
    xyz = cloud.xyz.copy()
    xyz[5, 1] = np.nan
    from fgrasp_core.ply import write_ply
    write_ply({"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}, path=str(nan))
    with pytest.raises(InputError, match=r"NaN"):
        _run(["mesh", str(nan), "-o", str(tmp_path / "m.ply"), "--default-mu", "0.5"])


def test_millimetre_cloud_is_refused(tmp_path):
    cloud, _ = sphere_cloud(300, seed=3)
    mm = tmp_path / "mm.ply"
    PointCloud(cloud.xyz * 1000, cloud.rgb, extra=dict(cloud.extra)).to_ply(str(mm))
    with pytest.raises(InputError, match=r"millimetres"):
        _run(["mesh", str(mm), "-o", str(tmp_path / "m.ply")])


def test_viewpoint_and_estimate_normals_options(tmp_path, capsys):
    cloud, _ = sphere_cloud(800, seed=4, with_normals=True)
    src = tmp_path / "c.ply"
    PointCloud(cloud.xyz, cloud.rgb, 2 * cloud.normals, dict(cloud.extra)).to_ply(str(src))
    out = tmp_path / "m.ply"
    with pytest.raises(InputError, match=r"not unit length"):
        _run(["mesh", str(src), "-o", str(out), "--depth", "5"])
    assert _run(["mesh", str(src), "-o", str(out), "--depth", "5", "--estimate-normals",
                 "--viewpoint", "0", "0", "1", "--viewpoint", "1", "0", "0.05", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["normals_estimated"] is True


def test_output_names_must_say_ply_and_png(cloud_ply, tmp_path):
    with pytest.raises(InputError, match=r"out\.obj: this writes a PLY friction mesh, but the "
                                         r"name ends in '\.obj'"):
        _run(["mesh", str(cloud_ply), "-o", str(tmp_path / "out.obj")])
    with pytest.raises(InputError, match=r"--png .*m\.jpg: this writes a PNG picture"):
        _run(["mesh", str(cloud_ply), "-o", str(tmp_path / "m.ply"), "--png",
              str(tmp_path / "m.jpg")])
    assert list(tmp_path.iterdir()) == []
