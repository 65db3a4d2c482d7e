"""Synthetic scenes with ground truth for the friction_model tests and benchmark.

A box-shaped object stands on the table (z = 0) of the robot base frame; its
surface is split into parts by a labelling function of position, each part
with a colour and a true friction. The cloud has Kinect-like depth noise, a
table around the object and a far background; the stroke is a straight line
across the top at 5 N with a few percent force noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from friction_model import EstimatedCloud, HapticTrace, PointCloud

__all__ = ["Scene", "box_scene", "stroke", "bands", "three_material_scene",
           "two_material_scene", "noisy_three_material_scene", "shaded_three_material_scene",
           "toy_blocks_scene", "cork_trivet_scene", "cup_estimate"]


@dataclass(frozen=True, eq=False)
class Scene:
    """A cloud with the truth behind it.

    Attributes
    ----------
    cloud : PointCloud
        The whole scene (object, table, background).
    part : (n,) int
        Part label of each point; -1 for table, -2 for background.
    part_mu : (p,) float
        True friction of each part.
    part_rgb : (p, 3) float
        Colour of each part.
    size : (3,) float
        Object box size (m); the box spans x, y in [-size/2, size/2], z in [0, h].
    """

    cloud: PointCloud
    part: np.ndarray
    part_mu: np.ndarray
    part_rgb: np.ndarray
    size: np.ndarray

    @property
    def object_mask(self) -> np.ndarray:
        return self.part >= 0

    @property
    def mu_true(self) -> np.ndarray:
        """(n,) true friction (NaN off the object)."""
        out = np.full(len(self.part), np.nan)
        out[self.object_mask] = self.part_mu[self.part[self.object_mask]]
        return out


#: Brightness of the top and the four sides (-y, +y, -x, +x) under the
#: simulated camera's light (ambient 0.75, diffuse 0.3, light from (0.3, 0.2, 1)).
FACE_SHADE = np.array([1.0, 0.75, 0.81, 0.75, 0.83])


def _box_surface(size, n, rng):
    """Uniform samples on the top and four sides of a box standing on z = 0;
    returns the points and the face of each (0 top, 1..4 sides)."""
    lx, ly, h = size
    areas = np.array([lx * ly, lx * h, lx * h, ly * h, ly * h])
    face = rng.choice(5, n, p=areas / areas.sum())
    u, v = rng.uniform(-0.5, 0.5, n), rng.uniform(0.0, 1.0, n)
    p = np.empty((n, 3))
    top = face == 0
    p[top] = np.c_[u[top] * lx, rng.uniform(-0.5, 0.5, top.sum()) * ly, np.full(top.sum(), h)]
    for f, (axis, sign) in enumerate([(1, -1), (1, 1), (0, -1), (0, 1)], start=1):
        m = face == f
        other = 0 if axis == 1 else 1
        ext = lx if other == 0 else ly
        q = np.zeros((m.sum(), 3))
        q[:, other] = u[m] * ext
        q[:, axis] = sign * size[axis] / 2
        q[:, 2] = v[m] * h
        p[m] = q
    return p, face


def box_scene(label_fn: Callable[[np.ndarray], np.ndarray], part_rgb, part_mu, *,
              size=(0.2, 0.1, 0.05), n_object: int = 10000, n_table: int = 6000,
              n_far: int = 500, depth_noise: float = 0.0015, color_noise: float = 0.02,
              shading: bool = False, seed: int = 0) -> Scene:
    """Return a scene whose object part at each point is ``label_fn(xyz)``.

    ``shading`` darkens each side face as the simulated camera's light does
    (:data:`FACE_SHADE`)."""
    rng = np.random.default_rng(seed)
    size = np.asarray(size, float)
    part_rgb = np.asarray(part_rgb, float)
    part_mu = np.asarray(part_mu, float)
    obj, face = _box_surface(size, n_object, rng)
    lab = np.asarray(label_fn(obj), int)
    half = size[:2] / 2 + 0.1
    table = np.c_[rng.uniform(-half[0], half[0], n_table), rng.uniform(-half[1], half[1], n_table),
                  np.zeros(n_table)]
    inside = (np.abs(table[:, 0]) < size[0] / 2) & (np.abs(table[:, 1]) < size[1] / 2)
    table = table[~inside]
    far = np.c_[rng.uniform(-1, 1, n_far), np.full(n_far, 2.5), rng.uniform(0, 1.5, n_far)]
    xyz = np.vstack([obj, table, far])
    xyz = xyz + rng.normal(0.0, depth_noise, xyz.shape)
    part = np.r_[lab, np.full(len(table), -1), np.full(n_far, -2)]
    rgb = np.empty((len(xyz), 3))
    rgb[: len(obj)] = part_rgb[lab] * (FACE_SHADE[face][:, None] if shading else 1.0)
    rgb[len(obj): len(obj) + len(table)] = [0.55, 0.45, 0.35]
    rgb[len(obj) + len(table):] = [0.9, 0.9, 0.9]
    rgb = np.clip(rgb + rng.normal(0.0, color_noise, rgb.shape), 0.0, 1.0)
    order = rng.permutation(len(xyz))
    cloud = PointCloud(xyz[order], rgb[order])
    return Scene(cloud=cloud, part=part[order], part_mu=part_mu, part_rgb=part_rgb, size=size)


def stroke(scene: Scene, x0: float, x1: float, *, y: float = 0.0, k: int = 300,
           label_fn: Callable[[np.ndarray], np.ndarray], f_normal: float = 5.0,
           force_noise: float = 0.03, position_noise: float = 0.001, seed: int = 1
           ) -> HapticTrace:
    """Return a straight stroke across the top of the box from x0 to x1 at ``y``."""
    rng = np.random.default_rng(seed)
    x = np.linspace(x0, x1, k)
    xyz = np.c_[x, np.full(k, y), np.full(k, scene.size[2])]
    mu = scene.part_mu[np.asarray(label_fn(xyz), int)]
    fn = f_normal * (1.0 + rng.normal(0.0, force_noise, k))
    ft = mu * f_normal * (1.0 + rng.normal(0.0, force_noise, k))
    return HapticTrace(xyz + rng.normal(0.0, position_noise, (k, 3)), ft, fn,
                       np.linspace(0.0, 0.01 * k, k))


def bands(edges):
    """Return a labelling by x: part i where ``edges[i-1] <= x < edges[i]``."""
    edges = np.asarray(edges, float)
    return lambda xyz: np.searchsorted(edges, xyz[:, 0])


@lru_cache(maxsize=8)
def three_material_scene(n_object: int = 10000, seed: int = 0, k: int = 300):
    """Red (mu 0.3), blue (0.8), green (0.5) bands along x; the stroke misses green.

    Returns (scene, trace, label_fn).
    """
    label_fn = bands([-0.03, 0.04])
    scene = box_scene(label_fn, [[0.8, 0.15, 0.1], [0.1, 0.2, 0.8], [0.15, 0.75, 0.2]],
                      [0.3, 0.8, 0.5], n_object=n_object, seed=seed)
    trace = stroke(scene, -0.09, 0.03, k=k, label_fn=label_fn, seed=seed + 1)
    return scene, trace, label_fn


@lru_cache(maxsize=8)
def shaded_three_material_scene(seed: int = 0):
    """As :func:`three_material_scene` with the sides darkened by the light."""
    label_fn = bands([-0.03, 0.04])
    scene = box_scene(label_fn, [[0.8, 0.15, 0.1], [0.1, 0.2, 0.8], [0.15, 0.75, 0.2]],
                      [0.3, 0.8, 0.5], shading=True, seed=seed)
    trace = stroke(scene, -0.09, 0.03, k=300, label_fn=label_fn, seed=seed + 1)
    return scene, trace, label_fn


@lru_cache(maxsize=8)
def noisy_three_material_scene(seed: int = 0):
    """As :func:`three_material_scene` with twice the depth noise (so filter with a
    10 mm plane distance), 2.5x the colour noise, 5 % force noise, 2 mm contact error
    and half the samples."""
    label_fn = bands([-0.03, 0.04])
    scene = box_scene(label_fn, [[0.8, 0.15, 0.1], [0.1, 0.2, 0.8], [0.15, 0.75, 0.2]],
                      [0.3, 0.8, 0.5], color_noise=0.05, depth_noise=0.003, seed=seed)
    trace = stroke(scene, -0.09, 0.03, k=150, label_fn=label_fn, force_noise=0.05,
                   position_noise=0.002, seed=seed + 1)
    return scene, trace, label_fn


@lru_cache(maxsize=8)
def two_material_scene(seed: int = 0):
    """Orange (mu 0.45) x < 0.02, purple (0.9) beyond; the stroke stays on orange."""
    label_fn = bands([0.02])
    scene = box_scene(label_fn, [[0.9, 0.55, 0.1], [0.5, 0.1, 0.6]], [0.45, 0.9],
                      size=(0.16, 0.12, 0.06), seed=seed)
    trace = stroke(scene, -0.07, 0.0, y=0.01, k=200, label_fn=label_fn, seed=seed + 1)
    return scene, trace, label_fn


@lru_cache(maxsize=8)
def toy_blocks_scene(seed: int = 0):
    """A 5 x 3 grid of blocks in six colours, all plastic (mu 0.4)."""
    colours = [[0.85, 0.1, 0.1], [0.1, 0.3, 0.85], [0.95, 0.85, 0.1], [0.1, 0.7, 0.2],
               [0.95, 0.5, 0.1], [0.6, 0.2, 0.7]]
    def label_fn(xyz):
        i = np.clip(((xyz[:, 0] + 0.1) / 0.04).astype(int), 0, 4)
        j = np.clip(((xyz[:, 1] + 0.05) / 0.0334).astype(int), 0, 2)
        return (i + 2 * j) % 6
    scene = box_scene(label_fn, colours, [0.4] * 6, seed=seed)
    trace = stroke(scene, -0.095, 0.095, k=300, label_fn=label_fn, seed=seed + 1)
    return scene, trace, label_fn


@lru_cache(maxsize=8)
def cork_trivet_scene(seed: int = 0):
    """One cork colour; the x > 0 half is wallpaper of the same colour (mu 0.35 vs 0.65)."""
    label_fn = bands([0.0])
    scene = box_scene(label_fn, [[0.6, 0.45, 0.3], [0.6, 0.45, 0.3]], [0.35, 0.65],
                      size=(0.2, 0.2, 0.02), seed=seed)
    trace = stroke(scene, -0.09, 0.09, k=300, label_fn=label_fn, seed=seed + 1)
    return scene, trace, label_fn


def cup_estimate(n: int = 20000, seed: int = 0):
    """Return the EstimatedCloud of a cup with no flat top, before any stroke.

    An open cylinder 9 cm tall, 4 cm in radius (a 3 mm wall: the inner surface is
    seen too) standing on the table at (0.5, 0, 0), in front of a robot base at
    the origin; red above 4 cm, blue below; every point equally unknown (SD 0.55),
    regions of 0.5 rad x 2 cm. The cloud has no normals, so the planner fits them.
    """
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, 2 * np.pi, n)
    radius = np.where(rng.random(n) < 0.6, 0.04, 0.037)
    z = rng.uniform(0.004, 0.09, n)
    xyz = np.c_[0.5 + radius * np.cos(theta), radius * np.sin(theta), z]
    xyz += rng.normal(0.0, 3e-4, (n, 3))
    region = (np.floor(theta / 0.5) * 10 + np.floor(z / 0.02)
              + 100 * (radius < 0.039)).astype(np.int64)
    rgb = np.where((z > 0.04)[:, None], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8])
    return EstimatedCloud(PointCloud(xyz, rgb), np.full(n, 0.5), np.full(n, 0.3), region,
                          np.zeros(n, bool))
