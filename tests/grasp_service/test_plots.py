"""Grasp pictures: rank labels that neither overlap nor leave the picture, the quality
table under each panel, and what changed between two panels."""

import numpy as np
import pytest
from matplotlib.image import imread
from matplotlib.text import Text

from grasp_service.planner import plan
from grasp_service.plots import grasp_figure, grasp_table, label_positions, plot_grasps
from meshing.examples import two_material_mug


def test_label_positions_keep_order_gap_and_bounds():
    rng = np.random.default_rng(4)
    for n in (1, 2, 5, 12, 30):
        y = rng.uniform(-0.3, 1.3, n)           # anchors may lie outside the axes
        pos = label_positions(y, lo=0.04, hi=0.96, gap=0.075)
        assert pos.min() >= 0.04 - 1e-12
        assert pos.max() <= 0.96 + 1e-12
        order = np.argsort(y, kind="stable")
        assert np.all(np.diff(pos[order]) >= min(0.075, 0.92 / max(n - 1, 1)) - 1e-12)
    # labels already apart stay next to their anchors
    np.testing.assert_allclose(label_positions(np.array([0.2, 0.5, 0.8])), [0.2, 0.5, 0.8])
    assert label_positions(np.zeros(0)).shape == (0,)


@pytest.fixture(scope="module")
def mug_panels():
    mug = two_material_mug()
    return mug, {m: list(plan(mug, friction=m, n_samples=600, top_k=5, seed=0).grasps)
                 for m in ("uniform:0.5", "estimated")}


def test_table_marks_the_same_grasps_and_the_quality_under_the_map(mug_panels):
    mug, panels = mug_panels
    rows = grasp_table(mug, panels)
    est = rows["estimated"]
    # under the map, an estimated-mode grasp keeps the quality it was planned with
    assert [r["map_quality"] for r in est] == pytest.approx([r["quality"] for r in est],
                                                            rel=1e-9)
    for r, g in zip(rows["uniform:0.5"], panels["uniform:0.5"], strict=True):
        assert r["map_mu"] in ([1.0, 1.0], [0.1, 0.1], [1.0, 0.1], [0.1, 1.0])
        assert r["quality"] == g.quality
    # the matches agree both ways and point at grasps with the same contacts
    for r in est:
        if r["same_as"] is not None:
            u = panels["uniform:0.5"][r["same_as"] - 1]
            e = panels["estimated"][r["rank"] - 1]
            d = min(np.abs(u.contacts - e.contacts).max(),
                    np.abs(u.contacts[::-1] - e.contacts).max())
            assert d <= 0.005 + 1e-9
            assert rows["uniform:0.5"][r["same_as"] - 1]["same_as"] == r["rank"]
    # a panel compared with itself: every grasp is the same one
    same = grasp_table(mug, {"a": panels["estimated"], "b": panels["estimated"]})
    assert [r["same_as"] for r in same["b"]] == [r["rank"] for r in same["b"]]


def test_plot_writes_labels_inside_and_titles_the_change(mug_panels, tmp_path):
    mug, panels = mug_panels
    path = tmp_path / "g.png"
    rows = plot_grasps(mug, panels, str(path))
    assert imread(str(path)).shape[1] > imread(str(path)).shape[0]
    kept = sum(r["same_as"] is not None for r in rows["estimated"])
    assert kept < len(rows["estimated"])     # uniform and estimated differ on this mug
    fig, _ = grasp_figure(mug, panels)
    fig.canvas.draw()
    fig_box = fig.bbox
    axes3d = [ax for ax in fig.axes if ax.name == "3d"]
    assert len(axes3d) == 2
    for ax in axes3d:
        labels = [t for t in ax.texts if t.get_text().isdigit()]
        assert sorted(t.get_text() for t in labels) == ["1", "2", "3", "4", "5"]
        boxes = [Text.get_window_extent(t) for t in labels]   # the text, not its leader line
        for b in boxes:                      # inside the picture
            assert fig_box.x0 <= b.x0
            assert b.x1 <= fig_box.x1
            assert fig_box.y0 <= b.y0
            assert b.y1 <= fig_box.y1
        for i, a in enumerate(boxes):        # and never on top of each other
            for b in boxes[i + 1:]:
                assert not a.overlaps(b)
    assert f"{len(rows['estimated']) - kept} new, {kept} also in uniform:0.5" in \
        axes3d[1].get_title()
