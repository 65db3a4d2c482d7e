"""Held-out objects: procedural multi-material objects nobody tuned anything on.

:func:`generate_object` turns a seed into an object file of the ordinary kind
(``docs/object-files.md``: one PLY mesh whose faces carry a ``material``
property, and a ``materials`` table), so the simulator, the scoring and
``fgrasp objects validate`` work on it unchanged. The seed picks

- a shape family (:data:`SHAPE_KINDS`): a trimesh primitive (box, cylinder,
  capsule, ellipsoid, cone frustum); a union of two or three overlapping
  primitives; a boolean shape (a primitive minus or intersected with another);
  a bent or tapered cylinder (a tube swept along an arc, its radius changing
  along it); or a bundled scan (:data:`SCAN_FILES`, the meshes that ship with
  pybullet_data: a mug, a duck, a bunny, a torus, random blobs);
- a size (largest side 6-18 cm) and the most stable way it rests on the table;
- a split into 2 or 3 materials by random planes (each side of a plane one
  material) or bands (a slab between two parallel planes), cut exactly along
  the planes so the material edges are straight where the truth says;
- a colour per material, in 30 % of objects two of them of nearly the same
  colour (each channel within 0.05: only the stroke can tell them apart);
- a friction per material drawn uniformly in :data:`MU_RANGE`, and a density
  (or, for an open scan, a mass).

``uneven_density=True`` (opt-in, off by default) gives every material its own
density: the seed's density times a factor log-uniform in
:data:`UNEVEN_DENSITY_RATIO` (as wood against steel, a hammer's handle against its
head), normalised so that the area-weighted mean factor is 1 (the object weighs
about what the default one does, so it stays liftable). The factors come from a
stream of their own, so the mesh
and everything else about the seed are those of the default object; the files
go to ``gen_<seed>u/``. These are the tuning objects of the hold model's
centre-of-mass spread (``benchmarks/tune_hold.py``): the true centre of mass is
then not the uniform-density one the planner assumes.

Everything is drawn from ``numpy.random.default_rng(seed)``: the same seed
gives the same files, byte for byte.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgrasp_core.checks import InputError
from fgrasp_core.fileio import atomic_write

__all__ = ["GeneratedObject", "generate_object", "generate_objects", "cut_by_plane",
           "SHAPE_KINDS", "SCAN_FILES", "MU_RANGE", "SIMILAR_COLOUR_SHARE",
           "GENERATOR_VERSION", "UNEVEN_DENSITY_RATIO"]

#: Written into every generated file; a change of the generator changes the objects.
GENERATOR_VERSION = "fgrasp-generator/1"
#: Shape families, drawn with equal chance.
SHAPE_KINDS = ("primitive", "union", "boolean", "bent_cylinder", "tapered_cylinder", "scan")
#: Meshes that ship with pybullet_data (paths inside its data folder); ``random_urdfs``
#: stands for one of its thousand random blobs.
SCAN_FILES = ("objects/mug.obj", "duck.obj", "bunny.obj", "torus/torus_textured.obj",
              "random_urdfs")
#: True friction of each material: uniform in this range.
MU_RANGE = (0.1, 1.2)
#: Share of objects with two materials of nearly the same colour.
SIMILAR_COLOUR_SHARE = 0.3
_SIZE = (0.06, 0.18)        # largest side (m)
_MIN_SIDE = 0.02            # smallest side (m): thinner cannot be seen or stroked
_MIN_SHARE = 0.12           # least share of the surface area each material covers
_SIMILAR = 0.05             # per channel (RGB) of the similar-colour pair
_DISTINCT = 0.35            # least RGB distance between other materials
_DENSITY = (200.0, 1200.0)  # kg/m^3
_OPEN_MASS = (0.05, 0.5)    # kg, for an open scan
_REST_XY = (0.5, 0.0)       # where generated objects stand (m), jittered by +-2 cm
#: ``uneven_density``: range of the per-material density factors (log-uniform); 1 to 13
#: is pine (~600 kg/m^3) to steel (~7850 kg/m^3), a hammer's handle to its head.
UNEVEN_DENSITY_RATIO = (1.0, 13.0)


@dataclass(frozen=True)
class GeneratedObject:
    """One generated object and its files.

    Attributes
    ----------
    seed : int
    name : str
    kind : str
        The shape family (:data:`SHAPE_KINDS`).
    shape : str
        What exactly (``"box"``, ``"duck.obj"``, ...).
    split : str
        ``"planes"`` or ``"bands"``.
    file : str
        The object JSON file.
    mesh_file : str
        Its PLY mesh (faces carry ``material``).
    mu : tuple of float
        True friction of each material, in material order.
    rgb : tuple of tuple of float
    similar_colours : tuple of int
        The two materials of nearly the same colour, or ().
    area_share : tuple of float
        Share of the surface area of each material.
    """

    seed: int
    name: str
    kind: str
    shape: str
    split: str
    file: str
    mesh_file: str
    mu: tuple
    rgb: tuple
    similar_colours: tuple = ()
    area_share: tuple = field(default_factory=tuple)
    density: tuple = ()

    def to_dict(self) -> dict:
        """Return the JSON-ready record (``density`` only for ``uneven_density`` objects)."""
        out = {"seed": self.seed, "name": self.name, "kind": self.kind, "shape": self.shape,
               "split": self.split, "file": self.file, "mesh_file": self.mesh_file,
               "mu": list(self.mu), "rgb": [list(c) for c in self.rgb],
               "similar_colours": list(self.similar_colours),
               "area_share": list(self.area_share)}
        if self.density:
            out["density"] = list(self.density)
        return out


# ---------------------------------------------------------------------- shapes
def _rand_primitive(rng: np.random.Generator, scale: float):
    """Return (trimesh, name) of one primitive about ``scale`` m in size."""
    import trimesh

    kind = str(rng.choice(["box", "cylinder", "capsule", "ellipsoid", "frustum"]))
    s = scale * rng.uniform(0.35, 1.0, 3)
    if kind == "box":
        m = trimesh.creation.box(s)
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=s[0] / 2, height=s[2], sections=48)
    elif kind == "capsule":
        m = trimesh.creation.capsule(height=s[2], radius=s[0] / 3, count=[24, 24])
    elif kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
        m.apply_scale(s)
    else:
        m = _tube(np.column_stack([np.zeros(2), np.zeros(2), [0.0, s[2]]]),
                  np.array([s[0] / 2, s[0] / 2 * rng.uniform(0.3, 0.8)]), 48)
    return m, kind


def _tube(path: np.ndarray, radii: np.ndarray, sections: int = 32):
    """Return a closed trimesh swept along ``path`` (k, 3) with radius ``radii`` (k,)
    interpolated along it, capped at both ends."""
    import trimesh

    k = len(path)
    if k == 2:  # a straight piece: subdivide so a taper is smooth
        t = np.linspace(0, 1, 16)[:, None]
        path = path[0] + t * (path[1] - path[0])
        radii = radii[0] + t[:, 0] * (radii[-1] - radii[0])
        k = len(path)
    tang = np.gradient(path, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    rings = []
    u = np.cross(tang[0], ref)
    u /= np.linalg.norm(u)
    th = np.linspace(0, 2 * math.pi, sections, endpoint=False)
    for i in range(k):
        # parallel transport of the frame along the path
        u = u - (u @ tang[i]) * tang[i]
        u /= np.linalg.norm(u)
        v = np.cross(tang[i], u)
        rings.append(path[i] + radii[i] * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v))
    verts = np.concatenate(rings + [path[:1], path[-1:]])
    faces = []
    for i in range(k - 1):
        a, b = i * sections, (i + 1) * sections
        for j in range(sections):
            j1 = (j + 1) % sections
            faces += [[a + j, a + j1, b + j1], [a + j, b + j1, b + j]]
    c0, c1 = k * sections, k * sections + 1
    last = (k - 1) * sections
    for j in range(sections):
        j1 = (j + 1) % sections
        faces += [[c0, j1, j], [c1, last + j, last + j1]]
    m = trimesh.Trimesh(verts, np.array(faces), process=True)
    if m.volume < 0:
        m.invert()
    return m


def _swept(rng: np.random.Generator, scale: float, *, bent: bool):
    """Return (trimesh, name): a cylinder bent along an arc and/or tapered."""
    length = scale * rng.uniform(0.8, 1.0)
    r0 = scale * rng.uniform(0.08, 0.18)
    r1 = r0 * (rng.uniform(0.4, 0.8) if not bent or rng.random() < 0.5 else 1.0)
    t = np.linspace(0.0, 1.0, 24)
    if bent:
        angle = math.radians(rng.uniform(40, 150))
        rc = length / angle
        a = (t - 0.5) * angle
        path = np.column_stack([rc * np.sin(a), rc * (1 - np.cos(a)), np.zeros_like(a)])
        name = f"bent {math.degrees(angle):.0f} deg" + (", tapered" if r1 != r0 else "")
    else:
        path = np.column_stack([np.zeros_like(t), np.zeros_like(t), length * t])
        name = "tapered"
    return _tube(path, r0 + t * (r1 - r0), 32), name


def _union(rng: np.random.Generator, scale: float):
    import trimesh

    parts, names = [], []
    for i in range(int(rng.integers(2, 4))):
        m, name = _rand_primitive(rng, scale * 0.7)
        m.apply_transform(_random_rotation(rng))
        if i:
            # overlap the previous pieces: centre near a surface point of the union so far
            anchor = trimesh.util.concatenate(parts).sample(1, seed=rng)[0]
            m.apply_translation(anchor - m.centroid * rng.uniform(0.2, 0.8))
        parts.append(m)
        names.append(name)
    return trimesh.boolean.union(parts), " + ".join(names)


def _boolean(rng: np.random.Generator, scale: float):
    import trimesh

    a, na = _rand_primitive(rng, scale)
    b, nb = _rand_primitive(rng, scale * 0.7)
    b.apply_transform(_random_rotation(rng))
    b.apply_translation(a.bounds.mean(axis=0) + rng.uniform(-0.5, 0.5, 3)
                        * (a.bounds[1] - a.bounds[0]) / 2)
    if rng.random() < 0.6:
        return trimesh.boolean.difference([a, b]), f"{na} minus {nb}"
    return trimesh.boolean.intersection([a, b]), f"{na} and {nb}"


def _scan(rng: np.random.Generator):
    import pybullet_data
    import trimesh

    base = Path(pybullet_data.getDataPath())
    name = str(rng.choice(SCAN_FILES))
    path = base / name
    if name == "random_urdfs":
        k = int(rng.integers(0, 1000))
        path = base / "random_urdfs" / f"{k:03d}" / f"{k:03d}.obj"
        name = f"random_urdfs/{k:03d}"
    m = trimesh.load(str(path), force="mesh", skip_materials=True, process=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    return trimesh.Trimesh(m.vertices, m.faces, process=True), name


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    return T


def _shape(rng: np.random.Generator, kind: str):
    scale = rng.uniform(*_SIZE)
    if kind == "primitive":
        m, name = _rand_primitive(rng, scale)
    elif kind == "union":
        m, name = _union(rng, scale)
    elif kind == "boolean":
        m, name = _boolean(rng, scale)
    elif kind in ("bent_cylinder", "tapered_cylinder"):
        m, name = _swept(rng, scale, bent=kind == "bent_cylinder")
    else:
        m, name = _scan(rng)
    if kind != "scan":
        m.apply_transform(_random_rotation(rng))
    # scale to the drawn size (largest side), then keep a side of at least 2 cm
    ext = np.ptp(m.vertices, axis=0)
    m.apply_scale(scale / float(ext.max()))
    return m, name


def _rest(m) -> np.ndarray:
    """Return the (4, 4) rotation putting the mesh on its most stable convex-hull face.

    For each face direction of the hull: the centre of mass must project inside the
    support polygon; the stablest is the one whose centre of mass is lowest relative
    to the polygon's inscribed distance (the tip-over angle is largest).
    """
    from scipy.spatial import ConvexHull

    hull = m.convex_hull
    com = np.asarray(m.center_mass if m.is_watertight else m.centroid)
    normals = np.round(np.asarray(hull.face_normals), 3)
    best, best_R = -np.inf, np.eye(4)
    for n in np.unique(normals, axis=0):
        n = n / np.linalg.norm(n)
        R = _align(n, np.array([0.0, 0.0, -1.0]))
        v = np.asarray(hull.vertices) @ R.T
        c = com @ R.T
        z0 = v[:, 2].min()
        foot = v[v[:, 2] <= z0 + 1e-4][:, :2]
        if len(foot) < 3:
            continue
        try:
            poly = ConvexHull(foot)
        except Exception:  # a degenerate (line) foot: not a face to rest on
            continue
        # signed distance of the centre's projection inside the polygon
        eq = poly.equations
        inside = -float(np.max(eq[:, :2] @ c[:2] + eq[:, 2]))
        if inside <= 0:
            continue
        score = math.atan2(inside, c[2] - z0)
        if score > best:
            best, best_R = score, np.eye(4)
            best_R[:3, :3] = R
    return best_R


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the (3, 3) rotation turning unit ``a`` onto unit ``b``."""
    from scipy.spatial.transform import Rotation

    v = np.cross(a, b)
    s, c = float(np.linalg.norm(v)), float(a @ b)
    if s < 1e-9:
        return np.eye(3) if c > 0 else Rotation.from_rotvec(
            math.pi * _perp(a)).as_matrix()
    return Rotation.from_rotvec(v / s * math.atan2(s, c)).as_matrix()


def _perp(a: np.ndarray) -> np.ndarray:
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(a, ref)
    return p / np.linalg.norm(p)


# ---------------------------------------------------------------------- materials
def cut_by_plane(m, normal: np.ndarray, offset: float, carried: list):
    """Return ``(mesh, side (f,) bool, carried)``: ``m`` with every triangle crossing the
    plane ``x . normal = offset`` split along it (the new vertices shared by both sides,
    so a closed mesh stays closed), the faces on the positive side, and the per-face
    arrays ``carried`` copied onto the pieces of their faces."""
    import trimesh

    v = np.asarray(m.vertices)
    f = np.asarray(m.faces)
    d = v @ normal - offset
    d = np.where(np.abs(d) < 1e-9, 0.0, d)   # on the plane: no sliver triangles
    verts = [v]
    n_v = len(v)
    edge_point: dict[tuple[int, int], int] = {}

    def cross_point(a: int, b: int) -> int:
        nonlocal n_v
        key = (min(a, b), max(a, b))
        if key not in edge_point:
            t = d[key[0]] / (d[key[0]] - d[key[1]])
            verts.append((v[key[0]] + t * (v[key[1]] - v[key[0]]))[None])
            edge_point[key] = n_v
            n_v += 1
        return edge_point[key]

    sign = np.sign(d[f])
    whole = (sign.min(axis=1) >= 0) | (sign.max(axis=1) <= 0)
    faces = [f[whole]]
    src = [np.flatnonzero(whole)]
    side = [sign[whole].max(axis=1) > 0]
    for i in np.flatnonzero(~whole):
        tri = f[i]
        # rotate so the lone vertex (alone on its side of the plane) comes first
        for r in range(3):
            a, b, c = tri[r], tri[(r + 1) % 3], tri[(r + 2) % 3]
            sa, sb, sc = np.sign(d[a]), np.sign(d[b]), np.sign(d[c])
            if sa != 0 and sb != sa and sc != sa:
                break
        if sb == 0:          # b on the plane: one cut through b
            p = cross_point(a, c)
            pieces = [([a, b, p], sa > 0), ([p, b, c], sc > 0)]
        elif sc == 0:        # c on the plane: one cut through c
            p = cross_point(a, b)
            pieces = [([a, p, c], sa > 0), ([p, b, c], sb > 0)]
        else:
            p, q = cross_point(a, b), cross_point(a, c)
            pieces = [([a, p, q], sa > 0), ([p, b, c], sb > 0), ([p, c, q], sb > 0)]
        faces.append(np.array([t for t, _ in pieces]))
        src.append(np.full(len(pieces), i))
        side.append(np.array([pos for _, pos in pieces]))
    src_all = np.concatenate(src)
    out = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
    return out, np.concatenate(side), [np.asarray(a)[src_all] for a in carried]


def _split(m, rng: np.random.Generator, n_materials: int):
    """Return (mesh, material (f,) int, "planes" or "bands", area share (n,)) with every
    material at least :data:`_MIN_SHARE` of the area, cut exactly along the planes.

    Planes: material k covers the positive side of the k-th plane (later planes win).
    Bands: material k covers the slab between two parallel planes, 15-35 % of the
    object's extent across.
    """
    split = "planes" if rng.random() < 0.5 else "bands"
    for _ in range(50):
        mesh = m
        label = np.zeros(len(mesh.faces), dtype=np.int64)
        for k in range(1, n_materials):
            normal = rng.normal(size=3)
            normal /= np.linalg.norm(normal)
            proj = np.asarray(mesh.vertices) @ normal
            lo, hi = np.percentile(proj, [20, 80])
            c = float(rng.uniform(lo, hi))
            if split == "planes":
                planes = [(normal, c)]
            else:
                w = float(rng.uniform(0.15, 0.35) * np.ptp(proj))
                planes = [(normal, c - w / 2), (-normal, -(c + w / 2))]
            inside = np.ones(len(mesh.faces), bool)
            for nrm, off in planes:
                mesh, side, (label, inside) = cut_by_plane(mesh, nrm, off, [label, inside])
                inside = inside & side
            label = np.where(inside, k, label)
        area = np.bincount(label, np.asarray(mesh.area_faces), n_materials) / mesh.area
        if area.min() >= _MIN_SHARE:
            return mesh, label, split, area
    raise InputError(f"could not split the shape into {n_materials} materials of at least "
                     f"{_MIN_SHARE:.0%} of its surface each", field="seed", code="range")


def _colours(rng: np.random.Generator, n: int) -> tuple[np.ndarray, tuple]:
    """Return (n, 3) colours and the similar pair (i, j) or ()."""
    import colorsys

    out: list[np.ndarray] = []
    for _ in range(n):
        for _ in range(200):
            h, s, v = rng.uniform(0, 1), rng.uniform(0.25, 0.9), rng.uniform(0.3, 0.95)
            c = np.array(colorsys.hsv_to_rgb(h, s, v))
            if all(np.linalg.norm(c - o) >= _DISTINCT for o in out):
                break
        out.append(c)
    pair: tuple = ()
    if n >= 2 and rng.random() < SIMILAR_COLOUR_SHARE:
        i, j = (int(x) for x in rng.choice(n, 2, replace=False))
        out[j] = np.clip(out[i] + rng.uniform(-_SIMILAR, _SIMILAR, 3), 0.0, 1.0)
        pair = tuple(sorted((i, j)))
    return np.round(np.array(out), 3), pair


# ---------------------------------------------------------------------- files
def generate_object(seed: int, out_dir: str | os.PathLike, *, kind: str | None = None,
                    force: bool = False, uneven_density: bool = False) -> GeneratedObject:
    """Write the object of ``seed`` into ``out_dir/gen_<seed>/``; return its record.

    Parameters
    ----------
    seed : int
        Everything about the object follows from it (>= 0).
    out_dir : path
        Folder of the generated objects (made when missing).
    kind : str, optional
        Force a shape family of :data:`SHAPE_KINDS` (default: drawn from the seed).
    force : bool
        Overwrite the object's files when they exist with other content.
    uneven_density : bool
        Give each material its own density (see the module's docstring); the
        default object's files are not changed by this option's existence.

    Raises
    ------
    InputError
        A bad seed or kind, a shape that cannot be split into materials, or files
        that exist with other content (without ``force``).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed!r}", field="seed",
                         code="range")
    if kind is not None and kind not in SHAPE_KINDS:
        raise InputError(f"kind must be one of {list(SHAPE_KINDS)}, got {kind!r}",
                         field="kind", code="range")
    from fgrasp_core.ply import write_ply

    rng = np.random.default_rng([int(seed), 12])
    kind = kind or str(rng.choice(SHAPE_KINDS))
    for _ in range(20):
        m, shape = _shape(rng, kind)
        if m.is_empty or len(m.faces) < 4:
            continue
        m.apply_transform(_rest(m))
        ext = np.ptp(m.vertices, axis=0)
        if ext.min() >= _MIN_SIDE:
            break
    else:
        raise InputError(f"seed {seed}: no {kind} shape of at least {_MIN_SIDE} m a side",
                         field="seed", code="range")
    lo = m.bounds[0]
    m.apply_translation([-(lo[0] + m.bounds[1][0]) / 2, -(lo[1] + m.bounds[1][1]) / 2, -lo[2]])
    n_mat = 2 if rng.random() < 0.6 else 3
    mesh, label, split, share = _split(m, rng, n_mat)
    rgb, pair = _colours(rng, n_mat)
    mu = np.round(rng.uniform(*MU_RANGE, n_mat), 2)
    closed = bool(mesh.is_watertight)
    dens = rng.uniform(*_DENSITY)
    total_mass = rng.uniform(*_OPEN_MASS)
    name = f"gen_{int(seed):05d}"
    per_material = None
    if uneven_density:  # its own stream: the default object's draws are untouched
        lo_d, hi_d = np.log(UNEVEN_DENSITY_RATIO)
        factor = np.exp(np.random.default_rng([int(seed), 12, 1]).uniform(lo_d, hi_d, n_mat))
        per_material = dens * factor / float(np.dot(share, factor))
        name += "u"
    folder = Path(out_dir) / name
    folder.mkdir(parents=True, exist_ok=True)
    ply = folder / f"{name}.ply"
    v = np.asarray(mesh.vertices)
    data = write_ply({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]},
                     np.asarray(mesh.faces), {"material": label.astype(np.int32)},
                     comments=[f"{GENERATOR_VERSION} seed {int(seed)}"])
    materials = {}
    for k in range(n_mat):
        entry = {"name": f"material_{k}", "material": f"generated material {k}",
                 "rgb": [float(c) for c in rgb[k]], "mu": float(mu[k]),
                 "mu_source": f"generated: uniform in [{MU_RANGE[0]}, {MU_RANGE[1]}] "
                              f"({GENERATOR_VERSION}, seed {int(seed)})"}
        if per_material is not None and closed:
            entry["density"] = round(float(per_material[k]), 1)
        elif per_material is not None:   # an open scan: the mass shared by area x density
            w = np.asarray(share) * per_material
            entry["mass"] = round(float(total_mass * w[k] / w.sum()), 4)
        elif closed:
            entry["density"] = round(float(dens), 1)
        else:
            entry["mass"] = round(float(total_mass * share[k]), 4)
        if per_material is not None:
            entry["mass_source"] = (f"generated: uneven density, factor log-uniform in "
                                       f"{list(UNEVEN_DENSITY_RATIO)} per material")
        materials[str(k)] = entry
    doc = {"format": "fgrasp-object/1", "name": name,
           "title": f"generated {kind}: {shape}, {n_mat} materials by {split}",
           "description": (f"{GENERATOR_VERSION}, seed {int(seed)}: {shape}; materials split "
                           f"by {split}; similar colours: {list(pair) or 'none'}"
                           + ("; uneven density per material" if uneven_density else "")),
           "rest": {"xy": [round(_REST_XY[0] + float(rng.uniform(-0.02, 0.02)), 4),
                           round(_REST_XY[1] + float(rng.uniform(-0.02, 0.02)), 4)],
                    "yaw_deg": round(float(rng.uniform(0, 360)), 1)},
           "mesh": {"file": ply.name, "units": "m", "material_property": "material"},
           "materials": materials}
    text = json.dumps(doc, indent=1)
    path = folder / f"{name}.json"
    for p, content in ((ply, data), (path, text.encode())):
        if p.exists() and not force and p.read_bytes() != content:
            raise InputError(f"{p} exists with other content; pass force=True (--force) to "
                             f"overwrite it", field="out", code="exists")
    atomic_write(ply, data)
    atomic_write(path, text)
    return GeneratedObject(seed=int(seed), name=name, kind=kind, shape=shape, split=split,
                           file=str(path), mesh_file=str(ply),
                           mu=tuple(float(x) for x in mu),
                           rgb=tuple(tuple(float(c) for c in row) for row in rgb),
                           similar_colours=pair,
                           area_share=tuple(round(float(s), 3) for s in share),
                           density=() if per_material is None else
                           tuple(round(float(d), 1) for d in per_material))


def generate_objects(seeds, out_dir, *, force: bool = False,
                     uneven_density: bool = False) -> list[GeneratedObject]:
    """Return the records of :func:`generate_object` for every seed in ``seeds``."""
    return [generate_object(int(s), out_dir, force=force, uneven_density=uneven_density)
            for s in seeds]
