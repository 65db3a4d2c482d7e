"""Friction / uncertainty maps (fig. 4 style) and the density plot (fig. 5 style)."""

import numpy as np
import pytest
from matplotlib.image import imread

from friction_model import EstimatedCloud, HapticTrace, PointCloud, estimate_friction
from friction_model.plots import (
    plot_friction_density,
    plot_friction_maps,
    save_pngs,
    stroke_view,
)
from tests.friction_model.friction_scenes import three_material_scene


def _stroke_line(ax):
    return next(ln for ln in ax.lines if ln.get_label() == "stroke")


def test_maps_and_density(tmp_path):
    scene, trace, _ = three_material_scene()
    est, _ = estimate_friction(scene.cloud, trace)
    fig = plot_friction_maps(est, trace, str(tmp_path / "maps.png"), title="three")
    ax_mu, ax_sd = fig.axes[:2]  # the colour bars are inset axes of each map
    # a stroke across the top face: seen from above, the stroke on both maps over the points
    assert "from above" in ax_mu.get_title()
    for ax in (ax_mu, ax_sd):
        line = _stroke_line(ax)
        np.testing.assert_allclose(line.get_xydata(), trace.contact_xyz[:, :2])
        assert line.get_zorder() >= ax.collections[0].get_zorder()
    # the explored regions are outlined on the uncertainty map, one closed ring each
    rings = [ln for ln in ax_sd.lines if ln.get_label() != "stroke"
             and ln.get_color() == "black"]
    assert 1 <= len(rings) <= len(np.unique(est.region[est.explored]))
    for ring in rings:
        np.testing.assert_allclose(ring.get_xydata()[0], ring.get_xydata()[-1])
    # the uncertainty colour scale spans the data, not 0..max
    lo, hi = ax_sd.collections[0].get_clim()
    np.testing.assert_allclose([lo, hi], np.percentile(est.mu_sd, [1, 99]))
    assert lo > 0.0
    # red = high friction, green = high uncertainty
    sc_mu, sc_sd = ax_mu.collections[0], ax_sd.collections[0]
    hi = sc_mu.to_rgba(np.array([est.mu.max()]))[0]
    assert hi[0] > 0.3 > max(hi[1], hi[2])
    hi = sc_sd.to_rgba(np.array([est.mu_sd.max()]))[0]
    assert hi[1] > max(hi[0], hi[2])
    # the lowest friction is still visibly coloured (not white on the white page)
    lo_rgba = sc_mu.to_rgba(np.array([0.0]))[0]
    assert min(lo_rgba[:3]) < 0.95
    img = imread(str(tmp_path / "maps.png"))
    assert img.shape[1] > img.shape[0]  # side by side
    fig2 = plot_friction_density(est, str(tmp_path / "density.png"))
    labels = [ln.get_label() for ln in fig2.axes[0].lines]
    assert any(lb.startswith("explored regions") for lb in labels)
    assert any(lb.startswith("unexplored regions") for lb in labels)
    # the explored curve peaks at the two touched frictions, not between them
    curve = next(ln for ln in fig2.axes[0].lines if ln.get_label().startswith("explored"))
    x, y = curve.get_xdata(), curve.get_ydata()
    peaks = x[1:-1][(y[1:-1] > y[:-2]) & (y[1:-1] > y[2:]) & (y[1:-1] > 0.1 * y.max())]
    assert np.abs(peaks[:, None] - np.array([0.3, 0.8])).min(axis=0).max() < 0.03
    assert y[np.abs(x - 0.55).argmin()] < 0.05 * y.max()
    paths = save_pngs(est, trace, str(tmp_path / "p"))
    assert all((tmp_path / p).exists() for p in paths)


def _cylinder_wall(n=6000, radius=0.034, height=0.1, seed=0):
    """Points on a vertical cylinder wall round (0.5, 0) with a band on z in [0.04, 0.065]."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(-np.pi, np.pi, n)
    z = rng.uniform(0.0, height, n)
    xyz = np.column_stack([0.5 + radius * np.cos(th), radius * np.sin(th), z])
    band = (z > 0.04) & (z < 0.065)
    return xyz, band


def test_a_vertical_stroke_on_a_wall_is_seen_from_its_side():
    xyz, _ = _cylinder_wall()
    # a stroke down the wall at the -x side (angle pi), from z 0.02 to 0.09
    zs = np.linspace(0.02, 0.09, 40)
    stroke = np.column_stack([np.full(40, 0.5 - 0.034), np.zeros(40), zs])
    view = stroke_view(xyz, stroke)
    assert view.name == "side"
    # looking at the stroke's side from outside: towards the viewer is -x
    np.testing.assert_allclose(view.towards_viewer, [-1.0, 0.0, 0.0], atol=0.05)
    uv = view.project(stroke)
    # the stroke shows at its length, vertical, in the middle of the picture
    np.testing.assert_allclose(uv[:, 1], zs, atol=1e-9)
    np.testing.assert_allclose(uv[:, 0], 0.0, atol=1e-3)
    # points nearest the viewer are the stroked side of the wall
    near = np.argsort(view.depth(xyz))[-50:]
    assert np.all(xyz[near, 0] < 0.5 - 0.03)
    # a stroke across a top face is seen from above, in world x and y
    top = np.column_stack([np.linspace(-0.05, 0.05, 50), np.zeros(50), np.full(50, 0.1)])
    plate = np.column_stack([np.random.default_rng(1).uniform(-0.1, 0.1, (4000, 2)),
                             np.full(4000, 0.1)])
    view = stroke_view(plate, top)
    assert view.name == "top"
    np.testing.assert_allclose(view.project(top), top[:, :2])
    assert stroke_view(plate, None).name == "top"


def test_side_map_shows_the_band_above_the_body(tmp_path):
    xyz, band = _cylinder_wall()
    n = len(xyz)
    rgb = np.where(band[:, None], [0.3, 0.2, 0.1], [0.8, 0.7, 0.1])
    est = EstimatedCloud(PointCloud(xyz, rgb), np.where(band, 1.0, 0.1),
                         np.where(band, 0.03, 0.06) ** 2, np.arange(n) // 500,
                         np.abs(xyz[:, 1]) < 0.01)
    zs = np.linspace(0.02, 0.09, 40)
    trace = HapticTrace(np.column_stack([np.full(40, 0.466), np.zeros(40), zs]),
                        np.full(40, 2.0), np.full(40, 5.0), np.linspace(0, 1, 40))
    fig = plot_friction_maps(est, trace, str(tmp_path / "side.png"))
    ax_mu = fig.axes[0]
    assert "stroked side" in ax_mu.get_title()
    assert ax_mu.get_ylabel() == "z (m)"
    # the stroke is drawn vertical at its true length (0.07 m)
    xy = _stroke_line(ax_mu).get_xydata()
    assert np.ptp(xy[:, 1]) == pytest.approx(0.07, abs=1e-9)
    assert np.ptp(xy[:, 0]) < 1e-3
    # median SDs of explored and unexplored points are in the uncertainty title
    title = fig.axes[1].get_title()
    ex = est.explored
    assert f"{np.median(est.mu_sd[ex]):.3f}" in title
    assert f"{np.median(est.mu_sd[~ex]):.3f}" in title
