"""Object files to :class:`~robot_bridge.objects.types.ObjectSpec`: every field checked.

:func:`parse_object` reads one object file's JSON document: its parts, each
part's shapes (box, cylinder, sphere, tube, or a mesh read from an OBJ, STL or
PLY file beside the object file, see ``mesh_parts.py``), or one mesh whose faces
carry a material property split into one part per material; masses (or
densities), frictions, colours, the rest pose and the optional fields
(``fields.py``). Each bad field raises an InputError naming the file and the
field. The JSON format is described in ``README.md`` beside this file and in
``docs/object-files.md``.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError

from .fields import object_stroke, texture_path
from .mesh_parts import UNITS, MeshData, cache_dir, mesh_data, read_mesh_file, split_by_material
from .types import FORMATS, ObjectSpec, Part, Primitive

__all__ = ["parse_object"]

_SHAPES = {"box", "cylinder", "sphere", "tube", "mesh"}
#: Largest friction coefficient an object file may give (well above rubber).
_MU_MAX = 3.0
#: Largest distance (m) of a shape's position from the object origin, and of the rest
#: position from the robot base (the Panda reaches 0.855 m).
_MAX_OFFSET = 2.0
_REST_RADIUS = 1.0
#: Boxes a tube may be built of.
_MAX_SEGMENTS = 256


# ----------------------------------------------------------------------------- fields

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


# ----------------------------------------------------------------------------- shapes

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
        return [_mesh_primitive(d, T, where, files)]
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


# ----------------------------------------------------------------------------- mesh shapes

class MeshFiles:
    """Mesh files read during one load, by resolved path (one read per file)."""

    def __init__(self, source: str):
        self.source = source
        self.base = Path(source).resolve().parent if source else Path.cwd()
        self._read: dict[Path, tuple] = {}

    def path(self, d: dict, where: str) -> Path:
        f = d.get("file")
        if not isinstance(f, str) or not f:
            raise InputError(f"{where}: a mesh needs 'file' (OBJ, STL or PLY, relative to "
                             f"the object file)", field=f"{where}.file", code="missing")
        return (self.base / f).resolve()

    def read(self, path: Path, where: str) -> tuple:
        if path not in self._read:
            v, f, props, data = read_mesh_file(path, f"{where}.file")
            self._read[path] = (v, f, props, hashlib.sha256(data).hexdigest())
        return self._read[path]

    def scale(self, d: dict, where: str) -> float:
        units = d.get("units", "m")
        if units not in UNITS:
            raise InputError(f"{where}.units: must be one of {sorted(UNITS)}, got "
                             f"{units!r}", field=f"{where}.units", code="format")
        return UNITS[units] * _num(d, "scale", where, default=1.0, high=1e6)

    def cache(self, path: Path) -> str:
        return str(cache_dir(self.source or None, path))


def _mesh_prim(md: MeshData, T: np.ndarray) -> Primitive:
    lo, hi = np.asarray(md.mesh.bounds)
    return Primitive("mesh", (hi - lo) / 2.0, T, md)


def _mesh_primitive(d: dict, T: np.ndarray, where: str, files: MeshFiles) -> Primitive:
    """Return the Primitive of one ``{"type": "mesh", "file": ...}`` shape at pose ``T``."""
    path = files.path(d, where)
    v, f, _, sha = files.read(path, where)
    md = mesh_data(v, f, file=str(path), sha256=sha, scale=files.scale(d, where),
                   cache=files.cache(path), field=f"{where}.file")
    return _mesh_prim(md, T)


def _material_parts(data: dict, where: str, files: MeshFiles) -> list[Part]:
    """Return one part per material of a mesh whose faces carry a material property."""
    d = data["mesh"]
    mw = f"{where}: mesh"
    if not isinstance(d, dict):
        raise InputError(f"{mw}: expected an object with 'file'", field="mesh", code="format")
    table = data.get("materials")
    if not isinstance(table, dict) or not table:
        raise InputError(f"{where}: a material-split 'mesh' needs a 'materials' table "
                         f"{{value: {{rgb, mu, mu_source, density or mass}}}}",
                         field="materials", code="missing")
    T = _pose(d, mw)
    path = files.path(d, mw)
    v, f, props, sha = files.read(path, mw)
    prop = str(d.get("material_property", "material"))
    groups = split_by_material(props, prop, len(f), f"{mw}.file")
    missing = sorted(set(groups) - set(table))
    if missing:
        raise InputError(f"{where}: materials: no entry for face {prop} value(s) "
                         f"{', '.join(missing)} of {path.name!r}", field="materials",
                         code="missing")
    unused = sorted(set(table) - set(groups))
    if unused:
        raise InputError(f"{where}: materials: {', '.join(unused)} has no faces in "
                         f"{path.name!r}", field="materials", code="format")
    scale, cache = files.scale(d, mw), files.cache(path)
    whole = mesh_data(v, f, file=str(path), sha256=sha, scale=scale, cache=cache,
                      field=f"{mw}.file")
    parts = []
    for i, key in enumerate(sorted(groups, key=lambda k: (len(k), k))):
        pd = table[key]
        pw = f"{where}: materials[{key}]"
        if not isinstance(pd, dict):
            raise InputError(f"{pw}: expected an object", field=f"materials.{key}",
                             code="format")
        pd = {"name": f"material_{key}", **pd}
        md = mesh_data(v, f[groups[key]], file=str(path), sha256=sha, scale=scale,
                       cache=cache, field=f"{mw}.file", selector=f"{prop}={key}",
                       whole=whole)
        parts.append(_part(pd, [_mesh_prim(md, T)], pw, i, files))
    return parts


# ----------------------------------------------------------------------------- parts and the object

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


def parse_object(data: dict, source: str = "") -> ObjectSpec:
    """Return the ObjectSpec of an object file's JSON document ``data``.

    Parameters
    ----------
    data : dict
        The parsed JSON of the file.
    source : str
        The file it was read from: mesh and texture files are found beside it,
        and every error message starts with it (``"object"`` when empty).

    Raises
    ------
    InputError
        A missing or bad field; the message and ``field`` name it.
    """
    where = source or "object"
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a JSON object", field="object", code="format")
    if data.get("format") not in FORMATS:
        raise InputError(f"{where}: 'format' must be one of {list(FORMATS)}, got "
                         f"{data.get('format')!r}", field="format", code="format")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: missing 'name'", field="name", code="missing")
    files = MeshFiles(source)
    raw_parts = data.get("parts")
    if "mesh" in data and raw_parts is None:
        parts = _material_parts(data, where, files)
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
