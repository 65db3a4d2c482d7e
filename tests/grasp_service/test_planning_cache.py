import numpy as np
import pytest

from grasp_service.gripper import PandaHand
from grasp_service.planner import plan
from grasp_service.planning_cache import PlanningCache, mesh_key
from meshing.friction_mesh import FrictionMesh
from tests.grasp_service.friction_meshes import standing_box, two_material_box


def _same(a, b):
    assert [g.quality for g in a.grasps] == [g.quality for g in b.grasps]
    for ga, gb in zip(a.grasps, b.grasps, strict=True):
        np.testing.assert_array_equal(ga.pose, gb.pose)
    assert a.rejections == b.rejections


def test_a_mesh_planned_again_reuses_its_structures_and_gives_the_same_grasps():
    cache = PlanningCache()
    box = two_material_box()
    first = plan(box, friction="estimated", n_samples=300, seed=1, cache=cache)
    assert (cache.hits, cache.misses, len(cache)) == (0, 1, 1)
    # the same geometry sent again (a new object, as the service parses each request)
    again = plan(FrictionMesh.from_ply(box.to_ply()), friction="estimated", n_samples=300,
                 seed=1, cache=cache)
    # other friction on the same faces is the same geometry too
    plan(box, friction="uniform:0.5", n_samples=300, seed=1, cache=cache)
    assert (cache.hits, cache.misses, len(cache)) == (2, 1, 1)
    _same(first, again)
    _same(first, plan(box, friction="estimated", n_samples=300, seed=1, cache=None))
    assert first.timing["setup"] >= 0


def test_key_follows_the_geometry_only():
    m = standing_box()
    k = mesh_key(m.vertices, m.faces)
    assert k == mesh_key(m.vertices.copy(), m.faces.copy())
    v = m.vertices.copy()
    v[0, 0] += 1e-9
    assert mesh_key(v, m.faces) != k
    assert mesh_key(m.vertices, m.faces[::-1]) != k


def test_lru_bounds_entries_and_faces():
    meshes = [standing_box(size=(0.05, 0.05, 0.06 + 0.01 * i)) for i in range(4)]
    hand = PandaHand()
    cache = PlanningCache(max_entries=2, max_faces=10**6)
    for m in meshes[:3]:
        cache.get(m, hand)
    assert len(cache) == 2
    cache.get(meshes[2], hand)                  # the most recent stays
    assert cache.hits == 1
    cache.get(meshes[0], hand)                  # evicted long ago: built again
    assert cache.misses == 4
    f = len(meshes[0].faces)
    small = PlanningCache(max_entries=16, max_faces=int(2.5 * f))
    for m in meshes[:3]:                        # equal sizes: two fit
        small.get(m, hand)
    assert small.n_faces <= 2.5 * f
    assert len(small) == 2
    tiny = PlanningCache(max_entries=4, max_faces=10)
    s = tiny.get(meshes[0], hand)               # too big to keep, still returned
    assert s.n_faces == f
    assert len(tiny) == 0
    # another hand is another entry
    cache.clear()
    cache.get(meshes[0], hand)
    cache.get(meshes[0], PandaHand(max_width=0.1))
    assert len(cache) == 2
    with pytest.raises(ValueError, match="max_entries and max_faces must be >= 1"):
        PlanningCache(max_entries=0)
