"""The coloured point cloud type and its PLY form."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_colors, check_points
from fgrasp_core.ply import read_ply, write_ply

__all__ = ["PointCloud", "read_cloud", "write_cloud", "VIEW_KEY"]

#: ``extra`` key of the per-point camera index into :attr:`PointCloud.viewpoints`.
VIEW_KEY = "view"
#: PLY header comment that carries one viewpoint: ``comment viewpoint X Y Z``.
_VIEWPOINT_COMMENT = "viewpoint"


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A coloured point cloud in the robot base frame.

    Attributes
    ----------
    xyz : (n, 3) float64
        Positions in metres.
    rgb : (n, 3) float64
        Colours in [0, 1].
    normals : (n, 3) float64 or None
        Unit normals, pointing out of the object, when known.
    extra : dict of str -> (n,) ndarray
        Further per-point properties carried through PLY (``mu``, ``region`` ...).
        ``extra["view"]`` (int), when present, is the row of :attr:`viewpoints`
        of the camera that saw each point.
    viewpoints : (m, 3) float64 or None
        Optional: the centres (metres, same frame as ``xyz``) of the cameras the
        cloud was captured from, when the capture knows them. Meshing orients
        normals towards them (each point towards its own camera when
        ``extra["view"]`` says which one saw it). In PLY they travel as header
        lines ``comment viewpoint X Y Z``, one per camera in order, which viewers
        ignore.
    """

    xyz: np.ndarray
    rgb: np.ndarray
    normals: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    viewpoints: np.ndarray | None = None

    def __post_init__(self):
        xyz = check_points(self.xyz, "xyz", allow_empty=True)
        rgb = check_colors(self.rgb, "rgb", n=len(xyz))
        object.__setattr__(self, "xyz", xyz)
        object.__setattr__(self, "rgb", rgb)
        if self.normals is not None:
            object.__setattr__(self, "normals",
                               check_array(self.normals, "normals", (len(xyz), 3),
                                           allow_empty=True))
        for key, arr in self.extra.items():
            a = np.asarray(arr)
            if a.shape != (len(xyz),):
                raise InputError(f"extra property {key!r}: expected ({len(xyz)},), got {a.shape}",
                                 field=key, code="shape")
        if self.viewpoints is not None:
            vp = check_array(self.viewpoints, "viewpoints", (None, 3), allow_empty=True)
            if len(vp) == 0:
                raise InputError("viewpoints: expected (m, 3) camera centres with m >= 1, "
                                 "got none (leave viewpoints out when they are not known)",
                                 field="viewpoints", code="empty")
            object.__setattr__(self, "viewpoints", vp)
            view = self.extra.get(VIEW_KEY)
            if view is not None and len(view):
                v = np.asarray(view)
                if v.dtype.kind not in "iu" or v.min() < 0 or v.max() >= len(vp):
                    raise InputError(
                        f"extra property {VIEW_KEY!r}: expected integer camera indices in "
                        f"[0, {len(vp)}) (one per viewpoint), got "
                        f"{v.dtype} values {v.min()}..{v.max()}", field=VIEW_KEY, code="range")

    def __len__(self) -> int:
        return len(self.xyz)

    def select(self, index) -> PointCloud:
        """Return the cloud restricted to ``index`` (int indices or bool mask)."""
        return PointCloud(
            self.xyz[index], self.rgb[index],
            None if self.normals is None else self.normals[index],
            {k: v[index] for k, v in self.extra.items()}, self.viewpoints,
        )

    def transformed(self, a_from_b: np.ndarray) -> PointCloud:
        """Return the cloud with points (and normals, viewpoints) mapped by a 4x4 transform."""
        R, t = a_from_b[:3, :3], a_from_b[:3, 3]
        return PointCloud(self.xyz @ R.T + t, self.rgb,
                          None if self.normals is None else self.normals @ R.T,
                          dict(self.extra),
                          None if self.viewpoints is None else self.viewpoints @ R.T + t)

    def to_ply(self, path=None) -> bytes:
        """Return the cloud as binary PLY bytes (writing ``path`` when given)."""
        return write_cloud(self, path)

    @classmethod
    def from_ply(cls, source) -> PointCloud:
        """Read a cloud from a PLY path or bytes."""
        return read_cloud(source)


_RESERVED = {"x", "y", "z", "red", "green", "blue", "alpha", "nx", "ny", "nz"}


def write_cloud(cloud: PointCloud, path=None) -> bytes:
    """Return ``cloud`` as binary PLY: x y z (double), red green blue (uchar),
    nx ny nz (float, when present), every extra property, and the viewpoints as
    ``comment viewpoint X Y Z`` header lines (when known)."""
    rgb8 = np.clip(np.rint(cloud.rgb * 255.0), 0, 255).astype(np.uint8)
    vertex = {"x": cloud.xyz[:, 0], "y": cloud.xyz[:, 1], "z": cloud.xyz[:, 2],
              "red": rgb8[:, 0], "green": rgb8[:, 1], "blue": rgb8[:, 2]}
    if cloud.normals is not None:
        n = cloud.normals.astype(np.float32)
        vertex.update(nx=n[:, 0], ny=n[:, 1], nz=n[:, 2])
    for key, arr in cloud.extra.items():
        vertex[key] = arr
    comments = [] if cloud.viewpoints is None else [
        f"{_VIEWPOINT_COMMENT} " + " ".join(repr(float(c)) for c in v) for v in cloud.viewpoints]
    return write_ply(vertex, path=path, comments=comments)


def _viewpoints_of(comments: list[str], where: str) -> np.ndarray | None:
    """Return the ``(m, 3)`` viewpoints of ``comment viewpoint X Y Z`` lines, or None."""
    rows = []
    for c in comments:
        parts = c.split()
        if not parts or parts[0] != _VIEWPOINT_COMMENT:
            continue
        try:
            rows.append([float(x) for x in parts[1:]])
        except ValueError:
            rows.append([])
        if len(rows[-1]) != 3:
            raise InputError(f"{where}: bad viewpoint comment {c!r}; expected "
                             f"'viewpoint X Y Z' (metres)", field="viewpoints", code="format")
    return np.array(rows, dtype=np.float64) if rows else None


def read_cloud(source) -> PointCloud:
    """Return the PointCloud stored in a PLY path or bytes.

    Colours stored as uchar are scaled to [0, 1]; float colours are taken as
    they are. A missing colour becomes mid-grey. Faces, if any, are ignored.
    """
    ply = read_ply(source)
    v = ply.vertex
    where = source if isinstance(source, str) else "<bytes>"
    if not all(k in v for k in ("x", "y", "z")):
        raise InputError(f"{where}: PLY lacks x, y, z", field="xyz", code="missing")
    xyz = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
    if all(k in v for k in ("red", "green", "blue")):
        rgb = np.column_stack([v["red"], v["green"], v["blue"]])
        rgb = rgb.astype(np.float64) / 255.0 if rgb.dtype.kind in "ui" else rgb.astype(np.float64)
    else:
        rgb = np.full((len(xyz), 3), 0.5)
    normals = None
    if all(k in v for k in ("nx", "ny", "nz")):
        normals = np.column_stack([v["nx"], v["ny"], v["nz"]]).astype(np.float64)
    extra = {k: a for k, a in v.items() if k not in _RESERVED}
    try:
        return PointCloud(xyz, rgb, normals, extra, _viewpoints_of(ply.comments, where))
    except InputError as exc:
        raise InputError(f"{where}: {exc}", field=exc.field, code=exc.code) from None
