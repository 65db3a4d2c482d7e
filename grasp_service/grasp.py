"""Grasp and friction-mode types, and their JSON forms.

A pose in Python is a 4x4 float64 ``world_from_gripper`` matrix; on the wire
it is ``{"position": [x, y, z], "orientation": [qx, qy, qz, qw]}`` (ROS order).
Gripper frame (Panda hand): +z approach (palm to fingertips), +y closing axis,
origin midway between the fingertip pads.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_pose

__all__ = [
    "FrictionMode",
    "Grasp",
    "pose_to_msg",
    "pose_from_msg",
    "grasps_to_dicts",
    "grasps_from_dicts",
]


@dataclass(frozen=True)
class FrictionMode:
    """How contact friction is taken from a FrictionMesh.

    ``uniform:<mu>`` one value everywhere; ``estimated`` each contact's face mu;
    ``lcb:<k>`` the lower confidence bound ``max(0, mu - k * sqrt(mu_var))``.
    """

    kind: str
    value: float = 0.0

    @classmethod
    def parse(cls, text: str | FrictionMode) -> FrictionMode:
        """Return the mode written as ``uniform:0.5``, ``estimated`` or ``lcb:2``."""
        if isinstance(text, FrictionMode):
            return text
        s = str(text).strip().lower()
        if s == "estimated":
            return cls("estimated")
        m = re.fullmatch(r"(uniform|lcb):([-+0-9.eE]+)", s)
        if not m:
            raise InputError(f"friction mode {text!r}: expected 'uniform:<mu>', 'estimated' "
                             f"or 'lcb:<k>'", field="friction", code="format")
        try:
            value = float(m.group(2))
        except ValueError:
            raise InputError(f"friction mode {text!r}: {m.group(2)!r} is not a number",
                             field="friction", code="format") from None
        if not math.isfinite(value) or value < 0:
            raise InputError(f"friction mode {text!r}: the value must be finite and >= 0",
                             field="friction", code="range")
        if m.group(1) == "uniform" and value > 10:
            raise InputError(f"friction mode {text!r}: mu above 10 is not a physical "
                             f"friction coefficient", field="friction", code="range")
        return cls(m.group(1), value)

    def __str__(self) -> str:
        return "estimated" if self.kind == "estimated" else f"{self.kind}:{self.value:g}"

    def contact_mu(self, mu: np.ndarray, mu_var: np.ndarray) -> np.ndarray:
        """Return the friction to plan with, given estimated ``mu`` and ``mu_var`` (any shape)."""
        if self.kind == "uniform":
            return np.full(np.shape(mu), self.value)
        if self.kind == "estimated":
            return np.asarray(mu, dtype=np.float64)
        return np.maximum(0.0, mu - self.value * np.sqrt(np.maximum(mu_var, 0.0)))


def pose_to_msg(world_from_gripper: np.ndarray) -> dict:
    """Return ``{"position": [x,y,z], "orientation": [qx,qy,qz,qw]}`` for a 4x4 pose."""
    from scipy.spatial.transform import Rotation  # scipy loads on first use, not at start-up

    q_xyzw = Rotation.from_matrix(world_from_gripper[:3, :3]).as_quat()
    if q_xyzw[3] < 0:  # one canonical sign, so equal poses give equal messages
        q_xyzw = -q_xyzw
    return {"position": [float(v) for v in world_from_gripper[:3, 3]],
            "orientation": [float(v) for v in q_xyzw]}


def pose_from_msg(msg: dict, field: str = "pose") -> np.ndarray:
    """Return the 4x4 pose of a ``{"position", "orientation" (xyzw)}`` message."""
    if not isinstance(msg, dict) or "position" not in msg or "orientation" not in msg:
        raise InputError(f"{field}: expected {{'position': [x,y,z], 'orientation': "
                         f"[qx,qy,qz,qw]}}", field=field, code="format")
    p = check_array(msg["position"], f"{field}.position", (3,))
    q_xyzw = check_array(msg["orientation"], f"{field}.orientation", (4,))
    norm = np.linalg.norm(q_xyzw)
    if abs(norm - 1.0) > 1e-3:
        raise InputError(f"{field}.orientation: quaternion (x, y, z, w) must have unit norm, "
                         f"got {norm:.4g}", field=f"{field}.orientation", code="range")
    T = np.eye(4)
    from scipy.spatial.transform import Rotation

    T[:3, :3] = Rotation.from_quat(q_xyzw / norm).as_matrix()
    T[:3, 3] = p
    return T


@dataclass(frozen=True, eq=False)
class Grasp:
    """One parallel-jaw grasp.

    Attributes
    ----------
    pose : (4, 4) float64
        ``world_from_gripper`` (Panda hand frame: +z approach, +y closing axis).
    width : float
        Finger opening at the contacts, metres.
    contacts : (2, 3) float64
        Contact points on the surface, metres.
    normals : (2, 3) float64
        Inward unit surface normals at the contacts.
    contact_mu : (2,) float64
        Friction used at each contact (after the friction mode).
    contact_mu_var : (2,) float64
        Estimated variance of the faces' friction at the contacts.
    quality : float
        Ferrari-Canny L1 epsilon (0 when not in force closure).
    friction_mode : str
        The mode the grasp was planned with.
    hold : float or None
        Hold margin (:mod:`grasp_service.hold`): the multiple of the object's
        weight the grip carries through the rotate-and-hold test with the
        mode's friction; ``>= 1`` is predicted to hold. None when not scored.
    p_hold : float or None
        Probability that ``hold >= 1`` with the estimated friction's
        uncertainty (:mod:`grasp_service.hold_probability`). None when not scored.
    """

    pose: np.ndarray
    width: float
    contacts: np.ndarray
    normals: np.ndarray
    contact_mu: np.ndarray
    contact_mu_var: np.ndarray
    quality: float
    friction_mode: str
    hold: float | None = None
    p_hold: float | None = None

    def to_dict(self) -> dict:
        """Return the JSON form used by ``fgrasp plan --json`` and the service."""
        scores = {k: float(v) for k, v in (("hold", self.hold), ("p_hold", self.p_hold))
                  if v is not None}
        return {
            "pose": pose_to_msg(self.pose),
            "width": float(self.width),
            "contacts": np.asarray(self.contacts, dtype=float).tolist(),
            "normals": np.asarray(self.normals, dtype=float).tolist(),
            "contact_mu": [float(v) for v in self.contact_mu],
            "contact_mu_var": [float(v) for v in self.contact_mu_var],
            "quality": float(self.quality),
            "friction_mode": str(self.friction_mode),
            **scores,
        }

    @classmethod
    def from_dict(cls, d: dict, field: str = "grasp") -> Grasp:
        """Return the Grasp of its JSON form, naming any bad field."""
        if not isinstance(d, dict):
            raise InputError(f"{field}: expected a JSON object", field=field, code="format")
        for key in ("pose", "width", "contacts", "normals"):
            if key not in d:
                raise InputError(f"{field}: missing '{key}'", field=f"{field}.{key}",
                                 code="missing")
        width = _number(d["width"], f"{field}.width")
        if not math.isfinite(width) or width < 0:
            raise InputError(f"{field}.width: must be finite and >= 0 m, got {width}",
                             field=f"{field}.width", code="range")
        return cls(
            pose=check_pose(pose_from_msg(d["pose"], f"{field}.pose"), f"{field}.pose"),
            width=width,
            contacts=check_array(d["contacts"], f"{field}.contacts", (2, 3)),
            normals=check_array(d["normals"], f"{field}.normals", (2, 3)),
            contact_mu=check_array(d.get("contact_mu", [0.0, 0.0]), f"{field}.contact_mu", (2,)),
            contact_mu_var=check_array(d.get("contact_mu_var", [0.0, 0.0]),
                                       f"{field}.contact_mu_var", (2,)),
            quality=_number(d.get("quality", 0.0), f"{field}.quality"),
            friction_mode=str(d.get("friction_mode", "")),
            hold=_score(d, "hold", field, 1e12),
            p_hold=_score(d, "p_hold", field, 1.0),
        )


def _score(d: dict, key: str, field: str, upper: float) -> float | None:
    """Return ``d[key]`` as a float in [0, upper], None when absent."""
    if d.get(key) is None:
        return None
    v = _number(d[key], f"{field}.{key}")
    if not math.isfinite(v) or not 0.0 <= v <= upper:
        raise InputError(f"{field}.{key}: must be finite and in [0, {upper:g}], got {v}",
                         field=f"{field}.{key}", code="range")
    return v


def _number(value, field: str) -> float:
    """Return a JSON number as float; anything else is an InputError naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{field}: expected a number, got {type(value).__name__}",
                         field=field, code="format")
    return float(value)


def grasps_to_dicts(grasps) -> list[dict]:
    """Return the JSON forms of a sequence of grasps."""
    return [g.to_dict() for g in grasps]


def grasps_from_dicts(items) -> list[Grasp]:
    """Return grasps from a JSON list (or ``{"grasps": [...]}`` document)."""
    if isinstance(items, dict):
        if "grasps" not in items:
            raise InputError("grasps: expected a list or {'grasps': [...]}", field="grasps",
                             code="format")
        items = items["grasps"]
    if not isinstance(items, list):
        raise InputError("grasps: expected a list", field="grasps", code="format")
    return [Grasp.from_dict(d, f"grasps[{i}]") for i, d in enumerate(items)]
