"""The coloured point cloud type and its PLY form."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .checks import InputError, check_array, check_colors, check_points
from .ply import read_ply, write_ply

__all__ = ["PointCloud", "read_cloud", "write_cloud"]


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
    """

    xyz: np.ndarray
    rgb: np.ndarray
    normals: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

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

    def __len__(self) -> int:
        return len(self.xyz)

    def select(self, index) -> PointCloud:
        """Return the cloud restricted to ``index`` (int indices or bool mask)."""
        return PointCloud(
            self.xyz[index], self.rgb[index],
            None if self.normals is None else self.normals[index],
            {k: v[index] for k, v in self.extra.items()},
        )

    def transformed(self, a_from_b: np.ndarray) -> PointCloud:
        """Return the cloud with points (and normals) mapped by a 4x4 transform."""
        R, t = a_from_b[:3, :3], a_from_b[:3, 3]
        return PointCloud(self.xyz @ R.T + t, self.rgb,
                          None if self.normals is None else self.normals @ R.T,
                          dict(self.extra))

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
    nx ny nz (float, when present) and every extra property."""
    rgb8 = np.clip(np.rint(cloud.rgb * 255.0), 0, 255).astype(np.uint8)
    vertex = {"x": cloud.xyz[:, 0], "y": cloud.xyz[:, 1], "z": cloud.xyz[:, 2],
              "red": rgb8[:, 0], "green": rgb8[:, 1], "blue": rgb8[:, 2]}
    if cloud.normals is not None:
        n = cloud.normals.astype(np.float32)
        vertex.update(nx=n[:, 0], ny=n[:, 1], nz=n[:, 2])
    for key, arr in cloud.extra.items():
        vertex[key] = arr
    return write_ply(vertex, path=path)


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
        return PointCloud(xyz, rgb, normals, extra)
    except InputError as exc:
        raise InputError(f"{where}: {exc}", field=exc.field, code=exc.code) from None
