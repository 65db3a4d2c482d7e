"""meshing: normals, screened Poisson reconstruction and per-face friction transfer."""

from .friction_mesh import FrictionMesh, check_mesh_scale
from .normals import estimate_normals
from .reconstruct import ReconstructReport, reconstruct, reconstruct_with_report
from .transfer import nearest_transfer

__all__ = [
    "FrictionMesh",
    "check_mesh_scale",
    "estimate_normals",
    "nearest_transfer",
    "reconstruct",
    "reconstruct_with_report",
    "ReconstructReport",
]
