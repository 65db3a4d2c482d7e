"""Supervoxels: partition, connectivity, determinism, boundary adherence."""

import numpy as np
import pytest
from scipy import sparse
from scipy.sparse import csgraph

from friction_model import InputError, supervoxels


def _cloud(rng, n=6000):
    """A noisy box top (two colours) plus a detached small blob."""
    xy = rng.uniform(-0.1, 0.1, (n, 2))
    xyz = np.c_[xy, 0.05 + rng.normal(0, 0.001, n)]
    rgb = np.where(xy[:, :1] > 0.013, [0.8, 0.1, 0.1], [0.1, 0.2, 0.8])
    blob = rng.normal([0.3, 0.3, 0.05], 0.002, (30, 3))
    xyz = np.vstack([xyz, blob])
    rgb = np.vstack([rgb, np.full((30, 3), 0.5)])
    return xyz, np.clip(rgb + rng.normal(0, 0.02, rgb.shape), 0, 1)


def _n_connected_pieces(sv):
    """Components of the voxel graph keeping only edges inside a region."""
    g = sv.adjacency.tocoo()
    same = sv.voxel_labels[g.row] == sv.voxel_labels[g.col]
    v = len(sv.voxel_labels)
    sub = sparse.csr_matrix((np.ones(same.sum()), (g.row[same], g.col[same])), shape=(v, v))
    return csgraph.connected_components(sub, directed=False)[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_partition_and_connectivity(seed):
    rng = np.random.default_rng(seed)
    xyz, rgb = _cloud(rng)
    sv = supervoxels(xyz, rgb)
    # every point in exactly one region, labels 0..R-1 all used
    assert sv.labels.shape == (len(xyz),)
    assert sv.labels.min() == 0
    assert sv.labels.max() == sv.n_regions - 1
    assert (np.bincount(sv.labels) > 0).all()
    # the point labels are their voxel's label
    np.testing.assert_array_equal(sv.labels, sv.voxel_labels[sv.point_voxel])
    # every region is one connected piece of the 26-neighbour graph
    assert _n_connected_pieces(sv) == sv.n_regions
    # each seed lies in its own region
    np.testing.assert_array_equal(sv.voxel_labels[sv.seeds], np.arange(sv.n_regions))
    # the detached blob is its own region(s), never shared with the box
    blob_labels = np.unique(sv.labels[-30:])
    assert not np.isin(blob_labels, sv.labels[:-30]).any()


def test_deterministic():
    rng = np.random.default_rng(5)
    xyz, rgb = _cloud(rng)
    a = supervoxels(xyz, rgb)
    b = supervoxels(xyz.copy(), rgb.copy())
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.seeds, b.seeds)


def test_regions_follow_colour_boundary():
    rng = np.random.default_rng(7)
    xyz, rgb = _cloud(rng)
    red = xyz[:-30, 0] > 0.013

    def minority(**kw):
        """Fraction of points in a region whose majority has the other colour."""
        sv = supervoxels(xyz[:-30], rgb[:-30], **kw)
        n, r = np.bincount(sv.labels), np.bincount(sv.labels, red)
        return np.minimum(r, n - r).sum() / len(red)

    assert minority() < 0.015
    assert minority() < 0.3 * minority(color_importance=0.0)


def test_region_size_follows_seed_resolution():
    rng = np.random.default_rng(8)
    xyz, rgb = _cloud(rng)
    coarse = supervoxels(xyz, rgb, seed_resolution=0.06).n_regions
    fine = supervoxels(xyz, rgb, seed_resolution=0.02).n_regions
    assert fine > 4 * coarse
    # a 0.2 m square at 0.03 m seeds: about (0.2/0.03)^2 = 44 regions
    assert 25 < supervoxels(xyz, rgb).n_regions < 80


def test_normals_keep_regions_on_one_face():
    rng = np.random.default_rng(9)
    top = np.c_[rng.uniform(0, 0.06, (3000, 2)), np.full(3000, 0.06)]
    side = np.c_[rng.uniform(0, 0.06, 3000), np.zeros(3000), rng.uniform(0, 0.06, 3000)]
    xyz = np.vstack([top, side])
    rgb = np.full((6000, 3), 0.5)
    normals = np.r_[np.tile([0, 0, 1.0], (3000, 1)), np.tile([0, -1.0, 0], (3000, 1))]
    is_top = np.r_[np.ones(3000), np.zeros(3000)]

    def minority(**kw):
        """Fraction of points in a region whose majority is the other face."""
        sv = supervoxels(xyz, rgb, seed_resolution=0.03, **kw)
        n = np.bincount(sv.labels)
        t = np.bincount(sv.labels, is_top)
        return np.minimum(t, n - t).sum() / len(xyz)

    blind = minority(normal_importance=0.0)
    assert minority(normals=normals) < 0.06
    assert minority() < 0.1  # normals estimated from the points
    assert minority() < 0.75 * blind


def test_errors():
    xyz = np.zeros((10, 3))
    with pytest.raises(InputError, match="voxel_resolution <= seed_resolution"):
        supervoxels(xyz, np.zeros((10, 3)), voxel_resolution=0.05, seed_resolution=0.01)
    with pytest.raises(InputError, match=r"rgb: expected \(10, 3\)"):
        supervoxels(xyz, np.zeros((9, 3)))
    with pytest.raises(InputError, match="importances must be"):
        supervoxels(xyz, np.zeros((10, 3)), color_importance=-1)
