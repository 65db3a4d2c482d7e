"""PLY reading and writing with arbitrary per-vertex and per-face properties.

One small codec shared by point clouds and friction meshes, so the extra
properties this project uses (``mu``, ``mu_var``, ``region``, ``explored``)
travel in a format MeshLab and Open3D open. Writes ``binary_little_endian``;
reads ``ascii``, ``binary_little_endian`` and ``binary_big_endian``.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field

import numpy as np

from .checks import InputError, clip
from .fileio import atomic_write

__all__ = ["PlyData", "PlyElement", "PlyHeader", "read_ply", "read_ply_header", "write_ply",
           "MAX_HEADER_BYTES", "MAX_ELEMENT_COUNT", "MAX_PLY_BYTES"]

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_NUMPY_TO_PLY = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort",
                 "i4": "int", "u4": "uint", "f4": "float", "f8": "double"}
_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")

#: The header must end within this many bytes.
MAX_HEADER_BYTES = 64 * 1024
#: Largest row count one element may declare (the body must also hold that many rows).
MAX_ELEMENT_COUNT = 2**31 - 1
#: Largest PLY file read from a path (bytes).
MAX_PLY_BYTES = 1 << 30
_END_HEADER = re.compile(rb"(?:\A|\n)end_header[ \t]*(?:\r?\n|\Z)")
_COUNT = re.compile(r"[0-9]{1,19}")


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


@dataclass(frozen=True)
class PlyElement:
    """One ``element`` of a PLY header.

    Attributes
    ----------
    name : str
    count : int
        Rows declared.
    properties : tuple
        ``("scalar", name, dtype code)`` or ``("list", name, count dtype, item dtype)``.
    """

    name: str
    count: int
    properties: tuple


@dataclass(frozen=True)
class PlyHeader:
    """A validated PLY header: its format, elements, comments and where the body starts."""

    format: str
    elements: tuple[PlyElement, ...]
    comments: tuple[str, ...]
    body_start: int

    def counts(self) -> dict[str, int]:
        """Return ``{element name: declared rows}``."""
        return {e.name: e.count for e in self.elements}


def _source_name(source) -> str:
    return str(source) if isinstance(source, str | os.PathLike) else "<bytes>"


def _bad(where: str, what: str, code: str = "format") -> InputError:
    return InputError(f"{where}: {what}", field="ply", code=code)


def read_ply_header(buf: bytes, where: str = "<bytes>") -> PlyHeader:
    """Return the validated header of PLY bytes, reading nothing of the body.

    Every line is checked: the ``ply`` magic, exactly one known ``format``
    before any element, ``element NAME COUNT`` with COUNT plain decimal digits
    (no sign, no ``_``) at most :data:`MAX_ELEMENT_COUNT`, ``property TYPE NAME``
    or ``property list INTTYPE TYPE NAME`` with known types and names unique in
    their element, an element with rows has properties, and ``end_header``
    within :data:`MAX_HEADER_BYTES`. The one header reader of the project: the
    service's limits and the object store count from it too.

    Raises
    ------
    InputError
        ``code="format"``, naming the header line at fault.
    """
    if not buf.startswith(b"ply"):
        raise _bad(where, "not a PLY file (it must start with 'ply')")
    m = _END_HEADER.search(buf, 0, MAX_HEADER_BYTES + 16)
    if m is None or m.start() > MAX_HEADER_BYTES:
        raise _bad(where, f"not a PLY file (no end_header line in the first "
                          f"{MAX_HEADER_BYTES // 1024} KiB)")
    lines = buf[:m.start()].decode("utf-8", errors="replace").split("\n")
    if lines[0].strip() != "ply":
        raise _bad(where, f"line 1: expected 'ply', got {clip(repr(lines[0]), 60)}")
    fmt = None
    elements: list[tuple[str, int, list]] = []
    comments = []
    for no, raw in enumerate(lines[1:], start=2):
        line = raw.rstrip("\r")
        parts = line.split()
        at = f"header line {no}"
        if not parts:
            continue
        key = parts[0]
        if key in ("comment", "obj_info"):
            comments.append(line.partition(" ")[2])
        elif key == "format":
            if fmt is not None or elements:
                raise _bad(where, f"{at}: 'format' must come once, before the elements")
            if len(parts) != 3 or parts[1] not in _FORMATS:
                raise _bad(where, f"{at}: unsupported format {clip(repr(line), 80)} (expected "
                                  f"'format ascii|binary_little_endian|binary_big_endian 1.0')")
            fmt = parts[1]
        elif key == "element":
            if len(parts) != 3 or not _COUNT.fullmatch(parts[2]):
                raise _bad(where, f"{at}: bad element line {clip(repr(line), 80)} (expected "
                                  f"'element NAME COUNT', COUNT in plain digits)")
            count = int(parts[2])
            if count > MAX_ELEMENT_COUNT:
                raise _bad(where, f"{at}: element {clip(parts[1], 40)!r} declares {count} rows, "
                                  f"more than the limit of {MAX_ELEMENT_COUNT}", "too_large")
            if any(e[0] == parts[1] for e in elements):
                raise _bad(where, f"{at}: element {clip(parts[1], 40)!r} is declared twice")
            elements.append((parts[1], count, []))
        elif key == "property":
            if not elements:
                raise _bad(where, f"{at}: property before any element")
            props = elements[-1][2]
            if len(parts) == 5 and parts[1] == "list":
                ctype, itype = _PLY_TYPES.get(parts[2]), _PLY_TYPES.get(parts[3])
                if ctype is None or itype is None or ctype[0] == "f":
                    raise _bad(where, f"{at}: bad list property {clip(repr(line), 80)} "
                                      f"(expected 'property list INTTYPE TYPE NAME')")
                prop = ("list", parts[4], ctype, itype)
            elif len(parts) == 3 and parts[1] in _PLY_TYPES:
                prop = ("scalar", parts[2], _PLY_TYPES[parts[1]])
            else:
                raise _bad(where, f"{at}: unknown property type in {clip(repr(line), 80)}")
            if any(q[1] == prop[1] for q in props):
                raise _bad(where, f"{at}: property {clip(prop[1], 40)!r} appears twice in "
                                  f"element {clip(elements[-1][0], 40)!r}")
            props.append(prop)
        else:
            raise _bad(where, f"{at}: unknown header keyword {clip(repr(key), 40)}")
    if fmt is None:
        raise _bad(where, "no 'format' line in the header")
    for name, count, props in elements:
        if count and not props:
            raise _bad(where, f"element {clip(name, 40)!r} declares {count} rows but no "
                              f"properties")
    return PlyHeader(fmt, tuple(PlyElement(n, c, tuple(p)) for n, c, p in elements),
                     tuple(comments), m.end())


def _check_ints(values: np.ndarray, code: str, where: str, what: str) -> np.ndarray:
    """Return float values as integer dtype ``code``, refusing fractions and overflow."""
    info = np.iinfo(np.dtype(code))
    ok = np.isfinite(values) & (values == np.round(values)) & (values >= info.min) \
        & (values <= info.max)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise _bad(where, f"{what} row {i}: {float(values[i]):g} is not a "
                          f"{np.dtype(code).name}")
    return values.astype(code)


def _ascii_numbers(tokens: list, where: str, what: str, width: int) -> np.ndarray:
    """Return ``(rows, width)`` float64 parsed from byte tokens."""
    arr = np.array(tokens, dtype=bytes)
    try:
        if arr.size and (np.char.count(arr, b"_") > 0).any():
            raise ValueError
        values = arr.astype(np.float64)
    except ValueError:
        for i, t in enumerate(tokens):
            try:
                if b"_" in t:
                    raise ValueError
                float(t)
            except ValueError:
                raise _bad(where, f"{what} row {i // width}: {clip(repr(t), 40)} is not a "
                                  f"number") from None
        raise _bad(where, f"{what}: values are not numbers") from None
    return values.reshape(-1, width)


def _read_ascii_element(tokens, ti: int, el: PlyElement, where: str):
    """Return ``(scalars, faces or None, next token index)`` of one ascii element."""
    props, count = el.properties, el.count
    what = f"element {clip(el.name, 40)!r}"
    lists = [p for p in props if p[0] == "list"]
    if lists and (len(lists) > 1 or props[0][0] != "list"):
        raise _bad(where, f"{what} has list properties this reader cannot parse")
    width = len(props) + (3 if lists else 0)  # a triangle list is 1 count + 3 indices
    if count == 0:
        return ({p[1]: np.zeros(0, p[2]) for p in props if p[0] != "list"},
                np.zeros((0, 3), np.int64) if lists else None, ti)
    need = count * width
    if need > len(tokens) - ti:
        raise _bad(where, f"{what} declares {count} rows of {width} values, but the file holds "
                          f"only {len(tokens) - ti} values: truncated or a wrong count")
    table = _ascii_numbers(tokens[ti:ti + need], where, what, width)
    faces = None
    col = 0
    if lists:
        n = table[:, 0]
        if count and (n != 3).any():
            i = int(np.flatnonzero(n != 3)[0])
            raise _bad(where, f"{what} row {i}: only triangle faces are supported (this row "
                              f"has {n[i]:g} indices)")
        faces = _check_ints(table[:, 1:4].reshape(-1), props[0][3], where, what)
        faces = faces.astype(np.int64).reshape(-1, 3)
        col = 4
    scal = {}
    for p in props:
        if p[0] == "list":
            continue
        values = table[:, col]
        col += 1
        if p[2][0] in "iu":
            scal[p[1]] = _check_ints(values, p[2], where, f"{what} property {clip(p[1], 40)!r}")
        else:
            with np.errstate(over="ignore"):  # beyond float32: inf, refused by the consumers
                scal[p[1]] = values.astype(p[2])
    return scal, faces, ti + need


def _read_binary_element(buf, pos: int, fmt: str, el: PlyElement, where: str):
    """Return ``(scalars, faces or None, next byte offset)`` of one binary element."""
    endian = "<" if fmt == "binary_little_endian" else ">"
    props, count = el.properties, el.count
    what = f"element {clip(el.name, 40)!r}"
    lists = [p for p in props if p[0] == "list"]
    if lists and (len(lists) > 1 or props[0][0] != "list"):
        raise _bad(where, f"{what} has list properties this reader cannot parse")
    if lists:  # the face element of a triangle mesh: one list of 3, then scalars
        _, _, ctype, itype = props[0]
        scalars = props[1:]
        dt = np.dtype([("n", endian + ctype), ("idx", endian + itype, (3,))]
                      + [(p[1], endian + p[2]) for p in scalars])
    else:
        scalars = props
        dt = np.dtype([(p[1], endian + p[2]) for p in props])
    nbytes = dt.itemsize * count
    if pos + nbytes > len(buf):
        if lists and count and pos < len(buf):
            first = np.frombuffer(buf, dtype=endian + props[0][2], count=1, offset=pos)[0] \
                if pos + np.dtype(props[0][2]).itemsize <= len(buf) else 3
            if first != 3:
                raise _bad(where, f"{what} row 0: only triangle faces are supported (this row "
                                  f"has {int(first)} indices)")
        raise _bad(where, f"{what} declares {count} rows of {dt.itemsize} bytes, but only "
                          f"{max(0, len(buf) - pos)} bytes follow: the file is truncated")
    arr = np.frombuffer(buf, dtype=dt, count=count, offset=pos)
    faces = None
    if lists:
        bad = np.flatnonzero(arr["n"] != 3)
        if bad.size:
            raise _bad(where, f"{what} row {int(bad[0])}: only triangle faces are supported "
                              f"(this row has {int(arr['n'][bad[0]])} indices)")
        faces = arr["idx"].astype(np.int64)
    return ({p[1]: arr[p[1]].astype(p[2]) for p in scalars}, faces, pos + nbytes)


def _read_source(source, where: str) -> bytes:
    if isinstance(source, bytes | bytearray | memoryview):
        return bytes(source)
    try:
        with open(source, "rb") as fh:
            buf = fh.read(MAX_PLY_BYTES + 1)
    except OSError as exc:
        raise InputError(f"{where}: cannot read ({exc.strerror or exc})", field="path",
                         code="missing") from None
    if len(buf) > MAX_PLY_BYTES:
        raise _bad(where, f"more than {MAX_PLY_BYTES >> 20} MiB; too large for a PLY file "
                          f"here", "too_large")
    return buf


def read_ply(source) -> PlyData:
    """Return the vertex and face data of a PLY file, path or bytes.

    The header is validated first (:func:`read_ply_header`); then each element's
    declared size is checked against the values or bytes present before anything
    is allocated, so a short file or a huge count is an error at once, never a
    long loop. Integer properties must hold integers of their type; face
    indices must name existing vertices.

    Raises
    ------
    InputError
        When the file is missing, not PLY, truncated, has non-triangle faces,
        values that are not numbers, no x/y/z, or face indices out of range.
    """
    where = _source_name(source)
    buf = _read_source(source, where)
    header = read_ply_header(buf, where)
    out = PlyData(vertex={}, comments=list(header.comments))
    if header.format == "ascii":
        tokens = buf[header.body_start:].split()
        pos = 0
        for el in header.elements:
            scal, faces, pos = _read_ascii_element(tokens, pos, el, where)
            _keep(out, el.name, scal, faces)
    else:
        pos = header.body_start
        for el in header.elements:
            scal, faces, pos = _read_binary_element(buf, pos, header.format, el, where)
            _keep(out, el.name, scal, faces)
    missing = [k for k in ("x", "y", "z") if k not in out.vertex]
    if missing:
        raise InputError(f"{where}: PLY has no vertex {'/'.join(missing)} properties",
                         field="ply", code="missing")
    if out.faces is not None and out.faces.size:
        n = len(out.vertex["x"])
        lo, hi = int(out.faces.min()), int(out.faces.max())
        if lo < 0 or hi >= n:
            raise InputError(f"{where}: face indices out of range for {n} vertices "
                             f"(min {lo}, max {hi})", field="faces", code="range")
    return out


def _keep(out: PlyData, name: str, scal: dict, faces) -> None:
    if name == "vertex":
        out.vertex = scal
    elif name == "face":
        out.faces = np.zeros((0, 3), np.int64) if faces is None else faces
        out.face = scal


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
