"""The zenoh query service: queryables, a bounded process pool, deadlines, replicas.

Queryables under ``<prefix>`` (see docs/service.md for every message):
``plan``, ``compare``, ``estimate``, ``mesh``, ``next_stroke``, ``hold``, ``grasp``
(cloud + stroke -> grasps in one request), ``health`` and ``objects/**``,
declared twice: on the shared keys ``<prefix>/<op>`` (so a plain zenoh ``get``
gets one answer from some replica) and on this replica's own keys
``<prefix>/replica/<id>/<op>`` (so a client can choose the replica). A
liveliness token ``<prefix>/replica/<id>`` announces the replica.

Zenoh runs each callback on one thread, so a callback only takes a slot and
hands the query on: decoding happens on a small intake thread pool, CPU work
(plan, compare, estimate, mesh, object put) in a pool of worker *processes*
(threads would share one core through the GIL; see ``worker_pool.py``). When
every slot is taken the answer is a ``busy`` error at once. Each request has a
deadline; past it the answer is a ``timeout`` error and the worker running it,
if any, is killed and replaced, so a request that never ends cannot keep a
worker. Workers die with the service, even on ``kill -9``. Every query is
answered exactly once and then dropped (finalised), whatever happens in the
worker, including its death.
"""

from __future__ import annotations

import json
import logging
import os
import re
import socket
import threading
import time
import uuid
from concurrent.futures import CancelledError, ThreadPoolExecutor
from dataclasses import dataclass, field

from fgrasp_core.checks import InputError, clip
from fgrasp_core.zenoh import default_endpoint, zenoh_config

from .schema import (
    VERSION,
    ErrorCode,
    Limits,
    ServiceError,
    check_blob_limits,
    deadline_seconds,
    decode_request,
    dumps,
    encoding_for,
)
from .service_worker import THREAD_ENV, jsonable, run_job, worker_init
from .store import ObjectStore, check_object_id
from .worker_pool import JobTimeout, WorkerDied, WorkerPool

__all__ = ["ServiceConfig", "GraspService", "OPS", "replica_listen", "replica_key",
           "default_replica_id"]

log = logging.getLogger("grasp_service.service")

#: Operations with a queryable each (``objects`` covers ``objects/**``).
OPS = ("plan", "compare", "estimate", "mesh", "next_stroke", "grasp", "hold", "health",
       "objects")
_HEAVY = ("plan", "compare", "estimate", "mesh", "next_stroke", "grasp", "hold")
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


# ---------------------------------------------------------------- service side

class _Pending:
    """One query to be answered exactly once, then dropped."""

    __slots__ = ("query", "key", "base", "op", "request_id", "t0", "done", "lock", "service")

    def __init__(self, service, query, key: str, base: str, op: str):
        self.service, self.query, self.key, self.base, self.op = service, query, key, base, op
        self.request_id: str | None = None
        self.t0 = time.perf_counter()
        self.done = False
        self.lock = threading.Lock()

    def ok(self, message: str, header: dict, data: bytes | None = None) -> None:
        header = {"version": VERSION, "replica": self.service.replica_id, **header}
        if self.request_id is not None:
            header["request_id"] = self.request_id
        with self.lock:
            if self.done:
                return
            self.done = True
            try:
                if data is None:
                    self.query.reply(self.key, dumps(header),
                                     encoding=encoding_for(message, version=header["version"]))
                else:
                    self.query.reply(self.key, data, attachment=dumps(header),
                                     encoding=encoding_for(message, "application/x-ply",
                                                           header["version"]))
                self.service._count(self.op, ok=True)
            except Exception as exc:
                log.error("%s: reply failed: %s", self.op, exc)
                self._err_locked(ServiceError(ErrorCode.INTERNAL, f"{self.op}: cannot send "
                                              f"the reply ({exc})"))
            finally:
                self._finish()

    def err(self, exc: ServiceError) -> None:
        with self.lock:
            if self.done:
                return
            self.done = True
            try:
                self._err_locked(exc)
            finally:
                self._finish()

    def _err_locked(self, exc: ServiceError) -> None:
        exc.request_id = self.request_id if exc.request_id is None else exc.request_id
        exc.replica = self.service.replica_id
        try:
            self.query.reply_err(dumps(exc.to_dict()), encoding=encoding_for("error"))
        except Exception as send_exc:
            log.error("%s: reply_err failed: %s", self.op, send_exc)
        self.service._count(self.op, ok=False)

    def _finish(self) -> None:
        try:
            self.query.drop()
        except Exception:  # already finalised
            pass


class GraspService:
    """One replica of the grasp service.

    ``GraspService(config).start()`` opens the zenoh session, starts the worker
    processes and declares the queryables and the liveliness token;
    :meth:`stop` undoes all of it. Also a context manager.
    """

    def __init__(self, config: ServiceConfig | None = None):
        self.config = config or ServiceConfig()
        self.replica_id = self.config.replica_id or default_replica_id()
        self.store = ObjectStore(self.config.data_dir)
        self.data_dir = str(self.store.root.parent)
        self.limits = self.config.limits
        self._session = None
        self._declared: list = []
        self._token = None
        self._pool: WorkerPool | None = None
        self._intake = ThreadPoolExecutor(4, thread_name_prefix="fgrasp-intake")
        self._slots = threading.BoundedSemaphore(self.config.capacity)
        self._light = threading.BoundedSemaphore(64)
        self._inflight = 0
        self._stats_lock = threading.Lock()
        self._served: dict[str, int] = dict.fromkeys(OPS, 0)
        self._failed: dict[str, int] = dict.fromkeys(OPS, 0)
        self._pending: set[_Pending] = set()
        self._listeners: list = []
        self._stopping = False
        self._stop_requested = threading.Event()
        self._stopped = threading.Event()
        self._t_start = time.time()
        self._pkg_version = _package_version()

    # -- lifecycle
    def start(self) -> GraspService:
        """Start workers, open the session, declare queryables and the token; return self.

        Raises
        ------
        InputError
            The zenoh config or an endpoint is unusable (e.g. the listen port is
            taken), the replica id is already live, or the workers cannot start.
            Everything started so far is stopped again.
        """
        try:
            self._start()
        except BaseException:
            self.stop()
            raise
        return self

    def _start(self) -> None:
        import zenoh

        c = self.config
        listen = replica_listen(c)
        try:
            conf = zenoh_config(c.zenoh_config, listen=listen, connect=c.connect)
            for path, value in c.zenoh_overrides:
                conf.insert_json5(path, value)
            self._session = zenoh.open(conf)
        except InputError:
            raise
        except Exception as exc:  # zenoh.ZError: bad endpoint, port in use, bad config
            from fgrasp_core.zenoh import session_error_message

            raise InputError(session_error_message(exc, listen=listen, connect=c.connect),
                             field="listen", code="format") from None
        self._pool = self._new_pool()
        try:
            self._pool.start(timeout=120)
        except RuntimeError:
            raise InputError("the worker processes died while starting (run the service from "
                             "a module or a script with an `if __name__ == '__main__':` guard)",
                             field="workers", code="format") from None
        token_key = replica_key(c.prefix, self.replica_id)
        if any(r.ok is not None for r in self._session.liveliness().get(token_key, timeout=1.0)):
            raise InputError(f"replica id {self.replica_id!r} is already serving {c.prefix}; "
                             f"give each replica its own --replica-id", field="replica_id",
                             code="exists")
        for op in OPS:
            suffix = "objects/**" if op == "objects" else op
            for base in (c.prefix, replica_key(c.prefix, self.replica_id)):
                key = f"{base}/{suffix}"
                q = self._session.declare_queryable(key, self._callback(op, base),
                                                    complete=True)
                self._declared.append(q)
        self._token = self._session.liveliness().declare_token(token_key)
        log.info("replica %s serving %s/{%s} (%d workers, capacity %d, data %s)",
                 self.replica_id, c.prefix, ",".join(OPS), c.workers, c.capacity, self.data_dir)

    def _new_pool(self) -> WorkerPool:
        threads = self.config.threads
        # spawn, not fork: forking a process that runs zenoh's threads is unsafe; the
        # thread-bounding variables are set while a worker starts (it reads them when it
        # imports numpy)
        return WorkerPool(self.config.workers, initializer=worker_init, initargs=(threads,),
                          env=dict.fromkeys(THREAD_ENV, str(threads)), context="spawn")

    def wait(self, timeout: float | None = None) -> bool:
        """Block until a stop is requested or done (or ``timeout`` s); return whether it was."""
        return self._stop_requested.wait(timeout)

    def request_stop(self) -> None:
        """Make :meth:`wait` return (safe from a signal handler); call :meth:`stop` after."""
        self._stop_requested.set()

    def stop(self) -> None:
        """Withdraw the token and queryables, answer what is pending, stop workers, close."""
        if self._stopping:
            self._stopped.wait(10)
            return
        self._stopping = True
        self._stop_requested.set()
        try:
            if self._token is not None:
                self._token.undeclare()
            for q in self._declared:
                q.undeclare()
        except Exception as exc:
            log.warning("undeclare failed: %s", exc)
        self._declared.clear()
        for p in list(self._pending):
            p.err(ServiceError(ErrorCode.UNAVAILABLE, f"replica {self.replica_id} is shutting "
                               f"down; retry on another replica"))
        self._intake.shutdown(wait=False, cancel_futures=True)
        if self._pool is not None:
            self._pool.shutdown()
        if self._session is not None:
            self._session.close()
            self._session = None
        self._stopped.set()

    def __enter__(self) -> GraspService:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- stats
    def _count(self, op: str, *, ok: bool) -> None:
        with self._stats_lock:
            (self._served if ok else self._failed)[op] += 1

    def health(self) -> dict:
        """Return the ``health-reply`` document (schemas/health-reply.json)."""
        with self._stats_lock:
            served, failed, inflight = dict(self._served), dict(self._failed), self._inflight
        w = self.config.workers
        pids = self._pool.pids() if self._pool is not None else []
        return {"prefix": self.config.prefix, "package_version": self._pkg_version,
                "uptime_s": time.time() - self._t_start, "workers": w,
                "threads_per_worker": self.config.threads,
                "capacity": self.config.capacity, "running": min(inflight, w),
                "queue_depth": max(0, inflight - w), "served": served, "failed": failed,
                "limits": self.limits.to_dict(), "worker_pids": pids}

    # -- queries
    def _callback(self, op: str, base: str):
        def on_query(query) -> None:
            # Runs on zenoh's callback thread: take a slot, hand on, return.
            key = _reply_key(query, base, op)
            p = _Pending(self, query, key, base, op)
            try:
                if self._stopping:
                    raise ServiceError(ErrorCode.UNAVAILABLE, f"replica {self.replica_id} is "
                                       f"shutting down; retry on another replica")
                if op == "health":
                    self._answer_health(p)
                    return
                # CPU work (and an object put, which carries a mesh to validate) takes a
                # worker slot; object get / list / delete only touch the disk
                heavy = op in _HEAVY or (op == "objects" and query.attachment is not None)
                sem = self._slots if heavy else self._light
                if not sem.acquire(blocking=False):
                    raise ServiceError(ErrorCode.BUSY, f"replica {self.replica_id} is busy: "
                                       f"{self.config.workers} workers and the queue are full "
                                       f"({self.config.capacity} requests in flight); retry "
                                       f"later or on another replica")
                with self._stats_lock:
                    self._pending.add(p)
                    if sem is self._slots:
                        self._inflight += 1
                try:
                    self._intake.submit(self._intake_job, p, sem)
                except BaseException:  # the intake pool is shut down: stopping
                    self._release(p, sem)
                    raise
            except ServiceError as exc:
                p.request_id = _peek_request_id(query)
                p.err(exc)
            except Exception as exc:
                if self._stopping:
                    p.err(ServiceError(ErrorCode.UNAVAILABLE, f"replica {self.replica_id} is "
                                       f"shutting down; retry on another replica"))
                    return
                log.exception("%s: callback failed", op)
                p.err(ServiceError(ErrorCode.INTERNAL, f"{op}: {type(exc).__name__}: {exc}"))
        return on_query

    def _release(self, p: _Pending, sem) -> None:
        with self._stats_lock:
            self._pending.discard(p)
            if sem is self._slots:
                self._inflight -= 1
        sem.release()

    def _answer_health(self, p: _Pending) -> None:
        q = p.query
        req = decode_request("health-request", _bytes(q.payload), _bytes(q.attachment),
                             self.limits, allow_empty=True)
        p.request_id = req.request_id
        p.ok("health-reply", self.health())

    def _intake_job(self, p: _Pending, sem) -> None:
        handed_on = False
        try:
            q = p.query
            payload, attachment = _bytes(q.payload), _bytes(q.attachment)
            if p.op == "objects":
                handed_on = self._objects(p, sem, payload, attachment)
                return
            req = decode_request(f"{p.op}-request", payload, attachment, self.limits)
            p.request_id = req.request_id
            doc, blob = req.doc, req.blob
            self._check_request(p.op, doc, blob)
            deadline = deadline_seconds(doc, self.limits)
            self._submit(p, sem, p.op, doc, blob, deadline)
            handed_on = True
        except ServiceError as exc:
            p.err(exc)
        except InputError as exc:
            p.err(ServiceError.from_input_error(exc))
        except Exception as exc:
            log.exception("%s: intake failed", p.op)
            p.err(ServiceError(ErrorCode.INTERNAL, f"{p.op}: {type(exc).__name__}: {exc}"))
        finally:
            if not handed_on:
                self._release(p, sem)

    def _check_plan_size(self, doc: dict) -> None:
        lim = self.limits
        if doc.get("n_samples", 0) > lim.max_samples:
            raise ServiceError(ErrorCode.TOO_LARGE, f"n_samples {doc['n_samples']} is above "
                               f"the limit of {lim.max_samples}", field="n_samples",
                               reason="samples")
        if doc.get("top_k", 0) > lim.max_top_k:
            raise ServiceError(ErrorCode.TOO_LARGE, f"top_k {doc['top_k']} is above the "
                               f"limit of {lim.max_top_k}", field="top_k", reason="top_k")

    def _check_request(self, op: str, doc: dict, blob: bytes | None) -> None:
        lim = self.limits
        if op in ("plan", "compare", "hold"):
            self._check_plan_size(doc)
            has_id = doc.get("object_id") is not None
            if has_id == (blob is not None):
                raise ServiceError(ErrorCode.SCHEMA, f"{op}: give either object_id or an "
                                   f"attached FrictionMesh PLY (payload, with the JSON as "
                                   f"attachment), not {'both' if has_id else 'neither'}",
                                   field="object_id", reason="required")
            if has_id:
                self.store.stat_key(doc["object_id"])  # not_found before taking a worker
            else:
                check_blob_limits(blob, lim, field="mesh", kind="mesh")
        elif op == "next_stroke":
            if blob is None:
                raise ServiceError(ErrorCode.SCHEMA, "next_stroke: attach the estimated cloud "
                                   "PLY as the payload (the JSON goes in the attachment)",
                                   field="cloud", reason="required")
            check_blob_limits(blob, lim, field="cloud", kind="cloud")
            k = len(doc.get("touched_xyz", []))
            if k > lim.max_trace_samples:
                raise ServiceError(ErrorCode.TOO_LARGE, f"touched_xyz has {k} points, more than "
                                   f"the limit of {lim.max_trace_samples}", field="touched_xyz",
                                   reason="trace_samples")
        elif op in ("estimate", "mesh", "grasp"):
            if op == "grasp":
                self._check_plan_size(doc)
            if blob is None:
                raise ServiceError(ErrorCode.SCHEMA, f"{op}: attach the point cloud PLY as the "
                                   f"payload (the JSON goes in the attachment)", field="cloud",
                                   reason="required")
            check_blob_limits(blob, lim, field="cloud", kind="cloud")
            if op in ("estimate", "grasp"):
                k = max(len(doc["trace"].get(f, [])) for f in ("contact_xyz", "f_normal", "t"))
                if k > lim.max_trace_samples:
                    raise ServiceError(ErrorCode.TOO_LARGE, f"trace has {k} samples, more than "
                                       f"the limit of {lim.max_trace_samples}", field="trace",
                                       reason="trace_samples")

    def submit_job(self, fn, *args, deadline: float):
        """Run ``fn(*args)`` (a picklable, module-level function) in a worker process.

        Returns its Future, which raises :class:`JobTimeout` when the job has not
        finished ``deadline`` seconds from now (its worker is then killed and
        replaced) and :class:`WorkerDied` when the worker died under it.
        ServiceError (unavailable) when the replica is stopping. For front ends
        beside the JSON queryables (grasp_service.ros2).
        """
        try:
            return self._pool.submit(fn, *args, deadline=deadline)
        except RuntimeError:  # the pool is shut down: stopping
            raise ServiceError(ErrorCode.UNAVAILABLE, f"replica {self.replica_id} is shutting "
                               f"down; retry on another replica") from None

    @property
    def session(self):
        """The open zenoh session (None before start / after stop)."""
        return self._session

    def add_result_listener(self, fn) -> None:
        """Call ``fn(op, header, data)`` after each successful worker result is sent
        (from a pool thread: ``fn`` must return quickly; its exceptions are logged)."""
        self._listeners.append(fn)

    def _submit(self, p: _Pending, sem, job: str, doc: dict, blob, deadline: float) -> None:
        fut = self.submit_job(run_job, job, self.data_dir, doc, blob, deadline=deadline)
        fut.add_done_callback(lambda f: self._on_done(p, sem, f, deadline))

    def _on_done(self, p: _Pending, sem, fut, deadline: float) -> None:
        try:
            if fut.cancelled():
                return
            exc = fut.exception()
            if isinstance(exc, JobTimeout):
                p.err(ServiceError(ErrorCode.TIMEOUT, f"{p.op} did not finish within its "
                                   f"deadline of {deadline * 1000:.0f} ms (the work was "
                                   f"stopped); ask for less work (n_samples, faces) or give a "
                                   f"larger deadline_ms", field="deadline_ms"))
                return
            if isinstance(exc, WorkerDied):
                p.err(ServiceError(ErrorCode.INTERNAL, f"{p.op}: the worker process died while "
                                   f"serving this request (out of memory or a crash); a new "
                                   f"worker was started", reason="worker_died"))
                return
            if exc is not None:
                p.err(ServiceError(ErrorCode.INTERNAL, f"{p.op}: {type(exc).__name__}: {exc}"))
                return
            res = fut.result()
            if res[0] == "ok":
                header, data, work_s = res[1], res[2], res[3]
                header["service_timing"] = {"work_s": work_s,
                                            "total_s": time.perf_counter() - p.t0}
                message = "object-info" if p.op == "objects" else f"{p.op}-reply"
                p.ok(message, jsonable(header), data)
                for listener in self._listeners:
                    try:
                        listener(p.op, header, data)
                    except Exception:
                        log.exception("%s: result listener failed", p.op)
            else:
                p.err(ServiceError(res[1], res[2], field=res[3], reason=res[4]))
        except (CancelledError, Exception) as exc:
            p.err(ServiceError(ErrorCode.INTERNAL, f"{p.op}: {type(exc).__name__}: {exc}"))
        finally:
            self._release(p, sem)

    # -- objects
    def _objects(self, p: _Pending, sem, payload, attachment) -> bool:
        """Serve one ``objects/**`` query; return True when handed to a worker."""
        base, qkey = p.base, str(p.query.key_expr)
        req = decode_request("objects-request", payload, attachment, self.limits,
                             allow_empty=True)
        p.request_id = req.request_id
        doc, blob = req.doc, req.blob
        if qkey == f"{base}/objects" or qkey.startswith(f"{base}/objects/"):
            rest = qkey[len(base) + len("/objects"):].lstrip("/")
        else:  # a wider wildcard such as <prefix>/** reached this queryable
            rest = "**"
        op = doc.get("op") or ("put" if blob is not None else "get" if rest else "list")
        _check_object_selector(p.query, qkey, rest, doc.get("op") or (
            "put" if blob is not None else None))
        if any(c in rest for c in "*$") or op == "list":
            if rest and not any(c in rest for c in "*$"):
                raise ServiceError(ErrorCode.SCHEMA, "objects: list is asked on "
                                   "<prefix>/objects (or a wildcard key), not on one id",
                                   field="op")
            self._list(p, base, qkey)
            return False
        oid = check_object_id(rest)
        if op == "get":
            info = self.store.info(oid).to_dict()
            p.ok("object-info", info, self.store.get_bytes(oid))
        elif op == "delete":
            existed = self.store.delete(oid)
            if not existed:
                raise InputError(f"object {oid!r} is not stored", field="object_id",
                                 code="not_found")
            p.ok("object-info", {"id": oid, "deleted": True})
        else:  # put: validating the mesh is CPU work for a worker
            if blob is None or sem is not self._slots:
                raise ServiceError(ErrorCode.SCHEMA, f"objects/{oid}: put needs the "
                                   f"FrictionMesh PLY as payload (JSON as attachment)",
                                   field="mesh", reason="required")
            check_blob_limits(blob, self.limits, field="mesh", kind="mesh")
            self._submit(p, sem, "put", {**doc, "object_id": oid}, blob,
                         deadline_seconds(doc, self.limits))
            return True
        return False

    def _list(self, p: _Pending, base: str, qkey: str) -> None:
        import zenoh

        infos = self.store.list()
        if qkey == f"{base}/objects":
            p.ok("objects-list", {"objects": [i.to_dict() for i in infos]})
            return
        # a wildcard query: one reply per stored object, on its own key
        ke = zenoh.KeyExpr(qkey)
        with p.lock:
            if p.done:
                return
            p.done = True
            try:
                for info in infos:
                    k = f"{base}/objects/{info.id}"
                    if ke.intersects(k):
                        doc = {"version": VERSION, "replica": self.replica_id, **info.to_dict()}
                        p.query.reply(k, dumps(doc), encoding=encoding_for("object-info"))
                self._count("objects", ok=True)
            finally:
                p._finish()


def _check_object_selector(query, qkey: str, rest: str, op: str | None) -> None:
    """Refuse an ``objects/**`` query whose key does not name what it would change.

    A wildcard names no single object, so an explicit put / delete / get (``op``,
    or an attached mesh) on one is an error, not a listing; and zenoh reads
    ``objects/a?b`` as key ``objects/a`` with selector parameters ``b``, so
    selector parameters are refused rather than storing under ``a``.
    """
    params = query.parameters
    if params is not None and not params.is_empty():
        raise ServiceError(ErrorCode.SCHEMA, f"objects: {qkey}?{clip(str(params), 80)}: "
                           f"selector parameters are not accepted ('?' starts them in zenoh, "
                           f"so this names {qkey!r}); object ids are letters, digits, '_', "
                           f"'.', '-'", field="object_id", reason="selector")
    if op in ("put", "delete", "get") and any(c in rest for c in "*$"):
        raise ServiceError(ErrorCode.SCHEMA, f"objects: {op} needs one object id, not the "
                           f"wildcard key {clip(qkey, 120)!r}", field="object_id",
                           reason="wildcard")


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("friction-grasp")
    except PackageNotFoundError:
        return "unknown"


def _peek_request_id(query) -> str | None:
    """Return the request_id of a query refused before decoding (busy, shutting down)."""
    try:
        z = query.attachment if query.attachment is not None else query.payload
        data = _bytes(z) or b""
        if len(data) > 64 * 1024:
            return None
        rid = json.loads(data).get("request_id")
        return rid if isinstance(rid, str) else None
    except Exception:
        return None


def _bytes(z) -> bytes | None:
    return None if z is None else z.to_bytes()


def _reply_key(query, base: str, op: str) -> str:
    """Return the key to answer on: the query's own key when concrete, else the op's key."""
    k = str(query.key_expr)
    if op == "objects" or not any(c in k for c in "*$"):
        return k
    return f"{base}/{op}"
