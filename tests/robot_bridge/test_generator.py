"""The held-out object generator: determinism, exact material cuts, valid object files."""

import json

import numpy as np
import pytest

from fgrasp_core.checks import InputError
from robot_bridge.objects import load_object
from robot_bridge.objects.generator import (
    MU_RANGE,
    SHAPE_KINDS,
    cut_by_plane,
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
    mesh, side, (tag,) = cut_by_plane(box, normal, 0.01, [np.arange(len(box.faces))])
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


# sha256 of the object JSON + PLY bytes of the default generator (fgrasp-generator/1), as
# written before the uneven-density option existed: the option must not move them (the
# held-out seeds are scored on these objects). A deliberate change of the generator bumps
# GENERATOR_VERSION and these.
_DEFAULT_BYTES = {13: "e4fe5aa2813bebed0d6c899c9a795737c0398530bc108872318f59b7247e4bba",
                  1000: "ddea6d6c541f74165a37802af7ef69fa133e940b48c65ddd113dddc6faeb6158"}


@pytest.mark.parametrize("seed", sorted(_DEFAULT_BYTES))
def test_the_default_objects_bytes_are_unchanged_by_the_uneven_density_option(tmp_path, seed):
    import hashlib
    from pathlib import Path

    g = generate_object(seed, tmp_path)
    blob = Path(g.file).read_bytes() + Path(g.mesh_file).read_bytes()
    assert hashlib.sha256(blob).hexdigest() == _DEFAULT_BYTES[seed]
    assert "density" not in g.to_dict()


def test_uneven_density_is_reproducible_and_moves_only_the_densities(tmp_path):
    from pathlib import Path

    from robot_bridge.objects.generator import UNEVEN_DENSITY_RATIO

    base = generate_object(6, tmp_path / "a")
    one = generate_object(6, tmp_path / "a", uneven_density=True)
    two = generate_object(6, tmp_path / "b", uneven_density=True)
    assert one.name == base.name + "u"
    assert Path(one.file).parent.name == one.name
    assert Path(one.file).read_bytes() == Path(two.file).read_bytes()
    assert Path(one.mesh_file).read_bytes() == Path(base.mesh_file).read_bytes()
    da, db = json.loads(Path(base.file).read_text()), json.loads(Path(one.file).read_text())
    assert da["rest"] == db["rest"]
    for k, m in da["materials"].items():
        u = db["materials"][k]
        assert (u["mu"], u["rgb"]) == (m["mu"], m["rgb"])
        assert "uneven" in u["mass_source"]
    dens = np.array(one.density)
    assert len(dens) == len(base.mu)
    assert np.ptp(dens) > 0
    assert dens.max() / dens.min() <= UNEVEN_DENSITY_RATIO[1] * (1 + 1e-3)
    # the area-weighted mean factor is 1: the density of the default object on average
    assert np.dot(one.area_share, dens) == pytest.approx(db_default_density(da), rel=2e-2)
    a, b = load_object(base.file), load_object(one.file)

    def com(spec):
        m = np.array([p.mass for p in spec.parts])
        return (m[:, None] * np.array([p.centroid() for p in spec.parts])).sum(0) / m.sum()

    assert np.linalg.norm(com(a) - com(b)) > 1e-3     # 1.4 cm on this cylinder minus box


def db_default_density(doc: dict) -> float:
    return float(next(iter(doc["materials"].values()))["density"])
