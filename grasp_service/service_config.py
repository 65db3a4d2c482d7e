"""How one replica of the service runs: its settings, its id, its keys, its endpoints.

Kept apart from :mod:`grasp_service.service` so a command line or a test can build
and check a configuration without the service's threads and pools.
"""

from __future__ import annotations

import os
import re
import socket
import uuid
from dataclasses import dataclass, field

from fgrasp_core.checks import InputError
from fgrasp_core.zenoh import default_endpoint

from .schema import Limits

__all__ = ["ServiceConfig", "replica_listen", "replica_key", "default_replica_id"]

_REPLICA_RE = re.compile(r"[^A-Za-z0-9_.-]+")


def default_replica_id() -> str:
    """Return ``<host>-<pid>-<4 hex>``, usable as one key chunk."""
    host = _REPLICA_RE.sub("-", socket.gethostname())[:32] or "host"
    return f"{host}-{os.getpid()}-{uuid.uuid4().hex[:4]}"


def replica_key(prefix: str, replica: str, op: str = "") -> str:
    """Return ``<prefix>/replica/<replica>[/<op>]``."""
    return f"{prefix}/replica/{replica}" + (f"/{op}" if op else "")


@dataclass(frozen=True)
class ServiceConfig:
    """How one replica runs.

    Attributes
    ----------
    prefix : str
        Key-expression prefix of every queryable (no wildcards).
    listen, connect : tuple of str
        Zenoh endpoints; ``None`` keeps what ``zenoh_config`` says (or the
        embedded default: listen on ``$FGRASP_ENDPOINT``, else ``tcp/127.0.0.1:7447``).
    zenoh_config : str, optional
        Path of a zenoh JSON5 config, used unchanged apart from explicit
        ``listen`` / ``connect``.
    workers : int
        Worker processes for CPU-bound requests.
    queue : int, optional
        Requests that may wait for a worker; default ``2 * workers``. Past
        ``workers + queue`` in flight the answer is ``busy``.
    data_dir : str
        Where ``objects/<id>.ply`` are kept.
    replica_id : str, optional
        Default :func:`default_replica_id`.
    limits : Limits
    threads_per_worker : int, optional
        Threads one worker may use (BLAS, the planner's hull pool); default
        ``max(1, cpu_count // workers)``, so the workers together fill the
        cores without oversubscribing them. Use 1 to run one replica per core.
    zenoh_overrides : tuple of (str, str)
        ``(path, JSON5 value)`` pairs set on the zenoh config last, e.g.
        ``(("timestamping/enabled", "true"),)`` (the ROS 2 bridge needs it).
    """

    prefix: str = "fgrasp/default"
    listen: tuple[str, ...] | None = None
    connect: tuple[str, ...] | None = None
    zenoh_config: str | None = None
    workers: int = 2
    queue: int | None = None
    data_dir: str = "fgrasp-data"
    replica_id: str | None = None
    limits: Limits = field(default_factory=Limits)
    threads_per_worker: int | None = None
    zenoh_overrides: tuple[tuple[str, str], ...] = ()

    def __post_init__(self):
        p = self.prefix.strip("/")
        if not p or any(c in p for c in "*$?#") or "//" in p:
            raise InputError(f"prefix: {self.prefix!r} must be a key expression without "
                             f"wildcards", field="prefix", code="format")
        object.__setattr__(self, "prefix", p)
        if not isinstance(self.workers, int) or self.workers < 1:
            raise InputError(f"workers: must be >= 1, got {self.workers!r}", field="workers",
                             code="range")
        if self.threads_per_worker is not None and (
                not isinstance(self.threads_per_worker, int) or self.threads_per_worker < 1):
            raise InputError(f"threads_per_worker: must be >= 1, got "
                             f"{self.threads_per_worker!r}", field="threads", code="range")
        if self.queue is not None and self.queue < 0:
            raise InputError(f"queue: must be >= 0, got {self.queue!r}", field="queue",
                             code="range")
        if self.replica_id is not None and not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}",
                                                            self.replica_id):
            raise InputError(f"replica_id: {self.replica_id!r} must be 1-64 letters, digits, "
                             f"'_', '.', '-'", field="replica_id", code="format")

    @property
    def threads(self) -> int:
        if self.threads_per_worker is not None:
            return self.threads_per_worker
        return max(1, (os.cpu_count() or 1) // self.workers)

    @property
    def capacity(self) -> int:
        return self.workers + (2 * self.workers if self.queue is None else self.queue)


def replica_listen(config: ServiceConfig) -> list[str] | None:
    """Return the endpoints a replica listens on: ``config.listen``; without it and
    without a zenoh config file, :func:`~fgrasp_core.zenoh.default_endpoint`
    (``$FGRASP_ENDPOINT``, else ``tcp/127.0.0.1:7447``); None keeps the file's."""
    if config.listen is None and not config.zenoh_config:
        return [default_endpoint()]
    return None if config.listen is None else list(config.listen)
