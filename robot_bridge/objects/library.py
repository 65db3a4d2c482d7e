"""The object library: multi-material objects read from JSON data files.

Each object is a set of parts; each part is one material (colour, true
friction against the plastic finger, mass or density) made of one or more
primitives (box, cylinder, sphere, a tube built of boxes, or a triangle mesh
read from an OBJ, STL or PLY file beside the object file; see
``mesh_parts.py``). One mesh whose faces carry a material property may also
stand for the whole object, split into one part per material. The object frame has its
origin on the table top under the object and +z up; the rest pose on the table
is ``world_from_object``. The JSON format is described in ``README.md`` beside
this file.

Ground truth for scoring: :func:`true_friction` gives the friction of the
part nearest to any point, :func:`part_index` which part that is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError, check_points, check_pose

from . import mesh_parts as _mp
from .fields import object_stroke, texture_path

__all__ = [
    "FORMAT",
    "FORMATS",
    "Primitive",
    "Part",
    "ObjectSpec",
    "load_object",
    "list_objects",
    "object_dir",
    "true_friction",
    "part_index",
    "signed_distance",
    "raycast",
    "sample_surface",
]

#: The ``format`` string every object file carries.
FORMAT = "fgrasp-object-simple/1"
#: Every accepted ``format``: the library's, and the general one of object files
#: (the same fields; the name says the file may use meshes).
FORMATS = (FORMAT, "fgrasp-object/1")

_DIR = Path(__file__).resolve().parent
_SHAPES = {"box", "cylinder", "sphere", "tube", "mesh"}
#: Largest friction coefficient an object file may give (well above rubber).
_MU_MAX = 3.0
#: Largest distance (m) of a shape's position from the object origin, and of the rest
#: position from the robot base (the Panda reaches 0.855 m).
_MAX_OFFSET = 2.0
_REST_RADIUS = 1.0
#: Boxes a tube may be built of.
_MAX_SEGMENTS = 256


def object_dir() -> Path:
    """Return the folder holding the bundled object files."""
    return _DIR


@dataclass(frozen=True, eq=False)
class Primitive:
    """One collision/visual primitive of a part, in the object frame.

    Attributes
    ----------
    kind : str
        ``"box"``, ``"cylinder"`` (axis local z), ``"sphere"`` or ``"mesh"``.
    size : (3,) float64
        Box half extents; cylinder ``(radius, half_length, 0)``; sphere ``(radius, 0, 0)``;
        mesh: half the sides of its box in the shape frame.
    object_from_shape : (4, 4) float64
    mesh : MeshData or None
        The triangles of a ``"mesh"`` primitive (shape frame, m).
    """

    kind: str
    size: np.ndarray
    object_from_shape: np.ndarray
    mesh: _mp.MeshData | None = None

    @property
    def volume(self) -> float:
        """Return the volume in m^3 (an open mesh: its convex hull's, for mass sharing)."""
        s = self.size
        if self.kind == "mesh":
            if self.mesh.volume is not None:
                return float(self.mesh.volume)
            return float(self.mesh.mesh.convex_hull.volume)
        if self.kind == "box":
            return float(8.0 * s[0] * s[1] * s[2])
        if self.kind == "cylinder":
            return float(math.pi * s[0] ** 2 * 2.0 * s[1])
        return float(4.0 / 3.0 * math.pi * s[0] ** 3)

    @property
    def exact_volume(self) -> float | None:
        """Return the volume in m^3, None for a mesh that does not enclose one."""
        return self.mesh.volume if self.kind == "mesh" else self.volume

    @property
    def area(self) -> float:
        """Return the surface area in m^2."""
        s = self.size
        if self.kind == "mesh":
            return float(self.mesh.mesh.area)
        if self.kind == "box":
            return float(8 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2]))
        if self.kind == "cylinder":
            return float(2 * math.pi * s[0] * (2 * s[1] + s[0]))
        return float(4 * math.pi * s[0] ** 2)

    def center(self) -> np.ndarray:
        """Return the (3,) centre of volume in the object frame."""
        T = self.object_from_shape
        if self.kind == "mesh":
            return T[:3, :3] @ self.mesh.center + T[:3, 3]
        return T[:3, 3].copy()

    def corners(self) -> np.ndarray:
        """Return the (8, 3) corners of the primitive's bounding box in the object frame
        (of a mesh: the axis-aligned box of its vertices there)."""
        if self.kind == "mesh":
            # the box of the placed vertices (a rotated box of the shape frame would put a
            # tilted mesh's rest pose above the table)
            T = self.object_from_shape
            v = np.asarray(self.mesh.mesh.vertices) @ T[:3, :3].T + T[:3, 3]
            lo, hi = v.min(axis=0), v.max(axis=0)
            signs = np.array([[sx, sy, sz] for sx in (0, 1) for sy in (0, 1) for sz in (0, 1)])
            return lo + signs * (hi - lo)
        if self.kind == "box":
            h = self.size
        elif self.kind == "cylinder":
            h = np.array([self.size[0], self.size[0], self.size[1]])
        else:
            h = np.full(3, self.size[0])
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        local = signs * h
        return local @ self.object_from_shape[:3, :3].T + self.object_from_shape[:3, 3]


@dataclass(frozen=True, eq=False)
class Part:
    """One material of an object.

    Attributes
    ----------
    name, material : str
    rgb : (3,) float64 in [0, 1]
    mu : float
        True (kinetic) friction coefficient against the plastic finger.
    mu_source : str
        Where the value comes from.
    mass : float
        kg.
    mass_source : str
        Where the mass comes from ("" when the file does not say).
    spinning_friction : float
        pybullet spinning friction of the part's link (m); 0 is pybullet's default.
    primitives : tuple of Primitive
    texture : str or None
        Absolute path of an image (PNG/JPEG) drawn on the part in the simulator
        instead of the flat ``rgb`` (which stays its mean colour).
    """

    name: str
    material: str
    rgb: np.ndarray
    mu: float
    mu_source: str
    mass: float
    spinning_friction: float
    primitives: tuple[Primitive, ...]
    texture: str | None = None
    mass_source: str = ""

    def centroid(self) -> np.ndarray:
        """Return the volume-weighted centre (3,) of the part's primitives (object frame)."""
        w = np.array([p.volume for p in self.primitives])
        c = np.array([p.center() for p in self.primitives])
        return (w[:, None] * c).sum(axis=0) / w.sum()


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    """A multi-material object of the library.

    Attributes
    ----------
    name, title, description : str
    parts : tuple of Part
    rest_xy : (2,) float64
        Where the object's frame origin rests on the table (world x, y, m).
    rest_yaw : float
        Rotation about world z at rest (rad).
    source : str
        The file it was read from.
    stroke : (2, 3) float64 or None
        The file's own exploration stroke (start, end) in the object frame, m:
        used by :func:`choose_stroke` instead of searching for a flat face.
    """

    name: str
    title: str
    description: str
    parts: tuple[Part, ...]
    rest_xy: np.ndarray
    rest_yaw: float
    source: str = ""
    stroke: np.ndarray | None = None

    @property
    def part_names(self) -> list[str]:
        """Return the part names in link order."""
        return [p.name for p in self.parts]

    @property
    def mass(self) -> float:
        """Return the total mass in kg."""
        return float(sum(p.mass for p in self.parts))

    @property
    def mu(self) -> np.ndarray:
        """Return the (n_parts,) true friction coefficients."""
        return np.array([p.mu for p in self.parts])

    def primitives(self) -> tuple[np.ndarray, list[Primitive]]:
        """Return ``(part_of (m,) int, primitives)`` over all parts."""
        owner, prims = [], []
        for i, part in enumerate(self.parts):
            owner.extend([i] * len(part.primitives))
            prims.extend(part.primitives)
        return np.array(owner, dtype=np.int64), prims

    def bounds(self) -> np.ndarray:
        """Return the (2, 3) axis-aligned bounds of the object in its own frame."""
        pts = np.concatenate([p.corners() for p in self.primitives()[1]])
        return np.stack([pts.min(axis=0), pts.max(axis=0)])

    def world_from_object(self) -> np.ndarray:
        """Return the (4, 4) rest pose: lowest point on the table top (z = 0)."""
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("z", self.rest_yaw).as_matrix()
        T[:2, 3] = self.rest_xy
        T[2, 3] = -self.bounds()[0, 2]
        return T

    def summary(self) -> dict:
        """Return the JSON-ready ground truth: parts with material, colour, mu, source, mass."""
        return {
            "name": self.name, "title": self.title, "description": self.description,
            "mass": self.mass, "source": self.source,
            "parts": [{"name": p.name, "material": p.material,
                       "rgb": [float(c) for c in p.rgb], "mu": p.mu,
                       "mu_source": p.mu_source, "mass": p.mass,
                       "mass_source": p.mass_source, "texture": p.texture,
                       "spinning_friction": p.spinning_friction} for p in self.parts],
        }


# ----------------------------------------------------------------------------- loading

def _pose(d: dict, where: str) -> np.ndarray:
    pos = d.get("position", [0.0, 0.0, 0.0])
    rpy = d.get("rpy", [0.0, 0.0, 0.0])
    try:
        pos = np.asarray(pos, dtype=np.float64).reshape(3)
        rpy = np.asarray(rpy, dtype=np.float64).reshape(3)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}: position and rpy must be lists of 3 numbers",
                         field=where, code="format") from None
    if not (np.isfinite(pos).all() and np.isfinite(rpy).all()):
        raise InputError(f"{where}: position and rpy must be finite", field=where, code="nan")
    if np.abs(pos).max() > _MAX_OFFSET or np.abs(rpy).max() > 4 * math.pi:
        raise InputError(f"{where}: position must be within {_MAX_OFFSET:g} m of the object "
                         f"origin and rpy within 4 pi rad, got {pos.tolist()}, {rpy.tolist()}",
                         field=where, code="range")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = pos
    return T


def _num(d: dict, key: str, where: str, *, low: float = 0.0, high: float = math.inf,
         default: float | None = None, strict_low: bool = True) -> float:
    if key not in d:
        if default is not None:
            return float(default)
        raise InputError(f"{where}: missing '{key}'", field=f"{where}.{key}", code="missing")
    if isinstance(d[key], bool):
        raise InputError(f"{where}.{key}: expected a number, got {d[key]!r}",
                         field=f"{where}.{key}", code="format")
    try:
        v = float(d[key])
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}.{key}: expected a number, got {d[key]!r}",
                         field=f"{where}.{key}", code="format") from None
    bad_low = v <= low if strict_low else v < low
    if not math.isfinite(v) or bad_low or v > high:
        rel = ">" if strict_low else ">="
        raise InputError(f"{where}.{key}: must be {rel} {low:g} and <= {high:g}, got {v:g}",
                         field=f"{where}.{key}", code="range")
    return v


def _count(d: dict, key: str, where: str, *, low: int, high: int, default: int) -> int:
    """Return an integer field in ``[low, high]`` (``1e308`` is not a count)."""
    v = _num(d, key, where, default=default, low=low, high=high, strict_low=False)
    if v != int(v):
        raise InputError(f"{where}.{key}: must be a whole number, got {v:g}",
                         field=f"{where}.{key}", code="format")
    return int(v)


def _tube(d: dict, T: np.ndarray, where: str) -> list[Primitive]:
    ro = _num(d, "outer_radius", where, high=1.0)
    ri = _num(d, "inner_radius", where, high=1.0)
    hl = _num(d, "length", where, high=2.0) / 2.0
    n = _count(d, "segments", where, default=16, low=2, high=_MAX_SEGMENTS)
    a0 = math.radians(_num(d, "start_deg", where, default=0.0, low=-360, high=360,
                           strict_low=False))
    a1 = math.radians(_num(d, "end_deg", where, default=360.0, low=-360, high=720,
                           strict_low=False))
    if ri >= ro:
        raise InputError(f"{where}: inner_radius {ri:g} must be below outer_radius {ro:g}",
                         field=f"{where}.inner_radius", code="range")
    if a1 <= a0 or a1 - a0 > 2 * math.pi + 1e-9:
        raise InputError(f"{where}: end_deg must exceed start_deg by at most 360",
                         field=f"{where}.end_deg", code="range")
    step = (a1 - a0) / n
    # boxes whose outer faces are tangent at ro and just cover the arc there
    half_w = ro * math.tan(step / 2.0)
    rm, half_t = (ro + ri) / 2.0, (ro - ri) / 2.0
    out = []
    # a full ring puts flat faces on the frame's axes (a finger closing along y meets a face)
    shift = 0.0 if abs(a1 - a0 - 2 * math.pi) < 1e-9 else 0.5
    for k in range(n):
        th = a0 + (k + shift) * step
        L = np.eye(4)
        L[:3, :3] = Rotation.from_euler("z", th).as_matrix()
        L[:3, 3] = [rm * math.cos(th), rm * math.sin(th), 0.0]
        out.append(Primitive("box", np.array([half_t, half_w, hl]), T @ L))
    return out


def _primitives(d: dict, where: str, files) -> list[Primitive]:
    if not isinstance(d, dict) or d.get("type") not in _SHAPES:
        raise InputError(f"{where}: 'type' must be one of {sorted(_SHAPES)}",
                         field=f"{where}.type", code="format")
    T = _pose(d, where)
    kind = d["type"]
    if kind == "mesh":
        from .mesh_loading import mesh_primitive

        return [mesh_primitive(d, T, where, files)]
    if kind == "box":
        try:
            h = np.asarray(d["half_extents"], dtype=np.float64).reshape(3)
        except (KeyError, TypeError, ValueError, OverflowError):
            raise InputError(f"{where}: box needs 'half_extents' [hx, hy, hz] in m",
                             field=f"{where}.half_extents", code="format") from None
        if not np.all(np.isfinite(h)) or h.min() <= 0 or h.max() > 1.0:
            raise InputError(f"{where}.half_extents: must be in (0, 1] m, got {h.tolist()}",
                             field=f"{where}.half_extents", code="range")
        return [Primitive("box", h, T)]
    if kind == "cylinder":
        r = _num(d, "radius", where, high=1.0)
        hl = _num(d, "length", where, high=2.0) / 2.0
        return [Primitive("cylinder", np.array([r, hl, 0.0]), T)]
    if kind == "sphere":
        return [Primitive("sphere", np.array([_num(d, "radius", where, high=1.0), 0.0, 0.0]), T)]
    return _tube(d, T, where)


def _rgb(value, where: str) -> np.ndarray:
    try:
        c = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}.rgb: expected [r, g, b] floats in [0, 1]",
                         field=f"{where}.rgb", code="format") from None
    if not np.all(np.isfinite(c)) or c.min() < 0 or c.max() > 1:
        raise InputError(f"{where}.rgb: colours are floats in [0, 1], got {c.tolist()}",
                         field=f"{where}.rgb", code="range")
    return c


def _mass(pd: dict, prims: list[Primitive], pw: str) -> float:
    """Return the part's mass: ``mass`` as given, or ``density`` times the volume."""
    if "mass" in pd or "density" not in pd:
        if "mass" not in pd:
            raise InputError(f"{pw}: missing 'mass' (kg) or 'density' (kg/m^3)",
                             field=f"{pw}.mass", code="missing")
        return _num(pd, "mass", pw, high=20.0)
    rho = _num(pd, "density", pw, high=30000.0)
    vols = [p.exact_volume for p in prims]
    if any(v is None for v in vols):
        bad = next(p for p, v in zip(prims, vols, strict=True) if v is None)
        raise InputError(f"{pw}: mesh {Path(bad.mesh.file).name!r} is not watertight, so "
                         f"it has no volume for 'density': give 'mass' (kg)",
                         field=f"{pw}.density", code="mesh")
    mass = rho * float(sum(vols))
    if not 0 < mass <= 20.0:
        raise InputError(f"{pw}: density {rho:g} kg/m^3 times the volume "
                         f"{float(sum(vols)):.3g} m^3 is {mass:.3g} kg, outside (0, 20] kg "
                         f"(check the units)", field=f"{pw}.density", code="range")
    return mass


def _part(pd: dict, prims: list[Primitive], pw: str, i: int, files=None) -> Part:
    if not isinstance(pd.get("mu_source"), str) or not pd["mu_source"]:
        raise InputError(f"{pw} ({pd['name']}): 'mu_source' must say where mu comes from",
                         field=f"parts[{i}].mu_source", code="missing")
    return Part(
        name=pd["name"], material=str(pd.get("material", "")),
        rgb=_rgb(pd.get("rgb"), pw), mu=_num(pd, "mu", pw, high=_MU_MAX),
        mu_source=pd["mu_source"], mass=_mass(pd, prims, pw),
        spinning_friction=_num(pd, "spinning_friction", pw, default=0.0, high=1.0,
                               strict_low=False),
        primitives=tuple(prims),
        texture=None if files is None else texture_path(pd, pw, i, files),
        mass_source=str(pd.get("mass_source", "")))


def _from_dict(data: dict, source: str) -> ObjectSpec:
    where = source or "object"
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a JSON object", field="object", code="format")
    if data.get("format") not in FORMATS:
        raise InputError(f"{where}: 'format' must be one of {list(FORMATS)}, got "
                         f"{data.get('format')!r}", field="format", code="format")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: missing 'name'", field="name", code="missing")
    from .mesh_loading import MeshFiles, material_parts

    files = MeshFiles(source)
    raw_parts = data.get("parts")
    if "mesh" in data and raw_parts is None:
        parts = material_parts(data, where, files)
        raw_parts = []
    elif not isinstance(raw_parts, list) or not raw_parts:
        raise InputError(f"{where}: 'parts' must be a non-empty list (or give 'mesh' with "
                         f"a 'materials' table)", field="parts", code="missing")
    else:
        parts = []
    for i, pd in enumerate(raw_parts):
        pw = f"{where}: parts[{i}]"
        if not isinstance(pd, dict) or not isinstance(pd.get("name"), str):
            raise InputError(f"{pw}: each part needs a 'name'", field=f"parts[{i}].name",
                             code="missing")
        shapes = pd.get("shapes")
        if not isinstance(shapes, list) or not shapes:
            raise InputError(f"{pw} ({pd['name']}): 'shapes' must be a non-empty list",
                             field=f"parts[{i}].shapes", code="missing")
        prims = []
        for j, sd in enumerate(shapes):
            prims.extend(_primitives(sd, f"{pw}.shapes[{j}]", files))
        parts.append(_part(pd, prims, pw, i, files))
    if len({p.name for p in parts}) != len(parts):
        raise InputError(f"{where}: part names must be unique", field="parts", code="format")
    rest_xy, rest_yaw = _rest(data.get("rest", {}), where)
    stroke = object_stroke(data, where)
    return ObjectSpec(name=name, title=str(data.get("title", name)),
                      description=str(data.get("description", "")), parts=tuple(parts),
                      rest_xy=rest_xy, rest_yaw=rest_yaw, source=source, stroke=stroke)


def _rest(rest, where: str) -> tuple[np.ndarray, float]:
    """Return ``(xy (2,), yaw rad)`` of a file's ``rest``: finite, within reach of the base."""
    try:
        rest_xy = np.asarray(rest.get("xy", [0.5, 0.0]), dtype=np.float64).reshape(2)
        yaw_deg = rest.get("yaw_deg", 0.0)
        if isinstance(yaw_deg, bool):
            raise TypeError
        yaw_deg = float(yaw_deg)
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise InputError(f"{where}: 'rest' must be {{'xy': [x, y], 'yaw_deg': a}}",
                         field="rest", code="format") from None
    if not np.isfinite(rest_xy).all() or np.hypot(*rest_xy) > _REST_RADIUS:
        raise InputError(f"{where}: rest.xy must be finite and within {_REST_RADIUS:g} m of "
                         f"the robot base, got {rest_xy.tolist()}", field="rest.xy",
                         code="range")
    if not math.isfinite(yaw_deg) or abs(yaw_deg) > 360.0:
        raise InputError(f"{where}: rest.yaw_deg must be in [-360, 360], got {yaw_deg!r}",
                         field="rest.yaw_deg", code="range")
    return rest_xy, math.radians(yaw_deg)


def list_objects() -> list[str]:
    """Return the names of the bundled objects, sorted."""
    return sorted(p.stem for p in _DIR.glob("*.json"))


def load_object(name_or_path: str | Path | dict | ObjectSpec) -> ObjectSpec:
    """Return the object named ``name_or_path`` (a bundled name, a JSON path or a dict).

    Raises
    ------
    InputError
        Unknown name (the message lists the known ones), unreadable file, or a
        bad field in the file (the message names it).
    """
    if isinstance(name_or_path, ObjectSpec):
        return name_or_path
    if isinstance(name_or_path, dict):
        return _from_dict(name_or_path, "")
    text = str(name_or_path)
    path = Path(text)
    if path.suffix != ".json" and "/" not in text:
        path = _DIR / f"{text}.json"
        if not path.exists():
            raise InputError(f"unknown object {text!r}; known objects: "
                             f"{', '.join(list_objects())}", field="object", code="missing")
    from fgrasp_core.jsonio import read_json

    return _from_dict(read_json(path, "object"), str(path))


# ----------------------------------------------------------------------------- geometry

def _local(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return (points - T[:3, 3]) @ T[:3, :3]


def _sdf(prim: Primitive, points: np.ndarray) -> np.ndarray:
    q = _local(points, prim.object_from_shape)
    if prim.kind == "mesh":
        return _mp.mesh_sdf(prim.mesh, q)
    s = prim.size
    if prim.kind == "box":
        d = np.abs(q) - s
    elif prim.kind == "cylinder":
        d = np.column_stack([np.hypot(q[:, 0], q[:, 1]) - s[0], np.abs(q[:, 2]) - s[1]])
    else:
        return np.linalg.norm(q, axis=1) - s[0]
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
    return outside + np.minimum(d.max(axis=1), 0.0)


def _prim_sdfs(prims: list[Primitive], points: np.ndarray) -> list[np.ndarray]:
    """Return each primitive's signed distance (n,); shares of one mesh take the side of
    their whole mesh, computed once."""
    sides: dict[int, np.ndarray] = {}
    out = []
    for p in prims:
        whole = p.mesh.whole if p.kind == "mesh" else None
        if whole is None:
            out.append(_sdf(p, points))
            continue
        q = _local(points, p.object_from_shape)
        if id(whole) not in sides:
            sides[id(whole)] = _mp.mesh_sdf(whole, q) < 0
        out.append(_mp.mesh_sdf(p.mesh, q, inside=sides[id(whole)]))
    return out


def _union_sdf(prims: list[Primitive], points: np.ndarray) -> np.ndarray:
    """Return the signed distance (n,) to the union of the primitives' solids.

    A material's share of a mesh is an open surface, not a solid: the shares
    of one mesh stand for their whole mesh here (the union of its shares).
    """
    cols, wholes = [], set()
    for p in prims:
        whole = p.mesh.whole if p.kind == "mesh" else None
        if whole is None:
            cols.append(_sdf(p, points))
        elif id(whole) not in wholes:
            wholes.add(id(whole))
            cols.append(_mp.mesh_sdf(whole, _local(points, p.object_from_shape)))
    return np.min(np.stack(cols, axis=1), axis=1)


def _to_object(obj: ObjectSpec, points, world_from_object) -> np.ndarray:
    pts = check_points(points, "points", allow_empty=True)
    if world_from_object is not None:
        T = check_pose(world_from_object, "world_from_object")
        pts = _local(pts, T)
    return pts


def signed_distance(obj: ObjectSpec, points, *, world_from_object=None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(sd (n,), prim_part (n,) int)``: signed distance to the nearest primitive
    surface (m, negative inside) and the part owning that primitive.

    Parameters
    ----------
    points : (n, 3) float
        In the object frame, or in the world frame when ``world_from_object`` is given.
    """
    pts = _to_object(obj, points, world_from_object)
    owner, prims = obj.primitives()
    if len(pts) == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    sd = np.stack(_prim_sdfs(prims, pts), axis=1)                 # (n, m)
    k = np.argmin(np.abs(sd), axis=1)
    return sd[np.arange(len(pts)), k], owner[k]


def part_index(obj: ObjectSpec, points, *, world_from_object=None,
               max_distance: float = math.inf) -> np.ndarray:
    """Return (n,) int: the part whose surface is nearest each point, -1 beyond ``max_distance``."""
    sd, part = signed_distance(obj, points, world_from_object=world_from_object)
    return np.where(np.abs(sd) <= max_distance, part, -1)


def true_friction(obj: ObjectSpec, points, *, world_from_object=None,
                  max_distance: float = math.inf) -> np.ndarray:
    """Return the true friction (n,) of the part nearest each point (NaN beyond ``max_distance``).

    Parameters
    ----------
    obj : ObjectSpec
    points : (n, 3) float
        Surface points, m; in the object frame, or in the world frame when
        ``world_from_object`` (4, 4) is given (use the backend's ``object_pose()``).
    max_distance : float
        Points farther than this from every part (m) get NaN (e.g. table points).
    """
    idx = part_index(obj, points, world_from_object=world_from_object,
                     max_distance=max_distance)
    mu = np.append(obj.mu, np.nan)
    return mu[idx]


def _ray_prim(prim: Primitive, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Return the entry distance (n,) of rays into one primitive (inf when missed)."""
    T = prim.object_from_shape
    ol = _local(o, T)
    dl = d @ T[:3, :3]
    if prim.kind == "mesh":
        return _mp.mesh_raycast(prim.mesh, ol, dl)
    s = prim.size
    inf = np.full(len(o), np.inf)
    if prim.kind == "box" or prim.kind == "cylinder":
        h = s if prim.kind == "box" else np.array([np.inf, np.inf, s[1]])
        parallel = dl == 0
        safe = np.where(parallel, 1.0, dl)
        with np.errstate(invalid="ignore"):
            t1 = (-h - ol) / safe
            t2 = (h - ol) / safe
        lo = np.where(parallel, -np.inf, np.minimum(t1, t2))
        hi = np.where(parallel, np.inf, np.maximum(t1, t2))
        # a ray parallel to a slab enters it nowhere when outside, everywhere when inside
        # (on the boundary counts as inside: rays along a seam between boxes hit)
        outside = parallel & (np.abs(ol) > h)
        lo[outside], hi[outside] = np.inf, -np.inf
        t_in, t_out = lo.max(axis=1), hi.min(axis=1)
        if prim.kind == "cylinder":
            a = dl[:, 0] ** 2 + dl[:, 1] ** 2
            b = 2 * (ol[:, 0] * dl[:, 0] + ol[:, 1] * dl[:, 1])
            c = ol[:, 0] ** 2 + ol[:, 1] ** 2 - s[0] ** 2
            disc = b * b - 4 * a * c
            with np.errstate(divide="ignore", invalid="ignore"):
                sq = np.sqrt(np.maximum(disc, 0))
                r1, r2 = (-b - sq) / (2 * a), (-b + sq) / (2 * a)
            axial = a < 1e-15
            r1 = np.where(axial, np.where(c <= 0, -np.inf, np.inf), r1)
            r2 = np.where(axial, np.where(c <= 0, np.inf, -np.inf), r2)
            r1 = np.where(~axial & (disc < 0), np.inf, r1)
            r2 = np.where(~axial & (disc < 0), -np.inf, r2)
            t_in, t_out = np.maximum(t_in, r1), np.minimum(t_out, r2)
        hit = (t_in <= t_out) & (t_out >= 0) & (t_in >= 0)
        return np.where(hit, t_in, inf)
    b = np.einsum("ij,ij->i", ol, dl)
    c = np.einsum("ij,ij->i", ol, ol) - s[0] ** 2
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0))
    return np.where((disc >= 0) & (t >= 0), t, inf)


def raycast(obj: ObjectSpec, origins, directions, *, world_from_object=None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(t (n,), part (n,) int)``: distance to the first surface hit along each
    unit ray and the part hit (inf / -1 when missed). Rays starting inside a
    primitive do not see it.

    Parameters
    ----------
    origins, directions : (n, 3) float
        Object frame, or world frame with ``world_from_object``.
    """
    o = check_points(origins, "origins", allow_empty=True)
    d = check_points(directions, "directions", allow_empty=True)
    if world_from_object is not None:
        T = check_pose(world_from_object, "world_from_object")
        o, d = _local(o, T), d @ T[:3, :3]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    owner, prims = obj.primitives()
    t = np.stack([_ray_prim(p, o, d) for p in prims], axis=1)
    k = np.argmin(t, axis=1)
    tb = t[np.arange(len(o)), k]
    return tb, np.where(np.isfinite(tb), owner[k], -1)


def _sample_prim(prim: Primitive, n: int, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray]:
    s = prim.size
    if prim.kind == "mesh":
        q, nrm = _mp.mesh_sample(prim.mesh, n, rng)
    elif prim.kind == "box":
        areas = np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]] * 2)
        face = rng.choice(6, size=n, p=areas / areas.sum())
        q = rng.uniform(-1, 1, size=(n, 3)) * s
        axis = face % 3
        sign = np.where(face < 3, 1.0, -1.0)
        q[np.arange(n), axis] = sign * s[axis]
        nrm = np.zeros((n, 3))
        nrm[np.arange(n), axis] = sign
    elif prim.kind == "cylinder":
        side, cap = 2 * math.pi * s[0] * 2 * s[1], math.pi * s[0] ** 2
        kind = rng.choice(3, size=n, p=np.array([side, cap, cap]) / (side + 2 * cap))
        th = rng.uniform(0, 2 * math.pi, n)
        r = np.where(kind == 0, s[0], s[0] * np.sqrt(rng.uniform(0, 1, n)))
        z = np.where(kind == 0, rng.uniform(-s[1], s[1], n), np.where(kind == 1, s[1], -s[1]))
        q = np.column_stack([r * np.cos(th), r * np.sin(th), z])
        nrm = np.where((kind == 0)[:, None],
                       np.column_stack([np.cos(th), np.sin(th), np.zeros(n)]),
                       np.column_stack([np.zeros(n), np.zeros(n), np.sign(z)]))
    else:
        nrm = rng.normal(size=(n, 3))
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        q = nrm * s[0]
    T = prim.object_from_shape
    return q @ T[:3, :3].T + T[:3, 3], nrm @ T[:3, :3].T


def sample_surface(obj: ObjectSpec, n: int, *, seed: int | np.random.Generator = 0,
                   world_from_object=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(points (k, 3), normals (k, 3), part (k,) int)`` on the outer surface.

    About ``n`` samples are drawn by area over all primitives; those inside
    another primitive (hidden faces) are dropped, so ``k <= n``. Object frame,
    or world frame with ``world_from_object``.
    """
    rng = np.random.default_rng(seed)
    owner, prims = obj.primitives()
    areas = np.array([p.area for p in prims])
    counts = rng.multinomial(n, areas / areas.sum())
    pts, nrms, part = [], [], []
    for i, (p, c) in enumerate(zip(prims, counts, strict=True)):
        if c:
            q, nn = _sample_prim(p, int(c), rng)
            pts.append(q)
            nrms.append(nn)
            part.append(np.full(int(c), owner[i]))
    pts, nrms, part = np.concatenate(pts), np.concatenate(nrms), np.concatenate(part)
    # a point just off the surface along its normal must be outside every primitive,
    # else the face is hidden (inside another primitive, or pressed against one)
    probe = pts + 1e-4 * nrms
    keep = _union_sdf(prims, probe) > 0.0
    pts, nrms, part = pts[keep], nrms[keep], part[keep]
    if world_from_object is not None:
        T = check_pose(world_from_object, "world_from_object")
        pts, nrms = pts @ T[:3, :3].T + T[:3, 3], nrms @ T[:3, :3].T
    return pts, nrms, part
