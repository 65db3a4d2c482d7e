"""The pybullet world: scene, camera, Panda control, exploration, grasp trials, the backend.

Everything here imports pybullet lazily, inside functions, so importing the
package stays cheap.
"""

__all__ = ["PybulletBackend"]


def __getattr__(name):
    if name == "PybulletBackend":
        from .pybullet_backend import PybulletBackend
        return PybulletBackend
    raise AttributeError(name)
