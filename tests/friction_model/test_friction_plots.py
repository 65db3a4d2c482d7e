"""Friction / uncertainty maps (fig. 4 style) and the density plot (fig. 5 style)."""

import numpy as np
from friction_scenes import three_material_scene
from matplotlib.image import imread

from friction_model import estimate_friction
from friction_model.plots import plot_friction_density, plot_friction_maps, save_pngs


def test_maps_and_density(tmp_path):
    scene, trace, _ = three_material_scene()
    est, _ = estimate_friction(scene.cloud, trace)
    fig = plot_friction_maps(est, trace, str(tmp_path / "maps.png"), title="three")
    ax_mu, ax_sd = fig.axes[:2]
    # the stroke is drawn on both maps, over the points
    for ax in (ax_mu, ax_sd):
        line = ax.lines[0]
        np.testing.assert_allclose(line.get_xydata(), trace.contact_xyz[:, :2])
        assert line.get_zorder() >= ax.collections[0].get_zorder()
    # red = high friction, green = high uncertainty
    sc_mu, sc_sd = ax_mu.collections[0], ax_sd.collections[0]
    hi = sc_mu.to_rgba(np.array([est.mu.max()]))[0]
    assert hi[0] > 0.3 > max(hi[1], hi[2])
    hi = sc_sd.to_rgba(np.array([est.mu_sd.max()]))[0]
    assert hi[1] > max(hi[0], hi[2])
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
