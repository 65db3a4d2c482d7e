"""Clouds from RGB-D images rendered from a known scene (a table plane and a box)."""

import json

import numpy as np
import pytest

from fgrasp_app.cli import main
from fgrasp_core.checks import InputError
from friction_model.pointcloud import read_cloud
from robot_bridge.recordings.rgbd import (
    RgbdView,
    cloud_from_rgbd,
    read_extrinsics,
    read_intrinsics,
)

pytest.importorskip("open3d")

W, H = 160, 120
K = {"width": W, "height": H, "fx": 140.0, "fy": 140.0, "cx": 79.5, "cy": 59.5}
BOX_LO, BOX_HI = np.array([0.45, -0.05, 0.0]), np.array([0.55, 0.05, 0.08])
PLANE_RGB, BOX_RGB = (128, 128, 128), (200, 30, 30)


def look_at(eye, target=(0.5, 0.0, 0.0)):
    """Return base_from_camera (optical frame: z forward, y down) looking at ``target``."""
    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


def render(base_from_camera):
    """Return (colour uint8 (H, W, 3), depth mm uint16 (H, W)) by ray casting the scene."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    d_cam = np.stack([(u - K["cx"]) / K["fx"], (v - K["cy"]) / K["fy"], np.ones_like(u, float)],
                     axis=-1).reshape(-1, 3)
    R, o = base_from_camera[:3, :3], base_from_camera[:3, 3]
    d = d_cam @ R.T  # t along d is the depth along the optical axis
    with np.errstate(divide="ignore", invalid="ignore"):
        t_plane = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
        t1, t2 = (BOX_LO - o) / d, (BOX_HI - o) / d
        t_near = np.minimum(t1, t2).max(axis=1)
        t_far = np.maximum(t1, t2).min(axis=1)
    t_box = np.where((t_near <= t_far) & (t_near > 0), t_near, np.inf)
    hit_box = t_box < t_plane
    t = np.minimum(t_box, t_plane)
    depth = np.where(np.isfinite(t), np.rint(1000 * t), 0).astype(np.uint16).reshape(H, W)
    colour = np.where(hit_box[:, None], BOX_RGB, PLANE_RGB).astype(np.uint8).reshape(H, W, 3)
    return colour, depth


def on_scene_surface(xyz, tol):
    """Return, per point, whether it lies on the table plane or on the box's surface."""
    on_plane = np.abs(xyz[:, 2]) < tol
    inside = np.all((xyz > BOX_LO - tol) & (xyz < BOX_HI + tol), axis=1)
    face = np.min(np.minimum(np.abs(xyz - BOX_LO), np.abs(xyz - BOX_HI)), axis=1) < tol
    return on_plane | (inside & face)


def write_view(tmp_path, name, T, *, depth=None):
    import open3d as o3d

    colour, d = render(T)
    c_path, d_path, t_path = (tmp_path / f"{name}_{k}" for k in ("color.png", "depth.png",
                                                                 "T.json"))
    o3d.io.write_image(str(c_path), o3d.geometry.Image(colour))
    o3d.io.write_image(str(d_path), o3d.geometry.Image(d if depth is None else depth))
    t_path.write_text(json.dumps({"base_from_camera": T.tolist()}))
    return str(c_path), str(d_path), str(t_path)


@pytest.fixture
def k_json(tmp_path):
    p = tmp_path / "K.json"
    p.write_text(json.dumps(K))
    return str(p)


def test_one_view_recovers_the_scene_in_the_base_frame(tmp_path, k_json):
    T = look_at([0.2, -0.3, 0.5])
    c, d, t = write_view(tmp_path, "a", T)
    cloud = cloud_from_rgbd([RgbdView(c, d, read_intrinsics(k_json), read_extrinsics(t))])
    assert len(cloud) == W * H  # every pixel sees the table or the box
    assert on_scene_surface(cloud.xyz, tol=0.002).all()
    red = np.all(np.abs(cloud.rgb - np.array(BOX_RGB) / 255) < 1e-6, axis=1)
    # colour goes with geometry: red points on the box, grey ones on the table
    assert np.all((cloud.xyz[red] > BOX_LO - 0.002) & (cloud.xyz[red] < BOX_HI + 0.002))
    assert np.all(np.abs(cloud.xyz[~red, 2]) < 0.002)
    top = red & (np.abs(cloud.xyz[:, 2] - 0.08) < 0.002)
    assert top.sum() > 50
    assert np.all((cloud.xyz[top, :2] > BOX_LO[:2] - 0.002)
                  & (cloud.xyz[top, :2] < BOX_HI[:2] + 0.002))


def test_two_views_merge_and_see_opposite_faces(tmp_path, k_json):
    Ta, Tb = look_at([0.2, 0.0, 0.4]), look_at([0.8, 0.0, 0.4])
    views = [write_view(tmp_path, n, T) for n, T in (("a", Ta), ("b", Tb))]
    argv = ["cloud", "from-rgbd", views[0][0], views[0][1], views[1][0], views[1][1],
            "--intrinsics", k_json, "--extrinsics", views[0][2], "--extrinsics", views[1][2],
            "-o", str(tmp_path / "merged.ply"), "--json"]
    assert main(argv) == 0
    cloud = read_cloud(str(tmp_path / "merged.ply"))
    assert len(cloud) == 2 * W * H
    assert on_scene_surface(cloud.xyz, tol=0.0025).all()
    side = (cloud.xyz[:, 2] > 0.01) & (cloud.xyz[:, 2] < 0.07)
    near_face = side & (np.abs(cloud.xyz[:, 0] - BOX_LO[0]) < 0.002)
    far_face = side & (np.abs(cloud.xyz[:, 0] - BOX_HI[0]) < 0.002)
    assert near_face.sum() > 20
    assert far_face.sum() > 20


def test_intrinsics_forms_agree(tmp_path):
    m = np.array([[K["fx"], 0, K["cx"]], [0, K["fy"], K["cy"]], [0, 0, 1]])
    (tmp_path / "ros.json").write_text(json.dumps({"width": W, "height": H,
                                                   "K": m.ravel().tolist()}))
    (tmp_path / "o3d.json").write_text(json.dumps({"width": W, "height": H,
                                                   "intrinsic_matrix": m.T.ravel().tolist()}))
    (tmp_path / "k.json").write_text(json.dumps(K))
    a, b, c = (read_intrinsics(tmp_path / f) for f in ("ros.json", "o3d.json", "k.json"))
    assert a == b == c
    pose = {"position": [0.1, 0.2, 0.3], "orientation": [0.0, 0.0, 0.0, 1.0]}
    (tmp_path / "T.json").write_text(json.dumps(pose))
    np.testing.assert_allclose(read_extrinsics(tmp_path / "T.json")[:3, 3], [0.1, 0.2, 0.3])


def test_bad_inputs(tmp_path, k_json):
    T = look_at([0.2, -0.3, 0.5])
    c, d, t = write_view(tmp_path, "a", T)
    Ki = read_intrinsics(k_json)
    _, small, _ = write_view(tmp_path, "s", T, depth=np.zeros((H // 2, W // 2), np.uint16))
    with pytest.raises(InputError, match=r"is 160 x 120 px but .* is 80 x 60 px"):
        cloud_from_rgbd([RgbdView(c, small, Ki)])
    _, d8, _ = write_view(tmp_path, "e", T, depth=np.full((H, W), 100, np.uint8))
    with pytest.raises(InputError, match="must be one 16-bit channel"):
        cloud_from_rgbd([RgbdView(c, d8, Ki)])
    other = read_intrinsics(k_json).__class__(320, 240, 140.0, 140.0, 160.0, 120.0)
    with pytest.raises(InputError, match="intrinsics are for 320 x 240 px"):
        cloud_from_rgbd([RgbdView(c, d, other)])
    with pytest.raises(InputError, match="2 views need an --extrinsics"):
        cloud_from_rgbd([RgbdView(c, d, Ki), RgbdView(c, d, Ki)])
    with pytest.raises(InputError, match="no pixel has a depth reading within 3 m"):
        cloud_from_rgbd([RgbdView(c, d, Ki)], depth_scale=1.0)
    with pytest.raises(InputError, match="no such color image"):
        cloud_from_rgbd([RgbdView(str(tmp_path / "x.png"), d, Ki)])
    (tmp_path / "bad.json").write_text(json.dumps({"width": W, "height": H, "fx": 1.0}))
    with pytest.raises(InputError, match="lacks 'fy'"):
        read_intrinsics(tmp_path / "bad.json")
    (tmp_path / "badT.json").write_text(json.dumps({"base_from_camera": np.ones((4, 4)).tolist()}))
    with pytest.raises(InputError, match="last row must be"):
        read_extrinsics(tmp_path / "badT.json")


def test_command_errors_leave_nothing(tmp_path, k_json, capsys):
    T = look_at([0.2, -0.3, 0.5])
    c, d, t = write_view(tmp_path, "a", T)
    out = tmp_path / "cloud.ply"
    assert main(["cloud", "from-rgbd", c, "-o", str(out), "--intrinsics", k_json]) == 2
    assert "COLOR DEPTH pairs" in capsys.readouterr().err
    _, small, _ = write_view(tmp_path, "s", T, depth=np.zeros((60, 80), np.uint16))
    assert main(["cloud", "from-rgbd", c, small, "-o", str(out), "--intrinsics", k_json]) == 2
    err = capsys.readouterr().err
    assert "80 x 60 px" in err
    assert "Traceback" not in err
    assert not out.exists()
    assert main(["cloud", "from-rgbd", c, d, "-o", str(out), "--intrinsics", k_json,
                 "--extrinsics", t]) == 0
    assert "in the 'base' frame" in capsys.readouterr().out
