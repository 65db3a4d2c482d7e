"""pybullet's files of mesh parts: the visual OBJ and the convex collision pieces.

pybullet needs convex pieces: :func:`collision_file` writes the raw mesh as
OBJ and, for a concave mesh, pybullet's V-HACD decomposition of it into
``.vhacd-cache/`` beside the object file (``MeshData.cache``), named by the
sha256 of the mesh file's bytes (plus the material selected from it) and a hash
of the V-HACD parameters, so a changed mesh never meets an old decomposition.
Where V-HACD's pieces stand out of the surface, or reach the surface over another
material's faces, surface tiles replace them.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np

from fgrasp_core.checks import InputError
from fgrasp_core.fileio import atomic_write

from ..objects.mesh_parts import MeshData, mesh_sdf

__all__ = ["VHACD_PARAMS", "MAX_PROUD", "MAX_PROUD_SHARED", "MAX_FOREIGN", "TILE_AREA",
           "TILE_DEPTH", "visual_file", "collision_file", "read_hulls"]

#: V-HACD parameters (pybullet ``p.vhacd`` keywords); part of the cache key.
VHACD_PARAMS = {"resolution": 50000, "depth": 20, "concavity": 0.0025,
                "maxNumVerticesPerCH": 64, "minVolumePerCH": 0.0001}
#: Largest distance (m) the collision pieces may stand out from the mesh (99th
#: percentile of samples on their surface) before V-HACD's pieces are replaced by tiles.
MAX_PROUD = 0.002
#: The same for a material's share of a multi-material mesh: a piece standing out at its
#: edge makes a ridge the finger rides on over the neighbouring material's face, feeling
#: this material's friction there (validation seed 2008, a tapered tube: a V-HACD piece
#: 1.7 mm proud at the 99th percentile and 2.3 mm along the boundary; 120 samples over
#: the neighbour's face, friction 0.97, read 0.15, this material's). Surface tiles stand
#: 0.0 mm out on the generated objects.
MAX_PROUD_SHARED = 0.0005
#: Surface tiles: about one per this area (m^2), at most this thick (m).
TILE_AREA = 0.012 ** 2
TILE_DEPTH = 0.004
#: A material's V-HACD pieces are replaced by its surface tiles when more than this share
#: of their outer surface (on the object's surface) lies over another material's faces: the slice
#: closed by cones from the centre (:func:`_slice_file`) reaches round a bent or
#: non-star-shaped object, and pybullet then gives the finger this material's friction on
#: the other's face (on the tuning seeds' strokes 11 % of the samples felt a friction other
#: than the face's under the finger).
MAX_FOREIGN = 0.01
#: m from the object's surface within which a hull sample is on it.
ON_SURFACE = 0.001
#: m from a material's own faces beyond which a hull sample on the surface is another's.
FOREIGN_DISTANCE = 0.002


def _writable(md: MeshData) -> Path:
    d = Path(md.cache)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the mesh cache {str(d)!r} beside the object file "
                         f"({exc.strerror})", field="file", code="file") from None
    return d


def _write_obj(path: Path, v: np.ndarray, f: np.ndarray, comment: str) -> None:
    lines = [f"# {comment}"]
    lines += [f"v {a:.9g} {b:.9g} {c:.9g}" for a, b, c in v]
    lines += [f"f {a} {b} {c}" for a, b, c in np.asarray(f) + 1]
    atomic_write(path, "\n".join(lines) + "\n")


def visual_file(md: MeshData) -> str:
    """Return an OBJ of the mesh in file units (written once, named by the content hash)."""
    d = _writable(md)
    path = d / f"{md.key}.obj"
    if not path.exists():
        _write_obj(path, md.raw_vertices(), md.mesh.faces,
                   f"{Path(md.file).name} {md.selector} sha256 {md.sha256}")
    return str(path)


def _slice_file(md: MeshData) -> str:
    """Return an OBJ of a material's share closed by cones from the whole's centre.

    The share alone is an open surface V-HACD cannot fill; the cones from the
    whole's centre of volume to the share's rim close it into the slice of
    the object that the share bounds (exact for a shape star-shaped about
    that centre).
    """
    path = Path(md.cache) / f"{md.key}-slice.obj"
    if not path.exists():
        f = np.asarray(md.mesh.faces)
        directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        _, inv, counts = np.unique(np.sort(directed, axis=1), axis=0, return_inverse=True,
                                   return_counts=True)
        rim = directed[counts[inv.reshape(-1)] == 1]
        apex = len(md.mesh.vertices)
        cones = np.column_stack([rim[:, 1], rim[:, 0], np.full(len(rim), apex)])
        v = np.vstack([md.raw_vertices(), md.whole.center / md.scale])
        _write_obj(path, v, np.vstack([f, cones]),
                   f"{Path(md.file).name} {md.selector} closed slice, sha256 {md.sha256}")
    return str(path)


@contextlib.contextmanager
def _quiet_stdout():
    """Silence the C library's prints on fd 1 (stdout carries --json; V-HACD writes a log)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def read_hulls(path: Path) -> list[np.ndarray]:
    """Return the vertex arrays (file units) of each ``o`` group of an OBJ of hulls."""
    hulls, cur = [], []
    for line in path.read_text().splitlines():
        if line.startswith("o ") and cur:
            hulls.append(np.array(cur))
            cur = []
        elif line.startswith("v "):
            cur.append([float(x) for x in line.split()[1:4]])
    if cur:
        hulls.append(np.array(cur))
    return hulls


def _hull_samples(md: MeshData, hulls: list[np.ndarray]) -> np.ndarray | None:
    """Return points (m, 3) sampled on the hulls' surfaces (shape frame), None if none."""
    import trimesh

    rng = np.random.default_rng(0)
    pts = []
    for h in hulls:
        if len(h) >= 4:
            hull = trimesh.convex.convex_hull(h * md.scale)
            pts.append(trimesh.sample.sample_surface(hull, 400, seed=rng)[0])
    return np.concatenate(pts) if pts else None


def _proud(md: MeshData, q: np.ndarray | None) -> float:
    """Return the 99th-percentile height (m) of the hull samples ``q`` above the mesh."""
    if q is None:
        return np.inf
    solid = md.whole if md.whole is not None else md
    return float(np.percentile(mesh_sdf(solid, q), 99))


def _foreign(md: MeshData, q: np.ndarray | None) -> float:
    """Return the share of the hull samples ``q`` of a material's pieces on the object's
    surface (within :data:`ON_SURFACE`) that lie where another material's faces are (more
    than :data:`FOREIGN_DISTANCE` from this material's own): a finger touching there
    would feel this material's friction on the other's face."""
    if q is None or md.whole is None:
        return 0.0
    on_surface = np.abs(mesh_sdf(md.whole, q)) <= ON_SURFACE
    if not on_surface.any():
        return 0.0
    own = np.abs(mesh_sdf(md, q[on_surface]))
    return float(np.mean(own > FOREIGN_DISTANCE))


def _tiles(md: MeshData) -> list[np.ndarray]:
    """Return convex tiles (file units) covering the surface: each the hull of a patch
    of faces and the patch moved inward by up to :data:`TILE_DEPTH` (less where
    the object is thinner), so the tiles' outer faces follow the surface."""
    from scipy.cluster.vq import kmeans2

    mesh = md.mesh
    cen = np.asarray(mesh.triangles_center)
    k = int(np.clip(round(float(mesh.area) / TILE_AREA), 8, 256))
    k = min(k, len(cen))
    _, label = kmeans2(cen, k, seed=np.random.default_rng(0), minit="++", iter=20)
    solid = (md.whole if md.whole is not None else md).mesh
    fn = np.asarray(mesh.face_normals)
    # thickness under each face: the first surface met going inward
    o = cen - 1e-5 * fn
    tri, ray, loc = solid.ray.intersects_id(o, -fn, multiple_hits=True, return_locations=True)
    depth = np.full(len(cen), np.inf)
    if len(ray):
        dist = np.linalg.norm(loc - o[ray], axis=1)
        ok = dist > 1e-6
        np.minimum.at(depth, ray[ok], dist[ok])
    faces = np.asarray(mesh.faces)
    v = np.asarray(mesh.vertices)
    out = []
    for c in range(k):
        sel = np.flatnonzero(label == c)
        if len(sel) == 0:
            continue
        t = min(TILE_DEPTH, 0.45 * float(depth[sel].min()))
        n = fn[sel].mean(axis=0)
        n /= max(float(np.linalg.norm(n)), 1e-12)
        pts = v[np.unique(faces[sel])]
        out.append(np.vstack([pts, pts - t * n]) / md.scale)
    return out


def _write_hulls(path: Path, hulls: list[np.ndarray], comment: str) -> None:
    import trimesh

    lines, base = [f"# {comment}"], 1
    for i, h in enumerate(hulls):
        try:
            hull = trimesh.convex.convex_hull(h)
        except Exception:  # a flat or degenerate patch: qhull refuses it; skip the tile
            continue
        lines.append(f"o hull_{i}")
        lines += [f"v {a:.9g} {b:.9g} {c:.9g}" for a, b, c in np.asarray(hull.vertices)]
        lines += [f"f {a} {b} {c}" for a, b, c in np.asarray(hull.faces) + base]
        base += len(hull.vertices)
    atomic_write(path, "\n".join(lines) + "\n")


def collision_file(md: MeshData, pb) -> str:
    """Return the OBJ pybullet builds the collision shape from (file units).

    A convex mesh is its own hull (the visual OBJ). A concave one is
    decomposed by V-HACD once, into ``<hash>-vhacd-<params>.obj`` in the
    cache; where V-HACD's pieces stand more than :data:`MAX_PROUD` out of the
    surface (it stops splitting small, thin or open shapes early; a material's share
    of a mesh: :data:`MAX_PROUD_SHARED`), or cover more
    than :data:`MAX_FOREIGN` of their surface with another material's faces, they
    are replaced by surface tiles, saved under the same name, so the check runs
    once too.
    """
    src = visual_file(md)
    if md.watertight and md.mesh.is_convex:
        return src
    if md.whole is not None:
        src = _slice_file(md)
    max_proud = MAX_PROUD if md.whole is None else MAX_PROUD_SHARED
    key = json.dumps({"vhacd": VHACD_PARAMS, "max_proud": max_proud, "tile_area": TILE_AREA,
                      "tile_depth": TILE_DEPTH, "max_foreign": MAX_FOREIGN,
                      "on_surface": ON_SURFACE, "foreign_distance": FOREIGN_DISTANCE},
                     sort_keys=True)
    phash = hashlib.sha256(key.encode()).hexdigest()[:12]
    out = Path(md.cache) / f"{md.key}-vhacd-{phash}.obj"
    if out.exists():
        return str(out)
    tmp = out.with_name(out.stem + f".tmp{os.getpid()}.obj")
    log = Path(md.cache) / f"{md.key}-vhacd-{phash}.log"
    print(f"convex decomposition (V-HACD) of {Path(md.file).name} {md.selector}".rstrip()
          + f" -> {out}", file=sys.stderr)
    with _quiet_stdout():
        pb.vhacd(src, str(tmp), str(log), **VHACD_PARAMS)
    hulls = read_hulls(tmp) if tmp.exists() else []
    q = _hull_samples(md, hulls)
    proud = _proud(md, q)
    foreign = _foreign(md, q) if np.isfinite(proud) else 0.0
    if proud > max_proud or foreign > MAX_FOREIGN:
        why = " and ".join(
            ([f"stand {proud * 1000:.1f} mm out of the surface"] if proud > max_proud else [])
            + ([f"put {100 * foreign:.0f} % of their outer surface on other materials' faces"]
               if foreign > MAX_FOREIGN else []))
        print(f"  V-HACD's {len(hulls)} piece(s) {why}: surface tiles instead",
              file=sys.stderr)
        hulls = _tiles(md)
        _write_hulls(tmp, hulls, f"surface tiles of {Path(md.file).name} {md.selector} "
                                 f"sha256 {md.sha256} (V-HACD's pieces {why})")
    if not hulls:
        raise InputError(f"no convex pieces found for {Path(md.file).name!r} (log: {log})",
                         field="file", code="mesh")
    os.replace(tmp, out)
    return str(out)
