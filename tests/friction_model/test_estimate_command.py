"""``fgrasp estimate``: output file, --json summary, --png, refusing to overwrite."""

import json

import numpy as np
import pytest

from fgrasp_app.cli import build_parser, main
from friction_model import EstimatedCloud, InputError, read_cloud
from tests.friction_model.friction_scenes import three_material_scene


def _run(argv):
    args = build_parser().parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("estimate")
    scene, trace, _ = three_material_scene()
    scene.cloud.to_ply(str(d / "scene.ply"))
    trace.to_json(str(d / "trace.json"))
    return d


def test_estimate_json_and_ply(inputs, capsys):
    out = inputs / "out.ply"
    assert _run(["estimate", str(inputs / "scene.ply"), str(inputs / "trace.json"),
                 "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    est = EstimatedCloud.from_ply(str(out))
    assert len(est) == summary["n_object_points"]
    # object points only: nothing on the table, nothing far away
    assert est.cloud.xyz[:, 2].min() > 0.005
    assert np.linalg.norm(est.cloud.xyz, axis=1).max() < 1.5
    assert summary["n_materials"] == 2
    np.testing.assert_allclose(sorted(m["mu"] for m in summary["materials"]), [0.3, 0.8],
                               atol=0.02)
    assert set(summary["dropped"]) == {"plane", "distance", "outliers", "samples_low_force",
                                       "samples_far", "samples_edge",
                                       "samples_transient", "samples_implausible"}
    assert "mu" in read_cloud(str(out)).extra


def test_refuses_to_overwrite_without_force(inputs, capsys):
    out = inputs / "exists.ply"
    out.write_bytes(b"keep me")
    argv = ["estimate", str(inputs / "scene.ply"), str(inputs / "trace.json"), "-o", str(out)]
    with pytest.raises(InputError, match="exists; pass --force"):
        _run(argv)
    assert out.read_bytes() == b"keep me"
    assert _run([*argv, "--force", "--materials", "2"]) == 0
    text = capsys.readouterr().out
    assert "material 0: mu 0.30" in text
    assert "material 1: mu 0.80" in text
    assert EstimatedCloud.from_ply(str(out)).mu.size > 0


def test_png(inputs, capsys):
    out = inputs / "png.ply"
    prefix = str(inputs / "pic")
    assert _run(["estimate", str(inputs / "scene.ply"), str(inputs / "trace.json"),
                 "-o", str(out), "--png", prefix, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["png"] == [prefix + "_maps.png", prefix + "_density.png"]
    for p in summary["png"]:
        with open(p, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_bad_arguments(inputs):
    base = ["estimate", str(inputs / "scene.ply"), str(inputs / "trace.json")]
    with pytest.raises(InputError, match="--materials: must be >= 1"):
        _run([*base, "-o", str(inputs / "a.ply"), "--materials", "0"])
    with pytest.raises(InputError, match="--plane: expected"):
        _run([*base, "-o", str(inputs / "a.ply"), "--plane", "floor"])
    with pytest.raises(InputError, match="does not exist"):
        _run([*base, "-o", str(inputs / "no" / "a.ply")])
    with pytest.raises(InputError, match="cannot read"):
        _run(["estimate", str(inputs / "missing.ply"), str(inputs / "trace.json"),
              "-o", str(inputs / "a.ply")])


def test_entry_point_exit_status(inputs, capsys):
    """The real ``fgrasp`` prints a one-line error and exits 2 on bad input."""
    out = inputs / "ep.ply"
    out.write_bytes(b"x")
    assert main(["estimate", str(inputs / "scene.ply"), str(inputs / "trace.json"), "-o",
                 str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err == (f"fgrasp estimate: error: -o {out}: exists; pass --force to "
                            f"overwrite it\n")
    assert captured.out == ""
    assert out.read_bytes() == b"x"


def test_cloud_file_with_0_255_float_colours(inputs, tmp_path):
    from fgrasp_core.ply import write_ply

    xyz = np.random.default_rng(0).uniform(0, 0.1, (50, 3))
    path = tmp_path / "bad.ply"
    write_ply({"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
               "red": np.full(50, 200.0), "green": np.full(50, 30.0),
               "blue": np.full(50, 30.0)}, path=str(path))
    with pytest.raises(InputError, match="look like 0-255 values"):
        _run(["estimate", str(path), str(inputs / "trace.json"), "-o", str(tmp_path / "o.ply")])


def test_output_name_must_end_in_ply(inputs, tmp_path):
    out = tmp_path / "x.txt"
    with pytest.raises(InputError, match=r"-o .*x\.txt: this writes a PLY point cloud, but the "
                                         r"name ends in '\.txt'"):
        _run(["estimate", str(inputs / "scene.ply"), str(inputs / "trace.json"), "-o", str(out)])
    assert not out.exists()


def test_summary_lines_name_every_dropped_sample_kind():
    from friction_model.commands import format_estimate_summary

    d = {"plane": 1, "distance": 2, "outliers": 3, "samples_low_force": 4,
         "samples_transient": 5, "samples_implausible": 6, "samples_far": 7, "samples_edge": 8}
    text = format_estimate_summary({"output": "e.ply", "dropped": d, "n_samples": 50,
                                    "n_samples_used": 20, "materials": []})
    for words, n in (("low force", 4), ("transient", 5), ("implausible", 6), ("far", 7),
                     ("at a colour edge", 8)):
        assert f"{words} {n}" in text
