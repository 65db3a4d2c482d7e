"""A pool of worker processes whose jobs have deadlines: a late job's worker is killed.

``concurrent.futures.ProcessPoolExecutor`` cannot stop a job that has started:
a request past its deadline was answered ``timeout`` while its worker stayed
busy, so a few hostile requests (a PLY that loops over 10^12 empty rows) took
every worker for good. Here each worker is one process with its own pipe; a
supervisor thread hands jobs to idle workers in order, and when a job's
deadline passes it kills that worker (SIGKILL: the job may be deep in C code)
and starts a fresh one, so only that job is lost. A worker that dies for any
other reason (out of memory, a crash) fails only its own job and is replaced.
A worker acknowledges each job before it runs it; a job whose worker died before
the acknowledgement never started (the worker was already dead, or killed, when
the job was handed over), so it goes back to the front of the queue for the
next worker instead of failing (at most :data:`MAX_HANDOVERS` times).

Workers die with their parent, busy or idle, even on ``kill -9`` of the parent:
on Linux the kernel sends them SIGKILL (``PR_SET_PDEATHSIG``, set through
``prctl``; the signal follows the *thread* that started the worker, so every
worker is started by the long-lived supervisor thread), and a watchdog thread
in each worker exits when its parent is gone (``getppid`` changes), which also
covers platforms without ``prctl``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
from collections import deque
from concurrent.futures import Future

__all__ = ["WorkerPool", "JobTimeout", "WorkerDied", "die_with_parent"]

log = logging.getLogger("grasp_service.worker_pool")

_PR_SET_PDEATHSIG = 1

#: Times a job may be handed to a worker that dies before acknowledging it, before the
#: job fails with :class:`WorkerDied` (workers dying at start-up over and over).
MAX_HANDOVERS = 3
_ENV_LOCK = threading.Lock()


class JobTimeout(Exception):
    """The job did not finish before its deadline (its worker, if it had one, was killed)."""


class WorkerDied(Exception):
    """The worker process running the job died (out of memory, a crash, killed)."""


def die_with_parent(parent_pid: int) -> None:
    """Make this process end when ``parent_pid`` (its parent) ends, however it ends."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the watchdog below still works
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="fgrasp-parent-watch", daemon=True).start()


def _worker_main(conn, parent_pid: int, initializer, initargs) -> None:
    """Run jobs received on ``conn`` until the pipe closes; answer each on ``conn``."""
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)
    conn.send(("ready", os.getpid()))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            break
        if msg is None:
            break
        job_id, fn, args = msg
        try:
            conn.send(("started", job_id))
        except (OSError, ValueError):
            break
        try:
            out = ("ok", fn(*args))
        except BaseException as exc:  # a job must never take its worker down with it
            out = ("exc", f"{type(exc).__name__}: {exc}"[:2000])
        try:
            conn.send((job_id, out))
        except (OSError, ValueError):
            break
    os._exit(0)


class _Job:
    __slots__ = ("id", "fn", "args", "future", "deadline", "handovers")

    def __init__(self, job_id, fn, args, deadline):
        self.id, self.fn, self.args, self.deadline = job_id, fn, args, deadline
        self.future: Future = Future()
        self.handovers = 0  # times handed to a worker (set running on the first)


class _Worker:
    __slots__ = ("proc", "conn", "ready", "job", "acknowledged", "started")

    def __init__(self, proc, conn):
        self.proc, self.conn = proc, conn
        self.ready = False
        self.job: _Job | None = None
        self.acknowledged = False  # the worker said it started ``job``
        self.started = time.monotonic()


class WorkerPool:
    """``n`` worker processes running jobs with deadlines.

    Parameters
    ----------
    n : int
        Worker processes.
    initializer, initargs
        Run once in each worker before its first job.
    env : dict of str -> str, optional
        Environment variables set while a worker is started (e.g. BLAS thread
        counts, read when the worker imports numpy), restored after.
    context : str
        multiprocessing start method; ``"spawn"`` (forking a process that runs
        zenoh's threads is unsafe).
    """

    def __init__(self, n: int, *, initializer=None, initargs=(), env: dict | None = None,
                 context: str = "spawn"):
        import multiprocessing

        if n < 1:
            raise ValueError(f"a pool needs >= 1 worker, got {n}")
        self.n = n
        self._ctx = multiprocessing.get_context(context)
        self._init, self._initargs, self._env = initializer, tuple(initargs), dict(env or {})
        self._queue: deque[_Job] = deque()
        self._workers: list[_Worker] = []
        self._lock = threading.Lock()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._next_id = 0
        self._stopping = False
        self._failures = 0     # workers in a row that died before they were ready
        self._respawn_at = 0.0
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fgrasp-worker-pool",
                                        daemon=True)

    # -- public
    def start(self, timeout: float = 120.0) -> WorkerPool:
        """Start the workers; return once all are ready.

        Raises
        ------
        RuntimeError
            The workers keep dying while they start, or are not ready in ``timeout`` s.
        """
        self._thread.start()
        if not self._ready.wait(timeout):
            self.shutdown()
            raise RuntimeError(f"the worker processes were not ready within {timeout:g} s")
        if self._stopping:
            raise RuntimeError("the worker processes died while starting")
        return self

    def submit(self, fn, *args, deadline: float) -> Future:
        """Queue ``fn(*args)`` for a worker; return its Future.

        The Future raises :class:`JobTimeout` when the job has not finished
        ``deadline`` seconds from now (counting the wait for a worker), and
        :class:`WorkerDied` when its worker died under it. ``fn`` and ``args``
        must pickle.
        """
        if self._stopping:
            raise RuntimeError("the worker pool is shut down")
        with self._lock:
            self._next_id += 1
            job = _Job(self._next_id, fn, args, time.monotonic() + float(deadline))
            self._queue.append(job)
        self._wake()
        return job.future

    def ready_workers(self) -> int:
        """Return how many workers are started and ready for a job (busy or idle)."""
        with self._lock:
            return sum(1 for w in self._workers if w.ready)

    def pids(self) -> list[int]:
        """Return the process ids of the live workers."""
        with self._lock:
            return [w.proc.pid for w in self._workers if w.proc.pid is not None]

    def shutdown(self) -> None:
        """Fail queued and running jobs, stop every worker and the supervisor thread."""
        self._stopping = True
        self._wake()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(15)

    # -- supervisor thread (the only one that starts, kills or talks to workers)
    def _wake(self) -> None:
        with self._lock:  # never write to a closed (and maybe reused) descriptor
            if self._wake_w is not None:
                with contextlib.suppress(BlockingIOError, OSError):
                    os.write(self._wake_w, b"x")

    def _spawn(self) -> None:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, name="fgrasp-worker", daemon=True,
                                 args=(child, os.getpid(), self._init, self._initargs))
        with _ENV_LOCK:
            saved = {k: os.environ.get(k) for k in self._env}
            os.environ.update(self._env)
            try:
                proc.start()
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
        child.close()
        with self._lock:
            self._workers.append(_Worker(proc, parent))

    def _retire(self, w: _Worker, *, kill: bool) -> None:
        if kill and w.proc.is_alive():
            w.proc.kill()
        w.proc.join(5)
        w.conn.close()
        with self._lock:
            self._workers.remove(w)

    def _run(self) -> None:
        from multiprocessing.connection import wait

        try:
            while not self._stopping:
                self._top_up()
                self._dispatch()
                now = time.monotonic()
                deadlines = [j.deadline for j in self._queue]
                deadlines += [w.job.deadline for w in self._workers if w.job is not None]
                timeout = max(0.0, min(deadlines, default=now + 1.0) - now)
                if len(self._workers) < self.n:
                    timeout = min(timeout, max(0.0, self._respawn_at - now) + 0.01)
                waitables = [self._wake_r]
                for w in self._workers:
                    waitables += [w.conn, w.proc.sentinel]
                ready = wait(waitables, timeout=min(timeout, 1.0))
                if self._wake_r in ready:
                    with contextlib.suppress(BlockingIOError, OSError):
                        os.read(self._wake_r, 4096)
                for w in list(self._workers):
                    if w.conn in ready:
                        self._receive(w)
                    elif w.proc.sentinel in ready:
                        self._died(w)
                self._expire(time.monotonic())
        except Exception:  # a bug here must not leave workers or futures hanging
            log.exception("worker pool supervisor failed")
        finally:
            self._stopping = True
            self._close()

    def _top_up(self) -> None:
        while (len(self._workers) < self.n and not self._stopping
               and time.monotonic() >= self._respawn_at):
            self._spawn()
        if not self._ready.is_set() and self._workers and all(w.ready for w in self._workers) \
                and len(self._workers) == self.n:
            self._ready.set()

    def _dispatch(self) -> None:
        for w in self._workers:
            if not self._queue:
                return
            if w.ready and w.job is None and w.proc.is_alive():
                with self._lock:
                    job = self._queue.popleft()
                if job.handovers == 0 and not job.future.set_running_or_notify_cancel():
                    continue
                job.handovers += 1
                try:
                    w.conn.send((job.id, job.fn, job.args))
                except (OSError, ValueError, EOFError) as exc:
                    if job.handovers < MAX_HANDOVERS:  # never reached it: the next worker
                        with self._lock:
                            self._queue.appendleft(job)
                    else:
                        job.future.set_exception(
                            WorkerDied(f"cannot hand the job to a worker: {exc}"))
                    self._retire(w, kill=True)
                    return
                w.job, w.acknowledged = job, False

    def _receive(self, w: _Worker) -> None:
        try:
            msg = w.conn.recv()
        except (EOFError, OSError):
            self._died(w)
            return
        if msg[0] == "ready":
            w.ready = True
            self._failures = 0
            return
        if msg[0] == "started":
            w.acknowledged = w.job is not None and w.job.id == msg[1]
            return
        job_id, (kind, value) = msg
        job, w.job = w.job, None
        if job is None or job.id != job_id:
            return
        if kind == "ok":
            job.future.set_result(value)
        else:
            job.future.set_exception(RuntimeError(value))

    def _died(self, w: _Worker) -> None:
        job = w.job
        self._retire(w, kill=True)
        code = w.proc.exitcode
        if not w.ready:
            self._failures += 1
            self._respawn_at = time.monotonic() + min(10.0, 0.5 * 2 ** self._failures)
            if self._failures >= 3 and not self._ready.is_set():
                log.error("worker processes die while starting (exit code %s)", code)
                self._stopping = True
                self._ready.set()
        if job is None or job.future.done():
            return
        if not w.acknowledged and job.handovers < MAX_HANDOVERS:
            with self._lock:  # it never started: the next worker takes it first
                self._queue.appendleft(job)
            return
        job.future.set_exception(WorkerDied(f"the worker process died (exit code {code})"))

    def _expire(self, now: float) -> None:
        late = [j for j in self._queue if j.deadline <= now]
        for job in late:
            with self._lock:
                self._queue.remove(job)
            # a job back in the queue after a handover is running already
            if job.handovers > 0 or job.future.set_running_or_notify_cancel():
                job.future.set_exception(JobTimeout("the job waited past its deadline"))
        for w in list(self._workers):
            job = w.job
            if job is not None and job.deadline <= now:
                log.warning("job %d ran past its deadline: killing worker %s", job.id,
                            w.proc.pid)
                w.job = None
                self._retire(w, kill=True)
                job.future.set_exception(JobTimeout("the job ran past its deadline; its "
                                                    "worker was stopped"))

    def _close(self) -> None:
        with self._lock:
            queued, self._queue = list(self._queue), deque()
        for job in queued:
            if job.future.set_running_or_notify_cancel():
                job.future.set_exception(RuntimeError("the worker pool was shut down"))
        for w in list(self._workers):
            with contextlib.suppress(OSError, ValueError):
                w.conn.send(None)
        for w in list(self._workers):
            w.proc.join(0.5)
            job = w.job
            self._retire(w, kill=True)
            if job is not None and not job.future.done():
                job.future.set_exception(RuntimeError("the worker pool was shut down"))
        self._ready.set()
        with self._lock:
            for fd in (self._wake_r, self._wake_w):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._wake_w = None
