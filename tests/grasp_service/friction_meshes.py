"""Friction meshes the grasp_service tests plan on: a subdivided standing box, the box
with two materials, and the two-material mug."""

import numpy as np
import trimesh

from meshing.examples import two_material_mug
from meshing.friction_mesh import FrictionMesh


def standing_box(size=(0.05, 0.05, 0.1), max_edge=0.006) -> trimesh.Trimesh:
    """A closed box standing on z = 0, subdivided so the sampler has many faces."""
    m = trimesh.creation.box(size)
    m.apply_translation([0, 0, size[2] / 2])
    return m.subdivide_to_size(max_edge)


def two_material_box(top_mu=1.0, bottom_mu=0.1, var=0.01) -> FrictionMesh:
    """Box whose upper half (z > 0.05) is high-friction, lower half low-friction."""
    m = standing_box()
    high = m.triangles_center[:, 2] > 0.05
    mu = np.where(high, top_mu, bottom_mu)
    return FrictionMesh(m, mu, np.full(len(mu), var))


def mug_mesh() -> FrictionMesh:
    """The example mug (meshing.examples): a grippy band on a slippery body."""
    return two_material_mug()
