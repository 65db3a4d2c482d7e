"""PLY reading and writing with arbitrary per-vertex and per-face properties.

One small codec shared by point clouds and friction meshes, so the extra
properties this project uses (``mu``, ``mu_var``, ``region``, ``explored``)
travel in a format MeshLab and Open3D open. Writes ``binary_little_endian``;
reads ``ascii``, ``binary_little_endian`` and ``binary_big_endian``.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field

import numpy as np

from .checks import InputError
from .fileio import atomic_write

__all__ = ["PlyData", "read_ply", "write_ply"]

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_NUMPY_TO_PLY = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort",
                 "i4": "int", "u4": "uint", "f4": "float", "f8": "double"}

MAX_HEADER_BYTES = 64 * 1024


@dataclass
class PlyData:
    """The contents of a PLY file.

    Attributes
    ----------
    vertex : dict of str -> (n,) ndarray
        Per-vertex properties in file order (``x``, ``y``, ``z``, ...).
    faces : (m, 3) int64 ndarray or None
        Triangle vertex indices, when the file has a face element.
    face : dict of str -> (m,) ndarray
        Per-face scalar properties.
    comments : list of str
    """

    vertex: dict[str, np.ndarray]
    faces: np.ndarray | None = None
    face: dict[str, np.ndarray] = field(default_factory=dict)
    comments: list[str] = field(default_factory=list)


def _source_name(source) -> str:
    return str(source) if isinstance(source, str | os.PathLike) else "<bytes>"


def _parse_header(buf: bytes, where: str):
    end = buf.find(b"end_header")
    if not buf.startswith(b"ply") or end < 0 or end > MAX_HEADER_BYTES:
        raise InputError(f"{where}: not a PLY file (no 'ply' magic or no end_header)",
                         field="ply", code="format")
    nl = buf.find(b"\n", end)
    body_start = len(buf) if nl < 0 else nl + 1
    lines = buf[:end].decode("ascii", errors="replace").splitlines()
    fmt = None
    elements: list[tuple[str, int, list[tuple]]] = []
    comments = []
    for line in lines[1:]:
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] in ("comment", "obj_info"):
            comments.append(line.partition(" ")[2])
        elif parts[0] == "element":
            try:
                elements.append((parts[1], int(parts[2]), []))
            except (IndexError, ValueError):
                raise InputError(f"{where}: bad element line {line!r}", field="ply",
                                 code="format") from None
        elif parts[0] == "property":
            if not elements:
                raise InputError(f"{where}: property before any element", field="ply",
                                 code="format")
            try:
                if parts[1] == "list":
                    elements[-1][2].append(("list", parts[4], _PLY_TYPES[parts[2]],
                                            _PLY_TYPES[parts[3]]))
                else:
                    elements[-1][2].append(("scalar", parts[2], _PLY_TYPES[parts[1]]))
            except (IndexError, KeyError):
                raise InputError(f"{where}: unknown property type in {line!r}", field="ply",
                                 code="format") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{where}: unsupported PLY format {fmt!r}", field="ply", code="format")
    return fmt, elements, comments, body_start


def _read_binary(buf, pos, fmt, name, count, props, where):
    endian = "<" if fmt == "binary_little_endian" else ">"
    lists = [p for p in props if p[0] == "list"]
    if not lists:
        dt = np.dtype([(p[1], endian + p[2]) for p in props])
        nbytes = dt.itemsize * count
        if pos + nbytes > len(buf):
            raise InputError(f"{where}: file is truncated in element '{name}'",
                             field="ply", code="format")
        arr = np.frombuffer(buf, dtype=dt, count=count, offset=pos)
        return {p[1]: arr[p[1]].copy() for p in props}, None, pos + nbytes
    # Fast path: the face element of a triangle mesh (one list of 3, then scalars).
    if len(lists) == 1 and props[0][0] == "list":
        _, lname, ctype, itype = props[0]
        scalars = props[1:]
        dt = np.dtype([("n", endian + ctype), ("idx", endian + itype, (3,))]
                      + [(p[1], endian + p[2]) for p in scalars])
        nbytes = dt.itemsize * count
        if pos + nbytes <= len(buf):
            arr = np.frombuffer(buf, dtype=dt, count=count, offset=pos)
            if count == 0 or (arr["n"] == 3).all():
                return ({p[1]: arr[p[1]].copy() for p in scalars},
                        arr["idx"].astype(np.int64), pos + nbytes)
        raise InputError(f"{where}: only triangle faces are supported in element '{name}'",
                         field="ply", code="format")
    raise InputError(f"{where}: element '{name}' has list properties this reader cannot parse",
                     field="ply", code="format")


def read_ply(source) -> PlyData:
    """Return the vertex and face data of a PLY file, path or bytes.

    Raises
    ------
    InputError
        When the file is missing, not PLY, truncated, or has non-triangle faces.
    """
    where = _source_name(source)
    if isinstance(source, bytes | bytearray | memoryview):
        buf = bytes(source)
    else:
        try:
            with open(source, "rb") as fh:
                buf = fh.read()
        except OSError as exc:
            raise InputError(f"{where}: cannot read ({exc.strerror})", field="path",
                             code="missing") from None
    fmt, elements, comments, pos = _parse_header(buf, where)
    out = PlyData(vertex={}, comments=comments)
    if fmt == "ascii":
        tokens = buf[pos:].split()
        ti = 0
        for name, count, props in elements:
            values: dict[str, list] = {p[1]: [] for p in props}
            faces = []
            for _ in range(count):
                for p in props:
                    if p[0] == "list":
                        n = int(tokens[ti])
                        faces.append([int(t) for t in tokens[ti + 1: ti + 1 + n]])
                        ti += 1 + n
                    else:
                        values[p[1]].append(float(tokens[ti]))
                        ti += 1
            scal = {p[1]: np.asarray(values[p[1]], dtype=p[2]) for p in props if p[0] != "list"}
            if name == "vertex":
                out.vertex = scal
            elif name == "face":
                if faces and any(len(f) != 3 for f in faces):
                    raise InputError(f"{where}: only triangle faces are supported",
                                     field="ply", code="format")
                out.faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
                out.face = scal
    else:
        for name, count, props in elements:
            scal, faces, pos = _read_binary(buf, pos, fmt, name, count, props, where)
            if name == "vertex":
                out.vertex = scal
            elif name == "face":
                out.faces, out.face = faces, scal
    if "x" not in out.vertex:
        raise InputError(f"{where}: PLY has no vertex x/y/z properties", field="ply",
                         code="missing")
    return out


def write_ply(vertex: dict[str, np.ndarray], faces: np.ndarray | None = None,
              face: dict[str, np.ndarray] | None = None, *,
              comments: list[str] | None = None, path=None) -> bytes:
    """Return a binary little-endian PLY as bytes; also write it to ``path`` if given.

    Parameters
    ----------
    vertex : dict of str -> (n,) array
        Per-vertex scalar properties; ``x``, ``y``, ``z`` first. Each array's
        dtype picks the PLY type (float64 becomes ``double``, uint8 ``uchar``).
    faces : (m, 3) int array, optional
    face : dict of str -> (m,) array, optional
        Per-face scalar properties.

    A write to ``path`` goes to a temporary file that is renamed over the
    target, so a crash never leaves a half-written file.
    """
    out = io.BytesIO()
    n = len(next(iter(vertex.values())))
    header = ["ply", "format binary_little_endian 1.0"]
    header += [f"comment {c}" for c in (comments or [])]
    header.append(f"element vertex {n}")
    vcols = _columns(vertex)
    header += [f"property {_NUMPY_TO_PLY[code[1:]]} {key}" for key, code, _ in vcols]
    fcols = []
    if faces is not None:
        faces = np.asarray(faces, dtype=np.int32).reshape(-1, 3)
        header.append(f"element face {len(faces)}")
        header.append("property list uchar int vertex_indices")
        fcols = _columns(face or {})
        header += [f"property {_NUMPY_TO_PLY[code[1:]]} {key}" for key, code, _ in fcols]
    header.append("end_header")
    out.write(("\n".join(header) + "\n").encode("ascii"))
    vrec = np.empty(n, dtype=[(k, c) for k, c, _ in vcols])
    for k, _, a in vcols:
        vrec[k] = a
    out.write(vrec.tobytes())
    if faces is not None:
        frec = np.empty(len(faces), dtype=[("n", "u1"), ("idx", "<i4", (3,))]
                        + [(k, c) for k, c, _ in fcols])
        frec["n"] = 3
        frec["idx"] = faces
        for k, _, a in fcols:
            frec[k] = a
        out.write(frec.tobytes())
    data = out.getvalue()
    if path is not None:
        atomic_write(path, data)
    return data


def _columns(props: dict[str, np.ndarray]) -> list[tuple[str, str, np.ndarray]]:
    """Return ``(name, little-endian dtype code, array)`` per property, in a PLY type.

    Booleans become uchar; types PLY lacks become double (floats) or int.
    """
    cols = []
    for key, arr in props.items():
        a = np.asarray(arr)
        if a.dtype == bool:
            a = a.astype(np.uint8)
        if a.dtype.str[1:] not in _NUMPY_TO_PLY:
            a = a.astype(np.float64) if a.dtype.kind == "f" else a.astype(np.int32)
        cols.append((key, "<" + a.dtype.str[1:], a))
    return cols
