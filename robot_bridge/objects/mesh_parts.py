"""Mesh parts of object files: loading (OBJ, STL, PLY), units, the per-material split, and
the geometry queries the library answers analytically for primitives.

A mesh primitive keeps its triangles in the shape frame, in metres (file units
times ``scale``). Queries run without an R-tree (trimesh's proximity needs
``rtree``, which is not installed): the signed distance takes the exact
closest point over the triangles of the nearest dense surface samples (a
scipy cKDTree), its sign from the normals of the triangles that share that
closest point; rays go through trimesh's embree intersector.

The simulator's files of a mesh (its visual OBJ, its V-HACD convex pieces) are
written by ``robot_bridge.sim.mesh_shapes`` into :func:`cache_dir`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgrasp_core.checks import InputError

__all__ = [
    "UNITS", "MAX_EXTENT", "MIN_EXTENT", "MAX_MESH_BYTES", "MeshData",
    "read_mesh_file",
    "mesh_data", "split_by_material", "mesh_sdf", "mesh_raycast", "mesh_sample",
    "cache_dir",
]

#: Length units a mesh file may be written in (metres per unit).
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: A mesh part larger than this (m, largest side of its box) is refused: it was
#: almost surely written in millimetres.
MAX_EXTENT = 2.0
#: A mesh part smaller than this (m) is refused: metres given for millimetres.
MIN_EXTENT = 0.002
#: Largest coordinate magnitude in a mesh file (file units): far beyond any object in any
#: unit, small enough that vertex merging's integer rounding cannot overflow.
MAX_COORDINATE = 1e9
#: Largest mesh file an object may name (bytes).
MAX_MESH_BYTES = 256 << 20
_SAMPLES = 20000     # surface samples of the distance tree
_K = 16              # nearest samples whose triangles are searched exactly
_BATCH = 16384       # points per exact-distance batch
_TIE = 1e-7          # closest-point distances within this (m) share the sign vote


@dataclass(frozen=True, eq=False)
class MeshData:
    """One mesh primitive's triangles and search structures (shape frame, metres).

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Scaled to metres, in the shape frame.
    file : str
        The mesh file (absolute path).
    sha256 : str
        Hex digest of the file's bytes.
    selector : str
        ``""`` for the whole file, ``"material=<k>"`` for one material's faces.
    scale : float
        Metres per file unit (``units`` times ``scale``).
    volume : float or None
        Enclosed volume (m^3), None when the mesh (or, for a material, the whole
        file's mesh) is not closed.
    center : (3,) float64
        Centre of the volume (or of the area when not closed), shape frame.
    watertight : bool
        The mesh itself is closed (never for a material's share).
    cache : str
        Folder of the simulator's files of the mesh (:func:`cache_dir`).
    whole : MeshData or None
        The file's full mesh when this is one material's share of it.
    """

    mesh: object
    file: str
    sha256: str
    selector: str
    scale: float
    volume: float | None
    center: np.ndarray
    watertight: bool
    cache: str
    tree: object
    sample_face: np.ndarray
    whole: MeshData | None = None
    inverted: bool = False

    @property
    def key(self) -> str:
        """Return the cache name of this mesh: content hash plus the material selected."""
        sel = self.selector.replace("=", "-").replace("/", "_")
        return self.sha256[:24] + (f"-{sel}" if sel else "")

    def raw_vertices(self) -> np.ndarray:
        """Return the (v, 3) vertices in file units (the shape frame before scaling)."""
        return np.asarray(self.mesh.vertices) / self.scale


def _file_error(path: Path, what: str, field: str) -> InputError:
    return InputError(f"{field}: mesh file {str(path)!r} {what}", field=field, code="file")


def read_mesh_file(path: str | Path, field: str = "file"
                   ) -> tuple[np.ndarray, np.ndarray, dict, bytes]:
    """Return ``(vertices (v, 3), faces (f, 3) int, face_props {name: (f,)}, file bytes)``.

    OBJ and STL go through trimesh (texture seams merged, so a closed model
    stays closed); PLY through the project's PLY reader, keeping per-face
    properties such as ``material``.

    Raises
    ------
    InputError
        Missing or unreadable file, an unknown extension, or a mesh without faces.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise _file_error(path, "does not exist (or is not a regular file)", field)
    try:
        size = path.stat().st_size
        if size > MAX_MESH_BYTES:
            raise _file_error(path, f"is {size} bytes, more than the limit of "
                                    f"{MAX_MESH_BYTES >> 20} MiB for a mesh part", field)
        data = path.read_bytes()
    except OSError as exc:
        raise _file_error(path, f"cannot be read ({exc.strerror or exc})", field) from None
    ext = path.suffix.lower()
    props: dict = {}
    if ext == ".ply":
        from fgrasp_core.ply import read_ply

        try:
            ply = read_ply(data)
        except InputError as exc:
            raise _file_error(path, f"cannot be read: {exc}", field) from None
        try:
            v = np.column_stack([ply.vertex[k] for k in ("x", "y", "z")]).astype(np.float64)
        except KeyError:
            raise _file_error(path, "has no x, y, z vertex properties", field) from None
        f = (np.zeros((0, 3), dtype=np.int64) if ply.faces is None
             else np.asarray(ply.faces))
        props = {k: np.asarray(val) for k, val in (ply.face or {}).items()}
    elif ext in (".obj", ".stl"):
        try:
            with _quiet("trimesh"):  # it logs a traceback per bad file; ours is one line
                m = trimesh.load(str(path), force="mesh", skip_materials=True, process=False)
        except Exception as exc:  # trimesh raises many types for a bad file
            raise _file_error(path, f"cannot be read ({type(exc).__name__}: {exc})",
                              field) from None
        if not isinstance(m, trimesh.Trimesh):
            raise _file_error(path, "holds no triangles", field)
        v, f = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces)
    else:
        raise _file_error(path, f"has extension {ext!r}; use .obj, .stl or .ply", field)
    if f.ndim != 2 or f.shape[0] == 0 or len(v) == 0:
        raise _file_error(path, "is empty (no faces)", field)
    if f.shape[1] != 3:
        raise _file_error(path, f"has {f.shape[1]}-sided faces; triangles only", field)
    if v.ndim != 2 or v.shape[1] != 3:
        raise _file_error(path, f"has vertices of shape {v.shape}; expected (n, 3)", field)
    if f.min() < 0 or f.max() >= len(v) or not np.all(np.isfinite(v)):
        raise _file_error(path, "has face indices out of range or non-finite vertices", field)
    if np.abs(v).max() > MAX_COORDINATE:
        raise _file_error(path, f"has coordinates beyond {MAX_COORDINATE:g} file units", field)
    return v, f.astype(np.int64), props, data


@contextlib.contextmanager
def _quiet(logger: str):
    import logging

    log = logging.getLogger(logger)
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def _closed(v: np.ndarray, f: np.ndarray):
    """Return the trimesh with texture/normal seams merged (process keeps face order)."""
    import trimesh

    m = trimesh.Trimesh(v, f, process=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    return m


def _tetra_volume(tris: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return signed volumes (f,) and centroids (f, 3) of the cones from ``ref`` to triangles."""
    a, b, c = (tris[:, k] - ref for k in range(3))
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    cen = ref + (a + b + c) / 4.0
    return vol, cen


def mesh_data(vertices: np.ndarray, faces: np.ndarray, *, file: str, sha256: str,
              scale: float, cache: str, field: str, selector: str = "",
              whole: MeshData | None = None) -> MeshData:
    """Return the MeshData of triangles ``faces`` of ``vertices`` (file units) scaled to metres.

    With ``whole`` (the MeshData of the file's full mesh) the faces are one
    material's share of it: inside and outside are the whole's, and the
    share's volume is its part of the whole volume (the cones from the
    whole's centre of volume to its faces).

    Raises
    ------
    InputError
        The scaled mesh is larger than :data:`MAX_EXTENT` (looks like
        millimetres) or smaller than :data:`MIN_EXTENT`.
    """
    import trimesh
    from scipy.spatial import cKDTree

    used = np.unique(faces)
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    mesh = _closed(vertices[used] * scale, remap[faces])
    extent = float(np.ptp(mesh.vertices, axis=0).max())
    name = Path(file).name
    if whole is None and extent > MAX_EXTENT:
        raise InputError(
            f"{field}: mesh {name!r} is {extent:.3g} m across at {scale:g} m per unit: "
            f"looks like millimetres (set \"units\": \"mm\" or a smaller \"scale\")",
            field=field, code="scale")
    if whole is None and extent < MIN_EXTENT:
        raise InputError(
            f"{field}: mesh {name!r} is only {extent * 1000:.3g} mm across at {scale:g} m "
            f"per unit: check \"units\" and \"scale\"", field=field, code="scale")
    volume: float | None = None
    inverted = False if whole is None else whole.inverted
    if whole is None:
        closed = bool(mesh.is_watertight and mesh.is_winding_consistent)
        if closed:
            ref = np.asarray(mesh.vertices).mean(axis=0)
            if float(_tetra_volume(np.asarray(mesh.triangles), ref)[0].sum()) < 0:
                mesh.invert()  # inward-facing winding: turn the faces outward
                inverted = True
    else:
        closed = whole.volume is not None
        if closed and whole.inverted:
            mesh.invert()
    tris = np.asarray(mesh.triangles)
    if closed:
        ref = whole.center if whole is not None else np.asarray(mesh.vertices).mean(axis=0)
        vol, cen = _tetra_volume(tris, ref)
        volume = float(vol.sum())
        if volume > 0:
            center = (vol[:, None] * cen).sum(axis=0) / volume
        else:
            volume = None
    if volume is None:
        area = np.asarray(mesh.area_faces)
        center = (area[:, None] * tris.mean(axis=1)).sum(axis=0) / max(area.sum(), 1e-300)
    rng = np.random.default_rng(0)
    pts, fid = trimesh.sample.sample_surface(mesh, _SAMPLES, seed=rng)
    pts = np.concatenate([pts, tris.mean(axis=1), tris.reshape(-1, 3)])
    fid = np.concatenate([fid, np.arange(len(tris)), np.repeat(np.arange(len(tris)), 3)])
    return MeshData(mesh=mesh, file=str(file), sha256=sha256, selector=selector, scale=scale,
                    volume=volume, center=np.asarray(center, dtype=np.float64),
                    watertight=volume is not None and whole is None, cache=str(cache),
                    tree=cKDTree(pts), sample_face=fid.astype(np.int64), whole=whole,
                    inverted=inverted)


def split_by_material(face_props: dict, prop: str, n_faces: int, field: str
                      ) -> dict[str, np.ndarray]:
    """Return ``{material key (str): face indices}`` from a per-face property.

    Raises
    ------
    InputError
        The property is missing or not one value per face.
    """
    if prop not in face_props:
        raise InputError(f"{field}: the mesh has no per-face property {prop!r} "
                         f"(it has {sorted(face_props) or 'none'})", field=field,
                         code="missing")
    vals = np.asarray(face_props[prop]).reshape(-1)
    if len(vals) != n_faces:
        raise InputError(f"{field}: property {prop!r} has {len(vals)} values for {n_faces} "
                         f"faces", field=field, code="format")
    keys = [str(int(k)) if float(k).is_integer() else str(k) for k in np.unique(vals)]
    return {k: np.flatnonzero(vals == u) for k, u in zip(keys, np.unique(vals), strict=True)}


# ----------------------------------------------------------------------------- queries

def mesh_sdf(md: MeshData, q: np.ndarray, *, inside: np.ndarray | None = None
             ) -> np.ndarray:
    """Return the signed distance (n,) of shape-frame points ``q`` (n, 3) to the mesh (m,
    negative inside).

    ``inside`` (n,) bool, when given, is the side of each point (a material's
    share takes its whole mesh's; callers that query several shares of one
    mesh compute it once).
    """
    if len(q) > _BATCH:  # bounded memory: k triangles per point are searched exactly
        return np.concatenate([
            _mesh_sdf(md, q[i:i + _BATCH], None if inside is None else inside[i:i + _BATCH])
            for i in range(0, len(q), _BATCH)])
    return _mesh_sdf(md, q, inside)


def _mesh_sdf(md: MeshData, q: np.ndarray, inside: np.ndarray | None) -> np.ndarray:
    from trimesh.triangles import closest_point

    if len(q) == 0:
        return np.zeros(0)
    k = min(_K, len(md.sample_face))
    _, idx = md.tree.query(q, k=k)
    idx = idx.reshape(len(q), k)
    cand = md.sample_face[idx]                                   # (n, k)
    tris = np.asarray(md.mesh.triangles)[cand.reshape(-1)]
    qq = np.repeat(q, k, axis=0)
    cp = closest_point(tris, qq).reshape(len(q), k, 3)
    diff = q[:, None, :] - cp
    dist = np.linalg.norm(diff, axis=2)                          # (n, k)
    dmin = dist.min(axis=1)
    # the triangles sharing the closest point vote with their normals (an edge's two
    # faces, a vertex's fan): a pseudo-normal test that holds at edges and corners
    fn = np.asarray(md.mesh.face_normals)[cand]                  # (n, k, 3)
    tie = dist <= dmin[:, None] + _TIE
    if inside is None and md.whole is not None:
        # a material's share is an open surface: inside and outside are the whole's
        inside = _mesh_sdf(md.whole, q, None) < 0
    if inside is not None:
        return np.where(inside, -dmin, dmin)
    vote = np.where(tie, np.einsum("nkj,nkj->nk", diff, fn), 0.0).sum(axis=1)
    return np.where(vote < 0, -dmin, dmin)


def mesh_raycast(md: MeshData, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Return the entry distance (n,) of unit rays (shape frame) into the mesh (inf when
    missed); faces seen from behind (a ray from inside) do not count."""
    t = np.full(len(o), np.inf)
    if len(o) == 0:
        return t
    tri, ray, loc = md.mesh.ray.intersects_id(o, d, multiple_hits=True,
                                              return_locations=True)
    if len(tri) == 0:
        return t
    fn = np.asarray(md.mesh.face_normals)[tri]
    front = np.einsum("ij,ij->i", fn, d[ray]) < 0
    dist = np.einsum("ij,ij->i", loc - o[ray], d[ray])
    ok = front & (dist >= -1e-9)
    np.minimum.at(t, ray[ok], np.maximum(dist[ok], 0.0))
    return t


def mesh_sample(md: MeshData, n: int, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(points (n, 3), outward normals (n, 3))`` drawn by area (shape frame)."""
    import trimesh

    pts, fid = trimesh.sample.sample_surface(md.mesh, int(n), seed=rng)
    return np.asarray(pts), np.asarray(md.mesh.face_normals)[fid]


# ----------------------------------------------------------------------------- cache folder

def cache_dir(object_file: str | Path | None, mesh_file: str | Path) -> Path:
    """Return the ``.vhacd-cache`` folder beside the object file (or the mesh file)."""
    base = Path(object_file).parent if object_file else Path(mesh_file).parent
    return base / ".vhacd-cache"

