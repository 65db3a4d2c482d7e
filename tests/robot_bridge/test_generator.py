"""The held-out object generator: determinism, exact material cuts, valid object files."""

import json

import numpy as np
import pytest

from friction_model.checks import InputError
from robot_bridge.objects import load_object
from robot_bridge.objects.generator import (
    MU_RANGE,
    SHAPE_KINDS,
    _cut,
    generate_object,
)
from robot_bridge.objects.validate import validate_object


def test_same_seed_same_files_other_seed_other_object(tmp_path):
    a = generate_object(7, tmp_path / "a")
    b = generate_object(7, tmp_path / "b")
    c = generate_object(8, tmp_path / "c")
    for x, y in ((a.file, b.file), (a.mesh_file, b.mesh_file)):
        assert open(x, "rb").read() == open(y, "rb").read()
    assert open(a.mesh_file, "rb").read() != open(c.mesh_file, "rb").read()


@pytest.mark.parametrize("kind", SHAPE_KINDS)
def test_every_shape_family_gives_a_valid_multi_material_object(tmp_path, kind):
    g = generate_object(3, tmp_path, kind=kind)
    assert g.kind == kind
    v = validate_object(g.file)
    assert v.ok, [p.message for p in v.problems]
    spec = load_object(g.file)
    assert 2 <= len(spec.parts) <= 3
    assert np.all((spec.mu >= MU_RANGE[0]) & (spec.mu <= MU_RANGE[1]))
    assert min(g.area_share) >= 0.12
    assert abs(sum(g.area_share) - 1) < 1e-2
    lo, hi = spec.bounds()
    size = hi - lo
    assert size.max() <= 0.19
    assert size.min() >= 0.019
    doc = json.loads(open(g.file).read())
    assert doc["mesh"]["material_property"] == "material"
    assert "seed 3" in doc["materials"]["0"]["mu_source"]


def test_scans_come_from_pybullet_data(tmp_path):
    shapes = {generate_object(s, tmp_path, kind="scan").shape for s in range(12)}
    assert shapes & {"objects/mug.obj", "duck.obj", "bunny.obj", "torus/torus_textured.obj"}
    assert any(s.startswith("random_urdfs/") for s in shapes)


def test_similar_colours_are_close_and_the_others_apart(tmp_path):
    recs = [generate_object(s, tmp_path) for s in range(40)]
    similar = [r for r in recs if r.similar_colours]
    assert 4 <= len(similar) <= 24                    # ~30 % of them
    for r in recs:
        rgb = np.array(r.rgb)
        for i in range(len(rgb)):
            for j in range(i + 1, len(rgb)):
                d = np.abs(rgb[i] - rgb[j])
                if (i, j) == tuple(r.similar_colours):
                    assert d.max() <= 0.05 + 1e-9
                else:
                    assert np.linalg.norm(d) >= 0.3


def test_a_plane_cut_is_exact_and_keeps_a_closed_mesh_closed():
    import trimesh

    box = trimesh.creation.box([0.1, 0.06, 0.04])
    normal = np.array([1.0, 0.5, 0.2]) / np.linalg.norm([1.0, 0.5, 0.2])
    mesh, side, (tag,) = _cut(box, normal, 0.01, [np.arange(len(box.faces))])
    assert mesh.is_watertight
    assert abs(mesh.area - box.area) < 1e-12
    assert abs(mesh.volume - box.volume) < 1e-12
    c = np.asarray(mesh.triangles_center) @ normal
    assert np.all(c[side] >= 0.01 - 1e-12)
    assert np.all(c[~side] <= 0.01 + 1e-12)
    # every piece keeps the normal of the face it came from
    assert np.allclose(np.asarray(mesh.face_normals), np.asarray(box.face_normals)[tag])


def test_bad_arguments_and_files_that_differ(tmp_path):
    with pytest.raises(InputError, match="seed must be an integer >= 0"):
        generate_object(-1, tmp_path)
    with pytest.raises(InputError, match="kind must be one of"):
        generate_object(1, tmp_path, kind="teapot")
    g = generate_object(1, tmp_path)
    generate_object(1, tmp_path)                       # same content: fine
    with open(g.mesh_file, "ab") as fh:
        fh.write(b"edited")
    with pytest.raises(InputError, match="exists with other content.*--force"):
        generate_object(1, tmp_path)
    generate_object(1, tmp_path, force=True)
