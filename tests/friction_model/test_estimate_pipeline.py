"""estimate_friction: the summary, and a clear error for every bad input."""

import json

import numpy as np
import pytest

from friction_model import (
    EstimatedCloud,
    HapticTrace,
    InputError,
    PointCloud,
    estimate_friction,
    read_cloud,
    read_trace,
)
from tests.friction_model.friction_scenes import three_material_scene


def test_summary_is_json_ready_and_counts_add_up():
    scene, trace, _ = three_material_scene()
    est, summary = estimate_friction(scene.cloud, trace, seed=0)
    assert isinstance(est, EstimatedCloud)
    text = json.dumps(summary)
    assert json.loads(text) == summary
    d = summary["dropped"]
    assert d["plane"] + d["distance"] + d["outliers"] + len(est) == len(scene.cloud)
    assert (summary["n_samples_used"] + d["samples_low_force"] + d["samples_far"]
            + d["samples_edge"] + d["samples_transient"] + d["samples_implausible"]
            ) == len(trace)
    # the stroke crosses one colour edge: a few samples either side are set aside
    assert 0 < d["samples_edge"] < 0.2 * len(trace)
    assert summary["n_object_points"] == len(est)
    assert set(summary["timing_s"]) == {"filter", "supervoxels", "fit", "predict", "total"}
    t = summary["timing_s"]
    # the stages run back to back: they add up to the total
    assert t["filter"] + t["supervoxels"] + t["fit"] + t["predict"] == pytest.approx(
        t["total"], rel=1e-9)
    assert min(t.values()) > 0
    assert summary["n_regions"] == len(np.unique(est.region))
    assert summary["n_explored_points"] == int(est.explored.sum())
    mus = [m["mu"] for m in summary["materials"]]
    assert mus == sorted(mus)
    for m in summary["materials"]:
        assert set(m) == {"mu", "sd", "weight", "rgb"}
    assert summary["background"]["sd"] >= 0.25
    # reproducible from its seed
    est2, _ = estimate_friction(scene.cloud, trace, seed=0)
    np.testing.assert_array_equal(est.mu, est2.mu)
    np.testing.assert_array_equal(est.region, est2.region)


def test_low_force_samples_are_dropped_and_counted():
    scene, trace, _ = three_material_scene()
    fn = trace.f_normal.copy()
    fn[:40] = 0.1
    _, summary = estimate_friction(scene.cloud, HapticTrace(trace.contact_xyz,
                                                            trace.f_tangential, fn, trace.t))
    assert summary["dropped"]["samples_low_force"] == 40
    d = summary["dropped"]
    assert summary["n_samples_used"] == (len(trace) - 40 - d["samples_edge"]
                                         - d["samples_transient"])


def test_no_usable_sample():
    scene, trace, _ = three_material_scene()
    weak = HapticTrace(trace.contact_xyz, trace.f_tangential, np.full(len(trace), 0.2), trace.t)
    with pytest.raises(InputError, match="no usable sample"):
        estimate_friction(scene.cloud, weak)


def test_no_points_after_filtering():
    scene, trace, _ = three_material_scene()
    # the whole cloud pushed below the table plane
    def moved(dz):
        t = np.eye(4)
        t[2, 3] = dz
        return scene.cloud.transformed(t)

    with pytest.raises(InputError, match="no points left after support-plane removal"):
        estimate_friction(moved(-2.0), trace)
    # only the far background is left above the table
    with pytest.raises(InputError, match="no points left after distance crop"):
        estimate_friction(moved(-1.0), trace)
    # a cloud left with points, but none near the stroke
    with pytest.raises(InputError, match="no usable sample lies within"):
        estimate_friction(scene.cloud, trace, max_distance=0.02, origin=(0.09, 0.0, 0.05))


@pytest.mark.parametrize(("shift", "scale", "match"), [
    ((0.0, 0.0, 0.4), 1.0, "robot base frame"),        # another frame
    ((0.0, 0.0, 0.0), 1000.0, "millimetres"),           # mm instead of m
])
def test_trace_far_from_cloud(shift, scale, match):
    scene, trace, _ = three_material_scene()
    moved = HapticTrace(trace.contact_xyz * scale + shift, trace.f_tangential, trace.f_normal,
                        trace.t)
    with pytest.raises(InputError, match=match) as exc:
        estimate_friction(scene.cloud, moved)
    assert exc.value.code == "units"


def test_nans_are_refused():
    scene, trace, _ = three_material_scene()
    xyz = scene.cloud.xyz.copy()
    xyz[5, 1] = np.nan
    with pytest.raises(InputError, match="xyz: 1 entries are NaN"):
        PointCloud(xyz, scene.cloud.rgb)
    data = trace.to_dict()
    data["f_tangential"][3] = float("nan")
    with pytest.raises(InputError, match=r"f_tangential\[3\] is NaN"):
        read_trace(json.dumps(data))
    # NaN colours in a PLY file
    bad = PointCloud(scene.cloud.xyz[:10], scene.cloud.rgb[:10],
                     extra={"mu": np.zeros(10)}).to_ply()
    raw = bytearray(bad)
    with pytest.raises(InputError, match="NaN"):
        read_cloud(bytes(raw[: raw.index(b"end_header")]).replace(b"uchar red", b"float red")
                   .replace(b"uchar green", b"float green")
                   .replace(b"uchar blue", b"float blue") + _nan_vertices(10))


def _nan_vertices(n):
    rec = np.zeros(n, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("red", "<f4"),
                             ("green", "<f4"), ("blue", "<f4"), ("mu", "<f8")])
    rec["red"] = np.nan
    return b"end_header\n" + rec.tobytes()


def test_colours_as_0_255_floats_are_refused():
    scene, _, _ = three_material_scene()
    with pytest.raises(InputError, match="look like 0-255 values"):
        PointCloud(scene.cloud.xyz, scene.cloud.rgb * 255.0)


def test_wrong_types():
    scene, trace, _ = three_material_scene()
    with pytest.raises(InputError, match="expected a PointCloud"):
        estimate_friction(scene.cloud.xyz, trace)
    with pytest.raises(InputError, match="expected a HapticTrace"):
        estimate_friction(scene.cloud, trace.to_dict())
