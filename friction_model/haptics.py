"""The haptic trace of one lateral-sliding stroke, and friction from it (Coulomb).

:func:`concatenate_traces` joins the strokes of an exploration into one trace,
so the model is refitted with all of them.

``mu = |f_t| / |f_n|`` (paper, eq. 7) is taken only where the normal force is
at least ``min_normal_force`` newtons: below that the finger is barely in
contact and the ratio is noise divided by almost nothing.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_points, check_vector
from fgrasp_core.fileio import atomic_write
from fgrasp_core.tolerances import NO_DIRECTION

from .params import ASSOCIATION

__all__ = ["HapticTrace", "plane_normal", "friction_samples", "read_trace",
           "concatenate_traces", "split_on_surface", "split_on_motion",
           "SURFACE_NORMAL_MIN_ANGLE", "SURFACE_NORMAL_MAX_ANGLE"]

#: Degrees between the cloud's normal at a contact and the press direction below
#: which the press split stands (the cloud cannot tell a smaller tilt from noise).
SURFACE_NORMAL_MIN_ANGLE = ASSOCIATION.surface_normal_min_angle
#: Degrees beyond which the cloud's normal is not believed (an edge, a stray point).
SURFACE_NORMAL_MAX_ANGLE = ASSOCIATION.surface_normal_max_angle
#: m of path under which a finger did not slide (its split is kept).
_MIN_MOTION = 1e-6
#: The optional (k, 3) fields of a trace, in the order of the constructor.
_OPTIONAL = ("force", "press", "tip_axis")


@dataclass(frozen=True, eq=False)
class HapticTrace:
    """Samples of one stroke, in the robot base frame.

    Attributes
    ----------
    contact_xyz : (k, 3) float64
        Contact points in metres (forward kinematics of the finger tip).
    f_tangential : (k,) float64
        Tangential force magnitude (or signed component) in newtons.
    f_normal : (k,) float64
        Normal force in newtons.
    t : (k,) float64
        Sample times in seconds.
    force : (k, 3) float64 or None
        The measured contact force on the finger (N, base frame) when the robot
        recorded it: :func:`split_on_motion` splits it again about the finger's
        direction of motion (what the association does by default),
        :func:`split_on_surface` about the captured cloud's normal at each contact.
    press : (k, 3) float64 or None
        The unit direction the finger was commanded to press along (into the
        surface, base frame) at each sample, when the robot recorded it.
    tip_axis : (k, 3) float64 or None
        Half of the fingertip's contact line at each sample (m, base frame): the
        finger can touch anywhere on ``contact_xyz +- s * tip_axis``, ``|s| <= 1``
        (the closed Panda fingertips form a 29 mm ridge along the closing axis).
        With ``force`` and ``press``, :func:`friction_model.contact.locate_contacts`
        finds where on it the captured surface was touched, and its normal there.
    """

    contact_xyz: np.ndarray
    f_tangential: np.ndarray
    f_normal: np.ndarray
    t: np.ndarray
    force: np.ndarray | None = None
    press: np.ndarray | None = None
    tip_axis: np.ndarray | None = None

    def __post_init__(self):
        xyz = check_points(self.contact_xyz, "contact_xyz", allow_empty=True)
        k = len(xyz)
        object.__setattr__(self, "contact_xyz", xyz)
        for name in ("f_tangential", "f_normal", "t"):
            object.__setattr__(self, name,
                               check_vector(getattr(self, name), name, k, allow_empty=True))
        for name in _OPTIONAL:
            if getattr(self, name) is not None:
                object.__setattr__(self, name, check_array(getattr(self, name), name, (k, 3),
                                                           allow_empty=True))
        if self.press is not None and len(self.press):
            norm = np.linalg.norm(self.press, axis=1)
            if np.any(np.abs(norm - 1.0) > 1e-3):
                raise InputError("press: each row must be a unit vector (the direction "
                                 "the finger pressed)", field="press", code="range")

    def __len__(self) -> int:
        return len(self.contact_xyz)

    def to_dict(self) -> dict:
        """Return the JSON-ready form ``{"contact_xyz": [[x,y,z],...], ...}``."""
        out = {"contact_xyz": self.contact_xyz.tolist(),
               "f_tangential": self.f_tangential.tolist(),
               "f_normal": self.f_normal.tolist(), "t": self.t.tolist()}
        for name in _OPTIONAL:
            if getattr(self, name) is not None:
                out[name] = getattr(self, name).tolist()
        return out

    def to_json(self, path=None) -> str:
        """Return the trace as JSON text (writing ``path`` when given)."""
        text = json.dumps(self.to_dict())
        if path is not None:
            atomic_write(path, text)
        return text

    @classmethod
    def from_dict(cls, data: dict, where: str = "trace") -> HapticTrace:
        """Build a trace from its JSON form, naming any missing or bad field."""
        if not isinstance(data, dict):
            raise InputError(f"{where}: expected a JSON object", field="trace", code="format")
        missing = [k for k in ("contact_xyz", "f_tangential", "f_normal", "t") if k not in data]
        if missing:
            raise InputError(f"{where}: missing field(s) {', '.join(missing)}",
                             field=missing[0], code="missing")
        try:
            return cls(data["contact_xyz"], data["f_tangential"], data["f_normal"], data["t"],
                       *(data.get(name) for name in _OPTIONAL))
        except InputError as exc:
            raise InputError(f"{where}: {exc}", field=exc.field, code=exc.code) from None



def plane_normal(points: np.ndarray, towards: np.ndarray) -> tuple[np.ndarray, float]:
    """Return the least-squares plane normal of ``points`` (k, 3) m, turned to the side of
    the unit vector ``towards`` (3,), and its cosine with it (>= 0)."""
    q = points - points.mean(axis=0)
    n = np.linalg.svd(q, full_matrices=False)[2][-1]
    c = float(n @ towards)
    if c < 0:
        n, c = -n, -c
    return n, c

def read_trace(source) -> HapticTrace:
    """Read a HapticTrace from a JSON file path, JSON text/bytes or a dict.

    The JSON is read by :func:`~fgrasp_core.jsonio.loads_bounded` (size,
    nesting, number and string lengths bounded; NaN, Infinity and overflowing
    numbers refused), so every malformed trace is an InputError naming the
    source and the field.
    """
    from fgrasp_core.jsonio import loads_bounded, read_json

    if isinstance(source, dict):
        return HapticTrace.from_dict(source)
    if isinstance(source, bytes | bytearray | memoryview):
        where = "trace"
        data = loads_bounded(source, where, field="trace")
    elif isinstance(source, str) and source.lstrip().startswith("{"):
        where = "trace"
        data = loads_bounded(source, where, field="trace")
    else:
        where = str(source)
        data = read_json(source, "trace")
    return HapticTrace.from_dict(data, where)


def concatenate_traces(traces) -> HapticTrace:
    """Return one trace holding every sample of ``traces``, in order, times increasing.

    Each trace's times are shifted to start one sample interval (its median
    spacing, 0.01 s for a single sample) after the previous trace's last time.
    A single HapticTrace is returned as it is.

    Raises
    ------
    InputError
        No trace, or an element that is not a HapticTrace.
    """
    if isinstance(traces, HapticTrace):
        return traces
    traces = list(traces)
    if not traces:
        raise InputError("traces: need at least one stroke", field="traces", code="empty")
    for i, tr in enumerate(traces):
        if not isinstance(tr, HapticTrace):
            raise InputError(f"traces[{i}]: expected a HapticTrace, got {type(tr).__name__}",
                             field="traces", code="format")
    ts, end = [], -math.inf
    for tr in traces:
        if len(tr) == 0:
            ts.append(tr.t)
            continue
        dt = float(np.median(np.diff(tr.t))) if len(tr) > 1 else 0.01
        dt = dt if dt > 0 else 0.01
        shift = 0.0 if not math.isfinite(end) else end + dt - float(tr.t[0])
        t = tr.t + shift
        ts.append(t)
        end = float(t[-1])
    # the optional fields survive when every trace has them
    extra = [np.concatenate([getattr(tr, name) for tr in traces])
             if all(getattr(tr, name) is not None for tr in traces) else None
             for name in _OPTIONAL]
    return HapticTrace(np.concatenate([tr.contact_xyz for tr in traces]),
                       np.concatenate([tr.f_tangential for tr in traces]),
                       np.concatenate([tr.f_normal for tr in traces]), np.concatenate(ts),
                       *extra)


def friction_samples(trace: HapticTrace, *, min_normal_force: float = ASSOCIATION.min_normal_force):
    """Return the Coulomb friction of each usable sample.

    Returns
    -------
    mu : (j,) float64
        ``|f_t| / |f_n|`` for the samples kept.
    keep : (k,) bool
        Which samples of the trace were kept (``|f_n| >= min_normal_force``).
    """
    if min_normal_force <= 0:
        raise InputError(f"min_normal_force must be > 0 N, got {min_normal_force}",
                         field="min_normal_force", code="range")
    fn = np.abs(trace.f_normal)
    keep = fn >= min_normal_force
    mu = np.abs(trace.f_tangential[keep]) / fn[keep]
    return mu, keep


def split_on_motion(trace: HapticTrace, *, window: float = ASSOCIATION.motion_window
                    ) -> HapticTrace:
    """Return ``trace`` with ``f_tangential`` / ``f_normal`` split about the finger's
    direction of motion instead of the press direction.

    Coulomb friction opposes the slip, and a fingertip kept on a face by the force
    loop slides along that face whatever its tilt: the direction ``v`` of the
    fingertip's motion (forward kinematics, ``contact_xyz`` over ``window`` m of path
    round each sample) lies in the contact plane, so ``f_t = |f . v|`` and ``f_n =
    |f - (f . v) v|`` for the measured force ``f``, with no surface normal needed.
    The press split reads a face tilted by ``a`` from the press (a side face pressed
    with the hand pitched, the rim on the face; a curved flank) as ``tan(atan(mu) +
    a)``; a flat pad square to a convex face moves square to the press, and both
    splits agree there.

    The path is cut where consecutive samples lie more than ``window`` apart (the
    strokes of a concatenated trace, the gap a hop leaves); a sample with no other
    within its stretch, or whose finger did not move, keeps its split, as do all when
    the trace has no ``force``.

    Parameters
    ----------
    trace : HapticTrace
    window : float
        m, > 0.

    Returns
    -------
    HapticTrace
        A new trace (the same one when nothing changes).
    """
    w = float(window) if isinstance(window, int | float | np.floating) \
        and not isinstance(window, bool) else math.nan
    if not (math.isfinite(w) and w > 0):
        raise InputError(f"motion_window must be a finite length > 0 m, got {window!r}",
                         field="motion_window", code="range")
    if trace.force is None or len(trace) < 2:
        return trace
    x = trace.contact_xyz
    step = np.linalg.norm(np.diff(x, axis=0), axis=1)
    # arc length within each stretch of the path, and each sample's stretch
    cut = np.r_[True, step > w]
    stretch = np.cumsum(cut) - 1
    s = np.r_[0.0, np.cumsum(np.where(cut[1:], 0.0, step))]
    start = np.flatnonzero(cut)
    end = np.r_[start[1:], len(x)] - 1
    first, last = start[stretch], end[stretch]
    # s rises within a stretch and jumps by 0 at a cut: search within the stretch only
    key = stretch * (s.max() + 10.0 * w + 1.0) + s
    lo = np.maximum(np.searchsorted(key, key - w / 2, side="left"), first)
    hi = np.minimum(np.searchsorted(key, key + w / 2, side="right") - 1, last)
    lone = hi <= lo
    hi = np.where(lone, np.minimum(np.arange(len(x)) + 1, last), hi)
    lo = np.where(lone, np.maximum(hi - 1, first), lo)
    v = x[hi] - x[lo]
    norm = np.linalg.norm(v, axis=1)
    moved = (hi > lo) & (norm > _MIN_MOTION)
    if not moved.any():
        return trace
    v = v / np.where(moved, norm, 1.0)[:, None]
    f = trace.force
    along = np.einsum("ij,ij->i", f, v)
    ft = np.where(moved, np.abs(along), trace.f_tangential)
    fn = np.where(moved, np.linalg.norm(f - along[:, None] * v, axis=1), trace.f_normal)
    return HapticTrace(trace.contact_xyz, ft, fn, trace.t, trace.force, trace.press,
                       trace.tip_axis)


def split_on_surface(trace: HapticTrace, xyz, press_direction, *,
                     max_distance: float = 0.01, radius: float = 0.008,
                     min_angle: float = SURFACE_NORMAL_MIN_ANGLE,
                     max_angle: float = SURFACE_NORMAL_MAX_ANGLE) -> HapticTrace:
    """Return ``trace`` with ``f_normal`` / ``f_tangential`` split about the captured
    surface's normal at each contact instead of the press direction.

    For a rounded fingertip on a curved face: the contact normal is the face's, not
    the press direction, and a 20-degree tilt turns 0.3 into 0.74 when the finger
    slides uphill. (A flat fingertip pad held square to the press, as the simulated
    Panda's, touches a convex face where its normal is the press direction: there the
    press split is the right one, and this split read a mug's band 2.2 for 0.9 where
    the press split read 1.01; the association therefore splits about the finger's
    motion instead, :func:`split_on_motion`, which needs no normal.)
    The normal at a contact
    is the plane fitted to the cloud points within ``radius`` of the cloud point
    nearest to it (what the camera saw, never the object model), turned to face
    ``-press_direction``. Samples keep the press split when the trace has no
    ``force``, no cloud point lies within ``max_distance``, the fitted normal is
    within ``min_angle`` deg of the press (noise) or beyond ``max_angle`` (an edge).

    Parameters
    ----------
    trace : HapticTrace
    xyz : (n, 3) float
        The captured cloud's points (m, base frame).
    press_direction : (3,) float
        The direction the finger pressed (into the surface).

    Returns
    -------
    HapticTrace
        A new trace (the same one when nothing changes).
    """
    from scipy.spatial import cKDTree

    if trace.force is None or len(trace) == 0:
        return trace
    pts = check_points(xyz, "xyz")
    press = check_vector(press_direction, "press_direction", 3)
    norm = float(np.linalg.norm(press))
    if norm < NO_DIRECTION:
        raise InputError("press_direction: must be non-zero", field="press_direction",
                         code="range")
    out_dir = -press / norm
    tree = cKDTree(pts)
    d, near = tree.query(trace.contact_xyz)
    fn = trace.f_normal.copy()
    ft = trace.f_tangential.copy()
    cos_min = np.cos(np.radians(min_angle))
    cos_max = np.cos(np.radians(max_angle))
    for i in np.flatnonzero(d <= max_distance):
        idx = tree.query_ball_point(pts[near[i]], radius)
        if len(idx) < 6:
            continue
        n, c = plane_normal(pts[idx], out_dir)
        if c > cos_min or c < cos_max:
            continue
        f = trace.force[i]
        fn[i] = float(f @ n)
        ft[i] = float(np.linalg.norm(f - fn[i] * n))
    if np.array_equal(fn, trace.f_normal):
        return trace
    return HapticTrace(trace.contact_xyz, ft, fn, trace.t, trace.force, trace.press,
                       trace.tip_axis)
