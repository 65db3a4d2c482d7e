"""The pybullet world: scene, camera, Panda control, exploration, grasp trials, the backend.

Everything here imports pybullet lazily, inside functions, so importing the
package stays cheap.
"""

from fgrasp_core.lazy import lazy_exports

_WHERE = {"PybulletBackend": ".pybullet_backend"}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
