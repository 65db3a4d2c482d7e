"""Straight haptic strokes over an object: choosing one across its materials, checking one.

A stroke is a straight path ``start -> end`` on one face of the object, pressed
along the face's inward normal. :func:`choose_stroke` searches the faces seen
from above and from eight horizontal directions for the path that crosses the
most materials while staying on a nearly flat face the finger can follow;
:func:`check_stroke` tells whether a given path lies on the object and returns
the pressing direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter

from fgrasp_core.checks import InputError, check_pose, check_vector
from fgrasp_core.tolerances import DIVISION_FLOOR
from friction_model.params import PLANNER, SIDE
from friction_model.stroke_geometry import SAMPLE_STEP

from .geometry import raycast, signed_distance, union_sdf
from .library import load_object
from .types import ObjectSpec

__all__ = ["StrokeCheck", "choose_stroke", "check_stroke", "surface_normal",
           "hand_press_direction", "hand_placed_stroke", "check_file_stroke", "MIN_SIDE_HEIGHT",
           "LEVEL_HAND_HEIGHT", "MAX_PRESS_TILT"]

#: Lowest world height (m) of a stroke on a vertical face. The hand presses a side
#: face with its closing axis horizontal, pitched down until the arm clears the table
#: (``robot_bridge.sim.stroke_posture``): at 2 cm the fingertip's own rim is the lowest
#: part, 7 mm above the table (an 8 cm mug at the library's rest point, pitch 20 deg);
#: held horizontal, the wrist reached the table below 5.5 cm.
MIN_SIDE_HEIGHT = SIDE.min_side_height
#: Lowest world height (m) of a side stroke the hand presses level (square to the face,
#: the flat of the fingertip on it): below it the wrist (link 7, 4.4 cm round the
#: flange axis) needs the hand pitched. :func:`choose_stroke` prefers strokes above it
#: when they cross as many materials.
LEVEL_HAND_HEIGHT = SIDE.level_hand_height
#: Largest angle (deg) between the surface under a stroke and the direction the finger
#: presses that the force loop follows (:func:`check_stroke` with a press direction).
MAX_PRESS_TILT = SIDE.max_press_tilt
_STEP = SAMPLE_STEP  # sample spacing along a path (m), the planner's
# the force loop's limits, as the planner's (friction_model.params.PLANNER): the largest
# depth change between neighbouring samples it follows and the largest range along a stroke
_MAX_JUMP = PLANNER.max_jump
_MAX_RANGE = PLANNER.max_range
_HAND_ROOM = 0.03   # half-width of the space the closed fingers and hand need (m)
_MAX_PROUD = 0.015  # how far a neighbouring surface may stand out towards the hand (m)


def surface_normal(obj: ObjectSpec, points, *, world_from_object=None) -> np.ndarray:
    """Return (n, 3) outward unit normals of the object's surface nearest each point
    (gradient of the union signed distance; world frame with ``world_from_object``)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if world_from_object is not None:
        T = check_pose(world_from_object, "world_from_object")
        pts = (pts - T[:3, 3]) @ T[:3, :3]
    h = 1e-4
    _, prims = obj.primitives()

    def union(q):
        return union_sdf(prims, q)
    g = np.stack([union(pts + h * e) - union(pts - h * e) for e in np.eye(3)], axis=1)
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), DIVISION_FLOOR)
    if world_from_object is not None:
        g = g @ T[:3, :3].T
    return g


def _frame(approach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = approach / np.linalg.norm(approach)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, ref)
    u /= np.linalg.norm(u)
    return u, np.cross(a, u)


def _windows(valid: np.ndarray, part: np.ndarray, depth: np.ndarray, n_max: int,
             n_min: int, n_margin: int, ok: np.ndarray | None = None):
    """Yield (i0, i1, n_parts, depth_range) of the best window in each valid run.

    The margin keeps off the face's edges; ``ok`` (samples the arm can reach, e.g.
    high enough above the table) cuts the run afterwards, with no margin, since
    that limit is no edge of the face.
    """
    idx = np.flatnonzero(np.diff(np.concatenate([[0], valid.astype(np.int8), [0]])))
    for r0, r1 in zip(idx[::2], idx[1::2], strict=True):
        a, b = r0 + n_margin, r1 - n_margin
        if ok is not None and b > a:
            good = np.flatnonzero(ok[a:b])
            if len(good) == 0:
                continue
            a, b = a + good[0], a + good[-1] + 1
        if b - a < n_min:
            continue
        w = min(n_max, b - a)
        best = None
        for s in range(a, b - w + 1, 4):
            seg = part[s:s + w]
            counts = np.bincount(seg[seg >= 0])
            # a material counts when the stroke stays on it for 1.5 cm (a sliver at an
            # edge is not a measurement)
            n_parts = int((counts >= 6).sum())
            rng = float(np.ptp(depth[s:s + w]))
            key = (n_parts, -rng)
            if best is None or key > best[0]:
                best = (key, s, s + w)
        if best is not None:
            yield best[1], best[2] - 1, best[0][0], -best[0][1]


def choose_stroke(obj: ObjectSpec | str, world_from_object=None, *, max_length: float = 0.15,
                  min_length: float = 0.03, margin: float = 0.008, n_angles: int = 12,
                  side_strokes: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(start (3,), end (3,))``: a straight stroke across the most materials.

    Parameters
    ----------
    obj : ObjectSpec or str
    world_from_object : (4, 4), optional
        Object pose; the rest pose when omitted. The stroke is in the world frame.
    max_length, min_length : float
        Stroke length bounds, m.
    margin : float
        Distance kept from a face's edge, m.
    n_angles : int
        Path directions tried on each face.
    side_strokes : bool
        Also try the object's vertical faces (pressed horizontally), above
        :data:`MIN_SIDE_HEIGHT`, on the side facing the robot (base at the origin);
        a window above :data:`LEVEL_HAND_HEIGHT` is preferred to a lower one that
        crosses no more materials.

    An object file may name its own stroke (``"stroke"``, object frame): then
    that stroke, moved to the pose, is returned as it is.

    Raises
    ------
    InputError
        No flat face long enough for ``min_length``.
    """
    obj = load_object(obj)
    T = obj.world_from_object() if world_from_object is None else check_pose(world_from_object)
    if obj.stroke is not None:
        world = obj.stroke @ T[:3, :3].T + T[:3, 3]
        check_file_stroke(obj, T)
        return world[0], world[1]
    corners = np.concatenate([p.corners() for p in obj.primitives()[1]]) @ T[:3, :3].T + T[:3, 3]
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    radius = float(np.linalg.norm(corners - centre, axis=1).max())
    approaches = [np.array([0.0, 0.0, -1.0])]
    if side_strokes:
        # vertical faces the arm can press from its own side: the finger points
        # away from the robot's base (at the world origin) by at least ~45 degrees
        radial = np.array([centre[0], centre[1], 0.0])
        radial /= max(float(np.linalg.norm(radial)), 1e-9)
        sides = [np.array([-math.cos(t), -math.sin(t), 0.0])
                 for t in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
        approaches += [a for a in sides if a @ radial > 0.7]
    n = int(2 * radius / _STEP) + 1
    along = np.linspace(-radius, radius, n)
    offsets = np.arange(-radius, radius + 1e-9, 0.005)
    best = None
    for k, a in enumerate(approaches):
        u, v = _frame(a)
        # one depth image of the face seen along a, then every line is read from it
        gu, gv = np.meshgrid(along, along, indexing="ij")
        origins = (centre + gu[..., None] * u + gv[..., None] * v
                   - (radius + 0.05) * a).reshape(-1, 3)
        t_img, part_img = raycast(obj, origins, np.broadcast_to(a, origins.shape),
                                  world_from_object=T)
        hit_img = np.isfinite(t_img)
        if not hit_img.any():
            continue
        pts_img = origins + np.where(hit_img, t_img, 0.0)[:, None] * a
        nrm = np.zeros_like(pts_img)
        nrm[hit_img] = surface_normal(obj, pts_img[hit_img], world_from_object=T)
        # room for the hand: no surface within a hand's reach around a sample may stand
        # more than 1.5 cm proud of it towards the finger (rules out a cup's inside
        # and the foot of a taller part)
        depth = np.where(hit_img, t_img, np.inf).reshape(n, n)
        k_room = int(round(_HAND_ROOM / (2 * radius) * (n - 1)))
        nearest = minimum_filter(depth, size=2 * k_room + 1, mode="constant", cval=np.inf)
        with np.errstate(invalid="ignore"):
            room = (depth - nearest).reshape(-1) <= _MAX_PROUD
        # 12 degrees: a line along the edge between two facets of a ring does not count
        face_img = ((nrm @ -a) > math.cos(math.radians(12))) & room
        for phi in np.linspace(0, math.pi, n_angles, endpoint=False):
            cu, cv = math.cos(phi), math.sin(phi)
            su = offsets[:, None] * -cv + along[None, :] * cu
            sv = offsets[:, None] * cu + along[None, :] * cv
            iu = np.rint((su + radius) / (2 * radius) * (n - 1)).astype(int)
            iv = np.rint((sv + radius) / (2 * radius) * (n - 1)).astype(int)
            inside = (iu >= 0) & (iu < n) & (iv >= 0) & (iv < n)
            flat = np.clip(iu, 0, n - 1) * n + np.clip(iv, 0, n - 1)
            hit = hit_img[flat] & inside
            t = np.where(hit, t_img[flat], np.inf)
            part = part_img[flat]
            pts = pts_img[flat]
            facing = face_img[flat] & hit
            # a sample on the very edge of a small step (a band's rim) has a slanted normal;
            # the finger rides over it when both neighbours face the finger
            inner = np.zeros_like(facing)
            inner[:, 1:-1] = facing[:, :-2] & facing[:, 2:]
            facing |= inner & hit
            jump = np.full_like(t, np.inf)
            with np.errstate(invalid="ignore"):
                dt = np.abs(np.diff(t, axis=1))
            jump[:, 1:] = np.nan_to_num(dt, nan=np.inf, posinf=np.inf)
            valid = facing & (jump <= _MAX_JUMP)
            # a side face: windows from MIN_SIDE_HEIGHT up, and (preferred when they cross
            # as many materials) from the height where the hand can stay horizontal
            floors = (-np.inf,) if k == 0 else (MIN_SIDE_HEIGHT, LEVEL_HAND_HEIGHT)
            for floor in floors:
                high = pts[..., 2] >= floor
                level = k == 0 or floor >= LEVEL_HAND_HEIGHT
                for row in np.flatnonzero((valid & high).sum(axis=1) * _STEP >= min_length):
                    for i0, i1, n_parts, rng in _windows(
                            valid[row], np.where(valid[row], part[row], -1), t[row],
                            int(max_length / _STEP), int(min_length / _STEP),
                            int(math.ceil(margin / _STEP)), high[row]):
                        if rng > _MAX_RANGE:
                            continue
                        length = (i1 - i0) * _STEP
                        key = (n_parts, k == 0, level, round(length, 3), -rng)
                        if best is None or key > best[0]:
                            # the exact line (not the grid) between the two chosen samples
                            p0 = (centre + su[row, i0] * u + sv[row, i0] * v
                                  - (radius + 0.05) * a)
                            p1 = (centre + su[row, i1] * u + sv[row, i1] * v
                                  - (radius + 0.05) * a)
                            best = (key, p0 + (radius + 0.05) * a, p1, t[row, i0],
                                    t[row, i1], a, t[row, i0:i1 + 1].copy())
    if best is None:
        size = np.ptp(corners, axis=0)
        raise InputError(f"object {obj.name!r} is too small or too curved to stroke: no flat "
                         f"face is {min_length:g} m long with room for the hand (the object "
                         f"is {size[0]:.3f} x {size[1]:.3f} x {size[2]:.3f} m); give the "
                         f"object file a 'stroke' (start, end in the object frame) or a "
                         f"stroke on the command line", field="object", code="range")
    _, p0, p1, t0, t1, a, profile = best
    # put the ends on the surface with one exact ray each
    o = np.stack([p0 - (radius + 0.05) * a, p1])
    t, _ = raycast(obj, o, np.broadcast_to(a, o.shape), world_from_object=T)
    t = np.where(np.isfinite(t), t, [t0, t1])
    start, end = o[0] + t[0] * a, o[1] + t[1] * a
    # a fingertip slides down a step but can jam against one that rises: run the
    # stroke the way its steps go down (the depth t grows where the surface drops)
    steps = np.diff(profile)
    if max(0.0, -steps.min(initial=0.0)) > max(0.0, steps.max(initial=0.0)) + 0.0005:
        start, end = end, start
    return start, end


@dataclass(frozen=True, eq=False)
class StrokeCheck:
    """What lies under a stroke.

    Attributes
    ----------
    normal : (3,) float64
        Outward surface normal (the finger presses along ``-normal``).
    points : (k, 3) float64
        Samples of the path projected on the surface, m.
    part : (k,) int
        The part under each sample (-1 off the object).
    on_object : float
        Fraction of samples within 1 cm of the surface.
    """

    normal: np.ndarray
    points: np.ndarray
    part: np.ndarray
    on_object: float


def check_stroke(obj: ObjectSpec | str, start, end, world_from_object=None, *,
                 min_on_object: float = 0.9, max_length: float = 0.3,
                 press_direction=None) -> StrokeCheck:
    """Return the StrokeCheck of the path ``start -> end`` (world frame, m).

    Without ``press_direction`` the path must lie on one face: the surface normals
    at its ends within 30 deg of each other. With it ((3,) world, into the surface)
    a curved path is allowed as long as the finger pressing along it can follow the
    surface: the normal at each end, and at most of the path, within
    :data:`MAX_PRESS_TILT` deg of ``-press_direction`` (the force loop follows the
    depth along the press; the robot splits the force about the captured cloud's
    normal, :func:`friction_model.haptics.split_on_surface`).

    Raises
    ------
    InputError
        Bad points, a path shorter than 1 cm or longer than ``max_length``, or a
        path that misses the object (less than ``min_on_object`` of it within
        1 cm of the surface, its ends not on the same face, or, with a press
        direction, a surface tilted more than :data:`MAX_PRESS_TILT` deg from it:
        the message names where and by how much).
    """
    obj = load_object(obj)
    T = obj.world_from_object() if world_from_object is None else check_pose(world_from_object)
    p0 = check_vector(start, "start", 3)
    p1 = check_vector(end, "end", 3)
    length = float(np.linalg.norm(p1 - p0))
    if length < 0.01 or length > max_length:
        raise InputError(f"stroke: length {length:.3f} m is outside [0.01, {max_length:g}] m",
                         field="start", code="range")
    k = max(int(length / _STEP) + 1, 5)
    line = p0 + np.linspace(0, 1, k)[:, None] * (p1 - p0)
    sd, _ = signed_distance(obj, line, world_from_object=T)
    near = np.abs(sd) <= 0.01
    ends = signed_distance(obj, np.stack([p0, p1]), world_from_object=T)[0]
    if near.mean() < min_on_object or np.any(np.abs(ends) > 0.01):
        raise InputError(
            f"stroke misses the object {obj.name!r}: only {100 * near.mean():.0f}% of the path "
            f"lies within 1 cm of its surface (ends {np.abs(ends).max() * 1000:.0f} mm away)",
            field="start", code="range")
    # the ends lie on the surface; the line between them may dip under a raised band
    n_ends = surface_normal(obj, np.stack([p0, p1]), world_from_object=T)
    if press_direction is None:
        if n_ends[0] @ n_ends[1] < math.cos(math.radians(30)):
            raise InputError(f"stroke on {obj.name!r} is not on one face: the surface normals "
                             f"at its ends differ by more than 30 degrees", field="start",
                             code="range")
        normal = n_ends.sum(axis=0)
        normal /= np.linalg.norm(normal)
        limit = 30.0
    else:
        normal = -check_vector(press_direction, "press_direction", 3)
        normal /= np.linalg.norm(normal)
        tilt = np.degrees(np.arccos(np.clip(n_ends @ normal, -1.0, 1.0)))
        if tilt.max() > MAX_PRESS_TILT:
            which = "start" if tilt[0] >= tilt[1] else "end"
            raise InputError(f"stroke on {obj.name!r}: the surface at its {which} is tilted "
                             f"{tilt.max():.0f} deg from the press direction; a finger "
                             f"pressing along it follows at most {MAX_PRESS_TILT:g} deg "
                             f"(press along the face's normal there, or shorten the stroke)",
                             field=which, code="range")
        limit = MAX_PRESS_TILT
    if abs(normal @ (p1 - p0)) / length > 0.2:
        raise InputError("stroke: the path runs into the surface, not along it",
                         field="end", code="range")
    t, part = raycast(obj, line + 0.02 * normal, np.broadcast_to(-normal, line.shape),
                      world_from_object=T)
    on = np.isfinite(t) & (np.abs(t - 0.02) <= 0.01)
    pts = line + (0.02 - np.where(on, t, 0.02))[:, None] * normal
    # edges of small steps (a band's rim) have slanted normals: allow a few
    facing = surface_normal(obj, pts[on], world_from_object=T) @ normal
    if on.sum() == 0 or np.mean(facing >= math.cos(math.radians(limit))) < 0.6:
        raise InputError(f"stroke on {obj.name!r} is not on one face: the surface normal turns "
                         f"by more than {limit:g} degrees along it", field="start",
                         code="range")
    return StrokeCheck(normal, pts, np.where(on, part, -1), float(on.mean()))


def check_file_stroke(obj: ObjectSpec | str, world_from_object=None) -> StrokeCheck | None:
    """Return the StrokeCheck of the object file's own ``stroke`` (None without one).

    Raises
    ------
    InputError
        ``field="stroke"``: the file's stroke misses the object, leaves one face or
        runs into it (the message of :func:`check_stroke`, prefixed with the field).
    """
    obj = load_object(obj)
    if obj.stroke is None:
        return None
    T = obj.world_from_object() if world_from_object is None else check_pose(world_from_object)
    world = obj.stroke @ T[:3, :3].T + T[:3, 3]
    try:
        return check_stroke(obj, world[0], world[1], T)
    except InputError as exc:
        raise InputError(f"stroke: the object file's stroke {obj.stroke.round(4).tolist()} "
                         f"(object frame, m) is unusable: {exc}", field="stroke",
                         code=exc.code or "range") from None


def hand_press_direction(obj: ObjectSpec | str, start, end, world_from_object=None
                         ) -> np.ndarray:
    """Return the (3,) unit direction a person placing the stroke ``start -> end`` by hand
    presses along: into the face under it (:func:`check_stroke`'s normal, negated).

    For the experimenter's hand-placed strokes only (the paper's protocol, and the
    reference strokes of the studies): it reads the object model, so a robot's own
    strokes take their press direction from what it planned on the cloud instead.
    """
    return -check_stroke(obj, start, end, world_from_object).normal


def hand_placed_stroke(obj: ObjectSpec | str, world_from_object=None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(start, end, press_direction)``: :func:`choose_stroke`'s stroke and the
    direction a person placing it presses (:func:`hand_press_direction`), ready for
    ``robot.explore(start, end, press_direction=press)``. Experimenter's use only."""
    obj = load_object(obj)
    T = obj.world_from_object() if world_from_object is None else check_pose(world_from_object)
    start, end = choose_stroke(obj, T)
    return start, end, hand_press_direction(obj, start, end, T)
