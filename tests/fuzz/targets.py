"""The readers under fuzz, each with valid seed inputs and the mutation kinds it gets.

A target's ``run(data, workdir)`` feeds one input to the reader (and to what
reads its result: a PLY also goes through the cloud, mesh and estimated-cloud
readers and the service's limit check) and returns ``"valid"`` or
``"input_error"`` (an InputError, a ServiceError the service would answer with,
or a Validation listing problems). Anything else it raises is a crash.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Target", "TARGETS", "REQUEST_TARGET", "tiny_mesh", "tiny_cloud"]


@dataclass(frozen=True)
class Target:
    """A reader under fuzz: its seeds, the mutation kinds it gets, how one input is run."""

    name: str
    kinds: tuple[str, ...]
    seeds: object   # () -> list[bytes]
    run: object     # (bytes, Path) -> str


# ----------------------------------------------------------------- seed inputs

def tiny_mesh():
    """Return a closed 4 cm box FrictionMesh (48 faces) with two frictions."""
    import trimesh

    from meshing.friction_mesh import FrictionMesh

    m = trimesh.creation.box((0.04, 0.04, 0.04)).subdivide()
    m.apply_translation([0, 0, 0.02])
    mu = np.where(m.triangles_center[:, 2] > 0.02, 0.9, 0.2)
    return FrictionMesh(m, mu, np.full(len(mu), 0.01))


def tiny_cloud():
    """Return a 385-point EstimatedCloud on a 6 cm cube standing on the table at x = 0.5 m
    (two colours split at its centre, mu, mu_var, outward normals)."""
    from friction_model.estimated_cloud import EstimatedCloud
    from friction_model.pointcloud import PointCloud

    rng = np.random.default_rng(3)
    g = np.linspace(-0.028, 0.028, 15)  # a 4 mm grid on top
    top = np.column_stack([np.repeat(g, 15), np.tile(g, 15), np.full(225, 0.03)])
    side = np.repeat(np.arange(4), 40)  # the four sides: 40 random points each
    q = rng.uniform(-0.03, 0.03, (160, 3))
    axis, sign = side % 2, np.where(side < 2, 1.0, -1.0)
    q[np.arange(160), axis] = 0.03 * sign
    q = np.concatenate([top, q])
    n = len(q)
    normals = np.zeros((n, 3))
    normals[:225, 2] = 1.0
    normals[np.arange(225, n), axis] = sign
    xyz = q + [0.5, 0.0, 0.03]  # in reach of the arm
    rgb = np.where(q[:, :1] > 0, [0.8, 0.2, 0.2], [0.2, 0.2, 0.8])
    mu = np.where(q[:, 0] > 0, 0.8, 0.3)
    return EstimatedCloud(PointCloud(xyz, rgb, normals), mu, np.full(n, 0.01),
                          (q[:, 0] > 0).astype(np.int64), q[:, 1] > 0)


def _ascii_mesh_ply(fm) -> bytes:
    v, f = np.asarray(fm.mesh.vertices), np.asarray(fm.mesh.faces)
    head = ["ply", "format ascii 1.0", "comment fuzz seed", f"element vertex {len(v)}",
            "property float x", "property float y", "property float z",
            f"element face {len(f)}", "property list uchar int vertex_indices",
            "property float mu", "property float mu_var", "end_header"]
    rows = [f"{a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
    rows += [f"3 {a} {b} {c} {m:.3f} {s:.3f}" for (a, b, c), m, s in
             zip(f, fm.face_mu, fm.face_mu_var, strict=True)]
    return ("\n".join(head + rows) + "\n").encode()


def _big_endian_cloud_ply(ec) -> bytes:
    xyz = ec.cloud.xyz
    rgb = np.clip(np.rint(ec.cloud.rgb * 255), 0, 255).astype(">u1")
    head = ("ply\nformat binary_big_endian 1.0\n"
            f"element vertex {len(xyz)}\nproperty double x\nproperty double y\n"
            "property double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
            "property float mu\nproperty float mu_var\nend_header\n").encode()
    rec = np.empty(len(xyz), dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8"), ("r", ">u1"),
                                     ("g", ">u1"), ("b", ">u1"), ("mu", ">f4"),
                                     ("var", ">f4")])
    rec["x"], rec["y"], rec["z"] = xyz.T
    rec["r"], rec["g"], rec["b"] = rgb.T
    rec["mu"], rec["var"] = ec.mu, ec.mu_var
    return head + rec.tobytes()


def _ply_seeds() -> list[bytes]:
    fm, ec = tiny_mesh(), tiny_cloud()
    return [fm.to_ply(), ec.to_ply(), _ascii_mesh_ply(fm), _big_endian_cloud_ply(ec),
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
            b"property float z\nend_header\n0 0 0\n"]


def _trace_seeds() -> list[bytes]:
    t = np.linspace(0.0, 1.0, 20)
    doc = {"contact_xyz": np.column_stack([np.linspace(-0.02, 0.02, 20), np.zeros(20),
                                           np.full(20, 0.04)]).tolist(),
           "f_tangential": (2.0 + 0.1 * np.sin(t * 9)).tolist(), "f_normal": [5.0] * 20,
           "t": t.tolist()}
    return [json.dumps(doc).encode(), json.dumps(doc, indent=1).encode()]


_PART = {"name": "base", "material": "wood", "rgb": [0.6, 0.4, 0.2], "mu": 0.5,
         "mu_source": "fuzz seed", "mass": 0.2}


def _object_seeds() -> list[bytes]:
    boxes = {"format": "fgrasp-object-simple/1", "name": "fuzz_boxes",
             "rest": {"xy": [0.5, 0.0], "yaw_deg": 10},
             "parts": [{**_PART, "shapes": [{"type": "box", "half_extents": [0.03, 0.03, 0.01],
                                             "position": [0, 0, 0.01]}]},
                       {**_PART, "name": "top", "mu": 1.0, "rgb": [0.1, 0.1, 0.1],
                        "shapes": [{"type": "cylinder", "radius": 0.01, "length": 0.02,
                                    "position": [0, 0, 0.03]}]}]}
    tube = {"format": "fgrasp-object-simple/1", "name": "fuzz_tube",
            "parts": [{**_PART, "shapes": [{"type": "tube", "outer_radius": 0.03,
                                            "inner_radius": 0.025, "length": 0.05,
                                            "segments": 8, "position": [0, 0, 0.025]}]}]}
    mesh = {"format": "fgrasp-object/1", "name": "fuzz_mesh",
            "parts": [{**_PART, "density": 500, "shapes": [
                {"type": "mesh", "file": "part.ply", "units": "m", "position": [0, 0, 0]}]}]}
    split = {"format": "fgrasp-object/1", "name": "fuzz_split",
             "mesh": {"file": "split.ply", "material_property": "material"},
             "materials": {"0": {"rgb": [0.5, 0.5, 0.5], "mu": 0.3, "mu_source": "seed",
                                 "density": 500},
                           "1": {"rgb": [0.9, 0.1, 0.1], "mu": 0.9, "mu_source": "seed",
                                 "density": 500}}}
    del mesh["parts"][0]["mass"]
    return [json.dumps(d, indent=1).encode() for d in (boxes, tube, mesh, split)]


def _write_mesh_files(workdir: Path) -> None:
    """Write the mesh files the object seeds name (once per work folder)."""
    if (workdir / "split.ply").exists():
        return
    from fgrasp_core.ply import write_ply

    fm = tiny_mesh()
    v, f = np.asarray(fm.mesh.vertices), np.asarray(fm.mesh.faces)
    cols = {"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}
    write_ply(cols, f, path=workdir / "part.ply")
    write_ply(cols, f, {"material": (fm.face_mu > 0.5).astype(np.uint8)},
              path=workdir / "split.ply")


def _mesh_file_seeds() -> list[bytes]:
    import trimesh

    fm = tiny_mesh()
    obj = trimesh.exchange.obj.export_obj(fm.mesh).encode()
    stl = trimesh.exchange.stl.export_stl_ascii(fm.mesh).encode()
    stl_bin = trimesh.exchange.stl.export_stl(fm.mesh)
    v, f = np.asarray(fm.mesh.vertices), np.asarray(fm.mesh.faces)
    from fgrasp_core.ply import write_ply

    ply = write_ply({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}, f)
    # the extension travels in the first line so one seed list covers the three readers
    return [b"ply\n" + ply, b"obj\n" + obj, b"stl\n" + stl, b"stl\n" + stl_bin]


def _grasp_seeds() -> list[bytes]:
    from grasp_service.planner import plan

    res = plan(tiny_mesh(), n_samples=150, top_k=3, seed=0)
    return [json.dumps(res.to_dict()).encode(),
            json.dumps([g.to_dict() for g in res.grasps]).encode()]


def _config_seeds() -> list[bytes]:
    return [b'// fuzz seed: a zenoh client config\n{\n  mode: "peer",\n'
            b'  scouting: { multicast: { enabled: false } },\n'
            b'  listen: { endpoints: [] },  /* nowhere */\n'
            b'  connect: { endpoints: ["tcp/127.0.0.1:7447"] },\n}\n',
            b'{"mode": "client", "connect": {"endpoints": ["tcp/127.0.0.1:7448"]}}']


# ----------------------------------------------------------------- running one input

def _input_errors():
    from fgrasp_core.checks import InputError
    from grasp_service.schema import ServiceError

    return (InputError, ServiceError)


def _run_ply(data: bytes, workdir: Path) -> str:
    from fgrasp_core.ply import read_ply
    from friction_model.estimated_cloud import EstimatedCloud
    from friction_model.pointcloud import read_cloud
    from grasp_service.schema import Limits, check_blob_limits
    from meshing.friction_mesh import FrictionMesh

    errors = _input_errors()
    try:
        read_ply(data)
        outcome = "valid"
    except errors:
        outcome = "input_error"
    for reader in (read_cloud, FrictionMesh.from_ply, EstimatedCloud.from_ply,
                   lambda d: check_blob_limits(d, Limits(), field="mesh", kind="mesh")):
        try:
            reader(data)
        except errors:
            pass
    return outcome


def _run_trace(data: bytes, workdir: Path) -> str:
    from friction_model.haptics import friction_samples, read_trace

    path = workdir / "trace.json"
    path.write_bytes(data)
    try:
        friction_samples(read_trace(str(path)))
        return "valid"
    except _input_errors():
        return "input_error"


def _validate(path: Path) -> str:
    from robot_bridge.objects.validate import validate_object

    try:
        result = validate_object(path)
    except _input_errors():
        return "input_error"
    return "valid" if result.ok else "input_error"


def _run_object(data: bytes, workdir: Path) -> str:
    _write_mesh_files(workdir)
    path = workdir / "object.json"
    path.write_bytes(data)
    return _validate(path)


def _run_mesh_file(data: bytes, workdir: Path) -> str:
    ext, _, body = data.partition(b"\n")
    ext = ext.decode("ascii", "replace") if ext in (b"ply", b"obj", b"stl") else "ply"
    mesh = workdir / f"fuzzed.{ext}"
    mesh.write_bytes(body)
    path = workdir / "mesh_object.json"
    path.write_text(json.dumps({"format": "fgrasp-object/1", "name": "fuzz_mesh_file",
                                "parts": [{**_PART, "shapes": [{"type": "mesh",
                                                                "file": mesh.name}]}]}))
    return _validate(path)


def _run_grasps(data: bytes, workdir: Path) -> str:
    from fgrasp_core.jsonio import read_json
    from grasp_service.grasp import grasps_from_dicts

    path = workdir / "grasps.json"
    path.write_bytes(data)
    try:
        grasps_from_dicts(read_json(path, "grasps"))
        return "valid"
    except _input_errors():
        return "input_error"


def _run_config(data: bytes, workdir: Path) -> str:
    from fgrasp_core.zenoh import zenoh_config

    path = workdir / "zenoh.json5"
    path.write_bytes(data)
    try:
        zenoh_config(str(path))
        return "valid"
    except _input_errors():
        return "input_error"


TARGETS = {t.name: t for t in (
    Target("ply", ("bytes", "ply"), _ply_seeds, _run_ply),
    Target("trace", ("bytes", "json"), _trace_seeds, _run_trace),
    Target("object", ("bytes", "json", "json"), _object_seeds, _run_object),
    Target("object_mesh", ("bytes", "ply"), _mesh_file_seeds, _run_mesh_file),
    Target("grasps", ("bytes", "json", "json"), _grasp_seeds, _run_grasps),
    Target("zenoh_config", ("bytes", "text"), _config_seeds, _run_config),
)}

#: The service target runs in the fuzz driver itself (see ``service_fuzz.py``).
REQUEST_TARGET = "request"


def corpus_dir() -> Path:
    """Return ``tests/fuzz_corpus`` (the regression corpus of crash inputs)."""
    return Path(__file__).resolve().parent.parent / "fuzz_corpus"


def workdir_for(base: str) -> Path:
    d = Path(base) / f"w{os.getpid()}"
    d.mkdir(parents=True, exist_ok=True)
    return d
