"""Object files: mesh parts, the material split, validation, the V-HACD cache, end to end."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from fgrasp_app.cli import main
from fgrasp_core.checks import InputError
from fgrasp_core.ply import write_ply
from robot_bridge.objects import (
    list_objects,
    load_object,
    object_dir,
    raycast,
    sample_surface,
    signed_distance,
    true_friction,
)
from robot_bridge.objects.validate import validate_object

DUCK_SCALE = 0.09          # pybullet_data's duck is 1.6 units long: 15 cm
# a stroke on the duck's crown, across both materials (the split is at obj x = -0.035)
DUCK_STROKE = (np.array([0.49, -0.05, 0.131]), np.array([0.49, -0.02, 0.135]))


def _duck_doc(**materials):
    doc = {"format": "fgrasp-object/1", "name": "duck", "title": "Duck with a rubber face",
           "rest": {"xy": [0.5, 0.0], "yaw_deg": 90},
           "mesh": {"file": "duck.ply", "units": "m", "scale": DUCK_SCALE,
                    "rpy": [np.pi / 2, 0, 0], "material_property": "material"},
           "materials": {
               "0": {"name": "body", "material": "plastic", "rgb": [0.9, 0.8, 0.1],
                     "mu": 0.3, "mu_source": "test value", "density": 150},
               "1": {"name": "face", "material": "rubber", "rgb": [0.2, 0.3, 0.8],
                     "mu": 0.9, "mu_source": "test value", "density": 150}}}
    doc["materials"].update(materials)
    return doc


@pytest.fixture(scope="module")
def duck_file(tmp_path_factory):
    """pybullet_data's duck as a PLY whose faces carry a material: the front (beak and
    face, obj x < -3.5 cm) rubber, the rest plastic."""
    import pybullet_data
    import trimesh

    d = tmp_path_factory.mktemp("duck")
    m = trimesh.load(os.path.join(pybullet_data.getDataPath(), "duck.obj"), force="mesh",
                     skip_materials=True, process=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    mat = (v[f].mean(axis=1)[:, 0] * DUCK_SCALE < -0.035).astype(np.int32)
    write_ply({k: v[:, i].astype(np.float32) for i, k in enumerate("xyz")}, faces=f,
              face={"material": mat}, path=str(d / "duck.ply"))
    path = d / "duck.json"
    path.write_text(json.dumps(_duck_doc()))
    return path


def _box_stl(path, half=(20.0, 15.0, 10.0)):
    import trimesh

    box = trimesh.creation.box(extents=2 * np.asarray(half))
    box.export(str(path))
    return box


def _write(path, doc):
    path.write_text(json.dumps(doc))
    return path


def _box_part(name, file, *, units="mm", position=(0, 0, 0), **kw):
    part = {"name": name, "material": "steel", "rgb": [0.5, 0.5, 0.5], "mu": 0.4,
            "mu_source": "test value", "mass": 0.2,
            "shapes": [{"type": "mesh", "file": file, "units": units,
                        "position": list(position)}]}
    part.update(kw)
    return part


# ----------------------------------------------------------------------------- geometry

def test_mesh_box_in_millimetres_matches_the_analytic_box(tmp_path):
    _box_stl(tmp_path / "box.stl")
    f = _write(tmp_path / "o.json", {
        "format": "fgrasp-object/1", "name": "block",
        "parts": [_box_part("block", "box.stl", density=1000.0, mass=None)]})
    doc = json.loads(f.read_text())
    del doc["parts"][0]["mass"]
    _write(f, doc)
    o = load_object(str(f))
    # 40 x 30 x 20 mm of water: 24 g, centred on the mesh
    assert o.mass == pytest.approx(1000 * 0.04 * 0.03 * 0.02, rel=1e-9)
    assert np.allclose(o.bounds(), [[-0.02, -0.015, -0.01], [0.02, 0.015, 0.01]])
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.04, 0.04, size=(500, 3))
    d = np.abs(q) - [0.02, 0.015, 0.01]
    exact = np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)
    sd, part = signed_distance(o, q)
    assert np.allclose(sd, exact, atol=1e-9)
    assert np.all(part == 0)
    t, hit = raycast(o, [[0, -0.2, 0], [0, -0.2, 0.05], [0, 0, 0]], [[0, 1, 0]] * 3)
    assert t[0] == pytest.approx(0.2 - 0.015)
    assert hit.tolist() == [0, -1, -1]          # a ray from inside does not see the box
    pts, nrm, _ = sample_surface(o, 500, seed=1)
    assert np.allclose(signed_distance(o, pts)[0], 0, atol=1e-9)
    assert np.all(signed_distance(o, pts + 1e-3 * nrm)[0] > 0)


def test_tilted_mesh_rests_with_its_lowest_vertex_on_the_table(tmp_path):
    box = _box_stl(tmp_path / "box.stl")
    part = _box_part("block", "box.stl")
    part["shapes"][0]["rpy"] = [0.3, 0.2, 0.0]
    o = load_object(str(_write(tmp_path / "o.json", {"format": "fgrasp-object/1",
                                                    "name": "tilted", "parts": [part]})))
    T = o.world_from_object()
    R = o.parts[0].primitives[0].object_from_shape[:3, :3]
    world = (box.vertices / 1000.0) @ R.T @ T[:3, :3].T + T[:3, 3]
    assert world[:, 2].min() == pytest.approx(0.0, abs=1e-12)


def test_duck_split_into_two_materials(duck_file):
    o = load_object(str(duck_file))
    assert o.part_names == ["body", "face"]
    # the duck is closed: density times each share's volume, shares adding up to the whole
    whole = o.parts[0].primitives[0].mesh.whole
    vols = [p.primitives[0].mesh.volume for p in o.parts]
    assert sum(vols) == pytest.approx(whole.volume, rel=1e-9)
    assert o.mass == pytest.approx(150 * whole.volume, rel=1e-9)
    assert 0.10 < float(np.ptp(o.bounds(), axis=0).max()) < 0.16
    pts, nrm, part = sample_surface(o, 3000, seed=2)
    assert set(part.tolist()) == {0, 1}
    T = o.world_from_object()
    world = pts @ T[:3, :3].T + T[:3, 3]
    assert np.mean(true_friction(o, world, world_from_object=T) == o.mu[part]) > 0.99
    sd = signed_distance(o, pts)[0]
    assert np.abs(sd).max() < 5e-4
    # just outside is outside, just inside is inside (the whole duck's sides)
    assert np.mean(signed_distance(o, pts + 1e-3 * nrm)[0] > 0) > 0.97
    assert np.mean(signed_distance(o, pts - 1e-3 * nrm)[0] < 0) > 0.95


def test_open_mesh_needs_a_mass_not_a_density(tmp_path):
    import trimesh

    box = trimesh.creation.box(extents=[0.04, 0.03, 0.02])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2])
    open_box.export(str(tmp_path / "open.obj"))
    part = _box_part("shell", "open.obj", units="m", density=500.0)
    del part["mass"]
    f = _write(tmp_path / "o.json", {"format": "fgrasp-object/1", "name": "shell",
                                     "parts": [part]})
    with pytest.raises(InputError, match="'open.obj' is not watertight.*give 'mass'"):
        load_object(str(f))


# ----------------------------------------------------------------------------- validation

def test_library_files_are_valid_object_files():
    for name in list_objects():
        r = validate_object(object_dir() / f"{name}.json")
        assert r.ok, (name, [p.message for p in r.problems])


def test_duck_validates_on_the_command_line(duck_file, capsys):
    assert main(["objects", "validate", str(duck_file)]) == 0
    assert capsys.readouterr().out.strip() == "ok"
    assert main(["objects", "--object", str(duck_file), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [p["mu"] for p in doc["parts"]] == [0.3, 0.9]


def _validate_cli(path, capsys):
    status = main(["objects", "validate", str(path), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is (status == 0)
    return status, doc["problems"]


def test_validate_missing_and_empty_files(tmp_path, capsys):
    (tmp_path / "empty.obj").write_text("# nothing\n")
    f = _write(tmp_path / "o.json", {
        "format": "fgrasp-object/1", "name": "two",
        "parts": [_box_part("a", "nowhere.stl"), _box_part("b", "empty.obj")]})
    status, problems = _validate_cli(f, capsys)
    assert status == 1
    msgs = [p["message"] for p in problems]
    assert len(msgs) == 2
    assert any("parts[0].shapes[0].file" in m and "'nowhere.stl'" not in m
               and "does not exist" in m for m in msgs)
    assert any("empty.obj" in m and ("empty" in m or "no triangles" in m) for m in msgs)
    with pytest.raises(InputError, match="does not exist"):
        load_object(str(f))
    # one line per problem for people, on stderr (stdout stays empty), naming the file
    assert main(["objects", "validate", str(f)]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert len(err.strip().splitlines()) == 2
    assert all(line.startswith(f"{f}: ") for line in err.strip().splitlines())


def test_validate_millimetre_mesh_declared_as_metres(tmp_path, capsys):
    _box_stl(tmp_path / "box.stl", half=(600.0, 400.0, 300.0))   # 1.2 m at 'mm' ...
    f = _write(tmp_path / "o.json", {"format": "fgrasp-object/1", "name": "big",
                                     "parts": [_box_part("a", "box.stl", units="m")]})
    status, problems = _validate_cli(f, capsys)
    assert status == 1
    assert problems[0]["code"] == "scale"
    assert "1.2e+03 m across" in problems[0]["message"]
    assert "looks like millimetres" in problems[0]["message"]
    with pytest.raises(InputError, match="looks like millimetres"):
        load_object(str(f))
    doc = json.loads(f.read_text())
    doc["parts"][0]["shapes"][0]["units"] = "mm"
    _write(f, doc)
    assert validate_object(f).ok


def test_validate_negative_mass_and_friction_out_of_range(tmp_path, capsys):
    _box_stl(tmp_path / "box.stl")
    f = _write(tmp_path / "o.json", {
        "format": "fgrasp-object/1", "name": "bad",
        "parts": [_box_part("a", "box.stl", mass=-0.1),
                  _box_part("b", "box.stl", mu=3.5, position=(0.04, 0, 0))]})
    status, problems = _validate_cli(f, capsys)
    assert status == 1
    by_field = {p["field"]: p["message"] for p in problems}
    assert set(by_field) == {"parts[0].mass", "parts[1].mu"}
    assert "-0.1 is less than or equal to the minimum of 0" in by_field["parts[0].mass"]
    assert "3.5 is greater than the maximum of 3" in by_field["parts[1].mu"]
    with pytest.raises(InputError, match=r"parts\[0\]\.mass: must be > 0"):
        load_object(str(f))


def test_validate_floating_part(tmp_path, capsys):
    _box_stl(tmp_path / "box.stl")                   # 40 x 30 x 20 mm
    doc = {"format": "fgrasp-object/1", "name": "pair",
           "parts": [_box_part("a", "box.stl"),
                     _box_part("b", "box.stl", position=(0.045, 0, 0))]}   # 5 mm gap
    f = _write(tmp_path / "o.json", doc)
    status, problems = _validate_cli(f, capsys)
    assert status == 1
    assert [p["code"] for p in problems] == ["floating", "floating"]
    assert "parts[1] (b): floats 5.0 mm from every other part (nearest: a)" in \
        problems[1]["message"]
    doc["parts"][1]["shapes"][0]["position"] = [0.041, 0, 0]                 # 1 mm: touches
    _write(f, doc)
    assert validate_object(f).ok
    doc["parts"][1]["shapes"] = [{"type": "box", "half_extents": [0.01, 0.01, 0.01],
                                  "position": [0.031, 0, 0]}]                 # a primitive
    _write(f, doc)
    assert validate_object(f).ok


def test_validate_material_table_and_schema(duck_file, tmp_path, capsys):
    doc = _duck_doc()
    del doc["materials"]["1"]
    f = _write(duck_file.parent / "no_face.json", doc)
    status, problems = _validate_cli(f, capsys)
    assert status == 1
    assert "no entry for face material value(s) 1" in problems[0]["message"]
    doc = _duck_doc()
    del doc["materials"]["0"]["density"]
    doc["parts"] = []
    f = _write(duck_file.parent / "both.json", doc)
    status, problems = _validate_cli(f, capsys)
    msgs = " | ".join(p["message"] for p in problems)
    assert "give 'mass' (kg) or 'density' (kg/m^3)" in msgs
    assert "give either 'parts' or one 'mesh'" in msgs
    assert main(["objects", "validate"]) == 2
    assert "give the object FILE" in capsys.readouterr().err


# ----------------------------------------------------------------------------- the cache

class _CountingVhacd:
    """Stands in for pybullet: ``vhacd`` writes the input's hull and counts the calls."""

    def __init__(self):
        self.calls = []

    def vhacd(self, src, out, log, **params):
        import trimesh

        self.calls.append((src, params))
        hull = trimesh.load(src, force="mesh").convex_hull
        body = "\n".join([f"v {a} {b} {c}" for a, b, c in hull.vertices]
                         + [f"f {a} {b} {c}" for a, b, c in hull.faces + 1])
        with open(out, "w") as fh:
            fh.write("o convex_0\n" + body + "\n")


def test_decomposition_runs_once_per_content_and_parameters(tmp_path, monkeypatch):
    import trimesh

    from robot_bridge.sim import mesh_shapes

    # a shallow dish: concave, and its hull stands at most ~1 mm proud, so V-HACD's
    # (here: the hull's) pieces are kept, not replaced by tiles
    dish = trimesh.creation.annulus(r_min=0.029, r_max=0.03, height=0.001, sections=24)
    bottom = trimesh.creation.cylinder(radius=0.03, height=0.002, sections=24)
    bottom.apply_translation([0, 0, -0.0015])
    trimesh.util.concatenate([dish, bottom]).export(str(tmp_path / "dish.obj"))
    f = _write(tmp_path / "dish.json", {"format": "fgrasp-object/1", "name": "dish",
                                        "parts": [_box_part("dish", "dish.obj", units="m")]})
    fake = _CountingVhacd()

    def pieces():
        return mesh_shapes.collision_file(load_object(str(f)).parts[0].primitives[0].mesh,
                                          fake)

    c1 = pieces()
    assert len(fake.calls) == 1
    assert pieces() == c1
    assert len(fake.calls) == 1                       # cached: not decomposed again
    monkeypatch.setattr(mesh_shapes, "VHACD_PARAMS",
                        {**mesh_shapes.VHACD_PARAMS, "resolution": 20000})
    c2 = pieces()
    assert c2 != c1                                   # other parameters, other file
    assert len(fake.calls) == 2
    assert fake.calls[1][1]["resolution"] == 20000
    bigger = trimesh.creation.cylinder(radius=0.031, height=0.002, sections=24)
    trimesh.util.concatenate([dish, bigger]).export(str(tmp_path / "dish.obj"))
    c3 = pieces()                                     # changed mesh: never the old file
    assert c3 not in (c1, c2)
    assert len(fake.calls) == 3


@pytest.mark.slow
def test_vhacd_cache_is_keyed_by_the_mesh_content(tmp_path, monkeypatch):
    import pybullet as pb
    import trimesh

    from robot_bridge.sim import mesh_shapes

    # the cache is under test, not the decomposition: a coarse V-HACD voxel grid (its
    # parameters are part of the cache key, so this cannot reuse a fine one), and rings as
    # tall as they are wide: pybullet's V-HACD puts 64 voxels across the mesh's thinnest
    # side, so a flat ring is millions of voxels (6 s of CPU each), a 7 cm one 0.7 s
    monkeypatch.setattr(mesh_shapes, "VHACD_PARAMS",
                        {**mesh_shapes.VHACD_PARAMS, "resolution": 5000, "depth": 4,
                         "concavity": 0.05})

    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.03, height=0.07, sections=24)
    ring.export(str(tmp_path / "ring.obj"))
    part = _box_part("ring", "ring.obj", units="m")
    f = _write(tmp_path / "ring.json", {"format": "fgrasp-object/1", "name": "ring",
                                        "parts": [part]})

    def pieces():
        md = load_object(str(f)).parts[0].primitives[0].mesh
        assert not md.mesh.is_convex
        return md, mesh_shapes.collision_file(md, pb)

    md1, c1 = pieces()
    assert os.path.dirname(c1) == str(tmp_path / ".vhacd-cache")
    assert os.path.basename(c1).startswith(md1.sha256[:24])
    stamp = os.stat(c1).st_mtime_ns
    _, again = pieces()
    assert again == c1
    assert os.stat(c1).st_mtime_ns == stamp
    # the same file name, other content: a new decomposition, never the old one
    wider = trimesh.creation.annulus(r_min=0.02, r_max=0.035, height=0.07, sections=24)
    wider.export(str(tmp_path / "ring.obj"))
    md2, c2 = pieces()
    assert md2.sha256 != md1.sha256
    assert c2 != c1
    hulls = mesh_shapes.read_hulls(Path(c2))
    assert np.concatenate(hulls)[:, :2].max() == pytest.approx(0.035, abs=2e-3)


# ----------------------------------------------------------------------------- end to end

@pytest.mark.slow
def test_duck_end_to_end(duck_file):
    """validate, capture, one stroke, estimate, mesh, plan, one trial on the duck."""
    from friction_model.pipeline import estimate_friction
    from grasp_service.planner import plan
    from meshing.reconstruct import reconstruct
    from robot_bridge.backend import TrialResult
    from robot_bridge.objects import check_stroke, hand_press_direction
    from robot_bridge.sim.camera import capture
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    assert validate_object(duck_file).ok
    spec = load_object(str(duck_file))
    crossed = check_stroke(spec, *DUCK_STROKE).part
    assert set(crossed[crossed >= 0].tolist()) == {0, 1}
    with PybulletBackend(str(duck_file), seed=0) as robot:
        T = robot.object_pose()
        cloud, seen = capture(robot.scene, 3, robot.rng, return_parts=True)
        assert {0, 1} <= set(seen.tolist())
        # the camera sees the part colours, and the points lie on the true surface
        assert np.allclose(cloud.rgb[seen == 1].mean(axis=0), [0.2, 0.3, 0.8], atol=0.12)
        on = seen >= 0
        sd, _ = signed_distance(spec, cloud.xyz[on], world_from_object=T)
        assert np.median(np.abs(sd)) < 0.003
        # the back slopes 20 deg: placed by hand, the finger presses into it (pressed
        # straight down it reads the rubber at 0.43 for 0.9)
        press = hand_press_direction(spec, *DUCK_STROKE, T)
        assert press[2] < -0.9
        trace = robot.explore(*DUCK_STROKE, press_direction=press)
        assert len(trace) > 20
        est, summary = estimate_friction(cloud, trace, seed=0)
        mus = sorted(m["mu"] for m in summary["materials"])
        assert len(mus) == 2
        assert mus[0] == pytest.approx(0.3, abs=0.1)
        assert mus[1] > 0.6
        fmesh = reconstruct(est, seed=0)
        assert len(fmesh.mesh.faces) > 1000
        result = plan(fmesh, friction="estimated", n_samples=300, top_k=3, seed=0,
                      max_tilt=0.6)
        assert result.grasps
        trial = robot.execute(result.grasps[0])
        assert isinstance(trial, TrialResult)


def _blocks(tmp_path):
    """Two 40 x 60 x 40 mm mesh blocks side by side: rubber and steel (an STL in mm)."""
    _box_stl(tmp_path / "half.stl", half=(20.0, 30.0, 20.0))

    def part(name, mu, rgb, x):
        return _box_part(name, "half.stl", mu=mu, rgb=rgb, mass=0.1, position=(x, 0, 0.02))

    return _write(tmp_path / "blocks.json", {
        "format": "fgrasp-object/1", "name": "two_blocks", "rest": {"xy": [0.5, 0.0]},
        "parts": [part("rubber", 0.9, [0.2, 0.3, 0.8], -0.02),
                  part("steel", 0.3, [0.7, 0.7, 0.7], 0.02)]})


@pytest.mark.slow
def test_explore_and_trial_commands_take_an_object_file(tmp_path, capsys):
    import trimesh

    from grasp_service.grasp import grasps_to_dicts
    from grasp_service.planner import plan
    from meshing.friction_mesh import FrictionMesh

    f = _blocks(tmp_path)
    trace, cloud = tmp_path / "t.json", tmp_path / "c.ply"
    assert main(["explore", "--object", str(f), "-o", str(trace), "--cloud", str(cloud),
                 "--views", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["object"] == "two_blocks"
    assert set(out["parts_crossed"]) == {"rubber", "steel"}
    # a top grasp across the 6 cm side, planned on the true shape
    spec = load_object(str(f))
    T = spec.world_from_object()
    box = trimesh.creation.box(extents=[0.08, 0.06, 0.04])
    box.apply_translation([0, 0, 0.02])
    box.apply_transform(T)
    grasps = plan(FrictionMesh.uniform(box, 0.5), friction="estimated", n_samples=200,
                  top_k=1, seed=0, max_tilt=0.3).grasps
    g = tmp_path / "g.json"
    g.write_text(json.dumps({"grasps": grasps_to_dicts(grasps)}))
    assert main(["trial", "--object", str(f), "--grasps", str(g), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["object"] == str(f)
    assert len(doc["trials"]) == 1


@pytest.mark.slow
def test_experiment_runs_an_object_file(tmp_path, capsys):
    f = _blocks(tmp_path)
    out = tmp_path / "report"
    assert main(["experiment", "paper", "--objects", str(f), "--runs", "1", "--no-grasps",
                 "-o", str(out), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert list(metrics["objects"]) == ["two_blocks"]
    assert metrics["objects"]["two_blocks"]["materials_true"] == 2
    assert (out / "two_blocks_maps.png").exists()


# ----------------------------------------------------------------------------- textures

def _textured_box_doc(texture):
    return {"format": "fgrasp-object/1", "name": "wallpapered_block",
            "parts": [{"name": "block", "material": "wood-textured wallpaper",
                       "rgb": [0.5, 0.3, 0.5], "mu": 0.5, "mu_source": "test value",
                       "mass": 0.2, "texture": texture,
                       "shapes": [{"type": "box", "half_extents": [0.04, 0.03, 0.02]}]}]}


def test_a_texture_image_is_what_the_camera_sees(tmp_path):
    from matplotlib.image import imsave

    from robot_bridge.sim.camera import capture
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    # a red and blue checkerboard of 8 x 8 squares: every face sees both colours
    checker = (np.add.outer(np.arange(64) // 8, np.arange(64) // 8) % 2).astype(bool)
    img = np.where(checker[:, :, None], [0.9, 0.1, 0.1], [0.1, 0.1, 0.9])
    imsave(tmp_path / "stripes.png", img)
    f = _write(tmp_path / "block.json", _textured_box_doc("stripes.png"))
    assert validate_object(f).ok
    spec = load_object(str(f))
    assert spec.parts[0].texture == str((tmp_path / "stripes.png").resolve())
    with PybulletBackend(str(f), seed=0) as robot:
        cloud, seen = capture(robot.scene, 1, robot.rng, return_parts=True)
    rgb = cloud.rgb[seen == 0]
    assert len(rgb) > 200
    red = (rgb[:, 0] > rgb[:, 2] + 0.3).mean()
    blue = (rgb[:, 2] > rgb[:, 0] + 0.3).mean()
    assert red > 0.1      # both colours of the image, not the part's flat purple rgb
    assert blue > 0.1


def test_validate_missing_or_broken_texture(tmp_path, capsys):
    f = _write(tmp_path / "a.json", _textured_box_doc("nowhere.png"))
    status, problems = _validate_cli(f, capsys)
    assert status == 1
    assert any("texture nowhere.png not found" in p["message"] for p in problems)
    (tmp_path / "broken.png").write_text("not an image")
    f = _write(tmp_path / "b.json", _textured_box_doc("broken.png"))
    with pytest.raises(InputError, match="not a readable PNG/JPEG image"):
        load_object(str(f))


def test_an_object_file_can_name_its_own_stroke(duck_file, tmp_path):
    from robot_bridge.objects.strokes import choose_stroke

    spec = load_object(str(duck_file))
    T = spec.world_from_object()
    with pytest.raises(InputError, match="flat face"):
        choose_stroke(spec, T)       # the curved duck has no face to search
    local = [(np.linalg.inv(T) @ np.r_[p, 1.0])[:3].tolist() for p in DUCK_STROKE]
    doc = {**_duck_doc(), "stroke": {"start": local[0], "end": local[1]}}
    f = _write(duck_file.parent / "duck_with_stroke.json", doc)
    assert validate_object(f).ok
    start, end = choose_stroke(load_object(str(f)), T)
    np.testing.assert_allclose(start, DUCK_STROKE[0], atol=1e-9)
    np.testing.assert_allclose(end, DUCK_STROKE[1], atol=1e-9)
    bad = _write(duck_file.parent / "duck_bad_stroke.json",
                 {**_duck_doc(), "stroke": {"start": local[0], "end": local[0]}})
    with pytest.raises(InputError, match="0.01-0.3 m long"):
        load_object(str(bad))


def test_friction_sources_cite_files_that_are_in_the_repository():
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    cited = set()
    for name in list_objects():
        for part in load_object(name).parts:
            assert "REFERENCES" not in part.mu_source, (name, part.name)
            cited |= set(re.findall(r"[\w./-]+\.md", part.mu_source))
    assert cited == {"docs/friction-sources.md"}
    assert all((root / c).is_file() for c in cited)
