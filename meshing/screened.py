"""open3d's screened Poisson surface (Kazhdan & Hoppe 2013) with density trimming.

The surface builder of ``reconstruct(method="screened")``: an adaptive octree
to ``depth``, then the vertices Poisson had least data for removed (the
invented, unseen bottom of an object on a table), what it extrapolated past the
cloud's bounds cropped, and degenerate, duplicated and small pieces cleaned.
It needs open3d (a ~0.5 s import) and, at depth 8, a second or two on a mug;
``method="grid"`` (:mod:`meshing.grid_poisson`) is the fast default.
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError

__all__ = ["screened_surface"]


def _faces(o3d_mesh) -> int:
    return len(o3d_mesh.triangles)


def screened_surface(xyz: np.ndarray, normals: np.ndarray, *, depth: int,
                     density_quantile: float, crop_margin: float, min_component: float,
                     n_threads: int, timing: dict[str, float]
                     ) -> tuple[np.ndarray, np.ndarray, dict]:
    """Return ``(vertices (v, 3), faces (f, 3), counts)`` of the screened Poisson surface.

    ``counts`` holds ``poisson`` (raw faces), ``trimmed``, ``cropped`` and
    ``cleaned`` (faces removed by each step) and ``density_threshold``;
    ``timing`` receives the seconds of ``poisson``, ``trim``, ``crop``, ``clean``.

    Raises
    ------
    InputError
        When Poisson finds no surface.
    """
    import time

    import open3d as o3d  # heavy: loaded only for this method

    t0 = time.perf_counter()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    pcd.normals = o3d.utility.Vector3dVector(normals)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            pcd, depth=int(depth), n_threads=int(n_threads))
    density = np.asarray(density)
    n_poisson = _faces(mesh)
    timing["poisson"] = time.perf_counter() - t0
    if n_poisson == 0:
        raise InputError(f"cloud: reconstruction produced no faces (screened Poisson at depth "
                         f"{depth} found no surface in {len(xyz)} points)", field="faces",
                         code="empty")

    t0 = time.perf_counter()
    threshold = float(np.quantile(density, density_quantile)) if density_quantile > 0 else -np.inf
    if density_quantile > 0:
        mesh.remove_vertices_by_mask(density < threshold)
    n_trimmed = n_poisson - _faces(mesh)
    timing["trim"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    lo, hi = xyz.min(axis=0) - crop_margin, xyz.max(axis=0) + crop_margin
    v = np.asarray(mesh.vertices)
    mesh.remove_vertices_by_mask(((v < lo) | (v > hi)).any(axis=1))
    n_cropped = n_poisson - n_trimmed - _faces(mesh)
    timing["crop"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    before_clean = _faces(mesh)
    mesh.remove_degenerate_triangles()
    mesh.remove_duplicated_triangles()
    mesh.remove_duplicated_vertices()
    mesh.remove_unreferenced_vertices()
    if _faces(mesh) and min_component > 0:
        labels, _, areas = mesh.cluster_connected_triangles()
        areas = np.asarray(areas)
        small = areas < min_component * areas.max()
        if small.any():
            mesh.remove_triangles_by_mask(small[np.asarray(labels)])
            mesh.remove_unreferenced_vertices()
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.triangles, dtype=np.int64)
    timing["clean"] = time.perf_counter() - t0
    counts = {"poisson": n_poisson, "trimmed": n_trimmed, "cropped": n_cropped,
              "cleaned": before_clean - len(faces), "density_threshold": threshold}
    return vertices, faces, counts
