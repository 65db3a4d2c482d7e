"""FrictionMesh: a triangle mesh whose faces carry a friction coefficient and its variance."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import trimesh

from fgrasp_core.checks import InputError, check_array, check_friction
from fgrasp_core.ply import read_ply, write_ply

__all__ = ["FrictionMesh", "check_mesh_scale", "check_face_material", "MIN_OBJECT_SIZE",
           "MAX_OBJECT_SIZE"]

log = logging.getLogger("meshing.friction_mesh")

#: Objects whose bounding-box diagonal lies outside this range (metres) are
#: refused: a mug in millimetres is 100 m across, one in kilometres is 0.1 mm.
MIN_OBJECT_SIZE = 0.005
MAX_OBJECT_SIZE = 2.0


def check_mesh_scale(extent: float, where: str = "mesh") -> None:
    """Raise InputError when a bounding-box diagonal (m) is implausible for a graspable object."""
    if extent > MAX_OBJECT_SIZE:
        hint = " (it looks like millimetres: scale by 0.001)" if extent < 2000 else ""
        raise InputError(f"{where}: object is {extent:.3g} m across, larger than "
                         f"{MAX_OBJECT_SIZE} m{hint}; units must be metres",
                         field="vertices", code="units")
    if extent < MIN_OBJECT_SIZE:
        raise InputError(f"{where}: object is {extent:.3g} m across, smaller than "
                         f"{MIN_OBJECT_SIZE * 1000:.0f} mm; units must be metres",
                         field="vertices", code="units")


def check_face_material(label, n_faces: int) -> np.ndarray:
    """Return a per-face material label as ``(n_faces,) int32`` (values >= 0).

    Raises
    ------
    InputError
        Not a 1-D array of ``n_faces`` whole numbers >= 0 (field ``face_material``).
    """
    a = np.asarray(label)
    if a.shape != (n_faces,):
        raise InputError(f"face_material: expected one label per face, shape ({n_faces},), "
                         f"got {a.shape}", field="face_material", code="shape")
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer)
                               or (np.issubdtype(a.dtype, np.floating)
                                   and np.all(np.isfinite(a)) and np.all(np.mod(a, 1) == 0))):
        raise InputError(f"face_material: expected integer labels, got dtype {a.dtype}",
                         field="face_material", code="format")
    if a.size and (a.min() < 0 or a.max() > np.iinfo(np.int32).max):
        raise InputError(f"face_material: labels must be integers >= 0, got min {a.min()}",
                         field="face_material", code="range")
    return a.astype(np.int32)


@dataclass(frozen=True, eq=False)
class FrictionMesh:
    """A triangle mesh with per-face friction.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Vertices in metres, robot base frame (or the object's own frame).
    face_mu : (F,) float64
        Friction coefficient of each face (dimensionless, >= 0).
    face_mu_var : (F,) float64
        Variance of that coefficient (>= 0); zeros when the value is known exactly.
    face_material : (F,) int32 or None
        Material label of each face (>= 0): the colour-friction component of the
        estimated cloud point nearest the face (:func:`meshing.reconstruct.reconstruct`),
        which the planner uses to split the solid into parts of unknown, different
        densities (:func:`grasp_service.object_mass.material_parts`). None: not known
        (a mesh from elsewhere); the planner then assumes one material.
    reoriented : bool
        The given mesh was closed but wound inward (negative signed volume): its
        faces were turned outward here (a copy; face order, so ``face_mu``, kept)
        and a warning logged. The planner takes normals from the winding, so an
        inward mesh would lose most grasps silently. An open mesh has no inside
        to test and is used as given.
    """

    mesh: trimesh.Trimesh
    face_mu: np.ndarray
    face_mu_var: np.ndarray
    face_material: np.ndarray | None = None
    reoriented: bool = field(default=False, init=False)

    def __post_init__(self):
        m = self.mesh
        if not isinstance(m, trimesh.Trimesh):
            raise InputError(f"mesh: expected trimesh.Trimesh, got {type(m).__name__}",
                             field="mesh", code="format")
        if len(m.faces) == 0 or len(m.vertices) == 0:
            raise InputError("mesh: has no faces", field="faces", code="empty")
        check_array(m.vertices, "vertices", (None, 3))
        F = len(m.faces)
        mu = check_friction(self.face_mu, "face_mu", F)
        var = check_friction(self.face_mu_var, "face_mu_var", F)
        object.__setattr__(self, "face_mu", mu)
        object.__setattr__(self, "face_mu_var", var)
        if self.face_material is not None:
            object.__setattr__(self, "face_material",
                               check_face_material(self.face_material, F))
        check_mesh_scale(float(np.linalg.norm(m.extents)))
        if m.is_watertight and m.is_winding_consistent:
            volume = float(m.volume)
            if volume < 0:
                fixed = m.copy()
                fixed.invert()
                object.__setattr__(self, "mesh", fixed)
                object.__setattr__(self, "reoriented", True)
                log.warning("mesh: its faces are wound inward (signed volume %.3g m^3, "
                            "normals point into the object); turned them outward", volume)

    @classmethod
    def uniform(cls, mesh: trimesh.Trimesh, mu: float, mu_var: float = 0.0) -> FrictionMesh:
        """Return ``mesh`` with the same friction ``mu`` on every face."""
        F = len(mesh.faces)
        return cls(mesh, np.full(F, float(mu)), np.full(F, float(mu_var)))

    @property
    def n_faces(self) -> int:
        return len(self.mesh.faces)

    @cached_property
    def center(self) -> np.ndarray:
        """Return the (3,) reference point for torques: the centre of mass of a
        watertight mesh, else the area-weighted surface centroid (metres)."""
        m = self.mesh
        if m.is_watertight and m.volume > 0:
            return np.asarray(m.center_mass, dtype=np.float64)
        return np.asarray(m.triangles_center.T @ m.area_faces / m.area, dtype=np.float64)

    @cached_property
    def rho(self) -> float:
        """Return the largest distance (m) from :attr:`center` to a vertex (torque scale)."""
        return float(np.linalg.norm(self.mesh.vertices - self.center, axis=1).max())

    def transformed(self, a_from_b: np.ndarray) -> FrictionMesh:
        """Return a copy moved by a 4x4 rigid transform; face friction follows its face."""
        m = self.mesh.copy()
        m.apply_transform(a_from_b)
        return FrictionMesh(m, self.face_mu.copy(), self.face_mu_var.copy(),
                            None if self.face_material is None else self.face_material.copy())

    def to_ply(self, path=None) -> bytes:
        """Return binary PLY bytes with face properties ``mu`` and ``mu_var``
        (float) and, when known, ``material`` (int); writes ``path`` atomically when
        given."""
        v = np.asarray(self.mesh.vertices, dtype=np.float64)
        face = {"mu": self.face_mu.astype(np.float32),
                "mu_var": self.face_mu_var.astype(np.float32)}
        comment = "friction-grasp FrictionMesh: face mu, mu_var"
        if self.face_material is not None:
            face["material"] = self.face_material.astype(np.int32)
            comment += ", material"
        return write_ply({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}, self.mesh.faces, face,
                         comments=[comment], path=path)

    @classmethod
    def from_ply(cls, source, *, default_mu: float | None = None) -> FrictionMesh:
        """Read a FrictionMesh from a PLY path or bytes.

        Parameters
        ----------
        default_mu : float, optional
            Friction given to every face when the file has no ``mu`` face
            property (variance 0). Without it a missing property is an error.
        """
        where = source if isinstance(source, str) else "<bytes>"
        ply = read_ply(source)
        if ply.faces is None or len(ply.faces) == 0:
            raise InputError(f"{where}: PLY has no faces (is it a point cloud? "
                             f"run 'fgrasp mesh' first)", field="faces", code="empty")
        v = np.column_stack([ply.vertex["x"], ply.vertex["y"], ply.vertex["z"]])
        if not np.isfinite(v).all():
            raise InputError(f"{where}: vertices contain NaN or infinite values",
                             field="vertices", code="nan")
        if ply.faces.min() < 0 or ply.faces.max() >= len(v):
            raise InputError(f"{where}: face indices out of range for {len(v)} vertices",
                             field="faces", code="range")
        mesh = trimesh.Trimesh(v, ply.faces, process=False)
        F = len(ply.faces)
        if "mu" in ply.face:
            mu = ply.face["mu"].astype(np.float64)
            var = ply.face.get("mu_var", np.zeros(F)).astype(np.float64)
        elif default_mu is not None:
            mu, var = np.full(F, float(default_mu)), np.zeros(F)
        else:
            raise InputError(f"{where}: PLY faces have no 'mu' property (plan with "
                             f"--friction uniform:<mu>, or build it with 'fgrasp mesh')",
                             field="mu", code="missing")
        material = ply.face.get("material")
        try:
            return cls(mesh, mu, var, material)
        except InputError as exc:
            raise InputError(f"{where}: {exc}", field=exc.field, code=exc.code) from None
