"""The base of every parameter object: a field that carries its value's reason, and the
table of them.

Each group of tuned values in the packages (:mod:`friction_model.params`,
:mod:`meshing.params`, :mod:`grasp_service.params`) is a frozen dataclass whose fields
are made with :func:`param`: the value, why it has that value (``why``) and where it
was chosen (``chosen``). :func:`describe_groups` turns instances into the rows of
``docs/parameters.md``.
"""

from __future__ import annotations

import inspect
from dataclasses import field, fields

__all__ = ["CHOSEN", "param", "describe_groups"]

#: Where a value was chosen (the ``chosen`` of :func:`param`).
CHOSEN = ("library", "physics", "tuned")


def param(value, why: str, chosen: str = "library"):
    """Return a dataclass field with default ``value`` and, in its metadata, ``why`` it has
    that value and where it was ``chosen`` (``"library"``, ``"physics"`` or ``"tuned"``)."""
    if chosen not in CHOSEN:
        raise ValueError(f"chosen: expected one of {CHOSEN}, got {chosen!r}")
    return field(default=value, metadata={"why": why, "chosen": chosen})


def _docstring_attributes(cls) -> dict:
    """Return ``{name: text}`` of the numpydoc ``Attributes`` section of ``cls``."""
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    out: dict = {}
    try:
        start = lines.index("Attributes") + 2
    except ValueError:
        return out
    names: list = []
    for line in lines[start:]:
        if line and not line.startswith(" "):
            if set(line) == {"-"}:
                break
            names = [n.strip() for n in line.split(":")[0].split(",")]
            for n in names:
                out[n] = ""
        elif names:
            for n in names:
                out[n] = (out[n] + " " + line.strip()).strip()
    return out


def describe_groups(named: dict) -> list[dict]:
    """Return one ``{"group", "name", "value", "why", "chosen"}`` per field of each
    parameter instance in ``named`` (``{group name: instance}``).

    A field made with :func:`param` carries its ``why`` and ``chosen``; a plain
    dataclass field (:class:`friction_model.gmm.GMMRegularization`) takes its
    ``why`` from the class docstring's ``Attributes`` section.
    """
    out = []
    for gname, inst in named.items():
        documented = _docstring_attributes(type(inst))
        for f in fields(inst):
            why = f.metadata.get("why") or documented.get(f.name) or (
                f"see the class docstring of {type(inst).__name__}")
            out.append({"group": gname, "name": f.name, "value": getattr(inst, f.name),
                        "why": why, "chosen": f.metadata.get("chosen", "library")})
    return out
