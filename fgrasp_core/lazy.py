"""Package exports that load on first use (PEP 562), so ``import pkg`` stays cheap.

A package's ``__init__`` names where each public name lives::

    _WHERE = {"FrictionMesh": ".friction_mesh", "reconstruct": ".reconstruct"}
    __all__ = list(_WHERE)
    __getattr__, __dir__ = lazy_exports(__name__, _WHERE)

``from pkg import X``, ``pkg.X``, ``pkg.submodule``, ``dir(pkg)`` and ``__all__`` work as
with eager imports, but the module defining ``X`` (and its numpy, scipy, trimesh) is
imported only when ``X`` is first asked for. Nothing here imports more than the standard
library: the ``fgrasp`` command line builds its parsers from packages that use it.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable, Mapping

__all__ = ["lazy_exports"]


class _LazyPackage(types.ModuleType):
    """A package module whose exports win over same-named submodules.

    When the import system loads ``meshing.reconstruct`` it binds the *module* to the
    package's ``reconstruct`` attribute; with an eager ``from .reconstruct import
    reconstruct`` the function then replaced it. This does the same replacement lazily.
    """

    def __setattr__(self, name: str, value) -> None:
        exports = self.__dict__.get("_lazy_where", {})
        if (name in exports and isinstance(value, types.ModuleType)
                and value.__name__ == f"{self.__name__}.{name}"):
            value = getattr(value, name, value)
        super().__setattr__(name, value)


def lazy_exports(package: str, where: Mapping[str, str]
                 ) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """Return the ``(__getattr__, __dir__)`` pair of a package with lazy exports.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    where : mapping of str to str
        Exported name -> the (relative) module that defines it, e.g. ``".checks"``.

    Returns
    -------
    (callable, callable)
        Module-level ``__getattr__(name)`` (imports the defining module on first use
        and caches the value on the package; falls back to a submodule of that name;
        raises AttributeError otherwise) and ``__dir__()``.
    """
    module = sys.modules[package]
    where = dict(where)
    module.__dict__["_lazy_where"] = where
    module.__class__ = _LazyPackage

    def __getattr__(name: str):
        target = where.get(name)
        if target is not None:
            value = getattr(importlib.import_module(target, package), name)
            setattr(module, name, value)
            return value
        if not name.startswith("__"):
            full = f"{package}.{name}"
            try:  # eager imports bound every submodule; keep ``pkg.submodule`` working
                return importlib.import_module(full)
            except ModuleNotFoundError as exc:
                if exc.name != full:
                    raise
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(module.__dict__) | set(where))

    return __getattr__, __dir__
