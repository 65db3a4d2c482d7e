"""Checks of an object file before any simulation: schema, files, scale, physics, contact.

:func:`validate_object` reads a file and returns every problem it finds, one
line each: the JSON against ``schema/object.schema.json`` (masses and
densities positive, friction in [0, 3], the fields each shape needs), the mesh
files (exist, load, not empty), then the loaded object (mesh scale plausible,
a mass for open meshes) and the contact between parts (a part farther than
``touch_tolerance`` from every other part floats, and is an error).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgrasp_core.checks import InputError, clip

from .geometry import primitive_sdf, sample_primitive
from .library import load_object
from .mesh_parts import read_mesh_file
from .types import ObjectSpec

__all__ = ["Problem", "Validation", "validate_object", "schema", "SCHEMA_PATH",
           "TOUCH_TOLERANCE"]

#: The JSON Schema of object files.
SCHEMA_PATH = Path(__file__).resolve().parent / "schema" / "object.schema.json"
#: A part farther than this (m) from every other part floats.
TOUCH_TOLERANCE = 0.002
_SAMPLE_AREA = 1e-6   # one touch-test sample per mm^2 of surface ...
_SAMPLES_MIN, _SAMPLES_MAX = 2000, 30000   # ... within these counts per part


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an object file.

    Attributes
    ----------
    field : str
        Where (``parts[1].mass``, ``mesh.file``, ``parts``).
    code : str
        ``schema``, ``file``, ``scale``, ``mesh``, ``range``, ``floating``, ...
    message : str
        One line a person can act on.
    """

    field: str
    code: str
    message: str

    def to_dict(self) -> dict:
        """Return the JSON-ready problem."""
        return {"field": self.field, "code": self.code, "message": self.message}


@dataclass(frozen=True, eq=False)
class Validation:
    """The result of :func:`validate_object`: the problems, and the object when it loaded."""

    path: str
    problems: tuple[Problem, ...]
    spec: ObjectSpec | None

    @property
    def ok(self) -> bool:
        """True when no problem was found."""
        return not self.problems

    def to_dict(self) -> dict:
        """Return ``{"file", "ok", "problems", "object"}`` (the object's summary or None)."""
        return {"file": self.path, "ok": self.ok,
                "problems": [p.to_dict() for p in self.problems],
                "object": self.spec.summary() if self.spec is not None and self.ok else None}


def schema() -> dict:
    """Return the object-file JSON Schema (draft 2020-12)."""
    return json.loads(SCHEMA_PATH.read_text())


def _field(path) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out or "(top level)"


def _schema_problems(data) -> list[Problem]:
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema())
    out = []
    for err in sorted(validator.iter_errors(data), key=lambda e: list(map(str, e.path))):
        where = clip(_field(err.absolute_path), 200)
        if err.validator == "oneOf" and not err.absolute_path:
            msg = "give either 'parts' or one 'mesh' with a 'materials' table, not both"
        elif err.validator == "anyOf" and {"mass", "density"} & set(
                map(str, sum((list(s.get("required", [])) for s in err.validator_value), []))):
            msg = "give 'mass' (kg) or 'density' (kg/m^3)"
        else:
            msg = clip(err.message, 300)
        out.append(Problem(where, "schema", f"{where}: {msg}"))
    return out


def _mesh_refs(data) -> list[tuple[str, dict]]:
    refs = []
    if isinstance(data.get("mesh"), dict):
        refs.append(("mesh", data["mesh"]))
    for i, part in enumerate(data.get("parts") or []):
        if not isinstance(part, dict):
            continue
        for j, shp in enumerate(part.get("shapes") or []):
            if isinstance(shp, dict) and shp.get("type") == "mesh":
                refs.append((f"parts[{i}].shapes[{j}]", shp))
    return refs


def _file_problems(data, base: Path) -> list[Problem]:
    out = []
    for where, d in _mesh_refs(data):
        f = d.get("file")
        if not isinstance(f, str) or not f:
            continue  # the schema reports it
        try:
            read_mesh_file(base / f, f"{where}.file")
        except InputError as exc:
            out.append(Problem(exc.field or f"{where}.file", exc.code or "file", str(exc)))
    return out


def _touch_problems(spec: ObjectSpec, tol: float) -> list[Problem]:
    """Return a problem for each part farther than ``tol`` from every other part."""
    if len(spec.parts) < 2:
        return []
    rng = np.random.default_rng(0)
    samples = []
    for part in spec.parts:
        area = sum(p.area for p in part.primitives)
        n = int(np.clip(area / _SAMPLE_AREA, _SAMPLES_MIN, _SAMPLES_MAX))
        pts = []
        for p in part.primitives:
            k = max(1, int(round(n * p.area / area)))
            pts.append(sample_primitive(p, k, rng)[0])
        samples.append(np.concatenate(pts))

    def gap(pts, part) -> float:
        d = []
        for p in part.primitives:
            sd = primitive_sdf(p, pts)
            # a material's share of a mesh is a surface: its distance, whatever the side
            d.append(np.abs(sd) if p.kind == "mesh" and p.mesh.whole is not None
                     else np.maximum(sd, 0.0))
        return float(np.min(d))

    out = []
    for i, part in enumerate(spec.parts):
        gaps = {j: gap(samples[i], other) for j, other in enumerate(spec.parts) if j != i}
        j = min(gaps, key=gaps.get)
        if gaps[j] > tol:
            out.append(Problem(
                f"parts[{i}]", "floating",
                f"parts[{i}] ({part.name}): floats {gaps[j] * 1000:.1f} mm from every other "
                f"part (nearest: {spec.parts[j].name}); parts must touch (within "
                f"{tol * 1000:g} mm)"))
    return out


def validate_object(path: str | Path, *, touch_tolerance: float = TOUCH_TOLERANCE
                    ) -> Validation:
    """Return the Validation of the object file ``path``: every problem found, one line each.

    Nothing is simulated. The checks, in order (a stage runs when the ones
    before found nothing): the JSON (read within bounds: size, nesting, no NaN
    or Infinity) and its schema; the mesh files (exist, load, have faces);
    loading (ranges, mesh scale, units, a mass where a mesh has no volume, a
    material with no faces); parts touching; the file's own stroke lying on the
    object.
    """
    from fgrasp_core.jsonio import read_json

    p = Path(path)
    if not math.isfinite(touch_tolerance) or touch_tolerance < 0:
        raise InputError(f"touch_tolerance: must be >= 0 m, got {touch_tolerance!r}",
                         field="touch_tolerance", code="range")
    try:
        data = read_json(p, "file")
    except InputError as exc:
        code = "file" if exc.code == "missing" else exc.code
        return Validation(str(p), (Problem(exc.field or "file", code, str(exc)),), None)
    problems = _schema_problems(data)
    if not problems:
        problems = _file_problems(data, p.resolve().parent)
    if problems:
        return Validation(str(p), tuple(problems), None)
    try:
        spec = load_object(str(p) if p.suffix == ".json" or "/" in str(p) else f"./{p}")
    except InputError as exc:
        return Validation(str(p), (Problem(exc.field or "object", exc.code or "load",
                                           str(exc)),), None)
    problems = _touch_problems(spec, touch_tolerance)
    if spec.stroke is not None:
        from .strokes import check_file_stroke

        try:
            check_file_stroke(spec)
        except InputError as exc:
            problems.append(Problem("stroke", exc.code or "range", str(exc)))
    return Validation(str(p), tuple(problems), spec)
