"""A simulated RGB-D camera: Kinect-like intrinsics, known poses, depth noise.

Images are rendered with pybullet's CPU renderer (``ER_TINY_RENDERER``, works
in ``p.DIRECT``), back-projected with the pinhole model and mapped into the
robot base frame with the view's known ``world_from_camera`` pose; several
views are merged into one PointCloud. Camera frames follow OpenCV (x right,
y down, z forward).

Depth noise follows the Kinect v1 axial model of Nguyen, Izadi and Lovell
(3DIMPVT 2012): ``sigma_z = 0.0012 + 0.0019 (z - 0.4)^2`` m, drawn from the
caller's numpy Generator, so a capture is reproducible from its seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError
from friction_model.pointcloud import PointCloud

from .scene import WORKSPACE_BOX, Scene, camera_target

__all__ = ["Intrinsics", "KINECT", "camera_poses", "look_at", "render_view", "capture",
           "depth_sigma", "MAX_VIEWS"]

MAX_VIEWS = 8


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels, and the depth range (m)."""

    width: int = 640
    height: int = 480
    fx: float = 525.0
    fy: float = 525.0
    cx: float = 319.5
    cy: float = 239.5
    near: float = 0.3
    far: float = 3.0

    def scaled(self, factor: float) -> Intrinsics:
        """Return the intrinsics of the same lens at ``factor`` times the resolution."""
        return Intrinsics(int(round(self.width * factor)), int(round(self.height * factor)),
                          self.fx * factor, self.fy * factor, (self.cx + 0.5) * factor - 0.5,
                          (self.cy + 0.5) * factor - 0.5, self.near, self.far)


#: Kinect v1 at VGA: fx = fy = 525 px, principal point at the centre (the usual calibration).
KINECT = Intrinsics()


def depth_sigma(z: np.ndarray) -> np.ndarray:
    """Return the Kinect axial depth noise (m) at depths ``z`` (m), Nguyen et al. 2012."""
    return 0.0012 + 0.0019 * (np.asarray(z) - 0.4) ** 2


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Return the (4, 4) ``world_from_camera`` (OpenCV axes) of a camera at ``eye``
    looking at ``target``."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def camera_poses(target: np.ndarray, views: int, *, distance: float = 0.75,
                 elevation_deg: float = 50.0) -> list[np.ndarray]:
    """Return ``views`` known camera poses looking at ``target`` (m, world).

    The first view looks from the robot's side of the table over the object
    (as the paper's Kinect did); further views are spread around it.
    """
    target = np.asarray(target, dtype=np.float64)
    el = math.radians(elevation_deg)
    poses = []
    for k in range(views):
        az = math.pi + (2 * math.pi * k / views)  # first view from -x (the robot's side)
        eye = target + distance * np.array([math.cos(el) * math.cos(az),
                                            math.cos(el) * math.sin(az), math.sin(el)])
        poses.append(look_at(eye, target))
    return poses


def _matrices(world_from_camera: np.ndarray, K: Intrinsics) -> tuple[list, list]:
    # OpenGL camera: x right, y up, looking down -z
    gl_from_cv = np.diag([1.0, -1.0, -1.0, 1.0])
    view = gl_from_cv @ np.linalg.inv(world_from_camera)
    n, f = K.near, K.far
    W, H = K.width, K.height
    proj = np.array([
        [2 * K.fx / W, 0.0, 1.0 - 2 * (K.cx + 0.5) / W, 0.0],
        [0.0, 2 * K.fy / H, 2 * (K.cy + 0.5) / H - 1.0, 0.0],
        [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
        [0.0, 0.0, -1.0, 0.0]])
    return view.T.reshape(-1).tolist(), proj.T.reshape(-1).tolist()


def render_view(scene: Scene, world_from_camera: np.ndarray, K: Intrinsics = KINECT
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(rgb (h, w, 3) in [0, 1], depth (h, w) m along the optical axis, seg (h, w))``.

    ``seg`` is pybullet's ``body + ((link + 1) << 24)`` code, -1 for background.
    """
    import pybullet as pb

    view, proj = _matrices(world_from_camera, K)
    _, _, rgba, zbuf, seg = pb.getCameraImage(
        K.width, K.height, viewMatrix=view, projectionMatrix=proj,
        renderer=pb.ER_TINY_RENDERER, flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        shadow=0, lightDirection=[0.3, 0.2, 1.0], lightAmbientCoeff=0.75,
        lightDiffuseCoeff=0.3, lightSpecularCoeff=0.0, physicsClientId=scene.client)
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(K.height, K.width, 4)
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(K.height, K.width)
    seg = np.asarray(seg, dtype=np.int64).reshape(K.height, K.width)
    n, f = K.near, K.far
    depth = f * n / (f - (f - n) * zbuf)
    return rgba[..., :3].astype(np.float64) / 255.0, depth, seg


def capture(scene: Scene, views: int, rng: np.random.Generator, *, K: Intrinsics = KINECT,
            target: np.ndarray | None = None, noise: bool = True,
            keep_robot: bool = False, workspace=WORKSPACE_BOX, return_parts: bool = False):
    """Return one PointCloud in the base frame merged from ``views`` known viewpoints.

    The cameras look at ``target`` (default :func:`camera_target`: the workspace,
    not the object, whose pose a robot does not know) and the cloud is cropped to
    the ``workspace`` box (``[[x, y, z] min, max]``, m). Every point carries
    ``extra["view"]`` (int32), the row of the cloud's ``viewpoints`` (the known
    camera centres, m) of the view that saw it, nothing else: no ground truth
    leaves the camera. Robot pixels are dropped unless ``keep_robot`` (a robot
    masks itself with its own model and joint angles), background pixels (nothing
    within ``K.far``) always.

    With ``return_parts`` the result is ``(cloud, part)``: ``part`` (n,) int32 is the
    object part each point shows (``spec.parts`` index, -1 for the table) - the
    simulator's ground truth, for tests and scoring only.
    """
    if not isinstance(views, int | np.integer) or not 1 <= int(views) <= MAX_VIEWS:
        raise InputError(f"views: must be an integer in [1, {MAX_VIEWS}], got {views!r}",
                         field="views", code="range")
    target = camera_target(workspace) if target is None else np.asarray(target, np.float64)
    box_lo, box_hi = np.asarray(workspace, dtype=np.float64)
    v, u = np.mgrid[0:K.height, 0:K.width]
    xyz, rgb, part, view_id = [], [], [], []
    poses = camera_poses(target, int(views))
    for k, T in enumerate(poses):
        col, depth, seg = render_view(scene, T, K)
        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        link = np.where(seg >= 0, (seg >> 24) - 1, -2)
        keep = (seg >= 0) & (depth < K.far * 0.999)
        if not keep_robot:
            keep &= body != scene.robot
        z = depth[keep]
        if noise:
            z = z + rng.normal(size=z.shape) * depth_sigma(z)
        x = (u[keep] - K.cx) / K.fx * z
        y = (v[keep] - K.cy) / K.fy * z
        pts = np.column_stack([x, y, z]) @ T[:3, :3].T + T[:3, 3]
        near = np.all((pts >= box_lo) & (pts <= box_hi), axis=1)
        xyz.append(pts[near])
        rgb.append(col[keep][near])
        lk = link[keep][near]
        is_obj = (body[keep][near] == scene.body) & (lk >= 0)
        part.append(np.where(is_obj, scene.link_part[np.clip(lk, 0, None)], -1).astype(np.int32))
        view_id.append(np.full(int(near.sum()), k, dtype=np.int32))
    cloud = PointCloud(np.concatenate(xyz), np.concatenate(rgb),
                       extra={"view": np.concatenate(view_id)},
                       viewpoints=np.array([T[:3, 3] for T in poses]))
    return (cloud, np.concatenate(part)) if return_parts else cloud
