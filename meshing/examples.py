"""Bundled test objects: deterministic friction meshes for demos and tests."""

from __future__ import annotations

import numpy as np
import trimesh

from fgrasp_core.checks import InputError

from .friction_mesh import FrictionMesh

__all__ = [
    "two_material_mug",
    "MUG_RADIUS",
    "MUG_HEIGHT",
    "MUG_WALL",
    "MUG_FLOOR",
    "MUG_BAND_Z",
]

#: Outer radius, height, wall and floor thickness of the bundled mug (metres).
MUG_RADIUS = 0.034
MUG_HEIGHT = 0.10
MUG_WALL = 0.004
MUG_FLOOR = 0.006
#: Height range (metres) of the rubber band on the outer wall.
MUG_BAND_Z = (0.04, 0.065)

_SECTIONS = 64


def _segment(p, q, n: int) -> np.ndarray:
    """Return ``n`` points from ``p`` towards ``q`` (``q`` itself excluded), shape (n, 2)."""
    s = np.linspace(0.0, 1.0, n + 1)[:-1, None]
    return (1.0 - s) * np.asarray(p, float) + s * np.asarray(q, float)


def _mug_profile() -> np.ndarray:
    """Return the closed (radius, height) profile of the cup wall, shape (m, 2).

    It starts and ends on the axis (radius 0), so revolving it gives a closed
    solid: base, outer wall, rim, inner wall, inner floor. The outer wall has
    vertices exactly at the band limits so no face straddles a material edge.
    """
    R, H, t, b = MUG_RADIUS, MUG_HEIGHT, MUG_WALL, MUG_FLOOR
    z_outer = np.unique(np.r_[np.linspace(0.0, H, 21), MUG_BAND_Z])
    z_inner = np.linspace(H, b, 19)
    parts = [
        _segment([0.0, 0.0], [R, 0.0], 4),
        np.column_stack([np.full(len(z_outer) - 1, R), z_outer[:-1]]),
        _segment([R, H], [R - t, H], 1),
        np.column_stack([np.full(len(z_inner) - 1, R - t), z_inner[:-1]]),
        _segment([R - t, b], [0.0, b], 4),
        [[0.0, b]],
    ]
    return np.vstack(parts)


def two_material_mug(*, band_mu: float = 1.0, body_mu: float = 0.1,
                     band_var: float = 0.0025, body_var: float = 0.0025) -> FrictionMesh:
    """Return a watertight mug-like cup whose outer band is rubber and the rest ceramic.

    The cup is an open-topped cylinder (outer radius :data:`MUG_RADIUS` = 0.034 m,
    height :data:`MUG_HEIGHT` = 0.10 m, wall 4 mm, floor 6 mm) standing on the
    plane z = 0 with its axis on z, built by revolving a closed profile in 64
    sections: a closed 2-manifold with outward normals and 5888 faces. It has
    no handle. The result is the same on every call.

    Parameters
    ----------
    band_mu, band_var : float
        Friction coefficient and its variance of the outer-wall faces whose
        centroid height lies in :data:`MUG_BAND_Z` = [0.04, 0.065] m (rubber).
    body_mu, body_var : float
        Friction and variance of every other face (glazed ceramic).

    Returns
    -------
    FrictionMesh
        ``face_mu``, ``face_mu_var`` of shape (5888,).
    """
    values = {"band_mu": band_mu, "body_mu": body_mu, "band_var": band_var,
              "body_var": body_var}
    for name, val in values.items():
        if not np.isfinite(val) or val < 0:
            raise InputError(f"{name}: must be a finite number >= 0, got {val!r}",
                             field=name, code="range")
    mesh = trimesh.creation.revolve(_mug_profile(), sections=_SECTIONS)
    c = mesh.triangles_center
    r = np.hypot(c[:, 0], c[:, 1])
    band = ((c[:, 2] >= MUG_BAND_Z[0]) & (c[:, 2] <= MUG_BAND_Z[1])
            & (r > MUG_RADIUS - 0.5 * MUG_WALL))
    mu = np.where(band, float(band_mu), float(body_mu))
    var = np.where(band, float(band_var), float(body_var))
    return FrictionMesh(mesh, mu, var)
