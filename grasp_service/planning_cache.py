"""Planning structures built once per mesh and reused: an LRU keyed by the mesh's content.

Planning on a mesh needs, besides the faces themselves, an embree scene for the
antipodal rays (trimesh builds it on the first ray query and keeps it with the
``Trimesh``), the per-face areas, normals and triangles (cached on the
``Trimesh`` too) and an FCL bounding-volume hierarchy of the object for the
hand's collision checks. For a 38k-face mesh these take ~0.3 s, more than the
sampling and scoring of 1000 candidates. :class:`PlanningCache` keeps them for
the meshes planned on most recently, keyed by a hash of the vertex and face
arrays (the friction on the faces is not part of the key: planning the same
mesh with ``uniform``, ``estimated`` and ``lcb`` friction, or a mesh sent again
in the next request, finds them built).

The cache is bounded by entries and by faces: :data:`DEFAULT_MAX_ENTRIES`
meshes and :data:`DEFAULT_MAX_FACES` faces in all, about 0.5 KB per face
(embree scene, FCL tree, trimesh's arrays), so ~250 MB at most. The least
recently used mesh goes first. One cache per process (:data:`PLANNING_CACHE`,
used by :func:`grasp_service.planner.plan`); each service worker process has its
own.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .gripper import GripperCollisionChecker, PandaHand

__all__ = ["PlanningStructures", "PlanningCache", "PLANNING_CACHE", "mesh_key",
           "DEFAULT_MAX_ENTRIES", "DEFAULT_MAX_FACES"]

#: Meshes kept at most.
DEFAULT_MAX_ENTRIES = 16
#: Faces kept at most over all entries (~0.5 KB each).
DEFAULT_MAX_FACES = 500_000


def mesh_key(vertices: np.ndarray, faces: np.ndarray) -> str:
    """Return the content hash (BLAKE2b, 16 bytes, hex) of a mesh's geometry."""
    h = hashlib.blake2b(digest_size=16)
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    h.update(np.array(v.shape + f.shape, dtype=np.int64).tobytes())
    h.update(v.tobytes())
    h.update(f.tobytes())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class PlanningStructures:
    """What planning on one mesh geometry needs beyond the friction.

    Attributes
    ----------
    key : str
        :func:`mesh_key` of the geometry.
    mesh : trimesh.Trimesh
        The geometry, with its embree scene and face arrays built.
    checker : GripperCollisionChecker
        The object's FCL tree and the hand's boxes.
    """

    key: str
    mesh: object
    checker: GripperCollisionChecker

    @property
    def n_faces(self) -> int:
        return len(self.mesh.faces)


def build_structures(tm, hand: PandaHand, key: str | None = None) -> PlanningStructures:
    """Return the planning structures of ``tm`` (a ``trimesh.Trimesh``), built now."""
    key = key or mesh_key(tm.vertices, tm.faces)
    # touch what the sampler uses, so a cached entry is complete
    _ = tm.area_faces, tm.face_normals, tm.triangles
    tm.ray.intersects_id(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))  # builds embree scene
    return PlanningStructures(key, tm, GripperCollisionChecker(tm.vertices, tm.faces, hand))


class PlanningCache:
    """An LRU of :class:`PlanningStructures`, bounded by entries and total faces.

    Parameters
    ----------
    max_entries : int
        Meshes kept at most (>= 1).
    max_faces : int
        Total faces kept at most; a mesh larger than this on its own is built
        and returned but not kept.

    Thread-safe; ``hits`` and ``misses`` count lookups.
    """

    def __init__(self, max_entries: int = DEFAULT_MAX_ENTRIES,
                 max_faces: int = DEFAULT_MAX_FACES):
        if max_entries < 1 or max_faces < 1:
            raise ValueError("PlanningCache: max_entries and max_faces must be >= 1")
        self.max_entries = int(max_entries)
        self.max_faces = int(max_faces)
        self._entries: OrderedDict[tuple, PlanningStructures] = OrderedDict()
        self._faces = 0
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def n_faces(self) -> int:
        """Faces held now."""
        return self._faces

    def get(self, tm, hand: PandaHand) -> PlanningStructures:
        """Return the structures of ``tm``'s geometry for ``hand``, built on a miss."""
        key = mesh_key(tm.vertices, tm.faces)
        with self._lock:
            entry = self._entries.get((key, hand))
            if entry is not None:
                self._entries.move_to_end((key, hand))
                self.hits += 1
                return entry
            self.misses += 1
        entry = build_structures(tm, hand, key)
        with self._lock:
            if (key, hand) not in self._entries and entry.n_faces <= self.max_faces:
                self._entries[(key, hand)] = entry
                self._faces += entry.n_faces
                while len(self._entries) > self.max_entries or self._faces > self.max_faces:
                    _, old = self._entries.popitem(last=False)
                    self._faces -= old.n_faces
        return entry

    def clear(self) -> None:
        """Drop every entry (the counters stay)."""
        with self._lock:
            self._entries.clear()
            self._faces = 0


#: The process's cache, used by :func:`grasp_service.planner.plan`.
PLANNING_CACHE = PlanningCache()
