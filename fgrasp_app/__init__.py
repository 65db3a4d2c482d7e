"""fgrasp_app: the ``fgrasp`` command line, assembled from each package's command definitions,
and what needs every package at once: the experiments (:mod:`fgrasp_app.experiment`) and
the demo (:mod:`fgrasp_app.demo`).

The application layer at the right end of the import chain (fgrasp_core <- friction_model
<- meshing <- grasp_service <- robot_bridge <- fgrasp_app): no package imports it. Names
load lazily, so ``import fgrasp_app`` loads no command module.
"""

from fgrasp_core.lazy import lazy_exports

_WHERE = {"main": ".cli", "build_parser": ".cli", "flag_for_field": ".cli",
          "LIBRARY_FIELD_FLAGS": ".cli", "COMMAND_MODULES": ".cli",
          "CommandDefinitionError": ".cli"}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
