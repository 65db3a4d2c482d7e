"""Mesh shapes of object files: reading the files once per load, the per-material split.

The object loader (``library.py``) calls :func:`mesh_primitive` for a part's
``{"type": "mesh", ...}`` shape and :func:`material_parts` for a file that
gives one ``mesh`` with a ``materials`` table instead of ``parts``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from fgrasp_core.checks import InputError

from . import mesh_parts as _mp
from .library import Part, Primitive, _num, _part, _pose

__all__ = ["MeshFiles", "mesh_primitive", "material_parts"]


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
            v, f, props, data = _mp.read_mesh_file(path, f"{where}.file")
            self._read[path] = (v, f, props, hashlib.sha256(data).hexdigest())
        return self._read[path]

    def scale(self, d: dict, where: str) -> float:
        units = d.get("units", "m")
        if units not in _mp.UNITS:
            raise InputError(f"{where}.units: must be one of {sorted(_mp.UNITS)}, got "
                             f"{units!r}", field=f"{where}.units", code="format")
        return _mp.UNITS[units] * _num(d, "scale", where, default=1.0, high=1e6)

    def cache(self, path: Path) -> str:
        return str(_mp.cache_dir(self.source or None, path))


def _mesh_prim(md: _mp.MeshData, T: np.ndarray) -> Primitive:
    lo, hi = np.asarray(md.mesh.bounds)
    return Primitive("mesh", (hi - lo) / 2.0, T, md)


def mesh_primitive(d: dict, T: np.ndarray, where: str, files: MeshFiles) -> Primitive:
    """Return the Primitive of one ``{"type": "mesh", "file": ...}`` shape at pose ``T``."""
    path = files.path(d, where)
    v, f, _, sha = files.read(path, where)
    md = _mp.mesh_data(v, f, file=str(path), sha256=sha, scale=files.scale(d, where),
                       cache=files.cache(path), field=f"{where}.file")
    return _mesh_prim(md, T)


def material_parts(data: dict, where: str, files: MeshFiles) -> list[Part]:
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
    groups = _mp.split_by_material(props, prop, len(f), f"{mw}.file")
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
    whole = _mp.mesh_data(v, f, file=str(path), sha256=sha, scale=scale, cache=cache,
                          field=f"{mw}.file")
    parts = []
    for i, key in enumerate(sorted(groups, key=lambda k: (len(k), k))):
        pd = table[key]
        pw = f"{where}: materials[{key}]"
        if not isinstance(pd, dict):
            raise InputError(f"{pw}: expected an object", field=f"materials.{key}",
                             code="format")
        pd = {"name": f"material_{key}", **pd}
        md = _mp.mesh_data(v, f[groups[key]], file=str(path), sha256=sha, scale=scale,
                           cache=cache, field=f"{mw}.file", selector=f"{prop}={key}",
                           whole=whole)
        parts.append(_part(pd, [_mesh_prim(md, T)], pw, i, files))
    return parts
