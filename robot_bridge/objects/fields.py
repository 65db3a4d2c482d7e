"""Optional fields of an object file: a part's texture image and the object's own stroke."""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError

__all__ = ["texture_path", "object_stroke"]


def texture_path(pd: dict, pw: str, i: int, files) -> str | None:
    """Return the absolute path of a part's ``texture`` image, checked to load."""
    name = pd.get("texture")
    if name is None:
        return None
    field = f"parts[{i}].texture"
    if not isinstance(name, str) or not name:
        raise InputError(f"{pw}: 'texture' must be an image file name", field=field,
                         code="format")
    path = (files.base / name).resolve()
    if not path.is_file():
        raise InputError(f"{pw}: texture {name} not found (looked for {path})", field=field,
                         code="missing")
    from matplotlib.image import imread

    try:
        img = imread(str(path))
    except Exception as exc:  # PIL raises many types (and its DecompressionBombError)
        raise InputError(f"{pw}: texture {name} is not a readable PNG/JPEG image ({exc})",
                         field=field, code="format") from None
    if img.ndim < 2 or min(img.shape[:2]) < 1:
        raise InputError(f"{pw}: texture {name} is empty", field=field, code="empty")
    return str(path)


def object_stroke(data: dict, where: str) -> np.ndarray | None:
    """Return the file's ``stroke`` as ``(2, 3)`` start/end in the object frame (m), or None."""
    stroke = None
    if data.get("stroke") is not None:
        sd = data["stroke"]
        try:
            stroke = np.array([sd["start"], sd["end"]], dtype=np.float64).reshape(2, 3)
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}: 'stroke' must be {{'start': [x, y, z], 'end': "
                             f"[x, y, z]}} in the object frame (m)", field="stroke",
                             code="format") from None
        if not np.isfinite(stroke).all() or not 0.01 <= np.linalg.norm(
                stroke[1] - stroke[0]) <= 0.3:
            raise InputError(f"{where}: 'stroke' must be 0.01-0.3 m long with finite ends",
                             field="stroke", code="range")
    return stroke
