import numpy as np
import pytest
import trimesh

from meshing.grid_poisson import PoissonGrid, poisson_indicator, trilinear_sample, trilinear_splat
from meshing.surface_nets import surface_nets
from tests.meshing.meshing_clouds import box_cloud, sphere_cloud


def _sphere_field(radius=0.03, cell=0.002, n=40):
    origin = np.full(3, -0.5 * (n - 1) * cell)
    g = origin + cell * np.indices((n, n, n)).reshape(3, -1).T
    values = (radius - np.linalg.norm(g, axis=1)).reshape(n, n, n)   # > 0 inside
    return PoissonGrid(values, origin, cell, 0.0)


def test_splat_keeps_the_sum_and_sampling_is_exact_for_linear_functions():
    rng = np.random.default_rng(0)
    origin, cell, dims = np.zeros(3), 0.01, np.array([7, 6, 5])
    xyz = rng.uniform(0.0, 0.039, (500, 3))
    vals = rng.normal(size=(500, 2))
    grid = trilinear_splat(xyz, vals, origin, cell, dims)
    assert grid.shape == (2, 7, 6, 5)
    np.testing.assert_allclose(grid.sum(axis=(1, 2, 3)), vals.sum(axis=0), rtol=1e-12)
    nodes = origin + cell * np.indices(tuple(dims)).reshape(3, -1).T
    linear = (nodes @ [1.0, -2.0, 3.0] + 0.5).reshape(tuple(dims))
    np.testing.assert_allclose(trilinear_sample(linear, xyz, origin, cell),
                               xyz @ [1.0, -2.0, 3.0] + 0.5, atol=1e-12)


def test_surface_nets_of_a_sphere_is_closed_outward_and_on_the_surface():
    grid = _sphere_field()
    v, f = surface_nets(grid)
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_watertight
    assert m.is_winding_consistent
    assert m.euler_number == 2
    assert m.volume > 0                                   # normals point out
    np.testing.assert_allclose(m.volume, 4 / 3 * np.pi * 0.03 ** 3, rtol=0.03)
    r = np.linalg.norm(v, axis=1)
    assert np.abs(r - 0.03).max() < 0.25 * grid.cell
    # every face normal points away from the centre
    assert (np.einsum("ij,ij->i", m.face_normals, m.triangles_center) > 0).all()


def test_surface_nets_without_a_sign_change_is_empty():
    g = PoissonGrid(-np.ones((5, 5, 5)), np.zeros(3), 0.01, 0.0)
    v, f = surface_nets(g)
    assert v.shape == (0, 3)
    assert f.shape == (0, 3)


def test_indicator_of_a_sphere_cloud_is_inside_positive_and_its_level_set_on_the_sphere():
    cloud, truth = sphere_cloud(4000, seed=1, with_normals=True)
    w = np.full(len(cloud), 4 * np.pi * 0.05 ** 2 / len(cloud))
    grid = poisson_indicator(cloud.xyz, cloud.normals, w, 0.003)
    inside = trilinear_sample(grid.values, truth.center[None], grid.origin, grid.cell)[0]
    outside = grid.values[0, 0, 0]
    assert inside > 0 > outside
    assert grid.values[-1, -1, -1] < 0
    # with area weights chi is the indicator (up to the constant the FFT leaves):
    # a step of 1 across the surface, the level set half way
    assert 0.85 < inside - outside < 1.15
    assert 0.4 < -outside < 0.6
    v, f = surface_nets(grid)
    err = np.abs(truth.sdf(v))
    assert np.median(err) < 3e-4
    assert err.max() < 2e-3
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_watertight
    assert m.volume > 0


@pytest.mark.parametrize("cell", [0.002, 0.004])
def test_box_seen_from_above_keeps_its_faces_within_a_cell(cell):
    cloud, truth = box_cloud(6000, seed=2)
    n = np.zeros_like(cloud.xyz)
    q = np.abs(cloud.xyz - truth.center) / (truth.hi - truth.center)
    axis = q.argmax(axis=1)
    n[np.arange(len(n)), axis] = np.sign((cloud.xyz - truth.center)[np.arange(len(n)), axis])
    grid = poisson_indicator(cloud.xyz, n, np.ones(len(n)), cell)
    v, _ = surface_nets(grid)
    near = np.abs(truth.sdf(v))
    # Poisson closes the unseen bottom itself; away from it the level set is on the faces
    up = v[:, 2] > 0.01
    assert np.percentile(near[up], 90) < 0.5 * cell + 5e-4
