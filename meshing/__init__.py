"""meshing: normals, screened Poisson reconstruction and per-face friction transfer."""

from .friction_mesh import FrictionMesh, check_mesh_scale

__all__ = ["FrictionMesh", "check_mesh_scale"]
