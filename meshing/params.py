"""The mesher's parameters, in one place, each with its reason.

:data:`MESHING` holds the defaults of :func:`meshing.reconstruct` (and
:func:`meshing.reconstruct_with_report`), of ``fgrasp mesh`` and of the
service's ``mesh`` and ``grasp`` requests; the fields are
:func:`fgrasp_core.params.param` fields, so
:func:`fgrasp_core.params.describe_groups` lists them and
``docs/parameters.md`` shows them. The sizing rules that turn ``feature_size``
into a depth and a face count are constants of :mod:`meshing.sizing`.
"""

from __future__ import annotations

from dataclasses import dataclass

from fgrasp_core.params import param

__all__ = ["MeshingParams", "MESHING", "groups"]


@dataclass(frozen=True)
class MeshingParams:
    """Point cloud with friction -> friction mesh (:mod:`meshing.reconstruct`)."""

    method: str = param(
        "grid", "Poisson solved by FFT on a regular grid with surface nets: no open3d, "
        "deterministic whatever the threads; 'screened' is open3d's octree Poisson")
    feature_size: float = param(
        0.005, "m: the smallest detail a grasp needs resolved, the Panda finger pad's contact "
        "radius (grasp_service's METRIC.contact_radius is the same number); sets the "
        "automatic depth and face count", "physics")
    max_faces: object = param(
        "auto", "decimate to a mean face area of feature_size^2 / 4 "
        "(meshing.sizing.target_faces: a few thousand on a mug); an int is a face count, "
        "None keeps every Poisson face")
    density_quantile: float = param(
        0.05, "screened only: vertices below this quantile of Poisson density are what "
        "Poisson invented where it saw no point; 0 keeps everything")
    max_gap_cells: float = param(
        2.0, "grid only: faces farther than this many Poisson cells from every point are "
        "removed (the unseen bottom of an object on a table)")
    crop_margin: float = param(
        0.005, "m added to each side of the cloud's axis-aligned bounds; vertices outside "
        "are removed, so the mesh never leaves bounds +/- margin")
    min_component: float = param(
        0.01, "connected pieces with less than this share of the largest piece's area are "
        "specks, removed")
    orient: str = param(
        "auto", "normal signs: towards the camera that saw each point when the cloud carries "
        "its viewpoints, else tangent-plane propagation and one global flip")
    k_normals_view: int = param(
        16, "neighbours of each point's normal when oriented towards the cameras (and of the "
        "area it stands for): chosen on the generated camera view of the bundled mug "
        "(tests/meshing/test_normals.py), 0.8 % of normals more than 90 degrees off against "
        "2.3 % with 30, as the fit then reaches over the rim less often")
    k_normals_propagate: int = param(
        30, "neighbours for tangent-plane propagation, whose graph needs more to stay "
        "connected")


MESHING = MeshingParams()


def groups() -> dict:
    """Return ``{group name: parameter instance}`` of the mesher."""
    return {"meshing": MESHING}
