"""A coloured point cloud in the base frame from RGB-D images (one or several views).

Each view is a colour PNG/JPEG (8-bit RGB), a depth PNG (16-bit, one channel;
``depth / depth_scale`` metres along the optical axis, 0 = no reading), the
camera's intrinsics and, to merge views, its pose. open3d back-projects every
pixel with a reading; the views' points are concatenated in the base frame.

File formats (all JSON, SI units):

- **K.json**, the pinhole intrinsics of the image size they were calibrated at:
  ``{"width": 640, "height": 480, "fx": 615.0, "fy": 615.0, "cx": 320.0, "cy": 240.0}``;
  or ``{"width", "height", "K": [9 numbers, row-major]}`` (``sensor_msgs/CameraInfo``'s
  ``k``); or open3d's ``{"width", "height", "intrinsic_matrix": [9 numbers,
  column-major]}``. Distortion is not modelled: give rectified images.
- **T.json**, ``base_from_camera`` (a point in the camera's optical frame, x right,
  y down, z forward, mapped into the robot base frame):
  ``{"base_from_camera": [[4 x 4]]}`` or the wire pose
  ``{"position": [x, y, z], "orientation": [qx, qy, qz, qw]}``.
  Without a T.json the cloud stays in the camera frame (one view only).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgrasp_core.checks import InputError, check_pose
from friction_model.pointcloud import PointCloud

__all__ = ["Intrinsics", "read_intrinsics", "read_extrinsics", "RgbdView", "cloud_from_rgbd",
           "DEFAULT_DEPTH_SCALE", "DEFAULT_DEPTH_TRUNC"]

#: Depth units per metre of a 16-bit depth PNG (millimetres, as RealSense and Kinect write).
DEFAULT_DEPTH_SCALE = 1000.0
#: Readings farther than this (m) are dropped.
DEFAULT_DEPTH_TRUNC = 3.0


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera intrinsics (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def matrix(self) -> np.ndarray:
        """Return the (3, 3) camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def _load_json(path, what: str) -> dict:
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc.strerror})", field=what,
                         code="missing") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: the {what} is not valid JSON ({exc.msg} at line "
                         f"{exc.lineno})", field=what, code="format") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: the {what} must be a JSON object", field=what,
                         code="format")
    return doc


def _number(doc: dict, key: str, path, what: str) -> float:
    if key not in doc:
        raise InputError(f"{path}: the {what} lacks {key!r}", field=key, code="missing")
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{path}: {key} must be a finite number, got {v!r}", field=key,
                         code="format")
    return float(v)


def read_intrinsics(path) -> Intrinsics:
    """Return the Intrinsics in a K.json (module docstring for its three forms)."""
    doc = _load_json(path, "intrinsics")
    w, h = _number(doc, "width", path, "intrinsics"), _number(doc, "height", path, "intrinsics")
    if w != int(w) or h != int(h) or w < 1 or h < 1:
        raise InputError(f"{path}: width and height must be positive integers, got {w:g} x "
                         f"{h:g}", field="width", code="range")
    if "K" in doc or "intrinsic_matrix" in doc:
        key = "K" if "K" in doc else "intrinsic_matrix"
        try:
            m = np.asarray(doc[key], dtype=np.float64).reshape(3, 3)
        except (TypeError, ValueError):
            raise InputError(f"{path}: {key} must hold 9 numbers", field=key,
                             code="shape") from None
        m = m if key == "K" else m.T  # open3d writes the matrix column-major
        fx, fy, cx, cy = m[0, 0], m[1, 1], m[0, 2], m[1, 2]
    else:
        fx, fy, cx, cy = (_number(doc, k, path, "intrinsics") for k in ("fx", "fy", "cx", "cy"))
    if not (fx > 0 and fy > 0):
        raise InputError(f"{path}: focal lengths must be > 0 px, got fx={fx:g}, fy={fy:g}",
                         field="fx", code="range")
    if not (0 <= cx <= w and 0 <= cy <= h):
        raise InputError(f"{path}: the principal point ({cx:g}, {cy:g}) px lies outside the "
                         f"{int(w)} x {int(h)} image", field="cx", code="range")
    return Intrinsics(int(w), int(h), float(fx), float(fy), float(cx), float(cy))


def read_extrinsics(path) -> np.ndarray:
    """Return the (4, 4) ``base_from_camera`` of a T.json (module docstring)."""
    from grasp_service.grasp import pose_from_msg

    doc = _load_json(path, "extrinsics")
    if "base_from_camera" in doc:
        try:
            return check_pose(doc["base_from_camera"], "base_from_camera")
        except InputError as exc:
            raise InputError(f"{path}: {exc}", field="base_from_camera",
                             code=exc.code) from None
    if "position" in doc and "orientation" in doc:
        try:
            return pose_from_msg(doc, "extrinsics")
        except InputError as exc:
            raise InputError(f"{path}: {exc}", field=exc.field, code=exc.code) from None
    raise InputError(f"{path}: expected {{'base_from_camera': 4x4}} or {{'position', "
                     f"'orientation'}}; got keys {sorted(doc)}", field="extrinsics",
                     code="missing")


@dataclass(frozen=True)
class RgbdView:
    """One camera view: image files, intrinsics and (optionally) ``base_from_camera``."""

    color: str
    depth: str
    intrinsics: Intrinsics
    base_from_camera: np.ndarray | None = None


def _read_image(path: str, what: str) -> np.ndarray:
    import open3d as o3d

    if not Path(path).is_file():
        raise InputError(f"{path}: no such {what} image", field=what, code="missing")
    img = np.asarray(o3d.io.read_image(str(path)))
    if img.size == 0:
        raise InputError(f"{path}: cannot read the {what} image (PNG or JPEG expected)",
                         field=what, code="format")
    return img


def _view_points(view: RgbdView, depth_scale: float, depth_trunc: float) -> PointCloud:
    import open3d as o3d

    color = _read_image(view.color, "color")
    depth = _read_image(view.depth, "depth")
    K = view.intrinsics
    if color.ndim == 3 and color.shape[2] == 4:
        color = np.ascontiguousarray(color[:, :, :3])
    if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        raise InputError(f"{view.color}: the colour image must be 8-bit RGB, got shape "
                         f"{color.shape} of {color.dtype}", field="color", code="format")
    if depth.ndim != 2 or depth.dtype != np.uint16:
        raise InputError(f"{view.depth}: the depth image must be one 16-bit channel (units of "
                         f"1/depth_scale m), got shape {depth.shape} of {depth.dtype}",
                         field="depth", code="format")
    if color.shape[:2] != depth.shape:
        raise InputError(f"{view.color} is {color.shape[1]} x {color.shape[0]} px but "
                         f"{view.depth} is {depth.shape[1]} x {depth.shape[0]} px; a view "
                         f"needs registered images of one size", field="depth", code="shape")
    if depth.shape != (K.height, K.width):
        raise InputError(f"{view.depth} is {depth.shape[1]} x {depth.shape[0]} px but the "
                         f"intrinsics are for {K.width} x {K.height} px", field="depth",
                         code="shape")
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(color), o3d.geometry.Image(depth), depth_scale=depth_scale,
        depth_trunc=depth_trunc, convert_rgb_to_intensity=False)
    intr = o3d.camera.PinholeCameraIntrinsic(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
    pcd = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, intr)
    cloud = PointCloud(np.asarray(pcd.points), np.clip(np.asarray(pcd.colors), 0.0, 1.0))
    if view.base_from_camera is not None:
        cloud = cloud.transformed(view.base_from_camera)
    return cloud


def cloud_from_rgbd(views: list[RgbdView], *, depth_scale: float = DEFAULT_DEPTH_SCALE,
                    depth_trunc: float = DEFAULT_DEPTH_TRUNC) -> PointCloud:
    """Return the merged coloured cloud of one or more RGB-D views.

    Parameters
    ----------
    views : list of RgbdView
        Several views need ``base_from_camera`` each (points of different
        cameras cannot be merged in their own frames).
    depth_scale : float
        Depth units per metre (1000: millimetres).
    depth_trunc : float
        Readings farther than this (m) are dropped.

    Raises
    ------
    InputError
        Unreadable or mismatched images (sizes, bit depths), bad scales, several
        views without extrinsics, or no valid depth at all.
    """
    if not views:
        raise InputError("give at least one view (COLOR DEPTH)", field="views", code="empty")
    for name, v in (("depth_scale", depth_scale), ("depth_trunc", depth_trunc)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{name}: must be a finite number > 0, got {v}", field=name,
                             code="range")
    if len(views) > 1 and any(v.base_from_camera is None for v in views):
        raise InputError(f"{len(views)} views need an --extrinsics T.json each (to merge "
                         f"them in the base frame)", field="extrinsics", code="missing")
    clouds = [_view_points(v, depth_scale, depth_trunc) for v in views]
    xyz = np.concatenate([c.xyz for c in clouds])
    if not len(xyz):
        raise InputError(f"no pixel has a depth reading within {depth_trunc:g} m (is "
                         f"--depth-scale {depth_scale:g} right?)", field="depth", code="empty")
    return PointCloud(xyz, np.concatenate([c.rgb for c in clouds]))
