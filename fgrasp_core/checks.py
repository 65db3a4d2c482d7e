"""Validation of arrays at the edges: shapes, finiteness, ranges.

Each ``check_*`` coerces one representation to float64 (or bool / int) and
raises :class:`InputError` naming what it expected and what it got, e.g.
``points: expected (n, 3) array, got (5, 2)``. The inside of the library trusts
what these return.
"""

from __future__ import annotations

import numpy as np

from .errors import MAX_MESSAGE_CHARS, InputError, clip
from .tolerances import ROTATION_TOLERANCE

__all__ = [
    "InputError",
    "clip",
    "MAX_MESSAGE_CHARS",
    "check_array",
    "check_points",
    "check_colors",
    "check_vector",
    "check_pose",
    "check_friction",
    "check_positive",
]


def _shape_text(shape: tuple[int | None, ...]) -> str:
    parts = ["n" if s is None else str(s) for s in shape]
    return "(" + ", ".join(parts) + (",)" if len(parts) == 1 else ")")


def check_array(
    value,
    name: str,
    shape: tuple[int | None, ...],
    *,
    dtype=np.float64,
    finite: bool = True,
    allow_empty: bool = False,
) -> np.ndarray:
    """Return ``value`` as a contiguous array of ``dtype`` with ``shape``.

    Parameters
    ----------
    value : array_like
    name : str
        Used in error messages.
    shape : tuple of int or None
        Expected shape; ``None`` matches any length.
    finite : bool
        Reject NaN and infinite entries (float arrays only).
    allow_empty : bool
        Accept a zero length along the first axis.
    """
    try:
        arr = np.ascontiguousarray(value, dtype=dtype)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{name}: cannot read as {np.dtype(dtype).name} array ({exc})",
                         field=name, code="format") from None
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
    ):
        raise InputError(
            f"{name}: expected {_shape_text(shape)} array, got {tuple(arr.shape)}",
            field=name, code="shape",
        )
    if not allow_empty and arr.ndim > 0 and arr.shape[0] == 0:
        raise InputError(f"{name}: is empty", field=name, code="empty")
    if finite and arr.dtype.kind == "f" and arr.size and not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).reshape(arr.shape[0], -1).any(axis=1).sum())
        raise InputError(f"{name}: {bad} entries are NaN or infinite", field=name, code="nan")
    return arr


def check_points(value, name: str = "points", *, allow_empty: bool = False) -> np.ndarray:
    """Return ``(n, 3)`` float64 points in metres."""
    return check_array(value, name, (None, 3), allow_empty=allow_empty)


def check_colors(value, name: str = "rgb", n: int | None = None) -> np.ndarray:
    """Return ``(n, 3)`` float64 colours in [0, 1].

    Colours given as 0-255 numbers are refused with a message saying so,
    rather than silently rescaled.
    """
    arr = check_array(value, name, (n, 3), allow_empty=True)
    if arr.size and arr.max() > 1.0 + 1e-9:
        if arr.max() <= 255.0 and arr.min() >= 0.0:
            raise InputError(
                f"{name}: colours must be floats in [0, 1]; these look like 0-255 values "
                f"(max {arr.max():.1f}); divide by 255",
                field=name, code="units",
            )
        raise InputError(f"{name}: colours must lie in [0, 1], got range "
                         f"[{arr.min():.3g}, {arr.max():.3g}]", field=name, code="range")
    if arr.size and arr.min() < 0.0:
        raise InputError(f"{name}: colours must lie in [0, 1], min is {arr.min():.3g}",
                         field=name, code="range")
    return arr


def check_vector(value, name: str, n: int | None = None, *, allow_empty: bool = False,
                 dtype=np.float64, finite: bool = True) -> np.ndarray:
    """Return a 1-D array of length ``n`` (any length when ``None``)."""
    return check_array(value, name, (n,), dtype=dtype, allow_empty=allow_empty, finite=finite)


def check_friction(value, name: str = "mu", n: int | None = None) -> np.ndarray:
    """Return ``(n,)`` friction coefficients, finite and >= 0."""
    arr = check_vector(value, name, n, allow_empty=True)
    if arr.size and arr.min() < 0.0:
        raise InputError(f"{name}: friction coefficients must be >= 0, min is {arr.min():.3g}",
                         field=name, code="range")
    return arr


def check_positive(value, name: str) -> float:
    """Return ``value`` as a finite float > 0 (a length, a force, a scale)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}", field=name,
                         code="format") from None
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a finite number > 0, got {value!r}", field=name,
                         code="range")
    return v


def check_pose(value, name: str = "pose") -> np.ndarray:
    """Return a ``(4, 4)`` homogeneous rigid transform (rotation orthonormal, det +1)."""
    T = check_array(value, name, (4, 4))
    R = T[:3, :3]
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise InputError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}",
                         field=name, code="format")
    if not np.allclose(R @ R.T, np.eye(3), atol=ROTATION_TOLERANCE) or np.linalg.det(R) < 0:
        raise InputError(f"{name}: rotation part is not a proper rotation matrix",
                         field=name, code="format")
    return T
