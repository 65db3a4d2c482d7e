"""The bundled library of objects: where its files are, their names, loading one.

The fifteen multi-material objects modelled on the paper's are JSON files
beside this module (``README.md`` lists them). :func:`load_object` returns one
by name, or reads any object file (a path) or document (a dict) through
``parsing.py``.
"""

from __future__ import annotations

from pathlib import Path

from fgrasp_core.checks import InputError

from .parsing import parse_object
from .types import ObjectSpec

__all__ = ["object_dir", "list_objects", "load_object"]

_DIR = Path(__file__).resolve().parent


def object_dir() -> Path:
    """Return the folder holding the bundled object files."""
    return _DIR


def list_objects() -> list[str]:
    """Return the names of the bundled objects, sorted."""
    return sorted(p.stem for p in _DIR.glob("*.json"))


def load_object(name_or_path: str | Path | dict | ObjectSpec) -> ObjectSpec:
    """Return the object named ``name_or_path`` (a bundled name, a JSON path or a dict).

    Raises
    ------
    InputError
        Unknown name (the message lists the known ones), unreadable file, or a
        bad field in the file (the message names it).
    """
    if isinstance(name_or_path, ObjectSpec):
        return name_or_path
    if isinstance(name_or_path, dict):
        return parse_object(name_or_path, "")
    text = str(name_or_path)
    path = Path(text)
    if path.suffix != ".json" and "/" not in text:
        path = _DIR / f"{text}.json"
        if not path.exists():
            raise InputError(f"unknown object {text!r}; known objects: "
                             f"{', '.join(list_objects())}", field="object", code="missing")
    from fgrasp_core.jsonio import read_json

    return parse_object(read_json(path, "object"), str(path))
