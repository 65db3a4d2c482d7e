"""Friction meshes stored on disk by id, under a data directory.

``<data_dir>/objects/<id>.ply``. Writes go to a temporary file in the same
directory, are flushed to disk and renamed over the target, so a crash leaves
either the old object or the new one, never half a file. Ids match
:data:`ID_PATTERN` (letters, digits, ``_ . -``, starting with a letter or digit,
at most 64 characters), so no id can name a path outside the directory, and
every id is also a valid zenoh key chunk.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from fgrasp_core.checks import InputError
from fgrasp_core.fileio import atomic_write

__all__ = ["ID_PATTERN", "ObjectInfo", "ObjectStore", "check_object_id"]

#: What an object id must look like.
ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
_ID_RE = re.compile(ID_PATTERN)
_SUFFIX = ".ply"


def check_object_id(object_id, field: str = "object_id") -> str:
    """Return ``object_id`` when it matches :data:`ID_PATTERN`; else raise InputError."""
    if not isinstance(object_id, str) or not _ID_RE.fullmatch(object_id):
        raise InputError(f"{field}: {object_id!r} is not a valid object id (1-64 characters of "
                         f"letters, digits, '_', '.', '-', starting with a letter or digit)",
                         field=field, code="format")
    return object_id


@dataclass(frozen=True)
class ObjectInfo:
    """What is stored under one id.

    Attributes
    ----------
    id : str
    n_faces, n_vertices : int
        From the PLY header.
    bytes : int
        File size.
    mtime : float
        Modification time, seconds since the epoch.
    """

    id: str
    n_faces: int
    n_vertices: int
    bytes: int
    mtime: float

    def to_dict(self) -> dict:
        return {"id": self.id, "n_faces": self.n_faces, "n_vertices": self.n_vertices,
                "bytes": self.bytes, "mtime": self.mtime}


def _header_counts(head: bytes, object_id: str) -> tuple[int, int]:
    """Return ``(faces, vertices)`` declared by a stored PLY's header (the shared validator)."""
    from fgrasp_core.ply import read_ply_header

    try:
        counts = read_ply_header(head, f"object {object_id!r}").counts()
    except InputError as exc:
        raise InputError(f"stored {exc}", field="object_id", code="format") from None
    return counts.get("face", 0), counts.get("vertex", 0)


class ObjectStore:
    """Friction meshes kept as PLY files under ``<data_dir>/objects``.

    Several processes may share one data directory: every write is a rename,
    so a reader sees a whole file or none.
    """

    def __init__(self, data_dir: str | os.PathLike):
        self.root = Path(data_dir).expanduser().resolve() / "objects"
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"data dir {data_dir}: cannot create ({exc.strerror})",
                             field="data_dir", code="missing") from None

    def path(self, object_id: str) -> Path:
        """Return the file of ``object_id`` (validated; inside the store by construction)."""
        p = self.root / (check_object_id(object_id) + _SUFFIX)
        if p.parent != self.root:  # belt and braces: the regex already forbids separators
            raise InputError(f"object_id: {object_id!r} leaves the store", field="object_id",
                             code="format")
        return p

    def exists(self, object_id: str) -> bool:
        return self.path(object_id).is_file()

    def put(self, object_id: str, ply: bytes, *, validate: bool = True) -> ObjectInfo:
        """Store the FrictionMesh PLY bytes under ``object_id`` atomically; return its info.

        Raises
        ------
        InputError
            Bad id, or (with ``validate``) bytes that are not a FrictionMesh PLY.
        """
        target = self.path(object_id)
        if validate:
            from meshing.friction_mesh import FrictionMesh

            FrictionMesh.from_ply(bytes(ply))
        atomic_write(target, ply)
        self._sync_dir()
        return self.info(object_id)

    def _sync_dir(self) -> None:
        try:
            dfd = os.open(self.root, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(dfd)
        except OSError:
            pass
        finally:
            os.close(dfd)

    def get_bytes(self, object_id: str) -> bytes:
        """Return the stored PLY bytes; InputError(code="not_found") when absent."""
        try:
            return self.path(object_id).read_bytes()
        except FileNotFoundError:
            raise InputError(f"object {object_id!r} is not stored", field="object_id",
                             code="not_found") from None

    def get(self, object_id: str):
        """Return the stored FrictionMesh."""
        from meshing.friction_mesh import FrictionMesh

        return FrictionMesh.from_ply(self.get_bytes(object_id))

    def stat_key(self, object_id: str) -> tuple[int, int]:
        """Return ``(mtime_ns, size)``: changes whenever the object is replaced."""
        try:
            st = self.path(object_id).stat()
        except FileNotFoundError:
            raise InputError(f"object {object_id!r} is not stored", field="object_id",
                             code="not_found") from None
        return st.st_mtime_ns, st.st_size

    def info(self, object_id: str) -> ObjectInfo:
        """Return what is stored under ``object_id``."""
        p = self.path(object_id)
        try:
            with open(p, "rb") as fh:
                head = fh.read(64 * 1024)
                st = os.fstat(fh.fileno())
        except FileNotFoundError:
            raise InputError(f"object {object_id!r} is not stored", field="object_id",
                             code="not_found") from None
        faces, vertices = _header_counts(head, object_id)
        return ObjectInfo(object_id, faces, vertices, st.st_size, st.st_mtime)

    def delete(self, object_id: str) -> bool:
        """Remove ``object_id``; return whether it was there."""
        try:
            self.path(object_id).unlink()
        except FileNotFoundError:
            return False
        self._sync_dir()
        return True

    def list(self) -> list[ObjectInfo]:
        """Return the infos of every stored object, sorted by id."""
        out = []
        for p in sorted(self.root.glob("*" + _SUFFIX)):
            oid = p.name[: -len(_SUFFIX)]
            if _ID_RE.fullmatch(oid):
                try:
                    out.append(self.info(oid))
                except InputError:
                    continue  # deleted between glob and open
        return out
