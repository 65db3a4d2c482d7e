"""Each material's collision pieces carry its friction only over its own faces.

A material's share of a mesh is closed into a slice by cones from the whole's
centre (:func:`robot_bridge.sim.mesh_shapes._slice_file`); on a bent tube, which is
not star-shaped about its centre, the slice's convex pieces reach round to the
surface over another material's faces, and pybullet gave the finger the wrong
material's friction there (on the tuning seeds' replayed strokes 44 % of the samples
on seed 2's bent tube away from any boundary). Such pieces are replaced by the
material's surface tiles.
"""

from pathlib import Path

import numpy as np

from robot_bridge.objects.generator import generate_object
from robot_bridge.objects.library import load_object
from robot_bridge.sim import mesh_shapes


def _shares(tmp_path, seed):
    g = generate_object(seed, tmp_path)
    spec = load_object(g.file)
    return g, [p.primitives[0].mesh for p in spec.parts]


def test_foreign_share_of_samples_on_another_materials_faces(tmp_path):
    import trimesh

    _, shares = _shares(tmp_path, 2)       # a bent tube in three bands
    md = shares[0]
    assert md.whole is not None
    rng = np.random.default_rng(0)
    own = trimesh.sample.sample_surface(md.mesh, 2000, seed=rng)[0]
    everywhere = trimesh.sample.sample_surface(md.whole.mesh, 4000, seed=rng)[0]
    assert mesh_shapes._foreign(md, own) < 0.005
    other_area = 1.0 - md.mesh.area / md.whole.mesh.area
    # points all over the object: the other materials' share of the area lies on their
    # faces, less a strip along each boundary (within 2 mm of this material's faces)
    assert 0.7 * other_area < mesh_shapes._foreign(md, everywhere) <= other_area + 0.02
    assert mesh_shapes._foreign(md, None) == 0.0


class _WholeTilesVhacd:
    """Stands in for V-HACD with pieces that follow the surface (never proud) but cover
    the whole object: the whole mesh's surface tiles, whatever material was asked for."""

    def __init__(self, whole):
        self.whole = whole

    def vhacd(self, src, out, log, **params):
        mesh_shapes._write_hulls(Path(out), mesh_shapes._tiles(self.whole), "whole tiles")


def test_pieces_over_other_materials_faces_become_tiles(tmp_path):
    _, shares = _shares(tmp_path, 2)
    md = shares[0]
    fake = _WholeTilesVhacd(md.whole)
    path = Path(mesh_shapes.collision_file(md, fake))
    first = path.read_text().splitlines()[0]
    assert "surface tiles" in first
    assert "other materials' faces" in first
    hulls = mesh_shapes.read_hulls(path)
    q = mesh_shapes._hull_samples(md, hulls)
    assert mesh_shapes._foreign(md, q) < 0.03        # the boundary tiles spill a little
    assert mesh_shapes._proud(md, q) <= mesh_shapes.MAX_PROUD
    # the whole object's tiles, kept before, put most of their outer surface elsewhere
    whole_q = mesh_shapes._hull_samples(md, mesh_shapes._tiles(md.whole))
    assert mesh_shapes._foreign(md, whole_q) > 0.3


class _ProudTilesVhacd:
    """Stands in for V-HACD with pieces over the asked material's own faces only, but
    standing ``out`` (m) out of the surface: its tiles, pushed out along their normals."""

    def __init__(self, md, out):
        self.md, self.out = md, out

    def vhacd(self, src, out, log, **params):
        hulls = []
        for h in mesh_shapes._tiles(self.md):
            c = h.mean(axis=0)
            direction = c - self.md.whole.center / self.md.scale   # outward from the centre
            direction /= np.linalg.norm(direction)
            hulls.append(h + direction * self.out / self.md.scale)
        mesh_shapes._write_hulls(Path(out), hulls, "proud tiles")


def test_a_shares_pieces_standing_out_a_millimetre_become_tiles(tmp_path):
    # a piece 1 mm proud at a boundary is a ridge the finger rides on over the
    # neighbour's face: within MAX_PROUD of a single-material mesh, past a share's limit
    _, shares = _shares(tmp_path, 2)
    md = shares[0]
    assert mesh_shapes.MAX_PROUD_SHARED < 0.001 < mesh_shapes.MAX_PROUD
    fake = _ProudTilesVhacd(md, 0.001)
    path = Path(mesh_shapes.collision_file(md, fake))
    first = path.read_text().splitlines()[0]
    assert "surface tiles" in first
    assert "mm out of the surface" in first
    tiles = mesh_shapes._hull_samples(md, mesh_shapes.read_hulls(path))
    assert mesh_shapes._proud(md, tiles) <= mesh_shapes.MAX_PROUD_SHARED
