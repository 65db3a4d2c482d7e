"""The types of the object library: an object, its parts (materials), their primitives.

Each object is a set of parts; each part is one material (colour, true
friction against the plastic finger, mass or density) made of one or more
primitives (box, cylinder, sphere, or a triangle mesh; a tube is built of
boxes). The object frame has its origin on the table top under the object and
+z up; the rest pose on the table is :meth:`ObjectSpec.world_from_object`.

Object files become these types in ``parsing.py``; the geometry queries over
them (signed distance, rays, surface samples, the ground truth for scoring)
are in ``geometry.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .mesh_parts import MeshData

__all__ = ["FORMAT", "FORMATS", "Primitive", "Part", "ObjectSpec"]

#: The ``format`` string every object file carries.
FORMAT = "fgrasp-object-simple/1"
#: Every accepted ``format``: the library's, and the general one of object files
#: (the same fields; the name says the file may use meshes).
FORMATS = (FORMAT, "fgrasp-object/1")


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
    mesh: MeshData | None = None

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
