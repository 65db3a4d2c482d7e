"""meshing: normals, screened Poisson reconstruction and per-face friction transfer."""

from fgrasp_core.lazy import lazy_exports

# Each public name -> the module defining it, imported on first use (fgrasp_core.lazy):
# ``import meshing`` loads none of them.
_WHERE = {
    "FrictionMesh": ".friction_mesh",
    "check_mesh_scale": ".friction_mesh",
    "estimate_normals": ".normals",
    "nearest_transfer": ".transfer",
    "reconstruct": ".reconstruct",
    "reconstruct_with_report": ".reconstruct",
    "ReconstructReport": ".reconstruct",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
